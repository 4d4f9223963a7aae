// RcmControllerNode over memq:// with a ManualClock and a tiny kinematic arm (joint state = last
// command): the wiring of every channel to the core (decisions are tested on ControllerCore in
// controller_core_test.cpp). Start-up in HOLD, the stop latch through
// TROCAR_SAFETY and TROCAR_SAFETY_COMMAND with its rcm_status_t fields, rejected inputs counted per
// channel and in rcm_status_t, channel flags, and the state trigger (with an RCM insertion end to end). A stand-in
// distance monitor publishes safety_t from "distance_monitor" at 10 Hz in every step(), naming the clear it accepted.
#include "rcm_controller.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "controller_messages.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/service/clock.hpp"

namespace trocar {
namespace {

using service::Reject;

constexpr int64_t kStepUs = 2000;   // 500 Hz [us]
constexpr double kRcmTol = 1e-6;    // RCM error bound of the kinematic loop [m]
constexpr double kSpeedTol = 0.02;  // relative insertion speed error [-]
constexpr double kTol = 1e-9;

class RcmControllerTest : public testing::Test {
 protected:
  void SetUp() override {
    arm_ = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
    scenario_ = load_scenario(std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml");
    options_.lcm_url = "memq://";
    make_controller();
    q_arm_ = arm_.mid_range();
  }

  //! (Re)builds the controller for arm_ and subscribes the test's arm, status and heartbeat readers.
  void make_controller() {
    controller_.reset();
    controller_ = std::make_unique<RcmControllerNode>(arm_, scenario_.incision, config_, options_, clock_);
    controller_->node().subscribe<joint_command_t>(config_.command_channel,
                                                   [this](const joint_command_t& msg, const service::MessageInfo&) {
                                                     ++commands_;
                                                     last_command_ = msg;
                                                     for (int i = 0; i < arm_.dof(); ++i)
                                                       q_arm_[i] = msg.positions[static_cast<std::size_t>(i)];
                                                     return service::Verdict::accept();
                                                   });
    controller_->node().subscribe<rcm_status_t>(config_.status_channel,
                                                [this](const rcm_status_t& msg, const service::MessageInfo&) {
                                                  last_status_ = msg;
                                                  ++statuses_;
                                                  return service::Verdict::accept();
                                                });
    controller_->node().subscribe<heartbeat_t>(config_.heartbeat_channel,
                                               [this](const heartbeat_t& msg, const service::MessageInfo&) {
                                                 last_heartbeat_ = msg.state;
                                                 return service::Verdict::accept();
                                               });
  }

  joint_state_t state_message() { return test::controller_state(q_arm_, clock_.wall_utime(), state_seq_++); }
  void publish_state() { controller_->node().publish(config_.state_channel, state_message()); }

  void publish_tool_motion(double speed, double wx = 0.0) {
    controller_->node().publish(config_.tool_motion_channel,
                                test::tool_motion(speed, wx, 0.0, 0.0, clock_.wall_utime(), tool_seq_++));
  }

  void request(int8_t mode) {
    controller_->node().publish(config_.request_channel,
                                test::controller_request(mode, clock_.wall_utime(), request_seq_++));
    controller_->node().handle_pending();
  }

  //! Publishes one safety_t from `source` naming the clear the stand-in monitor accepted.
  void publish_safety(int8_t state, const std::string& source, int64_t& seq) {
    controller_->node().publish(config_.safety_channel,
                                test::monitor_verdict(state, clock_.wall_utime(), seq++, accepted_, source));
    controller_->node().handle_pending();
  }
  //! The monitor's state changes to `state`: published now, then repeated at 10 Hz by step().
  void safety(int8_t state) {
    monitor_state_ = state;
    publish_safety(state, "distance_monitor", safety_seq_);
  }

  //! An operator's command on TROCAR_SAFETY_COMMAND; a clear is accepted by the stand-in monitor.
  void safety_command(int8_t request) {
    const safety_command_t msg = test::operator_command(request, clock_.wall_utime(), operator_seq_++);
    controller_->node().publish(config_.safety_command_channel, msg);
    controller_->node().handle_pending();
    // The controller sees the writer that signed it: this node's.
    if (request == safety_command_t::REQUEST_CLEAR) accepted_ = service::ClearId{controller_->node().writer(), msg.seq};
  }

  //! One 2 ms control period: the arm reports its state, the controller ticks, the arm follows.
  //! With the state trigger, the state itself starts the step and tick() is the loop's deadline.
  void step(bool with_state = true) {
    clock_.advance(kStepUs);
    if (monitor_on_ && steps_ % 50 == 0) publish_safety(monitor_state_, "distance_monitor", safety_seq_);
    ++steps_;
    if (with_state) publish_state();
    controller_->node().handle_pending();
    if (config_.trigger == ControlTrigger::kState) {
      controller_->on_deadline();
    } else {
      controller_->tick();
    }
    controller_->node().handle_pending();
  }

  void enter_rcm() {
    q_arm_ = test::approach_pose(arm_, scenario_);
    for (int i = 0; i < 5; ++i) step();
    request(controller_request_t::MODE_RCM);
    ASSERT_EQ(controller_->core().mode(), ControllerMode::kRcm);
  }

  RcmState rcm_at(const JointVector& q) { return test::rcm_at(arm_, q, scenario_.incision.center); }

  ArmModel arm_;
  Scenario scenario_;
  RcmControllerConfig config_;
  service::ServiceOptions options_;
  service::ManualClock clock_;
  std::unique_ptr<RcmControllerNode> controller_;
  JointVector q_arm_;
  joint_command_t last_command_{};
  rcm_status_t last_status_{};
  std::string last_heartbeat_;
  int64_t commands_ = 0;
  int64_t statuses_ = 0;
  int64_t state_seq_ = 0;
  int64_t tool_seq_ = 0;
  int64_t request_seq_ = 0;
  int64_t safety_seq_ = 0;
  int64_t operator_seq_ = 0;
  int64_t steps_ = 0;
  service::ClearId accepted_{};                // the clear the stand-in monitor names
  bool monitor_on_ = true;                     // the stand-in monitor publishes at 10 Hz
  int8_t monitor_state_ = safety_t::STATE_OK;  // what it publishes
};

TEST_F(RcmControllerTest, PublishesNothingBeforeTheFirstJointStateThenHoldCommandsStatusAndHeartbeat) {
  for (int i = 0; i < 10; ++i) step(false);
  EXPECT_EQ(commands_, 0);
  const JointVector start = q_arm_;
  for (int i = 0; i < 10; ++i) step();
  EXPECT_EQ(commands_, 10);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_HOLD);
  EXPECT_EQ(last_command_.utime, clock_.wall_utime());  // stamped by the node
  EXPECT_EQ(last_command_.source_seq, state_seq_ - 1);
  EXPECT_NEAR(last_command_.positions[0], start[0], kTol);
  EXPECT_EQ(statuses_, 2);  // 50 Hz over 40 ms, also before the first state
  EXPECT_EQ(last_status_.mode, rcm_status_t::MODE_HOLD);
  EXPECT_EQ(last_heartbeat_.rfind("running; mode=hold safety=ok stop=none trigger=rate", 0), 0u) << last_heartbeat_;
}

TEST_F(RcmControllerTest, MonitorStopLatchesReportsItAndOnlyAClearTheMonitorNamesReleasesIt) {
  enter_rcm();
  safety(safety_t::STATE_STOP);
  EXPECT_EQ(controller_->core().mode(), ControllerMode::kHold);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_HOLD);
  EXPECT_TRUE(last_status_.stop_latched);
  EXPECT_EQ(last_status_.stop_cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_NE(last_status_.stop_reason.find("link 4 clearance"), std::string::npos) << last_status_.stop_reason;
  EXPECT_EQ(last_status_.safety_state, safety_t::STATE_STOP);
  EXPECT_NE(controller_->status().find("safety=stop stop=clearance"), std::string::npos) << controller_->status();
  safety(safety_t::STATE_OK);  // an OK naming no clear
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->core().mode(), ControllerMode::kHold);
  safety_command(safety_command_t::REQUEST_CLEAR);
  safety(safety_t::STATE_OK);  // names the clear
  for (int i = 0; i < 30; ++i) step();
  EXPECT_FALSE(last_status_.stop_latched);
  EXPECT_EQ(last_status_.stop_cause, safety_t::CAUSE_NONE);
  EXPECT_EQ(last_status_.stop_reason, "");
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->core().mode(), ControllerMode::kRcm);
  EXPECT_EQ(controller_->rejected(Reject::kWrongMode), 1);
}

TEST_F(RcmControllerTest, OperatorStopOnTheSafetyCommandChannelLatchesTheController) {
  enter_rcm();
  safety_command(safety_command_t::REQUEST_STOP);
  EXPECT_EQ(controller_->core().mode(), ControllerMode::kHold);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_TRUE(last_status_.stop_latched);
  EXPECT_EQ(last_status_.stop_cause, safety_t::CAUSE_OPERATOR);
}

TEST_F(RcmControllerTest, BadJointStatesAreRejectedCountedAndNeverCommanded) {
  for (int i = 0; i < 5; ++i) step();
  const JointVector held = q_arm_;
  joint_state_t msg = state_message();
  msg.positions.assign(static_cast<std::size_t>(arm_.dof()), std::nan(""));
  controller_->node().publish(config_.state_channel, msg);  // NaN
  msg.positions.assign(static_cast<std::size_t>(arm_.dof()), 100.0);
  controller_->node().publish(config_.state_channel, msg);  // out of range
  msg = state_message();
  msg.seq = state_seq_ - 3;
  controller_->node().publish(config_.state_channel, msg);  // an old seq: out of order
  const char garbage[] = "not an lcm message";
  controller_->node().publish_raw(config_.state_channel, garbage, sizeof garbage);  // no auth tail
  std::vector<uint8_t> signed_garbage(100, 0x5a);
  controller_->node().publish_signed_raw(config_.state_channel, signed_garbage.data(), signed_garbage.size());
  controller_->node().handle_pending();
  controller_->tick();
  controller_->node().handle_pending();
  for (int i = 0; i < arm_.dof(); ++i) EXPECT_NEAR(last_command_.positions[static_cast<std::size_t>(i)], held[i], kTol);
  EXPECT_EQ(controller_->rejected(Reject::kNonFinite), 1);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 1);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfOrder), 1);
  EXPECT_EQ(controller_->node().rejected(config_.state_channel, Reject::kUnsigned), 1);
  EXPECT_EQ(controller_->node().rejected(config_.state_channel, Reject::kUndecodable), 1);
  EXPECT_GE(controller_->node().rejected_total(), 5);
}

TEST_F(RcmControllerTest, RejectedInputsOfEveryChannelAreCountedInTheStatus) {
  enter_rcm();
  for (int i = 0; i < 50; ++i) {
    publish_tool_motion(std::numeric_limits<double>::quiet_NaN());
    publish_tool_motion(5.0);  // 5 m/s
    step();
  }
  int64_t intruder_seq = 1'000'000;
  publish_safety(safety_t::STATE_STOP, "teleop", intruder_seq);  // another source: out_of_range
  EXPECT_EQ(controller_->core().mode(), ControllerMode::kRcm);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_EQ(last_status_.rejected_non_finite, 50);
  EXPECT_EQ(last_status_.rejected_out_of_range, 51);
  EXPECT_EQ(controller_->node().rejected(config_.safety_channel, Reject::kOutOfRange), 1);
  EXPECT_NE(controller_->status().find("TROCAR_TOOL_MOTION.non_finite=50"), std::string::npos) << controller_->status();
}

TEST_F(RcmControllerTest, SecondLiveWriterOfAnInputLatchesAWriterStopNamingBothWriters) {
  enter_rcm();
  for (int i = 0; i < 10; ++i) {
    publish_tool_motion(0.01);
    step();
  }
  // A second key holder sends v_u while the authorised writer (this node) was heard 2 ms ago.
  service::BusSigner rogue(controller_->node().key(), 0x0000000000bad001);
  ASSERT_TRUE(service::signed_publish(controller_->node().lcm(), rogue, config_.tool_motion_channel,
                                      test::tool_motion(0.05, 0.0, 0.0, 0.0, clock_.wall_utime(), 1'000'000)));
  controller_->node().handle_pending();
  EXPECT_EQ(controller_->node().rejected(config_.tool_motion_channel, Reject::kSecondWriter), 1);
  EXPECT_EQ(controller_->core().mode(), ControllerMode::kHold);
  ASSERT_TRUE(controller_->core().latch().latched());
  EXPECT_EQ(controller_->core().latch().cause(), safety_t::CAUSE_WRITER);
  const std::string reason = controller_->core().latch().reason();
  EXPECT_NE(reason.find("0000000000bad001"), std::string::npos) << reason;
  EXPECT_NE(reason.find(service::writer_name(controller_->node().writer())), std::string::npos) << reason;
  for (int i = 0; i < 30; ++i) step();
  EXPECT_TRUE(last_status_.stop_latched);
  EXPECT_EQ(last_status_.stop_cause, safety_t::CAUSE_WRITER);
}

TEST_F(RcmControllerTest, MonitorRestartedAfterASilenceIsAMonitorLostStopNotAWriterStop) {
  enter_rcm();
  monitor_on_ = false;
  for (int i = 0; i < 600; ++i) step();  // 1.2 s: the monitor is lost, and may be replaced
  ASSERT_EQ(controller_->core().latch().cause(), safety_t::CAUSE_MONITOR_LOST);
  service::BusSigner new_monitor(controller_->node().key());
  ASSERT_TRUE(service::signed_publish(controller_->node().lcm(), new_monitor, config_.safety_channel,
                                      test::monitor_verdict(safety_t::STATE_OK, clock_.wall_utime(), 0, {})));
  controller_->node().handle_pending();
  EXPECT_EQ(controller_->node().rejected_total(), 0) << controller_->node().rejection_summary();
  EXPECT_EQ(controller_->core().latch().cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_TRUE(controller_->core().latch().latched());
}

TEST_F(RcmControllerTest, ChannelFlagsNameEveryChannelWithThePrefixUnlessGivenOne) {
  RcmControllerConfig config;
  service::ChannelFlags flags;
  config.add_channel_flags(flags);
  service::ServiceOptions options;
  options.channel_prefix = "ARM2_";
  flags.apply(options);
  for (const std::string* channel :
       {&config.state_channel, &config.command_channel, &config.incision_channel, &config.tool_motion_channel,
        &config.plan_channel, &config.request_channel, &config.safety_channel, &config.safety_command_channel,
        &config.status_channel, &config.heartbeat_channel}) {
    EXPECT_EQ(channel->rfind("ARM2_TROCAR_", 0), 0u) << *channel;
  }
  EXPECT_EQ(config.safety_command_channel, "ARM2_TROCAR_SAFETY_COMMAND");
}

// --- state trigger ---------------------------------------------------------------------------------

TEST_F(RcmControllerTest, StateTriggerAnswersEveryJointStateAtOnceWithItsSeq) {
  config_.trigger = ControlTrigger::kState;
  make_controller();
  std::vector<int64_t> source_seqs;
  controller_->node().subscribe<joint_command_t>(
      config_.command_channel, [&source_seqs](const joint_command_t& msg, const service::MessageInfo&) {
        source_seqs.push_back(msg.source_seq);
        return service::Verdict::accept();
      });
  for (int i = 0; i < 20; ++i) {
    clock_.advance(kStepUs);
    publish_state();
    controller_->node().handle_pending();  // no tick(): the state starts the step
    controller_->node().handle_pending();
    ASSERT_EQ(static_cast<int64_t>(source_seqs.size()), i + 1);
    EXPECT_EQ(source_seqs.back(), state_seq_ - 1);
  }
  // The deadlines of the loop add nothing while states drive the steps.
  clock_.advance(kStepUs / 2);
  controller_->on_deadline();
  controller_->node().handle_pending();
  EXPECT_EQ(source_seqs.size(), 20u);
  EXPECT_EQ(controller_->core().cycles(), 20);
  // A rejected state does not start a step.
  joint_state_t bad = state_message();
  bad.num_joints = arm_.dof() + 1;  // arrays consistent with num_joints, one joint more than the arm
  bad.names.assign(static_cast<std::size_t>(bad.num_joints), "j");
  bad.positions.assign(static_cast<std::size_t>(bad.num_joints), 0.0);
  bad.velocities.assign(static_cast<std::size_t>(bad.num_joints), 0.0);
  controller_->node().publish(config_.state_channel, bad);
  controller_->node().handle_pending();
  EXPECT_EQ(source_seqs.size(), 20u);
  EXPECT_EQ(controller_->rejected(Reject::kSizeMismatch), 1);
}

TEST_F(RcmControllerTest, StateTriggerWatchdogHoldsAndKeepsCommandingWhenStatesStop) {
  config_.trigger = ControlTrigger::kState;
  make_controller();
  enter_rcm();
  for (int i = 0; i < 20; ++i) {
    publish_tool_motion(0.01);
    step();
  }
  const int64_t before = commands_;
  clock_.advance(kStepUs);  // one period without a state: the watchdog waits
  controller_->on_deadline();
  controller_->node().handle_pending();
  EXPECT_EQ(commands_, before);
  int ticks = 0;
  while (controller_->core().mode() == ControllerMode::kRcm && ticks < 1000) {
    step(false);
    ++ticks;
  }
  EXPECT_EQ(controller_->core().mode(), ControllerMode::kHold);
  EXPECT_LE(ticks, std::lround(config_.core.state_timeout / 0.002) + 1);  // noticed by the watchdog
  const int64_t held = commands_;
  for (int i = 0; i < 10; ++i) step(false);
  EXPECT_EQ(commands_, held + 10);  // hold commands keep flowing at the watchdog rate
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_HOLD);
}

TEST_F(RcmControllerTest, StateTriggeredRcmKeepsTheIncisionOnTheToolAxis) {
  config_.trigger = ControlTrigger::kState;
  make_controller();
  enter_rcm();
  const double depth0 = rcm_at(q_arm_).depth;
  double max_error = 0.0;
  for (int i = 0; i < 500; ++i) {
    if (i % 10 == 0) publish_tool_motion(0.01, 0.1);
    step();
    max_error = std::max(max_error, rcm_at(q_arm_).x_c_norm);
  }
  EXPECT_LT(max_error, kRcmTol);
  EXPECT_NEAR(rcm_at(q_arm_).depth - depth0, 0.01, kSpeedTol * 0.01);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_RCM);
  EXPECT_EQ(last_command_.source_seq, state_seq_ - 1);
  EXPECT_EQ(last_status_.mode, rcm_status_t::MODE_RCM);
  EXPECT_LT(last_status_.x_c_norm, kRcmTol);
  EXPECT_EQ(last_status_.tool_motion_seq, tool_seq_ - 1);
  EXPECT_NE(controller_->status().find("trigger=state"), std::string::npos) << controller_->status();
}

}  // namespace
}  // namespace trocar
