// SystemMonitor and the status report, driven through memq:// with a manual clock.
#include "status.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"

namespace trocar {
namespace {

constexpr int64_t kSecond = 1'000'000;  // [us]

class StatusTest : public ::testing::Test {
 protected:
  StatusTest() : node_("memq://", clock_), monitor_(node_, SystemChannels{}, clock_) {}

  void heartbeat(const std::string& service, int32_t pid, const std::string& state, double period = 0.5) {
    heartbeat_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = seq_++;
    msg.service = service;
    msg.pid = pid;
    msg.state = state;
    msg.period = period;
    node_.publish("TROCAR_HEARTBEAT", msg);
    node_.handle_pending();
  }
  //! The controller's status in `mode`, stamped now.
  rcm_status_t controller_status(int8_t mode) const {
    rcm_status_t msg{};
    msg.utime = clock_.wall_utime();
    msg.mode = mode;
    return msg;
  }
  void all_running() {
    heartbeat("arm_sim", 101, "running; motion=holding rejected=0");
    heartbeat("distance_monitor", 102, "running; safety=OK cause=none rejected=0");
    heartbeat("rcm_controller", 103,
              "running; mode=HOLD rejected=3 TROCAR_TOOL_MOTION.non_finite=2 TROCAR_PLAN.bad_length=1");
  }
  static RunDirEntry entry(const std::string& name, pid_t pid, bool alive) {
    RunDirEntry e;
    e.record.name = name;
    e.record.pid = pid;
    e.record.log_path = "run/logs/" + name + ".log";
    e.process_alive = alive;
    return e;
  }
  static const ServiceRow& row(const StatusReport& report, const std::string& name) {
    for (const ServiceRow& r : report.services) {
      if (r.name == name) return r;
    }
    throw Error("no row " + name);
  }
  static bool has_line(const StatusReport& report, const std::string& text) {
    for (const std::string& line : report.lines) {
      if (line.find(text) != std::string::npos) return true;
    }
    return false;
  }

  service::ManualClock clock_{10 * kSecond};
  service::LcmNode node_;
  SystemMonitor monitor_;
  int64_t seq_ = 0;
};

TEST(HeartbeatState, FirstWordDetailsAndValuesAreSplitAsTheConventionSays) {
  EXPECT_EQ(state_word("running; mode=RCM rejected=2"), "running");
  EXPECT_EQ(state_word("error: config broken"), "error");
  EXPECT_EQ(state_word("starting"), "starting");
  EXPECT_EQ(state_details("running; mode=RCM rejected=2"), "mode=RCM rejected=2");
  EXPECT_EQ(state_details("starting"), "");
  EXPECT_EQ(detail_value("mode=RCM rejected=2 TROCAR_X.stale=2", "rejected"), "2");
  EXPECT_EQ(detail_value("not_rejected=5 rejected=7", "rejected"), "7");
  EXPECT_EQ(detail_value("mode=RCM", "rejected"), "");
}

TEST(SystemChannelsTest, PrefixGoesInFrontOfEveryStandardName) {
  const SystemChannels c = SystemChannels::with_prefix("ARM2_");
  EXPECT_EQ(c.heartbeat, "ARM2_TROCAR_HEARTBEAT");
  EXPECT_EQ(c.safety_command, "ARM2_TROCAR_SAFETY_COMMAND");
  EXPECT_EQ(c.scenario_status, "ARM2_TROCAR_SCENARIO_STATUS");
  EXPECT_EQ(SystemChannels::with_prefix("").tool_motion, "TROCAR_TOOL_MOTION");
  try {
    SystemChannels::with_prefix("ARM-2");
    FAIL() << "a '-' in the prefix was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("character '-' not allowed"), std::string::npos) << e.what();
  }
}

TEST_F(StatusTest, EveryCoreServiceRunningMeansAllAliveAndShowsRejectedCounters) {
  all_running();
  const StatusReport report = build_status_report(monitor_, {});
  EXPECT_TRUE(report.all_alive);
  ASSERT_EQ(report.services.size(), 3U);
  EXPECT_EQ(report.services[0].name, "arm_sim");
  const ServiceRow& controller = row(report, "rcm_controller");
  EXPECT_TRUE(controller.alive);
  EXPECT_EQ(controller.pid, 103);
  EXPECT_EQ(controller.state, "running");
  EXPECT_EQ(controller.rejected, "3");
  ASSERT_EQ(controller.rejections.size(), 2U) << "the counters have their own section";
  EXPECT_EQ(controller.rejections[0].channel, "TROCAR_TOOL_MOTION");
  EXPECT_EQ(controller.rejections[0].reason, "non_finite");
  EXPECT_EQ(controller.rejections[0].count, 2);
  EXPECT_EQ(controller.details, "mode=HOLD") << "the total and the counters are not repeated in DETAILS";
  const std::string text = format_status(report);
  EXPECT_NE(text.find("REJECTED"), std::string::npos);
  EXPECT_NE(text.find("rcm_controller"), std::string::npos);
}

TEST_F(StatusTest, MissingOverdueStoppingOrErrorHeartbeatIsNotAlive) {
  heartbeat("arm_sim", 101, "running");
  heartbeat("distance_monitor", 102, "error: monitor failed");
  heartbeat("rcm_controller", 103, "stopping; rejected=0");
  heartbeat("planner", 104, "running");  // not expected, but listed
  StatusReport report = build_status_report(monitor_, {});
  EXPECT_FALSE(report.all_alive);
  EXPECT_TRUE(row(report, "arm_sim").alive);
  EXPECT_FALSE(row(report, "distance_monitor").alive);
  EXPECT_EQ(row(report, "distance_monitor").state, "error");
  EXPECT_FALSE(row(report, "rcm_controller").alive);
  EXPECT_TRUE(row(report, "planner").alive);

  clock_.advance(2 * kSecond);  // > 3 periods of 0.5 s
  report = build_status_report(monitor_, {});
  EXPECT_FALSE(row(report, "arm_sim").alive);
  EXPECT_NE(row(report, "arm_sim").details.find("heartbeat overdue"), std::string::npos);
}

TEST_F(StatusTest, NothingHeardMeansEveryCoreServiceIsMissing) {
  const StatusReport report = build_status_report(monitor_, {});
  EXPECT_FALSE(report.all_alive);
  ASSERT_EQ(report.services.size(), 3U);
  for (const ServiceRow& r : report.services) {
    EXPECT_FALSE(r.alive) << r.name;
    EXPECT_EQ(r.details, "no heartbeat");
  }
  EXPECT_TRUE(has_line(report, "no TROCAR_RCM_STATUS heard"));
  EXPECT_TRUE(has_line(report, "no TROCAR_SAFETY heard"));
}

TEST_F(StatusTest, RunDirPidsDecideForProcessesAndForServicesWithoutHeartbeat) {
  all_running();
  std::vector<RunDirEntry> run_dir = {entry("lcm_logger", 100, true), entry("arm_sim", 101, true),
                                      entry("distance_monitor", 102, true), entry("rcm_controller", 103, true)};
  StatusReport report = build_status_report(monitor_, run_dir);
  EXPECT_TRUE(report.all_alive);
  EXPECT_EQ(report.services[0].name, "lcm_logger");
  EXPECT_TRUE(row(report, "lcm_logger").alive);
  EXPECT_NE(row(report, "lcm_logger").details.find("sends no heartbeat"), std::string::npos);

  run_dir[2].process_alive = false;  // heartbeat still fresh, but the process is gone
  report = build_status_report(monitor_, run_dir);
  EXPECT_FALSE(report.all_alive);
  EXPECT_FALSE(row(report, "distance_monitor").alive);
  EXPECT_NE(row(report, "distance_monitor").details.find("process 102 is gone"), std::string::npos);

  run_dir[2].process_alive = true;
  run_dir.push_back(entry("planner", 104, true));  // runs, but never sent a heartbeat
  report = build_status_report(monitor_, run_dir);
  EXPECT_FALSE(report.all_alive);
  EXPECT_NE(row(report, "planner").details.find("no heartbeat (process 104 runs)"), std::string::npos);
}

TEST_F(StatusTest, LatestControllerSafetyClearanceAndScenarioAreSummarised) {
  rcm_status_t rcm = controller_status(rcm_status_t::MODE_RCM);
  rcm.x_c_norm = 0.00012;
  rcm.insertion_depth = 0.0234;
  node_.publish("TROCAR_RCM_STATUS", rcm);
  safety_t safety{};
  safety.utime = clock_.wall_utime();
  safety.state = safety_t::STATE_STOP;
  safety.latched = true;
  safety.cause = safety_t::CAUSE_OPERATOR;
  safety.reason = "operator stop by alice";
  node_.publish("TROCAR_SAFETY", safety);
  clearance_t clearance{};
  clearance.utime = clock_.wall_utime();
  clearance.min_clearance = 0.0123;
  clearance.min_link = 3;
  clearance.min_joint_margin = 0.3;
  clearance.min_margin_joint = 1;
  node_.publish("TROCAR_CLEARANCE", clearance);
  scenario_status_t scenario{};
  scenario.utime = clock_.wall_utime();
  scenario.scenario = "report";
  scenario.state = scenario_status_t::STATE_RUNNING;
  scenario.step_index = 1;
  scenario.num_steps = 6;
  scenario.step_kind = "insert";
  scenario.step_elapsed = 1.2;
  scenario.step_duration = 3.0;
  node_.publish("TROCAR_SCENARIO_STATUS", scenario);
  node_.handle_pending();

  const StatusReport report = build_status_report(monitor_, {});
  EXPECT_TRUE(has_line(report, "mode RCM, |x_c| 0.120 mm, depth 23.40 mm"));
  EXPECT_TRUE(has_line(report, "STOP (latched), cause operator: operator stop by alice"));
  EXPECT_TRUE(has_line(report, "min 12.30 mm (link 4), joint margin 17.2 deg (joint 2)"));
  EXPECT_TRUE(has_line(report, "report: running, step 2/6 insert 1.2 s of 3.0 s"));
}

TEST_F(StatusTest, InvalidInputsAreCountedAndKeepTheLastGoodValue) {
  rcm_status_t good = controller_status(rcm_status_t::MODE_HOLD);
  good.seq = 0;
  good.x_c_norm = 0.001;
  node_.publish("TROCAR_RCM_STATUS", good);
  rcm_status_t bad = good;
  bad.seq = 1;
  bad.x_c_norm = std::numeric_limits<double>::infinity();
  node_.publish("TROCAR_RCM_STATUS", bad);
  rcm_status_t bad_mode = good;
  bad_mode.seq = 2;
  bad_mode.mode = 7;
  node_.publish("TROCAR_RCM_STATUS", bad_mode);
  heartbeat_t nameless{};
  nameless.utime = clock_.wall_utime();
  nameless.state = "running";
  node_.publish("TROCAR_HEARTBEAT", nameless);
  const uint8_t garbage[5] = {1, 2, 3, 4, 5};
  node_.publish_raw("TROCAR_SAFETY", garbage, sizeof garbage);  // no auth tail
  const std::vector<uint8_t> signed_garbage(80, 0x5a);          // a key holder's garbage reaches decode
  node_.publish_signed_raw("TROCAR_SAFETY", signed_garbage.data(), signed_garbage.size());
  node_.handle_pending();

  ASSERT_TRUE(monitor_.rcm_status().has_value());
  EXPECT_EQ(monitor_.rcm_status()->x_c_norm, 0.001);
  EXPECT_EQ(node_.rejected("TROCAR_RCM_STATUS", service::Reject::kNonFinite), 1);
  EXPECT_EQ(node_.rejected("TROCAR_RCM_STATUS", service::Reject::kOutOfRange), 1);
  EXPECT_EQ(node_.rejected("TROCAR_HEARTBEAT", service::Reject::kOutOfRange), 1);
  EXPECT_EQ(node_.rejected("TROCAR_SAFETY", service::Reject::kUnsigned), 1);
  EXPECT_EQ(node_.rejected("TROCAR_SAFETY", service::Reject::kUndecodable), 1);
  EXPECT_TRUE(monitor_.heartbeats().empty());
  EXPECT_FALSE(monitor_.safety().has_value());
}

TEST_F(StatusTest, NanControllerValuesMeanNotKnownYet) {
  rcm_status_t unknown = controller_status(rcm_status_t::MODE_HOLD);
  unknown.x_c[0] = unknown.x_c[1] = unknown.x_c_norm = unknown.insertion_depth = std::nan("");
  node_.publish("TROCAR_RCM_STATUS", unknown);
  node_.handle_pending();
  EXPECT_EQ(node_.rejected_total(), 0);
  EXPECT_TRUE(has_line(build_status_report(monitor_, {}), "mode HOLD, |x_c| ? mm, depth ? mm"));
}

TEST_F(StatusTest, TwoLivePidsUnderOneServiceNameAreFlaggedAsTwoSystemsOnOneBus) {
  heartbeat("arm_sim", 101, "running; rejected=0");
  EXPECT_EQ(monitor_.live_pids("arm_sim"), 1);
  EXPECT_EQ(build_status_report(monitor_, {}).services[0].details.find("pids alive"), std::string::npos);
  heartbeat("arm_sim", 999, "running");  // another system's arm_sim on the same URL
  EXPECT_EQ(monitor_.live_pids("arm_sim"), 2);
  EXPECT_NE(build_status_report(monitor_, {}).services[0].details.find("heartbeats from 2 pids alive"),
            std::string::npos);
  clock_.advance(2 * kSecond);  // both silent for > 3 periods
  heartbeat("arm_sim", 999, "running");
  EXPECT_EQ(monitor_.live_pids("arm_sim"), 1) << "a dead pid is a restart, not a second system";
}

TEST_F(StatusTest, ControllerAndBridgeLatchesAndEveryCauseAreNamed) {
  rcm_status_t rcm = controller_status(rcm_status_t::MODE_HOLD);
  rcm.stop_latched = true;
  rcm.stop_cause = safety_t::CAUSE_MONITOR_LOST;
  rcm.stop_reason = "no safety_t for 0.5 s";
  node_.publish("TROCAR_RCM_STATUS", rcm);
  bridge_status_t bridge{};
  bridge.utime = clock_.wall_utime();
  bridge.link_state = bridge_status_t::LINK_CONNECTED;
  bridge.port = "/dev/pts/7";
  bridge.armed = true;
  bridge.stop_latched = true;
  bridge.stop_cause = safety_t::CAUSE_OPERATOR;
  node_.publish("TROCAR_BRIDGE_STATUS", bridge);
  node_.handle_pending();
  EXPECT_EQ(node_.rejected_total(), 0) << node_.rejection_summary();
  const StatusReport report = build_status_report(monitor_, {});
  EXPECT_TRUE(has_line(report, "mode HOLD")) << format_status(report);
  EXPECT_TRUE(has_line(report, "stop latched: cause monitor_lost: no safety_t for 0.5 s")) << format_status(report);
  EXPECT_TRUE(has_line(report, "bridge      armed, link connected on /dev/pts/7, stop latched: cause operator"))
      << format_status(report);
  EXPECT_EQ(safety_cause_name(safety_t::CAUSE_RCM_ERROR), "rcm_error");
  EXPECT_EQ(safety_cause_name(safety_t::CAUSE_INCISION), "incision");
  EXPECT_EQ(safety_cause_name(42), "cause 42");
}

}  // namespace
}  // namespace trocar
