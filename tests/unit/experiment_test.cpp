#include "experiment.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "scenario_observer.hpp"
#include "test_support.hpp"
#include "trocar/service/clock.hpp"

namespace trocar {
namespace {

constexpr double kRcmTol = 1e-6;       // the closed-loop bound on ‖x_c‖ [m]
constexpr double kDepthTol = 1e-4;     // insertion at the commanded speed [m]
constexpr double kApproachTol = 1e-6;  // approach pose error [m] / [rad]

ExperimentOptions options_for(const std::string& scenario) {
  ExperimentOptions options;
  options.scenario = scenario_path(scenario);
  return options;
}

std::vector<StepFigures> runs_of(const DemoSummary& summary) {
  std::vector<StepFigures> runs;
  for (const StepFigures& s : summary.steps) {
    if (s.is_run()) runs.push_back(s);
  }
  return runs;
}

TEST(Experiment, ReportScenarioOnLabArmApproachesAndKeepsTheRcmInEveryRun) {
  const ExperimentSummary summary = run_experiment(options_for("report.yaml"));
  ASSERT_TRUE(summary.approach.reachable);
  EXPECT_LT(summary.approach.position_error, kApproachTol);
  EXPECT_LT(summary.approach.rotation_error, kApproachTol);
  EXPECT_GT(summary.approach.min_clearance, 0.005);  // the scenario's margin
  const std::vector<StepFigures> runs = runs_of(summary.demo);
  ASSERT_EQ(runs.size(), 4u);
  for (const StepFigures& run : runs) {
    EXPECT_LT(run.max_rcm_error, kRcmTol) << run.v_u.transpose();
    EXPECT_NEAR(run.depth_end - run.depth_start, 0.03, kDepthTol) << run.v_u.transpose();
    EXPECT_NEAR(run.duration, 3.0, 1e-9);
    EXPECT_GT(run.min_joint_margin, 0.0) << run.v_u.transpose();
    EXPECT_GT(run.min_clearance, 0.0) << run.v_u.transpose();
    EXPECT_EQ(run.safety_stops, 0);
    EXPECT_EQ(run.samples, 3001);
    EXPECT_EQ(run.result, "done");
  }
  EXPECT_EQ(summary.demo.outcome, "done");
  EXPECT_EQ(summary.demo.arm_backend, "kinematic");
  EXPECT_EQ(summary.demo.steps.front().kind, "approach");
  EXPECT_EQ(summary.demo.steps.front().result, "done");
}

TEST(Experiment, ReportArmAsPrintedCannotReachTheReportsTargetAndSaysSo) {
  const ExperimentSummary summary = run_experiment(options_for("report_verbatim.yaml"));
  EXPECT_FALSE(summary.approach.reachable);
  EXPECT_GT(summary.approach.position_error, 1e-3);  // centimetres short, not a rounding issue
  EXPECT_TRUE(runs_of(summary.demo).empty());
  EXPECT_EQ(summary.demo.outcome, "failed");
  EXPECT_EQ(summary.demo.steps.front().result.rfind("failed: no approach pose", 0), 0u);
}

TEST(Experiment, AClearanceBelowTheSafetyThresholdStopsEveryRunAndAbortsTheScenario) {
  ExperimentOptions options = options_for("report.yaml");
  options.safety_clearance = 1.0;  // no pose is a metre from the ring: every run stops at once
  const ExperimentSummary summary = run_experiment(options);
  for (const StepFigures& run : runs_of(summary.demo)) {
    EXPECT_EQ(run.samples, 1);
    EXPECT_EQ(run.safety_stops, 1);
    EXPECT_EQ(run.result, "stopped: clearance below threshold");
  }
  EXPECT_EQ(summary.demo.outcome, "aborted");
  EXPECT_EQ(summary.demo.safety_stops, 4);
}

// Every key of `j` (objects recursively, the first element of arrays), as "a.b.c".
void collect_keys(const nlohmann::json& j, const std::string& prefix, std::set<std::string>& keys) {
  if (j.is_object()) {
    for (const auto& [key, value] : j.items()) {
      keys.insert(prefix + key);
      collect_keys(value, prefix + key + ".", keys);
    }
  } else if (j.is_array() && !j.empty() && j.front().is_structured()) {
    collect_keys(j.front(), prefix + "[].", keys);
  }
}

TEST(Experiment, KinematicAndSystemDemoWriteTheSameSummaryKeys) {
  const std::filesystem::path dir = temp_dir("experiment_test", "summary_keys");
  ExperimentOptions options = options_for("report.yaml");
  options.out_dir = dir.string();
  std::ostringstream out;
  ASSERT_EQ(run_experiment(options, out), 0);
  std::ifstream file(dir / "summary.json");
  const nlohmann::json kinematic = nlohmann::json::parse(file);

  // The system demo's side: its observer fed an approach step and one scenario run.
  service::ManualClock clock{0};
  service::LcmNode node("memq://", clock);
  const ArmModel arm = load_arm_model(arm_path("lab_arm.yaml"));
  ScenarioObserver observer(arm, load_scenario(options.scenario).incision, node);
  joint_state_t state{};
  state.num_joints = arm.dof();
  state.positions.assign(static_cast<std::size_t>(arm.dof()), 0.0);
  for (int k = 0; k < arm.dof(); ++k) state.positions[static_cast<std::size_t>(k)] = arm.mid_range()[k];
  scenario_status_t status{};
  status.state = scenario_status_t::STATE_RUNNING;
  for (const auto& [index, kind, run] : {std::tuple{0, "approach", -1}, std::tuple{1, "move", 0}}) {
    status.step_index = index;
    status.step_kind = kind;
    status.run_index = run;
    observer.add_scenario_status(status);
    observer.add_joint_state(state);
  }
  status.state = scenario_status_t::STATE_DONE;
  observer.add_scenario_status(status);
  DemoSummary system = to_summary(observer.observed(), arm.name, "/tmp/demo.lcm");
  system.arm_backend = "sim";
  const nlohmann::json live = nlohmann::json::parse(summary_json(system));

  std::set<std::string> kinematic_keys, live_keys;
  collect_keys(kinematic, "", kinematic_keys);
  collect_keys(live, "", live_keys);
  EXPECT_EQ(kinematic_keys, live_keys);
  EXPECT_TRUE(kinematic_keys.contains("runs.[].max_rcm_error_m"));
  EXPECT_TRUE(kinematic_keys.contains("approach.min_joint_margin_rad"));
  EXPECT_TRUE(kinematic_keys.contains("arm_backend"));
}

}  // namespace
}  // namespace trocar
