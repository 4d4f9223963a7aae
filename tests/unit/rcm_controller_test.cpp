// RcmController over memq:// with a ManualClock and a tiny kinematic arm (joint state = last
// command): start-up in HOLD, RCM insertion on lab_arm, safety stop, safety channel required and
// timed out, safety source, bad input, TRACK bounds, incision bounds and jumps, state trigger. A
// stand-in distance monitor publishes safety_t from "distance_monitor" at 10 Hz in every step().
#include "rcm_controller.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "trocar/pose_ik.hpp"
#include "trocar/service/clock.hpp"

namespace trocar {
namespace {

using service::Reject;

constexpr int64_t kStepUs = 2000;   // 500 Hz [us]
constexpr double kRcmTol = 1e-6;    // RCM error bound the brief asks for [m]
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

  //! (Re)builds the controller for arm_ and subscribes the test's arm and status readers.
  void make_controller() {
    controller_.reset();
    controller_ = std::make_unique<RcmController>(arm_, scenario_.incision, config_, options_, clock_);
    controller_->node().subscribe<joint_command_t>("TROCAR_JOINT_COMMAND",
                                                   [this](const joint_command_t& msg, const service::MessageInfo&) {
                                                     ++commands_;
                                                     last_command_ = msg;
                                                     if (frozen_) return service::Verdict::accept();
                                                     for (int i = 0; i < arm_.dof(); ++i)
                                                       q_arm_[i] = msg.positions[static_cast<std::size_t>(i)];
                                                     return service::Verdict::accept();
                                                   });
    controller_->node().subscribe<rcm_status_t>("TROCAR_RCM_STATUS",
                                                [this](const rcm_status_t& msg, const service::MessageInfo&) {
                                                  last_status_ = msg;
                                                  ++statuses_;
                                                  return service::Verdict::accept();
                                                });
  }

  //! Tool tip on the ring centre, tool axis along the ring axis (as tools/trocar/experiment.cpp).
  JointVector approach_pose() {
    PoseIkOptions options;
    options.time_limit = 0.05;
    options.position_tolerance = 1e-10;
    options.rotation_tolerance = 1e-10;
    const PoseIk ik(arm_, options);
    PoseIkResult result;
    const Eigen::Vector3d axis = scenario_.incision.rotation.col(2);
    ik.solve_axis(AxisTarget{scenario_.incision.center, axis}, scenario_.start, result);
    EXPECT_TRUE(result.ok) << "position error " << result.position_error;
    return result.q;
  }

  void publish_state() {
    joint_state_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = state_seq_++;
    msg.command_seq = commands_ - 1;
    msg.num_joints = arm_.dof();
    msg.names.assign(static_cast<std::size_t>(arm_.dof()), "j");
    msg.positions.assign(q_arm_.data(), q_arm_.data() + q_arm_.size());
    msg.velocities.assign(static_cast<std::size_t>(arm_.dof()), 0.0);
    controller_->node().publish("TROCAR_JOINT_STATE", msg);
  }

  void publish_tool_motion(double speed, double wx = 0.0, double wy = 0.0, double wz = 0.0) {
    tool_motion_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = tool_seq_++;
    msg.insertion_speed = speed;
    msg.angular_velocity[0] = wx;
    msg.angular_velocity[1] = wy;
    msg.angular_velocity[2] = wz;
    controller_->node().publish("TROCAR_TOOL_MOTION", msg);
  }

  void request(int8_t mode) {
    controller_request_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = request_seq_++;
    msg.mode = mode;
    msg.plan_seq = -1;
    msg.time_scale = 1.0;
    msg.rcm_gain = 0.0;
    msg.who = "test";
    controller_->node().publish("TROCAR_CONTROLLER_REQUEST", msg);
    controller_->node().handle_pending();
  }

  //! Publishes one safety_t from `source` with its own sequence counter.
  void publish_safety(int8_t state, const std::string& source, int64_t& seq) {
    safety_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = seq++;
    msg.state = state;
    msg.latched = state == safety_t::STATE_STOP;
    msg.cause = state == safety_t::STATE_STOP ? safety_t::CAUSE_OPERATOR : safety_t::CAUSE_NONE;
    msg.source = source;
    controller_->node().publish("TROCAR_SAFETY", msg);
    controller_->node().handle_pending();
  }

  //! An operator's REQUEST_CLEAR on TROCAR_SAFETY_COMMAND.
  void clear() {
    safety_command_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = clear_seq_++;
    msg.request = safety_command_t::REQUEST_CLEAR;
    msg.who = "test";
    msg.reason = "cause gone";
    controller_->node().publish("TROCAR_SAFETY_COMMAND", msg);
    controller_->node().handle_pending();
  }

  //! The monitor's state changes to `state`: published now, then repeated at 10 Hz by step().
  void safety(int8_t state) {
    monitor_state_ = state;
    publish_safety(state, "distance_monitor", safety_seq_);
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

  //! Publishes an incision like the scenario's, centre moved by `offset` [m], moving at `velocity` [m/s].
  void publish_incision(const Eigen::Vector3d& offset, const Eigen::Vector3d& velocity = Eigen::Vector3d::Zero(),
                        double tube_radius = 0.001, double angular_rate = 0.0) {
    incision_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = incision_seq_++;
    for (int i = 0; i < 3; ++i) {
      msg.centre[i] = scenario_.incision.center[i] + offset[i];
      msg.linear_velocity[i] = velocity[i];
      for (int j = 0; j < 3; ++j) msg.rotation[3 * i + j] = scenario_.incision.rotation(i, j);
    }
    msg.angular_velocity[2] = angular_rate;
    msg.radius = scenario_.incision.radius;
    msg.tube_radius = tube_radius;
    controller_->node().publish("TROCAR_INCISION", msg);
    controller_->node().handle_pending();
  }

  //! A TRACK request with `time_scale`.
  void request_track(double time_scale) {
    controller_request_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = request_seq_++;
    msg.mode = controller_request_t::MODE_TRACK;
    msg.plan_seq = -1;
    msg.time_scale = time_scale;
    msg.who = "test";
    controller_->node().publish("TROCAR_CONTROLLER_REQUEST", msg);
    controller_->node().handle_pending();
  }

  //! A plan from the current arm position: each later point moves joint `joint` by `dq` [rad]
  //! in `dt` [s].
  plan_t make_plan(int points, int joint, double dq, double dt) {
    plan_t plan{};
    plan.utime = clock_.wall_utime();
    plan.seq = plan_seq_++;
    plan.name = "test";
    plan.joint_state_seq = state_seq_ - 1;
    plan.num_points = points;
    plan.num_joints = arm_.dof();
    plan.num_values = points * arm_.dof();
    const auto n = static_cast<std::size_t>(arm_.dof());
    std::vector<double> q(q_arm_.data(), q_arm_.data() + n);
    for (int k = 0; k < points; ++k) {
      plan.time_from_start.push_back(k * dt);
      plan.positions.insert(plan.positions.end(), q.begin(), q.end());
      q[static_cast<std::size_t>(joint)] += dq;
    }
    plan.velocities.assign(static_cast<std::size_t>(plan.num_values), 0.0);
    return plan;
  }

  //! Approach pose, a few steps, then an RCM request that must be accepted.
  void enter_rcm() {
    q_arm_ = approach_pose();
    for (int i = 0; i < 5; ++i) step();
    request(controller_request_t::MODE_RCM);
    ASSERT_EQ(controller_->mode(), ControllerMode::kRcm);
  }

  RcmState rcm_at(const JointVector& q) {
    const Kinematics kin(arm_);
    ArmFrames frames;
    kin.forward(q, frames);
    return compute_rcm_state(frames, scenario_.incision.center);
  }

  ArmModel arm_;
  Scenario scenario_;
  RcmControllerConfig config_;
  service::ServiceOptions options_;
  service::ManualClock clock_;
  std::unique_ptr<RcmController> controller_;
  JointVector q_arm_;
  joint_command_t last_command_{};
  rcm_status_t last_status_{};
  int64_t commands_ = 0;
  int64_t statuses_ = 0;
  int64_t state_seq_ = 0;
  int64_t tool_seq_ = 0;
  int64_t request_seq_ = 0;
  int64_t safety_seq_ = 0;
  int64_t clear_seq_ = 0;
  int64_t incision_seq_ = 0;
  int64_t plan_seq_ = 0;
  int64_t steps_ = 0;
  bool monitor_on_ = true;                     // the stand-in monitor publishes at 10 Hz
  bool frozen_ = false;                        // the stand-in arm ignores its commands
  int8_t monitor_state_ = safety_t::STATE_OK;  // what it publishes
};

TEST_F(RcmControllerTest, StartsInHoldAndCommandsNothingBeforeTheFirstJointState) {
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  for (int i = 0; i < 10; ++i) step(false);
  EXPECT_EQ(commands_, 0);
  const JointVector start = q_arm_;
  for (int i = 0; i < 10; ++i) step();
  EXPECT_EQ(commands_, 10);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_HOLD);
  for (int i = 0; i < arm_.dof(); ++i) {
    EXPECT_NEAR(last_command_.positions[static_cast<std::size_t>(i)], start[i], kTol);
    EXPECT_EQ(last_command_.velocities[static_cast<std::size_t>(i)], 0.0);
  }
  EXPECT_GT(statuses_, 0);
  EXPECT_EQ(last_status_.mode, rcm_status_t::MODE_HOLD);
}

TEST_F(RcmControllerTest, RcmRequestAwayFromTheIncisionIsRefusedAndCounted) {
  for (int i = 0; i < 5; ++i) step();  // mid-range: the tool axis is far from the incision
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->refused(), 1);
  EXPECT_EQ(controller_->rejected(Reject::kWrongMode), 1);
}

TEST_F(RcmControllerTest, RcmModeKeepsTheIncisionOnTheToolAxisAndInsertsAtTheCommandedSpeed) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  ASSERT_EQ(controller_->mode(), ControllerMode::kRcm);
  const double speed = 0.01;  // 1 cm/s, the report's insertion [m/s]
  const double depth0 = rcm_at(q_arm_).depth;
  double max_error = 0.0;
  constexpr int kSteps = 500;  // 1 s
  for (int i = 0; i < kSteps; ++i) {
    if (i % 10 == 0) publish_tool_motion(speed);
    step();
    max_error = std::max(max_error, rcm_at(q_arm_).x_c_norm);
  }
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  EXPECT_LT(max_error, kRcmTol);
  const double inserted = rcm_at(q_arm_).depth - depth0;
  EXPECT_NEAR(inserted, speed * kSteps * kStepUs * 1e-6, kSpeedTol * speed);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_RCM);
}

TEST_F(RcmControllerTest, RcmModePivotsAboutTheIncision) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  ASSERT_EQ(controller_->mode(), ControllerMode::kRcm);
  double max_error = 0.0;
  for (int i = 0; i < 500; ++i) {
    if (i % 10 == 0) publish_tool_motion(0.01, 0.1);
    step();
    max_error = std::max(max_error, rcm_at(q_arm_).x_c_norm);
  }
  EXPECT_LT(max_error, kRcmTol);
}

TEST_F(RcmControllerTest, ToolMotionStopsWhenItGoesStale) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  publish_tool_motion(0.01);
  for (int i = 0; i < 150; ++i) step();  // 0.3 s > 0.2 s timeout
  const JointVector q = q_arm_;
  for (int i = 0; i < 50; ++i) step();
  EXPECT_LT((q_arm_ - q).norm(), 1e-9);
}

TEST_F(RcmControllerTest, SafetyStopHoldsAndRefusesModeChangesUntilOk) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  ASSERT_EQ(controller_->mode(), ControllerMode::kRcm);
  for (int i = 0; i < 50; ++i) {
    publish_tool_motion(0.01);
    step();
  }
  const JointVector measured = q_arm_;  // what the next joint state reports
  step();
  safety(safety_t::STATE_STOP);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  step();
  const JointVector held = q_arm_;
  EXPECT_LT((held - measured).norm(), kTol);  // held at the measured position
  for (int i = 0; i < 50; ++i) {
    publish_tool_motion(0.01);
    step();
  }
  EXPECT_LT((q_arm_ - held).norm(), kTol);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_HOLD);
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->refused(), 1);
  safety(safety_t::STATE_WARN);  // not OK yet: still refused
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  safety(safety_t::STATE_OK);  // an OK without an operator's clear (a restarted monitor): still stopped
  step();
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->refused(), 3);
  clear();
  safety(safety_t::STATE_OK);
  step();
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  EXPECT_EQ(controller_->refused(), 3);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_EQ(last_status_.rejected_wrong_mode, 3);
}

TEST_F(RcmControllerTest, NonFiniteAndOutOfRangeToolMotionIsRejectedAndNotApplied) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  ASSERT_EQ(controller_->mode(), ControllerMode::kRcm);
  const JointVector q = q_arm_;
  for (int i = 0; i < 50; ++i) {
    publish_tool_motion(std::numeric_limits<double>::quiet_NaN());
    publish_tool_motion(0.01, std::numeric_limits<double>::infinity());
    publish_tool_motion(5.0);  // 5 m/s
    step();
  }
  EXPECT_LT((q_arm_ - q).norm(), 1e-9);
  EXPECT_EQ(controller_->rejected(Reject::kNonFinite), 100);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 50);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_EQ(last_status_.rejected_non_finite, 100);
  EXPECT_EQ(last_status_.rejected_out_of_range, 50);
}

TEST_F(RcmControllerTest, BadJointStatesAreRejectedAndNeverCommanded) {
  for (int i = 0; i < 5; ++i) step();
  const JointVector held = q_arm_;
  joint_state_t msg{};
  msg.utime = clock_.wall_utime();
  msg.seq = 1000;
  msg.num_joints = arm_.dof();
  msg.names.assign(static_cast<std::size_t>(arm_.dof()), "j");
  msg.positions.assign(static_cast<std::size_t>(arm_.dof()), std::nan(""));
  msg.velocities.assign(static_cast<std::size_t>(arm_.dof()), 0.0);
  controller_->node().publish("TROCAR_JOINT_STATE", msg);  // NaN
  msg.positions.assign(static_cast<std::size_t>(arm_.dof()), 100.0);
  controller_->node().publish("TROCAR_JOINT_STATE", msg);  // out of range
  joint_state_t wide = msg;  // one joint more than the arm (arrays consistent with num_joints)
  wide.num_joints = arm_.dof() + 1;
  wide.names.assign(static_cast<std::size_t>(wide.num_joints), "j");
  wide.positions.assign(static_cast<std::size_t>(wide.num_joints), 0.0);
  wide.velocities.assign(static_cast<std::size_t>(wide.num_joints), 0.0);
  controller_->node().publish("TROCAR_JOINT_STATE", wide);  // wrong size
  msg.positions.assign(q_arm_.data(), q_arm_.data() + q_arm_.size());
  msg.utime = clock_.wall_utime() - 1'000'000;
  controller_->node().publish("TROCAR_JOINT_STATE", msg);  // stale
  const char garbage[] = "not an lcm message";
  controller_->node().publish_raw("TROCAR_JOINT_STATE", garbage, sizeof garbage);
  controller_->node().handle_pending();
  controller_->tick();
  controller_->node().handle_pending();
  for (int i = 0; i < arm_.dof(); ++i) EXPECT_NEAR(last_command_.positions[static_cast<std::size_t>(i)], held[i], kTol);
  EXPECT_EQ(controller_->rejected(Reject::kNonFinite), 1);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 1);
  EXPECT_EQ(controller_->rejected(Reject::kSizeMismatch), 1);
  EXPECT_EQ(controller_->rejected(Reject::kStale), 1);
  EXPECT_GE(controller_->node().rejected_total(), 5);
}

TEST_F(RcmControllerTest, StaleJointStateSwitchesToHoldAtTheLastCommand) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  for (int i = 0; i < 20; ++i) {
    publish_tool_motion(0.01);
    step();
  }
  // Integration runs on the commanded state, so the controller keeps going until the timeout.
  int ticks = 0;
  while (controller_->mode() == ControllerMode::kRcm && ticks < 1000) {
    step(false);
    ++ticks;
  }
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  // The state timeout at 2 ms per tick, plus the tick that notices it.
  EXPECT_LE(ticks, std::lround(controller_->config().state_timeout / 0.002) + 1);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_HOLD);
  const JointVector last = controller_->commanded();
  for (int i = 0; i < 100; ++i) step(false);
  EXPECT_LT((controller_->commanded() - last).norm(), kTol);  // holds the last command
  const int64_t before = commands_;
  step(false);
  EXPECT_EQ(commands_, before + 1);  // hold commands keep flowing
}

TEST_F(RcmControllerTest, TrackFollowsThePlanByTimeAndHoldsItsEnd) {
  for (int i = 0; i < 5; ++i) step();
  // Points as plain vectors (GCC's -Wmaybe-uninitialized misfires on copied fixed-capacity Eigen
  // vectors here).
  const auto n = static_cast<std::size_t>(arm_.dof());
  std::vector<double> q0(q_arm_.data(), q_arm_.data() + n);
  std::vector<double> q1 = q0;
  q1[0] += 0.1;
  std::vector<double> q2 = q1;
  q2[1] += 0.1;
  plan_t plan{};
  plan.utime = clock_.wall_utime();
  plan.seq = 7;
  plan.name = "test";
  plan.joint_state_seq = state_seq_ - 1;
  plan.num_points = 3;
  plan.num_joints = arm_.dof();
  plan.time_from_start = {0.0, 0.5, 1.0};
  plan.num_values = 3 * arm_.dof();
  for (const std::vector<double>* q : {&q0, &q1, &q2}) {
    plan.positions.insert(plan.positions.end(), q->begin(), q->end());
  }
  plan.velocities.assign(static_cast<std::size_t>(plan.num_values), 0.0);
  request(controller_request_t::MODE_TRACK);  // no plan yet
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  controller_->node().publish("TROCAR_PLAN", plan);
  controller_->node().handle_pending();
  request(controller_request_t::MODE_TRACK);
  ASSERT_EQ(controller_->mode(), ControllerMode::kTrack);
  for (int i = 0; i < 125; ++i) step();  // 0.25 s: half-way to q1
  EXPECT_NEAR(q_arm_[0], q0[0] + 0.05, 1e-9);
  EXPECT_NEAR(controller_->commanded_velocity()[0], 0.2, 1e-9);
  for (int i = 0; i < 250; ++i) step();  // 0.75 s: half-way from q1 to q2
  EXPECT_NEAR(q_arm_[0], q1[0], 1e-9);
  EXPECT_NEAR(q_arm_[1], q1[1] + 0.05, 1e-9);
  for (int i = 0; i < 250; ++i) step();  // past the end
  for (std::size_t j = 0; j < n; ++j) EXPECT_NEAR(q_arm_[static_cast<int>(j)], q2[j], 1e-9);
  EXPECT_EQ(controller_->commanded_velocity().norm(), 0.0);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_TRACK);
}

TEST_F(RcmControllerTest, RcmInsertionSlowsDownAndStopsAtAJointLimit) {
  q_arm_ = approach_pose();
  // Joint limits 0.1 rad around the approach pose, so that insertion reaches one within a second.
  for (int j = 0; j < arm_.dof(); ++j) {
    JointModel& joint = arm_.joints[static_cast<std::size_t>(j)];
    joint.q_min = std::max(joint.q_min, q_arm_[j] - 0.1);
    joint.q_max = std::min(joint.q_max, q_arm_[j] + 0.1);
  }
  make_controller();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  ASSERT_EQ(controller_->mode(), ControllerMode::kRcm);
  // Insert at 5 cm/s for 2 s: beyond what the joints allow, so some joint must reach a limit.
  for (int i = 0; i < 1000; ++i) {
    if (i % 10 == 0) publish_tool_motion(0.05);
    step();
    for (int j = 0; j < arm_.dof(); ++j) {
      const JointModel& joint = arm_.joints[static_cast<std::size_t>(j)];
      ASSERT_GE(q_arm_[j], joint.q_min - kTol);
      ASSERT_LE(q_arm_[j], joint.q_max + kTol);
    }
  }
  EXPECT_LT(min_joint_margin(arm_, q_arm_), 1e-6);  // stopped at a limit
  const JointVector stopped = q_arm_;
  for (int i = 0; i < 50; ++i) {
    if (i % 10 == 0) publish_tool_motion(0.05);
    step();
  }
  EXPECT_LT((q_arm_ - stopped).norm(), 1e-6);  // and stays there
  EXPECT_LT(rcm_at(q_arm_).x_c_norm, 1e-4);
}

// --- safety channel required (point 1) and its source (point 2) ----------------------------------

TEST_F(RcmControllerTest, MotionRequestsAreRefusedUntilTheMonitorIsHeard) {
  monitor_on_ = false;
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->refused(), 1);
  EXPECT_EQ(controller_->rejected(Reject::kWrongMode), 1);
  EXPECT_NE(controller_->status().find("safety=missing"), std::string::npos) << controller_->status();
  EXPECT_FALSE(controller_->safety_allows_motion(clock_.now()));
  for (int i = 0; i < 30; ++i) step();
  EXPECT_EQ(last_status_.safety_state, safety_t::STATE_STOP);  // a silent required channel reads as a stop
  safety(safety_t::STATE_OK);
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  EXPECT_NE(controller_->status().find("safety=ok"), std::string::npos) << controller_->status();
}

TEST_F(RcmControllerTest, SilentSafetyChannelSwitchesRcmToHoldAndRefusesUntilItIsBack) {
  enter_rcm();
  monitor_on_ = false;  // last safety_t at step 0; timeout 0.5 s = 250 steps
  int ticks = 0;
  while (controller_->mode() == ControllerMode::kRcm && ticks < 1000) {
    publish_tool_motion(0.01);
    step();
    ++ticks;
  }
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_GE(ticks, 240);  // 0.5 s after the last safety_t (5 steps before enter_rcm's request)
  EXPECT_LE(ticks, 250);
  const JointVector held = q_arm_;
  for (int i = 0; i < 50; ++i) {
    publish_tool_motion(0.01);
    step();
  }
  EXPECT_LT((q_arm_ - held).norm(), kTol);
  EXPECT_EQ(last_command_.mode, joint_command_t::MODE_HOLD);
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->refused(), 1);
  monitor_on_ = true;
  safety(safety_t::STATE_OK);
  step();
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
}

TEST_F(RcmControllerTest, WithoutRequireSafetyMotionRunsWithNoMonitorButAStopStillHolds) {
  config_.require_safety = false;
  make_controller();
  monitor_on_ = false;
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  request(controller_request_t::MODE_RCM);
  ASSERT_EQ(controller_->mode(), ControllerMode::kRcm);
  for (int i = 0; i < 500; ++i) step();  // 1 s: no safety timeout
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  EXPECT_NE(controller_->status().find("safety=ok"), std::string::npos) << controller_->status();
  safety(safety_t::STATE_STOP);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
}

TEST_F(RcmControllerTest, SafetyFromAnotherSourceIsRejectedAndCannotClearOrCauseAStop) {
  enter_rcm();
  int64_t intruder_seq = 1'000'000;  // far ahead of the monitor's seq: must not block it
  publish_safety(safety_t::STATE_STOP, "teleop", intruder_seq);
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 1);
  EXPECT_EQ(controller_->node().rejected("TROCAR_SAFETY", Reject::kOutOfRange), 1);
  safety(safety_t::STATE_STOP);  // the monitor's own stop is obeyed
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  publish_safety(safety_t::STATE_OK, "teleop", intruder_seq);
  publish_safety(safety_t::STATE_OK, "", intruder_seq);
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);  // the stop is not cleared by others
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 3);
  clear();  // the operator's clear, then the monitor's OK
  safety(safety_t::STATE_OK);
  step();
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_EQ(last_status_.rejected_out_of_range, 3);
}

// --- TRACK bounds (point 3) -----------------------------------------------------------------------

TEST_F(RcmControllerTest, TrackTimeScaleOutsideOneToTwentyIsRejected) {
  for (int i = 0; i < 5; ++i) step();
  const plan_t plan = make_plan(2, 0, 0.1, 1.0);  // 0.1 rad/s
  controller_->node().publish("TROCAR_PLAN", plan);
  controller_->node().handle_pending();
  for (const double scale : {0.5, 0.999, 20.001, 100.0}) {
    request_track(scale);
    EXPECT_EQ(controller_->mode(), ControllerMode::kHold) << "time_scale " << scale;
  }
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 4);
  EXPECT_EQ(controller_->refused(), 4);
  for (const double scale : {0.0, -1.0, 1.0, 20.0}) {  // <= 0 means 1
    request_track(scale);
    EXPECT_EQ(controller_->mode(), ControllerMode::kTrack) << "time_scale " << scale;
    request(controller_request_t::MODE_HOLD);
  }
  request_track(0.0);
  for (int i = 0; i < 250; ++i) step();  // 0.5 s at time_scale 1: half-way
  EXPECT_NEAR(controller_->commanded_velocity()[0], 0.1, 1e-9);
}

TEST_F(RcmControllerTest, TrackPlanFasterThanAJointLimitIsRejectedNamingJointSegmentSpeedAndLimit) {
  for (int i = 0; i < 5; ++i) step();
  const double limit = arm_.joints[1].max_velocity;  // 60 deg/s on lab_arm
  // Segment 0 at half the limit, segment 1 at 1.5 x the limit on joint 2 (index 1).
  plan_t plan = make_plan(3, 1, 0.5 * limit * 0.1, 0.1);
  plan.positions[2 * 6 + 1] = plan.positions[1 * 6 + 1] + 1.5 * limit * 0.1;
  const service::Verdict v = check_plan_speed(plan, arm_, 1.0, 0.01);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_NE(std::string(v.what()).find("segment 1 (points 1-2) joint 2: speed 1.571 rad/s"), std::string::npos)
      << v.what();
  EXPECT_NE(std::string(v.what()).find("max_velocity 1.047 rad/s"), std::string::npos) << v.what();
  EXPECT_TRUE(check_plan_speed(plan, arm_, 1.5, 0.01).ok());  // 1.5x slower: exactly at the limit
  controller_->node().publish("TROCAR_PLAN", plan);
  controller_->node().handle_pending();
  request_track(1.0);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 1);
  request_track(1.49);  // still 0.7 % over, within the 1 % tolerance
  EXPECT_EQ(controller_->mode(), ControllerMode::kTrack);
  request(controller_request_t::MODE_HOLD);
  request_track(1.4);  // 7 % over
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 2);
}

// --- incision bounds, expiry and jumps (point 4) --------------------------------------------------

TEST_F(RcmControllerTest, IncisionsTooFastOrWithATubeAsThickAsTheRingAreRejected) {
  for (int i = 0; i < 5; ++i) step();
  publish_incision(Eigen::Vector3d(0.01, 0, 0), Eigen::Vector3d(0.04, 0.03, 0.01));    // 5.1 cm/s
  publish_incision(Eigen::Vector3d(0.01, 0, 0), Eigen::Vector3d::Zero(), 0.001, 1.5);  // 1.5 rad/s
  publish_incision(Eigen::Vector3d(0.01, 0, 0), Eigen::Vector3d::Zero(), scenario_.incision.radius);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 3);
  for (int i = 0; i < 30; ++i) step();
  for (int i = 0; i < 3; ++i) EXPECT_EQ(last_status_.incision_point[i], scenario_.incision.center[i]);
  publish_incision(Eigen::Vector3d(0.01, 0, 0), Eigen::Vector3d(0.03, 0.03, 0.0));  // 4.2 cm/s
  for (int i = 0; i < 30; ++i) step();
  EXPECT_NEAR(last_status_.incision_point[0], scenario_.incision.center[0] + 0.01, kTol);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 3);
}

TEST_F(RcmControllerTest, IncisionVelocityExpiresAfterTheTimeoutButItsPoseStays) {
  enter_rcm();
  const JointVector q0 = q_arm_;
  publish_incision(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 0.0, 0.02));  // one message, 2 cm/s up
  for (int i = 0; i < 50; ++i) step();                                         // 0.1 s: the feed-forward moves the tool
  EXPECT_GT((q_arm_ - q0).norm(), 1e-4);
  for (int i = 0; i < 400; ++i) step();  // 0.8 s more: expired at 0.2 s, the error gain pulls back
  const JointVector q1 = q_arm_;
  for (int i = 0; i < 50; ++i) step();
  EXPECT_LT((q_arm_ - q1).norm(), 1e-9);        // no more motion
  EXPECT_LT(rcm_at(q_arm_).x_c_norm, kRcmTol);  // on the (unchanged) incision point
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  EXPECT_EQ(last_status_.incision_seq, 0);  // the pose is still the one in use
}

TEST_F(RcmControllerTest, IncisionJumpInRcmIsRejectedAndHoldsButMotionItsVelocityExplainsIsAccepted) {
  enter_rcm();
  publish_incision(Eigen::Vector3d(0.003, 0, 0));  // 3 mm: within the 5 mm bound
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 0);
  for (int i = 0; i < 100; ++i) step();
  // Breathing: 50 Hz, 2 cm/s along z for 0.5 s = 1 cm in total, every message explained by its velocity.
  const Eigen::Vector3d v(0.0, 0.0, 0.02);
  Eigen::Vector3d offset(0.003, 0, 0);
  for (int k = 0; k < 25; ++k) {
    offset += v * 0.02;
    publish_incision(offset, v);
    for (int i = 0; i < 10; ++i) step();
  }
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 0);
  EXPECT_NEAR(last_status_.incision_point[2], scenario_.incision.center[2] + 0.01, kTol);
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
  // 6 mm with a velocity that explains none of it: rejected, not applied, and the controller holds
  // rather than pivot about a point that is no longer the incision.
  publish_incision(offset + Eigen::Vector3d(0.006, 0, 0), v);
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 1);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_NEAR(last_status_.incision_point[0], scenario_.incision.center[0] + 0.003, kTol);  // not applied
  // Out of RCM the jump is a new incision to approach, not a glitch: accepted.
  publish_incision(offset + Eigen::Vector3d(0.02, 0, 0));
  EXPECT_EQ(controller_->rejected(Reject::kOutOfRange), 1);
  for (int i = 0; i < 30; ++i) step();
  EXPECT_NEAR(last_status_.incision_point[0], scenario_.incision.center[0] + 0.023, kTol);
}

TEST_F(RcmControllerTest, ArmThatStopsFollowingMakesTheControllerHoldWhereItIs) {
  enter_rcm();
  frozen_ = true;  // the arm stops following its commands (a blocked joint, a bridge dropping them)
  const JointVector stuck = q_arm_;
  int ticks = 0;
  while (controller_->mode() == ControllerMode::kRcm && ticks < 2000) {
    publish_tool_motion(0.01, 0.3);
    step();
    ++ticks;
  }
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->tracking_faults(), 1);
  // Held where the arm is, not where it was commanded: catching up would sweep the tool sideways.
  EXPECT_LT((controller_->commanded() - stuck).cwiseAbs().maxCoeff(), 1e-12);
  // It took the error bound plus the timeout, not longer: at 0.3 rad/s that is well under 2 s.
  EXPECT_LT(ticks, 1000);
}

TEST_F(RcmControllerTest, MotionIsRefusedWhileTheMonitorIsNotEvaluatingTheClearance) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  safety_t warn{};
  warn.utime = clock_.wall_utime();
  warn.seq = safety_seq_++;
  warn.state = safety_t::STATE_WARN;
  warn.cause = safety_t::CAUSE_STALE_INPUT;
  warn.reason = "no incision known: clearance not evaluated";
  warn.source = "distance_monitor";
  controller_->node().publish("TROCAR_SAFETY", warn);
  controller_->node().handle_pending();
  monitor_on_ = false;
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_EQ(controller_->refused(), 1);
  monitor_on_ = true;
  safety(safety_t::STATE_OK);
  request(controller_request_t::MODE_RCM);
  EXPECT_EQ(controller_->mode(), ControllerMode::kRcm);
}

// --- state trigger (task B) ------------------------------------------------------------------------

TEST_F(RcmControllerTest, StateTriggerAnswersEveryJointStateAtOnceWithItsSeq) {
  config_.trigger = ControlTrigger::kState;
  make_controller();
  std::vector<int64_t> source_seqs;
  controller_->node().subscribe<joint_command_t>(
      "TROCAR_JOINT_COMMAND", [&source_seqs](const joint_command_t& msg, const service::MessageInfo&) {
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
  EXPECT_EQ(controller_->cycles(), 20);
  // A rejected state does not start a step.
  joint_state_t bad{};
  bad.utime = clock_.wall_utime();
  bad.seq = state_seq_++;
  bad.num_joints = arm_.dof() + 1;  // arrays consistent with num_joints, one joint more than the arm
  bad.names.assign(static_cast<std::size_t>(bad.num_joints), "j");
  bad.positions.assign(static_cast<std::size_t>(bad.num_joints), 0.0);
  bad.velocities.assign(static_cast<std::size_t>(bad.num_joints), 0.0);
  controller_->node().publish("TROCAR_JOINT_STATE", bad);
  controller_->node().handle_pending();
  EXPECT_EQ(source_seqs.size(), 20u);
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
  while (controller_->mode() == ControllerMode::kRcm && ticks < 1000) {
    step(false);
    ++ticks;
  }
  EXPECT_EQ(controller_->mode(), ControllerMode::kHold);
  EXPECT_LE(ticks, std::lround(controller_->config().state_timeout / 0.002) + 1);  // noticed by the watchdog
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
    if (i % 10 == 0) publish_tool_motion(0.01, 0.0, 0.1);
    step();
    max_error = std::max(max_error, rcm_at(q_arm_).x_c_norm);
  }
  EXPECT_LT(max_error, kRcmTol);
  EXPECT_NEAR(rcm_at(q_arm_).depth - depth0, 0.01, kSpeedTol * 0.01);
  EXPECT_EQ(last_command_.source_seq, state_seq_ - 1);
  EXPECT_NE(controller_->status().find("trigger=state"), std::string::npos) << controller_->status();
}

}  // namespace
}  // namespace trocar
