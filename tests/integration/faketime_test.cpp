// Wall-clock steps on one service at a time (issue 10, part 2): the report scenario (its first three
// runs, one step in each) runs on the
// whole system (`trocar chaos --passes 1`, which starts it as `trocar demo` does) with ONE service
// under Debian's libfaketime (LD_PRELOAD, FAKETIME_TIMESTAMP_FILE re-read at every clock call with
// FAKETIME_NO_CACHE=1, so the offset changes mid-run). Its wall clock is stepped by -10 s, then
// -150 ms, then +10 s, each 1 s into an RCM move. FAKETIME_DONT_FAKE_MONOTONIC=1: a real wall-clock
// step never moves CLOCK_MONOTONIC, so neither does the test's. Ordering is by (writer, counter)
// and freshness by the receiver's monotonic time, so the figures must be those of an unstepped run
// made in the same test (done, no stop, every run's max|x_c| within the normal spread of it), and
// `trocar log check` must find nothing applied stale or out of order in the recording.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "process.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

constexpr const char* kLibfaketime = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1";  // `trocar chaos`'s default

constexpr double kRcmBound = 0.5e-3;   // the bound on every run's max |x_c| [m]
constexpr double kSpread = 0.15e-3;    // spread of max |x_c| between two clean runs on a loaded 2-core machine [m]
constexpr double kDepthPerRun = 0.03;  // 1 cm/s for 3 s [m]
constexpr double kDepthTol = 0.005;    // servo lag and timing [m]
constexpr double kOffsetTol = 0.03;    // heartbeat utime against the test's clock: bus latency [s]
const std::vector<double> kSteps = {-10.0, -0.150, 10.0};  // the steps, in this order [s]
constexpr std::size_t kRuns = 3;  // the report's first three runs: one step in each [-]

struct PassRun {
  nlohmann::json report;   // chaos.json
  nlohmann::json summary;  // the pass's summary.json
};

nlohmann::json read_json(const fs::path& path) {
  std::ifstream in(path);
  if (!in) return nullptr;
  return nlohmann::json::parse(in, nullptr, false);
}

std::string test_name() {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  std::string name = std::string(info->test_suite_name()) + "_" + info->name();
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  return name;
}

//! The report scenario with its first kRuns runs only (the steps fall in the first three; a
//! fourth run would add 6 s to each of the five passes), its arm path made absolute.
fs::path three_run_scenario() {
  const fs::path source = fs::path(TROCAR_SOURCE_DIR) / "config/scenarios/report.yaml";
  std::ifstream in(source);
  std::string text, line;
  std::size_t runs = 0;
  bool in_runs = false;
  while (std::getline(in, line)) {
    if (line.rfind("arm: ", 0) == 0) line = "arm: " + (source.parent_path() / "../arms/lab_arm.yaml").string();
    if (line.rfind("runs:", 0) == 0) in_runs = true;
    if (in_runs && line.rfind("  - ", 0) == 0 && ++runs > kRuns) continue;
    text += line + "\n";
  }
  EXPECT_GT(runs, kRuns) << source << ": expected the report's four runs";
  const fs::path path = fs::path(TROCAR_TEST_LOG_DIR) / "faketime_report_three_runs.yaml";
  std::ofstream(path) << text;
  return path;
}

//! One scenario pass under `trocar chaos`; `faketime` empty = the unstepped run.
PassRun run_pass(const std::string& faketime) {
  const std::string what = faketime.empty() ? "unstepped" : faketime;
  const fs::path out = fs::path(TROCAR_TEST_LOG_DIR) / (test_name() + "_" + what);
  fs::remove_all(out);
  static const fs::path scenario = three_run_scenario();
  std::vector<std::string> args = {"chaos", "--seed", "1", "--passes", "1", "--scenario", scenario.string(),
                                   "--out", out.string()};
  if (faketime.empty()) {
    args.insert(args.end(), {"--faults", "none"});
  } else {
    args.insert(args.end(), {"--faults", "clock-step", "--faketime", faketime, "--clock-steps=-10,-0.15,10"});
  }
  const double start = monotonic_s();
  ChildProcess chaos(TROCAR_EXE, args, out.string() + ".log");
  const ExitStatus exit = chaos.wait(240.0);
  std::cout << "--- " << what << " (" << monotonic_s() - start << " s) ---\n" << chaos.log();
  EXPECT_TRUE(exit.exited) << what << ": trocar chaos did not finish";
  EXPECT_EQ(exit.code, 0) << what << ": see " << out;
  PassRun run;
  run.report = read_json(out / "chaos.json");
  if (run.report.is_object() && !run.report["passes"].empty()) {
    run.summary = read_json(run.report["passes"][0]["summary"].get<std::string>());
  }
  return run;
}

//! What every run, stepped or not, must show: the scenario done, no stop, the log check passed.
void expect_clean(const PassRun& run, const std::string& what) {
  SCOPED_TRACE(what);
  ASSERT_TRUE(run.report.is_object()) << "no chaos.json";
  ASSERT_TRUE(run.summary.is_object()) << "no pass summary";
  EXPECT_EQ(run.summary["outcome"], "done") << run.summary["detail"];
  // No stop from the first step to the last. (A monitor that starts late on a loaded machine can
  // latch "no joint state" before the scenario begins; the operator's clear then comes first.)
  for (const nlohmann::json& step : run.summary["steps"]) {
    EXPECT_EQ(step["safety_stops"].get<int>(), 0) << step["kind"] << " " << step["index"];
    EXPECT_EQ(step["result"], "done") << step["kind"] << " " << step["index"];
  }
  EXPECT_EQ(run.report["stops_latched"].get<int>(), run.report["clears"]["accepted"].get<int>())
      << "every stop was one before the scenario, cleared";
  EXPECT_TRUE(run.report["errors"].empty()) << run.report["errors"].dump();
  ASSERT_EQ(run.report["checks"].size(), 1u) << "one bus, one recording";
  const nlohmann::json& check = run.report["checks"][0];
  EXPECT_EQ(check["exit_code"].get<int>(), 0) << "trocar log check: " << check["first"].get<std::string>();
  EXPECT_EQ(check["violations"].get<int>(), 0);
  ASSERT_EQ(run.summary["runs"].size(), kRuns);
  for (const nlohmann::json& r : run.summary["runs"]) {
    EXPECT_LT(r["max_rcm_error_m"].get<double>(), kRcmBound);
    EXPECT_EQ(r["safety_stops"].get<int>(), 0);
    EXPECT_NEAR(r["depth_end_m"].get<double>() - r["depth_start_m"].get<double>(), kDepthPerRun, kDepthTol);
  }
}

// One case: the unstepped run, then each service in turn alone under libfaketime, compared with
// that one unstepped run (ctest runs every gtest case in a process of its own, so two cases would
// each need their own 35 s reference pass).
TEST(WallClockSteps, OfOneServiceAtATimeDuringRcmMovesChangeNoFigureAndApplyNothingStale) {
  if (!std::filesystem::exists(kLibfaketime)) GTEST_SKIP() << kLibfaketime << " not found: install Debian's faketime";
  const PassRun unstepped = run_pass("");
  ASSERT_NO_FATAL_FAILURE(expect_clean(unstepped, "unstepped"));
  for (const std::string service : {"arm_sim", "rcm_controller", "distance_monitor", "planner"}) {
    const PassRun stepped = run_pass(service);
    ASSERT_NO_FATAL_FAILURE(expect_clean(stepped, service));
    SCOPED_TRACE(service);
    EXPECT_EQ(stepped.report["faketime"], nlohmann::json::array({service})) << "one service under libfaketime";
    ASSERT_EQ(stepped.report["clock_steps_applied_s"].size(), kSteps.size()) << "every step was made";
    for (std::size_t i = 0; i < kSteps.size(); ++i) {
      EXPECT_DOUBLE_EQ(stepped.report["clock_steps_applied_s"][i].get<double>(), kSteps[i]);
    }
    // The steps reached the service: its heartbeats' utime ran 0, -10, -10.15, then -0.15 s off.
    const nlohmann::json& seen = stepped.report["clock_offsets_seen_s"][service];
    ASSERT_EQ(seen.size(), kSteps.size() + 1) << seen.dump();
    double offset = 0.0;
    for (std::size_t i = 0; i <= kSteps.size(); ++i) {
      EXPECT_NEAR(seen[i].get<double>(), offset, kOffsetTol) << "offset " << i << " of " << seen.dump();
      if (i < kSteps.size()) offset += kSteps[i];
    }
    for (std::size_t i = 0; i < kRuns; ++i) {
      const double a = unstepped.summary["runs"][i]["max_rcm_error_m"].get<double>();
      const double b = stepped.summary["runs"][i]["max_rcm_error_m"].get<double>();
      EXPECT_NEAR(b, a, kSpread) << "run " << i + 1 << ": max|x_c| stepped " << b << " m, unstepped " << a << " m";
    }
    const nlohmann::json& a = unstepped.summary["approach"];
    const nlohmann::json& b = stepped.summary["approach"];
    EXPECT_NEAR(b["position_error_m"].get<double>(), a["position_error_m"].get<double>(), kSpread);
  }
}

}  // namespace
}  // namespace trocar::integration
