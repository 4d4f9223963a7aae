// Issue 10, per-run session keys on the real system: run 1 (`trocar up --record`, a real
// lcm-logger) holds, is stopped and cleared by the operator, and goes down; run 2 starts on the
// same URL with the same system key and a session of its own; run 1's recording is replayed into
// it with the real lcm-logplayer. Every replayed datagram is refused as bad_mac by every service
// that hears it (their heartbeats' counters and `trocar status` show it), nothing latches, nothing
// moves, no writer of run 1 is taken for a writer of run 2; and run 1's recording still checks
// (`trocar log check`) under its own session, not under run 2's.
#include <gtest/gtest.h>
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "process.hpp"
#include "rogue_audit.hpp"
#include "system_support.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/logging.hpp"
#include "trocar/service/session_key.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

constexpr double kStill = 1e-9;         // an arm that holds does not move at all [rad]
constexpr double kCommandTimeout = 60;  // a `trocar` command [s]
// Local multicast at real-time playback loses next to nothing; this much of each channel's
// recorded datagrams must be counted as bad_mac by each service that subscribes to it [-].
constexpr double kCountedFraction = 0.95;
const std::string kArm = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";  // the report scenario's
const std::vector<std::string> kServices = {"arm_sim", "distance_monitor", "rcm_controller"};

std::string log_path(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::string(TROCAR_TEST_LOG_DIR) + "/session_" + info->name() + "_" + what + ".log";
}

ExitStatus trocar(const std::string& label, const std::vector<std::string>& args, std::string& out) {
  ChildProcess child(TROCAR_EXE, args, log_path(label));
  const ExitStatus s = child.wait(kCommandTimeout);
  out = child.log();
  return s;
}

//! The one recording in `dir`.
std::string recording_in(const fs::path& dir) {
  std::string found;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() == ".lcm") found = e.path().string();
  }
  return found;
}

class Session : public testing::Test {
 protected:
  void SetUp() override {
    service::init_logging("session_test", "error");  // not every replayed datagram the test's node refuses
    url_ = udpm_url(unique_port());
  }
  void TearDown() override {
    std::string out;
    for (const fs::path& run : {dir_.path() / "run1", dir_.path() / "run2"}) {
      if (fs::exists(run / "services.json")) trocar("down", {"down", "--run-dir", run.string()}, out);
    }
  }
  std::string up(const fs::path& run, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"up", "--no-planner", "--lcm-url", url_, "--run-dir", run.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    std::string out;
    const ExitStatus s = trocar("up_" + run.filename().string(), args, out);
    EXPECT_TRUE(s.exited && s.code == 0) << out;
    return out;
  }

  TempDir dir_{"session"};
  std::string url_;
};

TEST_F(Session, ARecordingOfOneRunReplayedIntoAnotherRunOnTheSameBusIsRefusedAsBadMacAndMovesNothing) {
  const fs::path run1 = dir_.path() / "run1";
  const fs::path run2 = dir_.path() / "run2";
  const fs::path record1 = dir_.path() / "record1";
  std::string out;

  // --- run 1: holds, an operator stop and clear, down; lcm-logger records all of it ------------
  up(run1, {"--record", record1.string()});
  const std::string session1 = run_session(run1.string());
  ASSERT_EQ(session1.size(), 32u) << "services.json records no bus session";
  ASSERT_TRUE(trocar("stop1", {"safety", "stop", "--run-dir", run1.string(), "--reason", "run 1"}, out).code == 0)
      << out;
  ASSERT_TRUE(trocar("clear1", {"safety", "clear", "--run-dir", run1.string(), "--who", "run1"}, out).code == 0)
      << out;
  usleep(1'000'000);
  ASSERT_TRUE(trocar("down1", {"down", "--run-dir", run1.string()}, out).code == 0) << out;
  const std::string recording = recording_in(record1);
  ASSERT_FALSE(recording.empty()) << "no recording in " << record1;
  const std::optional<service::SessionNonce> beside =
      service::read_session_file(service::session_file_for(recording));
  ASSERT_TRUE(beside) << "no session file beside the recording";
  EXPECT_EQ(service::session_hex(*beside), session1);

  // Under its own session every recorded trocar message authenticates; `trocar log check` passes.
  const RecordingAudit own = audit_recording(recording, recording_key(recording), "",
                                             [](const std::string&, const uint8_t*, uint32_t) {});
  EXPECT_TRUE(own.rejected.empty()) << own.rejected.size() << " kinds of refused events under run 1's own key";
  ASSERT_GT(own.accepted.count(channel::kJointCommand), 0u);
  ASSERT_GT(own.accepted.count(channel::kSafetyCommand), 0u) << "the operator's stop and clear are recorded";
  const ExitStatus check = trocar("check1", {"log", "check", recording, "--arm", kArm, "--json"}, out);
  EXPECT_TRUE(check.exited && check.code == 0) << out;
  EXPECT_NE(out.find("\"verdict\": \"pass\""), std::string::npos) << out;

  // --- run 2 on the same URL, the same system key, a new session --------------------------------
  up(run2, {});
  const std::string session2 = run_session(run2.string());
  ASSERT_EQ(session2.size(), 32u);
  ASSERT_NE(session2, session1) << "two runs drew the same session";
  // Run 1's recording does not verify under run 2's session, nor does `log check` pass with it.
  const RecordingAudit foreign =
      audit_recording(recording, run_key(run2.string()), "", [](const std::string&, const uint8_t*, uint32_t) {});
  EXPECT_TRUE(foreign.accepted.empty()) << "an event of run 1 authenticates under run 2's key";
  EXPECT_EQ(trocar("check_wrong", {"log", "check", recording, "--arm", kArm, "--session", session2}, out).code, 2)
      << out;
  EXPECT_NE(out.find("MAC"), std::string::npos) << "cannot check, for want of an authentic message:\n" << out;

  service::SystemClock clock;
  service::LcmNode node(url_, clock, run_key(run2.string()));
  BusAudit audit(node);
  ASSERT_TRUE(audit.fresh_heartbeats(kServices, 2, 10.0));
  std::map<std::string, int64_t> writers;
  std::map<std::string, RejectionTable> before;
  for (const std::string& s : kServices) {
    writers[s] = audit.heartbeat(s)->writer;
    before[s] = parse_rejections(audit.heartbeat(s)->rejections);
  }
  const int64_t controller = writers["rcm_controller"];
  audit.pump(0.3);
  audit.mark_motion();
  audit.reset_verdicts();

  // --- replay run 1 onto run 2's bus ---------------------------------------------------------------
  ChildProcess player(TROCAR_LCM_LOGPLAYER, {"--lcm-url=" + url_, recording}, log_path("lcm_logplayer"));
  const double deadline = monotonic_s() + 120.0;
  while (player.running() && monotonic_s() < deadline) audit.pump(0.05);
  const ExitStatus played = player.wait(1.0);
  ASSERT_TRUE(played.exited && played.code == 0) << "lcm-logplayer did not finish: " << player.log();
  ASSERT_TRUE(audit.fresh_heartbeats(kServices, 2, 5.0));

  // Every service counted what it heard of the recording as bad_mac, and nothing else.
  for (const std::string& s : kServices) {
    SCOPED_TRACE(s);
    const RejectionTable after = parse_rejections(audit.heartbeat(s)->rejections);
    EXPECT_EQ(audit.heartbeat(s)->writer, writers[s]) << "a recorded writer was taken for run 2's " << s;
    for (const std::string& c : service_subscriptions().at(s)) {
      const auto rec = own.accepted.find(c);
      const int64_t recorded = rec == own.accepted.end() ? 0 : rec->second;
      const int64_t bad = count_of(after, c, "bad_mac") - count_of(before[s], c, "bad_mac");
      std::cout << "  " << s << " " << c << ": " << bad << " bad_mac of " << recorded << " recorded\n";
      EXPECT_LE(bad, recorded) << c;
      EXPECT_GE(static_cast<double>(bad), kCountedFraction * static_cast<double>(recorded)) << c;
      for (const char* reason : {"unsigned", "replayed", "second_writer"}) {
        EXPECT_EQ(count_of(after, c, reason), count_of(before[s], c, reason)) << c << "." << reason;
      }
    }
  }
  // Nothing latched, nothing moved, only run 2's controller commanded and only its monitor judged.
  EXPECT_LE(audit.max_motion(), kStill) << "the holding arm moved during the replay";
  EXPECT_EQ(audit.stop_verdicts(), 0) << "a STOP verdict was accepted";
  EXPECT_GT(audit.verdicts(), 0);
  EXPECT_EQ(audit.safety_writers(), std::set<int64_t>{writers["distance_monitor"]});
  EXPECT_EQ(audit.command_writers(), std::set<int64_t>{controller});
  for (int64_t w : audit.applied_writers()) EXPECT_TRUE(w == 0 || w == controller) << service::writer_name(w);
  EXPECT_NE(audit.heartbeat("rcm_controller")->state.find("mode=hold safety=ok stop=none"), std::string::npos)
      << audit.heartbeat("rcm_controller")->state;
  EXPECT_NE(audit.heartbeat("distance_monitor")->state.find("safety=ok"), std::string::npos)
      << audit.heartbeat("distance_monitor")->state;
  const RejectionTable mine = audit.rejections();
  EXPECT_GT(count_of(mine, channel::kJointCommand, "bad_mac"), 0) << "the test's node heard no replayed command";

  // `trocar status` (run 2's session from its run dir) shows the refusals and a normal system.
  const ExitStatus status = trocar("status2", {"status", "--json", "--run-dir", run2.string()}, out);
  EXPECT_TRUE(status.exited && status.code == 0) << out;
  const auto brace = out.find('{');
  ASSERT_NE(brace, std::string::npos) << out;
  const nlohmann::json report = nlohmann::json::parse(out.substr(brace), nullptr, false);
  ASSERT_FALSE(report.is_discarded()) << out;
  for (const nlohmann::json& row : report["services"]) {
    if (row["name"] == "arm_sim") {
      EXPECT_GT(row["rejections"][channel::kJointCommand]["bad_mac"].get<int64_t>(), 0) << row.dump();
    }
  }
  const ExitStatus text = trocar("status2_text", {"status", "--run-dir", run2.string(), "--listen", "1"}, out);
  EXPECT_TRUE(text.exited && text.code == 0) << out;
  EXPECT_NE(out.find("controller  mode HOLD"), std::string::npos) << out;
  EXPECT_NE(out.find("safety      OK"), std::string::npos) << out;
  EXPECT_NE(out.find("all expected services alive"), std::string::npos) << out;
}

}  // namespace
}  // namespace trocar::integration
