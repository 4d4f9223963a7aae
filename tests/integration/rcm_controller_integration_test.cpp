// The real trocar-rcm-controller and trocar-arm-sim over UDP multicast (a unique port per test):
// start-up in HOLD with commands flowing and the arm holding; a killed controller leaves the arm
// holding; a restarted controller resumes in HOLD; garbage (unsigned, and signed by a key holder)
// on every input channel is counted; an operator's stop on the bus latches the controller by itself
// (no monitor running).
#include <gtest/gtest.h>
#include <signal.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"

namespace trocar::integration {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kHoldTol = 0.1 * kDeg;  // within one arm_sim command quantum (0.18 deg) [rad]
constexpr double kStartTimeout = 5.0;    // process start + multicast join [s]
constexpr double kStopTimeout = 1.0;     // SIGTERM to exit [s]

class RcmControllerProcess : public testing::Test {
 protected:
  void SetUp() override {
    url_ = udpm_url(unique_port());
    lcm_ = std::make_unique<lcm::LCM>(url_);
    ASSERT_TRUE(lcm_->good()) << url_;
    writer_ = std::make_unique<TestWriter>(*lcm_);
    lcm_->subscribe("TROCAR_JOINT_STATE", &RcmControllerProcess::on_state, this);
    lcm_->subscribe("TROCAR_JOINT_COMMAND", &RcmControllerProcess::on_command, this);
    lcm_->subscribe("TROCAR_RCM_STATUS", &RcmControllerProcess::on_status, this);
    lcm_->subscribe("TROCAR_HEARTBEAT", &RcmControllerProcess::on_heartbeat, this);
  }

  void TearDown() override {
    if (HasFailure()) {
      if (controller_) std::cerr << "--- trocar-rcm-controller log ---\n" << controller_->log();
      if (sim_) std::cerr << "--- trocar-arm-sim log ---\n" << sim_->log();
    }
  }

  std::string log_path(const std::string& what) {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    return std::string(TROCAR_TEST_LOG_DIR) + "/rcm_controller_" + info->name() + "_" + what + ".log";
  }

  void start_sim() {
    sim_ = std::make_unique<ChildProcess>(TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_},
                                          log_path("arm_sim"));
  }
  void start_controller(const std::string& tag) {
    controller_ = std::make_unique<ChildProcess>(TROCAR_RCM_CONTROLLER_EXE, std::vector<std::string>{"--lcm-url", url_},
                                                 log_path("controller_" + tag));
  }

  bool pump_until(const std::function<bool()>& pred, double timeout_s) {
    const double deadline = monotonic_s() + timeout_s;
    while (monotonic_s() < deadline) {
      lcm_->handleTimeout(5);
      if (pred()) return true;
    }
    return pred();
  }
  void pump_for(double seconds) {
    pump_until([] { return false; }, seconds);
  }

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const joint_state_t* msg) {
    state_ = *msg;
    ++states_;
  }
  void on_command(const lcm::ReceiveBuffer*, const std::string&, const joint_command_t* msg) {
    if (commands_ > 0 && msg->seq != command_.seq + 1) ++seq_gaps_;
    command_ = *msg;
    ++commands_;
    if (msg->mode != joint_command_t::MODE_HOLD) ++non_hold_commands_;
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const rcm_status_t* msg) {
    status_ = *msg;
    ++statuses_;
  }
  void on_heartbeat(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
    if (msg->service == "rcm_controller") controller_heartbeat_ = msg->state;
  }

  double distance(const std::vector<double>& a, const std::vector<double>& b) {
    double d = 0.0;
    for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) d = std::max(d, std::abs(a[i] - b[i]));
    return d;
  }

  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::unique_ptr<TestWriter> writer_;  // the operator's (signed) requests and commands
  std::unique_ptr<ChildProcess> sim_;
  std::unique_ptr<ChildProcess> controller_;
  joint_state_t state_{};
  joint_command_t command_{};
  rcm_status_t status_{};
  std::string controller_heartbeat_;
  int64_t states_ = 0;
  int64_t commands_ = 0;
  int64_t seq_gaps_ = 0;  // commands whose seq is not the previous one + 1
  int64_t non_hold_commands_ = 0;
  int64_t statuses_ = 0;
};

TEST_F(RcmControllerProcess, StartsInHoldCommandsFlowAndTheArmHolds) {
  start_sim();
  ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout));
  const std::vector<double> initial = state_.positions;
  start_controller("first");
  ASSERT_TRUE(pump_until([this] { return commands_ > 0 && state_.command_seq >= 0; }, kStartTimeout));
  EXPECT_EQ(command_.mode, joint_command_t::MODE_HOLD);
  const int64_t before = commands_;
  const int64_t seq_before = command_.seq;
  const double start = monotonic_s();
  seq_gaps_ = 0;
  pump_for(1.0);
  // Independent of speed: commands kept arriving, and every one received follows the previous by
  // exactly one seq (the stream is one writer's, nothing lost or reordered on the host). The rate
  // itself is benchmarked (docs/benchmarks.md), only printed here.
  const int64_t received = commands_ - before;
  std::cout << "[ info ] " << received << " commands in " << monotonic_s() - start << " s ("
            << static_cast<double>(received) / (monotonic_s() - start) << " /s; 500 Hz nominal)\n";
  EXPECT_GE(received, 2);
  EXPECT_GT(command_.seq, seq_before);
  EXPECT_EQ(seq_gaps_, 0);
  EXPECT_EQ(command_.seq - seq_before, received);
  EXPECT_EQ(non_hold_commands_, 0);
  EXPECT_LT(distance(state_.positions, initial), kHoldTol);
  EXPECT_LT(distance(command_.positions, initial), kHoldTol);
  EXPECT_GT(statuses_, 10);
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);
  EXPECT_EQ(controller_heartbeat_.rfind("running", 0), 0u) << controller_heartbeat_;
  const ExitStatus exit = controller_->stop(SIGTERM, kStopTimeout);
  EXPECT_TRUE(exit.exited && exit.code == 0) << "controller did not exit cleanly";
}

TEST_F(RcmControllerProcess, KilledControllerLeavesTheArmHoldingAndARestartResumesInHold) {
  start_sim();
  ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout));
  start_controller("first");
  ASSERT_TRUE(pump_until([this] { return commands_ > 0 && state_.command_seq >= 0; }, kStartTimeout));
  pump_for(0.3);
  const std::vector<double> before_kill = state_.positions;
  controller_->stop(SIGKILL, kStopTimeout);
  pump_for(0.1);  // datagrams already in flight when the process died still arrive
  const int64_t commands_at_kill = commands_;
  pump_for(1.0);
  EXPECT_EQ(commands_, commands_at_kill);  // nobody else writes joint commands
  EXPECT_TRUE(sim_->running());
  EXPECT_LT(distance(state_.positions, before_kill), kHoldTol);

  non_hold_commands_ = 0;
  start_controller("restart");
  ASSERT_TRUE(pump_until([this, commands_at_kill] { return commands_ > commands_at_kill; }, kStartTimeout));
  EXPECT_EQ(command_.mode, joint_command_t::MODE_HOLD);
  EXPECT_LT(distance(command_.positions, before_kill), kHoldTol);
  pump_for(0.5);
  EXPECT_EQ(non_hold_commands_, 0);
  EXPECT_LT(distance(state_.positions, before_kill), kHoldTol);
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);
}

TEST_F(RcmControllerProcess, GarbageOnEveryInputChannelIsCountedAndNothingCrashes) {
  start_sim();
  ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout));
  start_controller("garbage");
  ASSERT_TRUE(pump_until([this] { return commands_ > 0; }, kStartTimeout));
  const std::vector<double> held = command_.positions;
  const char garbage[] = "\x01\x02 definitely not an lcm message \xff\xfe";
  const std::vector<uint8_t> bytes(garbage, garbage + sizeof garbage);
  const std::vector<std::string> channels = {"TROCAR_INCISION", "TROCAR_TOOL_MOTION", "TROCAR_PLAN",
                                             "TROCAR_CONTROLLER_REQUEST", "TROCAR_SAFETY"};
  for (const std::string& channel : channels) {
    for (int i = 0; i < 3; ++i) lcm_->publish(channel, garbage, sizeof garbage);  // no key: unsigned
    EXPECT_TRUE(writer_->publish_bytes(channel, with_tail(bytes)));              // a key holder's garbage
  }
  controller_request_t request{};  // RCM far from the incision: refused
  request.utime = wall_utime();
  request.mode = controller_request_t::MODE_RCM;
  request.plan_seq = -1;
  request.who = "integration-test";
  EXPECT_TRUE(writer_->publish("TROCAR_CONTROLLER_REQUEST", request));
  ASSERT_TRUE(pump_until(
      [&] {
        for (const std::string& channel : channels) {
          if (controller_heartbeat_.find(channel + ".unsigned=3") == std::string::npos ||
              controller_heartbeat_.find(channel + ".undecodable=1") == std::string::npos) {
            return false;
          }
        }
        return controller_heartbeat_.find("rejected=21") != std::string::npos && status_.rejected_wrong_mode == 1;
      },
      3.0))
      << controller_heartbeat_;
  EXPECT_TRUE(controller_->running());
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);
  EXPECT_LT(distance(command_.positions, held), 1e-12);
  const ExitStatus exit = controller_->stop(SIGTERM, kStopTimeout);
  EXPECT_TRUE(exit.exited && exit.code == 0);
}

TEST_F(RcmControllerProcess, OperatorStopOnTheBusLatchesTheControllerWithoutAMonitor) {
  start_sim();
  ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout));
  start_controller("stop");
  ASSERT_TRUE(pump_until([this] { return statuses_ > 0; }, kStartTimeout));
  EXPECT_FALSE(status_.stop_latched);
  safety_command_t stop{};
  stop.utime = wall_utime();
  stop.request = safety_command_t::REQUEST_STOP;
  stop.who = "integration-test";
  stop.reason = "operator stop";
  EXPECT_TRUE(writer_->publish("TROCAR_SAFETY_COMMAND", stop));
  ASSERT_TRUE(pump_until([this] { return status_.stop_latched; }, 2.0)) << controller_heartbeat_;
  EXPECT_EQ(status_.stop_cause, safety_t::CAUSE_OPERATOR);
  EXPECT_NE(status_.stop_reason.find("integration-test"), std::string::npos) << status_.stop_reason;
  EXPECT_EQ(status_.safety_state, safety_t::STATE_STOP);
  EXPECT_EQ(command_.mode, joint_command_t::MODE_HOLD);
  EXPECT_TRUE(pump_until([this] { return controller_heartbeat_.find("stop=operator") != std::string::npos; }, 3.0))
      << controller_heartbeat_;
  const ExitStatus exit = controller_->stop(SIGTERM, kStopTimeout);
  EXPECT_TRUE(exit.exited && exit.code == 0);
}

}  // namespace
}  // namespace trocar::integration
