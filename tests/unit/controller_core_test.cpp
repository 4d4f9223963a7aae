// ControllerCore driven directly with explicit times (no LCM, no clock): a tiny kinematic arm
// (joint state = last command, optionally frozen or offset) and a stand-in distance monitor that
// publishes a verdict every 0.1 s naming the last clear it accepted. Modes, TRACK, RCM, incision
// bounds, the stop latch in its follower role, supervision, and the review's findings (issue 9):
// incision walk and drift, rcm_gain floor and RCM error supervision, ramps from the measured state,
// a stale state held where the arm was measured, operator stop, monitor lost or restarted, clears
// in every order.
#include "controller_core.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "controller_messages.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

using service::ClearId;
using service::Reject;
using service::Verdict;

constexpr int64_t kStepUs = 2000;                 // 500 Hz [us]
constexpr int64_t kWall = 1'700'000'000'000'000;  // wall clock = monotonic + kWall [us]
constexpr double kRcmTol = 1e-6;                  // RCM error bound of the kinematic loop [m]
constexpr double kSpeedTol = 0.02;                // relative insertion speed error [-]
constexpr double kTol = 1e-9;
constexpr double kDeg = std::numbers::pi / 180.0;

bool has_event(const EventList& events, const std::string& text) {
  for (std::size_t i = 0; i < events.size(); ++i) {
    if (std::string(events[i].what()).find(text) != std::string::npos) return true;
  }
  return false;
}

class ControllerCoreTest : public testing::Test {
 protected:
  void SetUp() override {
    arm_ = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
    scenario_ = load_scenario(std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml");
    q_arm_ = arm_.mid_range();
    offset_ = JointVector::Zero(arm_.dof());
    make_core();
  }

  void make_core() {
    core_ = std::make_unique<ControllerCore>(arm_, scenario_.incision, config_, now_);
    command_ = core_->make_command_message();
    status_ = ControllerCore::make_status_message();
  }

  int64_t wall() const { return now_ + kWall; }

  //! The stand-in arm reports where it is (plus offset_).
  Verdict publish_state() {
    reported_ = q_arm_ + offset_;
    return core_->on_state(test::controller_state(reported_, wall(), state_seq_++), now_, wall());
  }

  //! One verdict of the stand-in monitor: `state`, naming the clear it accepted last.
  Verdict verdict(int8_t state, int64_t seq) {
    return core_->on_safety(test::monitor_verdict(state, wall(), seq, accepted_), now_, wall());
  }
  //! The monitor's state changes to `state`: sent now, then repeated at 10 Hz by step().
  Verdict safety(int8_t state) {
    monitor_state_ = state;
    return verdict(state, monitor_seq_++);
  }

  //! An operator's safety command stamped now.
  safety_command_t operator_command(int8_t request) { return test::operator_command(request, wall(), operator_seq_++); }
  //! An operator's clear that reaches the controller and that the monitor accepts.
  void clear_accepted() {
    const safety_command_t clear = operator_command(safety_command_t::REQUEST_CLEAR);
    EXPECT_TRUE(core_->on_safety_command(clear, now_, wall()).ok());
    accepted_ = ClearId{clear.utime, clear.seq};
  }

  Verdict request(int8_t mode, double rcm_gain = 0.0, double time_scale = 1.0) {
    return core_->on_request(test::controller_request(mode, wall(), request_seq_++, rcm_gain, time_scale), now_,
                             wall());
  }

  Verdict publish_tool_motion(double speed, double wx = 0.0, double wy = 0.0, double wz = 0.0) {
    return core_->on_tool_motion(test::tool_motion(speed, wx, wy, wz, wall(), tool_seq_++), now_, wall());
  }

  //! An incision like the scenario's, centre moved by `offset` [m], moving at `velocity` [m/s].
  incision_t make_incision(const Eigen::Vector3d& offset, const Eigen::Vector3d& velocity = Eigen::Vector3d::Zero(),
                           double tube_radius = 0.001, double angular_rate = 0.0) {
    incision_t msg{};
    msg.utime = wall();
    msg.seq = incision_seq_++;
    for (int i = 0; i < 3; ++i) {
      msg.centre[i] = scenario_.incision.center[i] + offset[i];
      msg.linear_velocity[i] = velocity[i];
      for (int j = 0; j < 3; ++j) msg.rotation[3 * i + j] = scenario_.incision.rotation(i, j);
    }
    msg.angular_velocity[2] = angular_rate;
    msg.radius = scenario_.incision.radius;
    msg.tube_radius = tube_radius;
    return msg;
  }
  Verdict publish_incision(const Eigen::Vector3d& offset, const Eigen::Vector3d& velocity = Eigen::Vector3d::Zero(),
                           double tube_radius = 0.001, double angular_rate = 0.0) {
    return core_->on_incision(make_incision(offset, velocity, tube_radius, angular_rate), now_, wall());
  }

  //! One 2 ms period: the monitor (every 50th), the arm's state, the step; the arm follows.
  void step(bool with_state = true) {
    now_ += kStepUs;
    if (monitor_on_ && steps_ % 50 == 0) verdict(monitor_state_, monitor_seq_++);
    ++steps_;
    if (with_state) publish_state();
    previous_command_ = command_.positions;
    out_ = core_->step(now_, command_, status_);
    if (out_.command) {
      ++commands_;
      if (!frozen_) {
        for (int i = 0; i < arm_.dof(); ++i) q_arm_[i] = command_.positions[static_cast<std::size_t>(i)];
      }
    }
    core_->events().clear();
  }
  //! `steps` periods with the operator sending v_u = [speed, wx, 0, 0] at every one.
  void run(int steps, double speed, double wx = 0.0) {
    for (int i = 0; i < steps; ++i) {
      publish_tool_motion(speed, wx);
      step();
    }
  }
  //! Largest |Δq_j| / (max_velocity_j dt) between the last two commands [-].
  double last_step_speed_ratio() const {
    double ratio = 0.0;
    for (int j = 0; j < arm_.dof(); ++j) {
      const auto i = static_cast<std::size_t>(j);
      const double dq = std::abs(command_.positions[i] - previous_command_[i]);
      ratio = std::max(ratio, dq / (arm_.joints[i].max_velocity * kStepUs * 1e-6));
    }
    return ratio;
  }

  JointVector approach_pose() { return test::approach_pose(arm_, scenario_); }

  //! Approach pose, a few steps, then an RCM request that must be accepted.
  void enter_rcm() {
    q_arm_ = approach_pose();
    for (int i = 0; i < 5; ++i) step();
    ASSERT_TRUE(request(controller_request_t::MODE_RCM).ok());
    ASSERT_EQ(core_->mode(), ControllerMode::kRcm);
  }

  //! A plan from the arm's position: each later point moves joint `joint` by `dq` [rad] in `dt` [s].
  plan_t make_plan(int points, int joint, double dq, double dt) {
    plan_t plan{};
    plan.utime = wall();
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

  RcmState rcm_at(const JointVector& q) { return test::rcm_at(arm_, q, scenario_.incision.center); }

  JointVector commanded_positions() const {
    JointVector q = JointVector::Zero(arm_.dof());
    for (int i = 0; i < arm_.dof(); ++i) q[i] = command_.positions[static_cast<std::size_t>(i)];
    return q;
  }

  ArmModel arm_;
  Scenario scenario_;
  ControllerConfig config_;
  std::unique_ptr<ControllerCore> core_;
  joint_command_t command_{};
  rcm_status_t status_{};
  StepOutput out_;
  std::vector<double> previous_command_;
  int64_t now_ = 1'000'000;
  JointVector q_arm_;
  JointVector offset_;    // added to what the arm reports
  JointVector reported_;  // what the arm reported last
  int64_t commands_ = 0;
  int64_t state_seq_ = 0;
  int64_t tool_seq_ = 0;
  int64_t request_seq_ = 0;
  int64_t monitor_seq_ = 0;
  int64_t operator_seq_ = 0;
  int64_t incision_seq_ = 0;
  int64_t plan_seq_ = 0;
  int64_t steps_ = 0;
  ClearId accepted_{};                         // the clear the stand-in monitor names
  bool monitor_on_ = true;                     // the stand-in monitor publishes at 10 Hz
  bool frozen_ = false;                        // the stand-in arm ignores its commands
  int8_t monitor_state_ = safety_t::STATE_OK;  // what it publishes
};

// --- start-up, RCM, TRACK (behaviour kept from the LCM-level tests) -------------------------------

TEST_F(ControllerCoreTest, StartsInHoldAndCommandsNothingBeforeTheFirstJointState) {
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  for (int i = 0; i < 10; ++i) step(false);
  EXPECT_EQ(commands_, 0);
  const JointVector start = q_arm_;
  for (int i = 0; i < 10; ++i) step();
  EXPECT_EQ(commands_, 10);
  EXPECT_EQ(command_.mode, joint_command_t::MODE_HOLD);
  EXPECT_EQ(command_.source_seq, state_seq_ - 1);
  for (int i = 0; i < arm_.dof(); ++i) {
    EXPECT_NEAR(command_.positions[static_cast<std::size_t>(i)], start[i], kTol);
    EXPECT_EQ(command_.velocities[static_cast<std::size_t>(i)], 0.0);
  }
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);
  EXPECT_FALSE(status_.stop_latched);
}

TEST_F(ControllerCoreTest, RcmRequestAwayFromTheIncisionIsRefusedAndCounted) {
  for (int i = 0; i < 5; ++i) step();  // mid-range: the tool axis is far from the incision
  const Verdict v = request(controller_request_t::MODE_RCM);
  EXPECT_EQ(v.reason, Reject::kWrongMode);
  EXPECT_NE(std::string(v.what()).find("rcm_entry_tolerance"), std::string::npos) << v.what();
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_EQ(core_->refused(), 1);
  EXPECT_TRUE(has_event(core_->events(), "refused rcm request from 'test'"));
}

TEST_F(ControllerCoreTest, RcmModeKeepsTheIncisionOnTheToolAxisAndInsertsAtTheCommandedSpeed) {
  enter_rcm();
  const double speed = 0.01;  // 1 cm/s, the report's insertion [m/s]
  const double depth0 = rcm_at(q_arm_).depth;
  double max_error = 0.0;
  constexpr int kSteps = 500;  // 1 s
  for (int i = 0; i < kSteps; ++i) {
    if (i % 10 == 0) publish_tool_motion(speed);
    step();
    max_error = std::max(max_error, rcm_at(q_arm_).x_c_norm);
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  EXPECT_LT(max_error, kRcmTol);
  EXPECT_NEAR(rcm_at(q_arm_).depth - depth0, speed * kSteps * kStepUs * 1e-6, kSpeedTol * speed);
  EXPECT_EQ(command_.mode, joint_command_t::MODE_RCM);
}

TEST_F(ControllerCoreTest, RcmModePivotsAboutTheIncision) {
  enter_rcm();
  double max_error = 0.0;
  for (int i = 0; i < 500; ++i) {
    if (i % 10 == 0) publish_tool_motion(0.01, 0.1);
    step();
    max_error = std::max(max_error, rcm_at(q_arm_).x_c_norm);
  }
  EXPECT_LT(max_error, kRcmTol);
}

TEST_F(ControllerCoreTest, ToolMotionStopsWhenItGoesStale) {
  enter_rcm();
  publish_tool_motion(0.01);
  for (int i = 0; i < 150; ++i) step();  // 0.3 s > 0.2 s timeout
  const JointVector q = q_arm_;
  for (int i = 0; i < 50; ++i) step();
  EXPECT_LT((q_arm_ - q).norm(), 1e-9);
}

TEST_F(ControllerCoreTest, NonFiniteAndOutOfRangeToolMotionIsRejectedAndNotApplied) {
  enter_rcm();
  const JointVector q = q_arm_;
  for (int i = 0; i < 50; ++i) {
    EXPECT_EQ(publish_tool_motion(std::numeric_limits<double>::quiet_NaN()).reason, Reject::kNonFinite);
    EXPECT_EQ(publish_tool_motion(0.01, std::numeric_limits<double>::infinity()).reason, Reject::kNonFinite);
    EXPECT_EQ(publish_tool_motion(5.0).reason, Reject::kOutOfRange);             // 5 m/s
    EXPECT_EQ(publish_tool_motion(0.01, 0.0, 1.5).reason, Reject::kOutOfRange);  // 1.5 rad/s
    step();
  }
  EXPECT_LT((q_arm_ - q).norm(), 1e-9);
}

TEST_F(ControllerCoreTest, BadJointStatesAreRejectedAndNeverCommanded) {
  for (int i = 0; i < 5; ++i) step();
  const JointVector held = q_arm_;
  joint_state_t msg = test::controller_state(q_arm_, wall(), 1000);
  msg.positions.assign(static_cast<std::size_t>(arm_.dof()), std::nan(""));
  EXPECT_EQ(core_->on_state(msg, now_, wall()).reason, Reject::kNonFinite);
  msg.positions.assign(static_cast<std::size_t>(arm_.dof()), 100.0);
  EXPECT_EQ(core_->on_state(msg, now_, wall()).reason, Reject::kOutOfRange);
  joint_state_t wide = msg;  // one joint more than the arm (arrays consistent with num_joints)
  wide.num_joints = arm_.dof() + 1;
  wide.names.assign(static_cast<std::size_t>(wide.num_joints), "j");
  wide.positions.assign(static_cast<std::size_t>(wide.num_joints), 0.0);
  wide.velocities.assign(static_cast<std::size_t>(wide.num_joints), 0.0);
  EXPECT_EQ(core_->on_state(wide, now_, wall()).reason, Reject::kSizeMismatch);
  msg.positions.assign(q_arm_.data(), q_arm_.data() + q_arm_.size());
  msg.positions[0] += 0.01;
  msg.utime = wall() - 1'000'000;
  EXPECT_EQ(core_->on_state(msg, now_, wall()).reason, Reject::kStale);
  step(false);
  for (int i = 0; i < arm_.dof(); ++i) EXPECT_NEAR(command_.positions[static_cast<std::size_t>(i)], held[i], kTol);
  EXPECT_EQ(core_->state_seq(), state_seq_ - 1);
}

TEST_F(ControllerCoreTest, TrackFollowsThePlanByTimeAndHoldsItsEnd) {
  for (int i = 0; i < 5; ++i) step();
  const auto n = static_cast<std::size_t>(arm_.dof());
  std::vector<double> q0(q_arm_.data(), q_arm_.data() + n);
  std::vector<double> q1 = q0;
  q1[0] += 0.1;
  std::vector<double> q2 = q1;
  q2[1] += 0.1;
  plan_t plan{};
  plan.utime = wall();
  plan.seq = 7;
  plan.name = "test";
  plan.num_points = 3;
  plan.num_joints = arm_.dof();
  plan.time_from_start = {0.0, 0.5, 1.0};
  plan.num_values = 3 * arm_.dof();
  for (const std::vector<double>* q : {&q0, &q1, &q2})
    plan.positions.insert(plan.positions.end(), q->begin(), q->end());
  plan.velocities.assign(static_cast<std::size_t>(plan.num_values), 0.0);
  EXPECT_EQ(request(controller_request_t::MODE_TRACK).reason, Reject::kWrongMode);  // no plan yet
  ASSERT_TRUE(core_->on_plan(plan, now_, wall()).ok());
  ASSERT_TRUE(request(controller_request_t::MODE_TRACK).ok());
  ASSERT_EQ(core_->mode(), ControllerMode::kTrack);
  for (int i = 0; i < 125; ++i) step();  // 0.25 s: half-way to q1
  EXPECT_NEAR(q_arm_[0], q0[0] + 0.05, 1e-9);
  EXPECT_NEAR(core_->commanded_velocity()[0], 0.2, 1e-9);
  for (int i = 0; i < 250; ++i) step();  // 0.75 s: half-way from q1 to q2
  EXPECT_NEAR(q_arm_[0], q1[0], 1e-9);
  EXPECT_NEAR(q_arm_[1], q1[1] + 0.05, 1e-9);
  for (int i = 0; i < 250; ++i) step();  // past the end
  for (std::size_t j = 0; j < n; ++j) EXPECT_NEAR(q_arm_[static_cast<int>(j)], q2[j], 1e-9);
  EXPECT_EQ(core_->commanded_velocity().norm(), 0.0);
  EXPECT_EQ(command_.mode, joint_command_t::MODE_TRACK);
}

TEST_F(ControllerCoreTest, TrackTimeScaleOutsideOneToTwentyIsRejected) {
  for (int i = 0; i < 5; ++i) step();
  ASSERT_TRUE(core_->on_plan(make_plan(2, 0, 0.1, 1.0), now_, wall()).ok());  // 0.1 rad/s
  for (const double scale : {0.5, 0.999, 20.001, 100.0}) {
    EXPECT_EQ(request(controller_request_t::MODE_TRACK, 0.0, scale).reason, Reject::kOutOfRange) << scale;
    EXPECT_EQ(core_->mode(), ControllerMode::kHold) << "time_scale " << scale;
  }
  EXPECT_EQ(core_->refused(), 4);
  for (const double scale : {0.0, -1.0, 1.0, 20.0}) {  // <= 0 means 1
    EXPECT_TRUE(request(controller_request_t::MODE_TRACK, 0.0, scale).ok()) << scale;
    EXPECT_EQ(core_->mode(), ControllerMode::kTrack) << "time_scale " << scale;
    request(controller_request_t::MODE_HOLD);
  }
  request(controller_request_t::MODE_TRACK, 0.0, 0.0);
  for (int i = 0; i < 250; ++i) step();  // 0.5 s at time_scale 1: half-way
  EXPECT_NEAR(core_->commanded_velocity()[0], 0.1, 1e-9);
}

TEST_F(ControllerCoreTest, TrackPlanFasterThanAJointLimitIsRejectedNamingJointSegmentSpeedAndLimit) {
  for (int i = 0; i < 5; ++i) step();
  const double limit = arm_.joints[1].max_velocity;  // 60 deg/s on lab_arm
  // Segment 0 at half the limit, segment 1 at 1.5 x the limit on joint 2 (index 1).
  plan_t plan = make_plan(3, 1, 0.5 * limit * 0.1, 0.1);
  plan.positions[2 * 6 + 1] = plan.positions[1 * 6 + 1] + 1.5 * limit * 0.1;
  const Verdict v = check_plan_speed(plan, arm_, 1.0, 0.01);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_NE(std::string(v.what()).find("segment 1 (points 1-2) joint 2: speed 1.571 rad/s"), std::string::npos)
      << v.what();
  EXPECT_NE(std::string(v.what()).find("max_velocity 1.047 rad/s"), std::string::npos) << v.what();
  EXPECT_TRUE(check_plan_speed(plan, arm_, 1.5, 0.01).ok());  // 1.5x slower: exactly at the limit
  ASSERT_TRUE(core_->on_plan(plan, now_, wall()).ok());
  EXPECT_EQ(request(controller_request_t::MODE_TRACK).reason, Reject::kOutOfRange);
  EXPECT_TRUE(request(controller_request_t::MODE_TRACK, 0.0, 1.49).ok());  // 0.7 % over: within 1 %
  request(controller_request_t::MODE_HOLD);
  EXPECT_EQ(request(controller_request_t::MODE_TRACK, 0.0, 1.4).reason, Reject::kOutOfRange);  // 7 % over
}

TEST_F(ControllerCoreTest, RcmInsertionSlowsDownAndStopsAtAJointLimit) {
  q_arm_ = approach_pose();
  // Joint limits 0.1 rad around the approach pose, so that insertion reaches one within a second.
  for (int j = 0; j < arm_.dof(); ++j) {
    JointModel& joint = arm_.joints[static_cast<std::size_t>(j)];
    joint.q_min = std::max(joint.q_min, q_arm_[j] - 0.1);
    joint.q_max = std::min(joint.q_max, q_arm_[j] + 0.1);
  }
  make_core();
  for (int i = 0; i < 5; ++i) step();
  ASSERT_TRUE(request(controller_request_t::MODE_RCM).ok());
  for (int i = 0; i < 1000; ++i) {  // 5 cm/s for 2 s: beyond what the joints allow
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
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
}

TEST_F(ControllerCoreTest, ArmThatStopsFollowingMakesTheControllerHoldWhereItIs) {
  enter_rcm();
  frozen_ = true;  // the arm stops following its commands (a blocked joint, a bridge dropping them)
  const JointVector stuck = q_arm_;
  int ticks = 0;
  while (core_->mode() == ControllerMode::kRcm && ticks < 2000) {
    publish_tool_motion(0.01, 0.3);
    step();
    ++ticks;
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_EQ(core_->tracking_faults(), 1);
  // Held where the arm is, not where it was commanded: catching up would sweep the tool sideways.
  EXPECT_LT((core_->commanded() - stuck).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(ticks, 1000);  // the error bound plus the timeout: at 0.3 rad/s well under 2 s
}

// --- incision ---------------------------------------------------------------------------------------

TEST_F(ControllerCoreTest, IncisionsTooFastOrWithATubeAsThickAsTheRingAreRejected) {
  for (int i = 0; i < 5; ++i) step();
  const Eigen::Vector3d moved(0.01, 0, 0);
  EXPECT_EQ(publish_incision(moved, Eigen::Vector3d(0.04, 0.03, 0.01)).reason, Reject::kOutOfRange);    // 5.1 cm/s
  EXPECT_EQ(publish_incision(moved, Eigen::Vector3d::Zero(), 0.001, 1.5).reason, Reject::kOutOfRange);  // 1.5 rad/s
  EXPECT_EQ(publish_incision(moved, Eigen::Vector3d::Zero(), scenario_.incision.radius).reason, Reject::kOutOfRange);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(core_->incision_point()[i], scenario_.incision.center[i]);
  // Out of RCM a moved incision is a new one to approach: accepted.
  EXPECT_TRUE(publish_incision(moved, Eigen::Vector3d(0.03, 0.03, 0.0)).ok());  // 4.2 cm/s
  for (int i = 0; i < 30; ++i) step();
  EXPECT_NEAR(status_.incision_point[0], scenario_.incision.center[0] + 0.01, kTol);
}

TEST_F(ControllerCoreTest, IncisionVelocityExpiresAfterTheTimeoutButItsPoseStays) {
  enter_rcm();
  const JointVector q0 = q_arm_;
  ASSERT_TRUE(publish_incision(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 0.0, 0.02)).ok());  // 2 cm/s up
  for (int i = 0; i < 50; ++i) step();  // 0.1 s: the feed-forward moves the tool
  EXPECT_GT((q_arm_ - q0).norm(), 1e-4);
  for (int i = 0; i < 400; ++i) step();  // 0.8 s more: expired at 0.2 s, the error gain pulls back
  const JointVector q1 = q_arm_;
  for (int i = 0; i < 50; ++i) step();
  EXPECT_LT((q_arm_ - q1).norm(), 1e-9);        // no more motion
  EXPECT_LT(rcm_at(q_arm_).x_c_norm, kRcmTol);  // on the (unchanged) incision point
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  EXPECT_EQ(status_.incision_seq, 0);  // the pose is still the one in use
}

TEST_F(ControllerCoreTest, BreathingIsAcceptedInRcmButAJumpIsRejectedHoldsAndLatchesAStop) {
  enter_rcm();
  EXPECT_TRUE(publish_incision(Eigen::Vector3d(0.003, 0, 0)).ok());  // 3 mm: within the 5 mm bound
  for (int i = 0; i < 100; ++i) step();
  // Breathing: 50 Hz, 2 cm/s along z for 0.5 s = 1 cm in all, within speed, jump and drift bounds.
  const Eigen::Vector3d v(0.0, 0.0, 0.02);
  Eigen::Vector3d offset(0.003, 0, 0);
  for (int k = 0; k < 25; ++k) {
    offset += v * 0.02;
    EXPECT_TRUE(publish_incision(offset, v).ok()) << k;
    for (int i = 0; i < 10; ++i) step();
  }
  EXPECT_NEAR(status_.incision_point[2], scenario_.incision.center[2] + 0.01, kTol);
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  // 6 mm at once: rejected, not applied, and the controller holds rather than pivot about a point
  // that is no longer the incision; the stop is latched with its own cause.
  const Verdict jump = publish_incision(offset + Eigen::Vector3d(0.006, 0, 0), v);
  EXPECT_EQ(jump.reason, Reject::kOutOfRange);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_INCISION);
  EXPECT_NEAR(core_->incision_point()[0], scenario_.incision.center[0] + 0.003, kTol);  // not applied
  // Out of RCM the jump is a new incision to approach: accepted (motion stays latched).
  EXPECT_TRUE(publish_incision(offset + Eigen::Vector3d(0.02, 0, 0)).ok());
  EXPECT_NEAR(core_->incision_point()[0], scenario_.incision.center[0] + 0.023, kTol);
}

// Finding: twenty incision_t with the same utime and seq+1, each 4.9 mm further, moved the incision
// 98 mm in RCM (each step was within the 5 mm jump bound of its predecessor).
TEST_F(ControllerCoreTest, IncisionWalkOfSmallStepsWithOneUtimeIsRejectedAndLatchesAStop) {
  enter_rcm();
  incision_t msg = make_incision(Eigen::Vector3d::Zero());
  int accepted_in_rcm = 0;
  double moved_in_rcm = 0.0;
  bool rejected = false;
  for (int k = 1; k <= 20; ++k) {
    msg.seq = incision_seq_++;
    msg.centre[0] = scenario_.incision.center[0] + 0.0049 * k;
    const bool in_rcm = core_->mode() == ControllerMode::kRcm;
    const Verdict v = core_->on_incision(msg, now_, wall());  // same utime, same receive time
    if (!in_rcm) continue;  // out of RCM an incision is a new one to approach (motion is latched)
    if (v.ok()) {
      ++accepted_in_rcm;
      moved_in_rcm = std::max(moved_in_rcm, (core_->incision_point() - scenario_.incision.center).norm());
    } else if (!rejected) {
      rejected = true;
      EXPECT_EQ(v.reason, Reject::kOutOfRange);
      EXPECT_NE(std::string(v.what()).find("centre moved"), std::string::npos) << v.what();
    }
  }
  EXPECT_TRUE(rejected);
  EXPECT_EQ(accepted_in_rcm, 1);
  EXPECT_LE(moved_in_rcm, config_.max_incision_jump + kTol);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_INCISION);
  for (int i = 0; i < 10; ++i) step();  // one status period
  EXPECT_TRUE(status_.stop_latched);
  EXPECT_EQ(status_.stop_cause, safety_t::CAUSE_INCISION);
  EXPECT_NE(status_.stop_reason.find("centre moved"), std::string::npos) << status_.stop_reason;
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
}

// Finding (drift): a walk slow enough for the speed bound still may not carry the incision more
// than max_incision_drift (2 cm) from where RCM began.
TEST_F(ControllerCoreTest, IncisionDriftSinceRcmEntryIsBoundedEvenWhenEveryStepIsSlow) {
  enter_rcm();
  const Eigen::Vector3d v(0.04, 0.0, 0.0);  // 4 cm/s, below max_incision_speed
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  int k = 0;
  while (core_->mode() == ControllerMode::kRcm && k < 100) {
    offset += v * 0.02;
    const Verdict verdict = publish_incision(offset, v);
    if (!verdict.ok()) {
      EXPECT_NE(std::string(verdict.what()).find("max_incision_drift"), std::string::npos) << verdict.what();
    }
    for (int i = 0; i < 10; ++i) step();
    ++k;
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_INCISION);
  EXPECT_LE((core_->incision_point() - scenario_.incision.center).norm(), config_.max_incision_drift + kTol);
  EXPECT_GE(k, 24);  // 2 cm at 0.8 mm per message
}

// --- RCM gain and error supervision ---------------------------------------------------------------

// Finding: a requested rcm_gain had no lower bound (1e-9 switched the correction off).
TEST_F(ControllerCoreTest, RcmGainBelowTheMinimumIsRejectedOutOfRange) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  for (const double gain : {1e-9, 0.5}) {
    const Verdict v = request(controller_request_t::MODE_RCM, gain);
    EXPECT_EQ(v.reason, Reject::kOutOfRange) << gain;
    EXPECT_NE(std::string(v.what()).find("min_rcm_gain"), std::string::npos) << v.what();
    EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  }
  EXPECT_EQ(core_->refused(), 2);
  EXPECT_TRUE(request(controller_request_t::MODE_RCM, 1.0).ok());
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  config_.rcm_gain = 0.5;
  try {
    make_core();
    FAIL() << "rcm_gain below min_rcm_gain accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("rcm_gain = 0.5"), std::string::npos) << e.what();
  }
}

// Finding: ‖x_c‖ was only checked on entry. An arm that reports the tool 5 mm off the incision for
// longer than rcm_error_timeout is held and the stop latched (CAUSE_RCM_ERROR); shorter excursions
// are not.
TEST_F(ControllerCoreTest, RcmErrorAboveItsBoundForTheTimeoutHoldsAndLatchesAStop) {
  enter_rcm();
  // A joint-1 offset that puts the measured tool axis 5 mm from the incision (well inside the 5°
  // tracking bound).
  JointVector q = q_arm_;
  const double per_rad = [&] {
    JointVector probe = q;
    probe[0] += 1e-3;
    return rcm_at(probe).x_c_norm / 1e-3;
  }();
  const double delta = 0.005 / per_rad;
  ASSERT_LT(delta, config_.max_tracking_error);
  offset_[0] = delta;
  for (int i = 0; i < 25; ++i) step();  // 50 ms < 100 ms: an excursion, not a fault
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  offset_[0] = 0.0;
  for (int i = 0; i < 25; ++i) step();
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  offset_[0] = delta;
  int ticks = 0;
  while (core_->mode() == ControllerMode::kRcm && ticks < 500) {
    step();
    ++ticks;
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_GE(ticks, 50);  // the 0.1 s timeout at 2 ms per step
  EXPECT_LE(ticks, 52);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_RCM_ERROR);
  EXPECT_NE(std::string(core_->latch().reason()).find("max_rcm_error"), std::string::npos);
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);  // latched
}

// --- ramps from where the arm is --------------------------------------------------------------------

// Finding: a TRACK start jumped to plan[0], up to plan_start_tolerance (2°) from the arm.
TEST_F(ControllerCoreTest, TrackStartRampsFromTheMeasuredStateWithinTheJointSpeedLimits) {
  for (int i = 0; i < 5; ++i) step();
  plan_t plan = make_plan(3, 2, 0.05, 0.5);
  for (int p = 0; p < 3; ++p) {  // the whole plan 1.9° off on joints 1 and 2
    plan.positions[static_cast<std::size_t>(p * 6 + 0)] += 1.9 * kDeg;
    plan.positions[static_cast<std::size_t>(p * 6 + 1)] -= 1.9 * kDeg;
  }
  ASSERT_TRUE(core_->on_plan(plan, now_, wall()).ok());
  const JointVector measured = q_arm_;
  ASSERT_TRUE(request(controller_request_t::MODE_TRACK).ok());
  step();
  // The first TRACK command is one ramp step from the measured state, not the plan's first point.
  EXPECT_LE(last_step_speed_ratio(), config_.ramp_speed_scale + 1e-9);
  EXPECT_LT((commanded_positions() - measured).cwiseAbs().maxCoeff(), 2.0 * kStepUs * 1e-6);
  double worst = 0.0;
  for (int i = 0; i < 700; ++i) {
    step();
    worst = std::max(worst, last_step_speed_ratio());
  }
  EXPECT_LE(worst, 1.0 + config_.plan_speed_tolerance);
  for (int j = 0; j < arm_.dof(); ++j) {  // and the plan is played to its end
    EXPECT_NEAR(q_arm_[j], plan.positions[static_cast<std::size_t>(2 * 6 + j)], 1e-9) << j;
  }
}

// Finding (RCM start): RCM integrated from an older hold, not from where the arm was measured.
TEST_F(ControllerCoreTest, RcmStartsFromTheMeasuredStateNotFromAnOlderHold) {
  const JointVector approach = approach_pose();
  q_arm_ = approach;
  q_arm_[0] += 0.5 * kDeg;  // the hold is set here ...
  for (int i = 0; i < 5; ++i) step();
  frozen_ = true;  // ... and the arm then reports the approach pose (it settled elsewhere)
  q_arm_ = approach;
  for (int i = 0; i < 5; ++i) step();
  EXPECT_EQ(core_->tracking_faults(), 0);  // 0.5° is within the tracking bound
  ASSERT_TRUE(request(controller_request_t::MODE_RCM).ok());
  step();
  EXPECT_LT((commanded_positions() - approach).cwiseAbs().maxCoeff(), arm_.joints[0].max_velocity * kStepUs * 1e-6);
}

// Finding: a stale joint state held at the last *command*, ahead of the arm, with the not-following
// check off. It now holds where the arm was last measured, reached by a ramp within the speed limits.
TEST_F(ControllerCoreTest, StaleJointStateHoldsWhereTheArmWasLastMeasuredNotAtTheCommandAhead) {
  for (int i = 0; i < 5; ++i) step();
  ASSERT_TRUE(core_->on_plan(make_plan(2, 0, 0.5, 1.0), now_, wall()).ok());  // 0.5 rad/s
  ASSERT_TRUE(request(controller_request_t::MODE_TRACK).ok());
  for (int i = 0; i < 50; ++i) step();
  const JointVector last_measured = reported_;  // what the last joint state reported
  frozen_ = true;                               // the arm stalls and its state stops
  int ticks = 0;
  while (core_->mode() == ControllerMode::kTrack && ticks < 1000) {
    step(false);
    ++ticks;
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_LE(ticks, std::lround(config_.state_timeout / 0.002) + 1);
  EXPECT_GT((commanded_positions() - last_measured).cwiseAbs().maxCoeff(), 0.05);  // the command ran ahead
  double worst = last_step_speed_ratio();
  for (int i = 0; i < 200; ++i) {
    step(false);
    worst = std::max(worst, last_step_speed_ratio());
  }
  EXPECT_LE(worst, config_.ramp_speed_scale + 1e-9);                             // back within the speed limits
  EXPECT_LT((core_->commanded() - last_measured).cwiseAbs().maxCoeff(), 1e-12);  // where the arm was measured
  EXPECT_EQ(command_.mode, joint_command_t::MODE_HOLD);
  const int64_t before = commands_;
  step(false);
  EXPECT_EQ(commands_, before + 1);  // hold commands keep flowing
}

// Finding (supervision): in HOLD the not-following check was off; an arm that ends up away from its
// hold (slipped, pushed, or stalled while its state was stale) is now noticed and held where it is.
TEST_F(ControllerCoreTest, ArmAwayFromItsHoldIsNoticedAndHeldWhereItIs) {
  for (int i = 0; i < 5; ++i) step();
  frozen_ = true;
  q_arm_[1] += 6.0 * kDeg;  // beyond the 5° tracking bound
  int ticks = 0;
  while (core_->tracking_faults() == 0 && ticks < 500) {
    step();
    ++ticks;
  }
  EXPECT_EQ(core_->tracking_faults(), 1);
  EXPECT_NEAR(ticks * 0.002, config_.tracking_timeout, 0.005);
  EXPECT_LT((core_->commanded() - q_arm_).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
}

// --- the stop latch (follower) ----------------------------------------------------------------------

TEST_F(ControllerCoreTest, MonitorStopHoldsWhereTheArmIsAndOnlyAClearTheMonitorNamesReleasesIt) {
  enter_rcm();
  run(50, 0.01);
  publish_state();  // the arm's latest state, then the stop
  const JointVector measured = q_arm_;
  safety(safety_t::STATE_STOP);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_TRUE(has_event(core_->events(), "stop latched (clearance)"));
  step();
  EXPECT_LT((q_arm_ - measured).norm(), kTol);  // held at the measured position
  run(50, 0.01);
  EXPECT_LT((q_arm_ - measured).norm(), kTol);
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  safety(safety_t::STATE_WARN);
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  safety(safety_t::STATE_OK);  // an OK naming no clear (a restarted monitor): still stopped
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  EXPECT_TRUE(has_event(core_->events(), "still latched"));
  EXPECT_EQ(core_->refused(), 3);
  clear_accepted();
  EXPECT_TRUE(core_->latch().latched());  // the clear alone releases nothing
  safety(safety_t::STATE_OK);             // the monitor's OK naming it does
  EXPECT_FALSE(core_->latch().latched());
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
}

// Finding: REQUEST_STOP reached only the monitor; now it latches the controller directly.
TEST_F(ControllerCoreTest, OperatorStopLatchesAndHoldsWithoutAMonitorStop) {
  enter_rcm();
  run(20, 0.01);
  ASSERT_TRUE(core_->on_safety_command(operator_command(safety_command_t::REQUEST_STOP), now_, wall()).ok());
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_OPERATOR);
  for (int i = 0; i < 100; ++i) step();  // the monitor keeps saying OK (naming no clear)
  EXPECT_EQ(status_.safety_state, safety_t::STATE_STOP);
  EXPECT_TRUE(status_.stop_latched);
  EXPECT_EQ(status_.stop_cause, safety_t::CAUSE_OPERATOR);
  EXPECT_STREQ(core_->safety_word(now_), "stop");
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  clear_accepted();
  step();
  for (int i = 0; i < 50; ++i) step();  // the monitor's next verdict names the clear
  EXPECT_FALSE(core_->latch().latched());
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
}

TEST_F(ControllerCoreTest, OperatorSafetyCommandOlderThanTheOneAgeLimitIsRejected) {
  for (int i = 0; i < 5; ++i) step();
  safety_command_t stop = operator_command(safety_command_t::REQUEST_STOP);
  stop.utime = wall() - service::kSafetyCommandMaxAge - 1000;
  EXPECT_EQ(core_->on_safety_command(stop, now_, wall()).reason, Reject::kStale);
  EXPECT_FALSE(core_->latch().latched());
  stop = operator_command(safety_command_t::REQUEST_STOP);
  stop.utime = wall() - service::kSafetyCommandMaxAge + 1000;
  EXPECT_TRUE(core_->on_safety_command(stop, now_, wall()).ok());
  EXPECT_TRUE(core_->latch().latched());
}

// Finding: a silent monitor only held the arm (no latch); when it came back, motion was allowed again.
TEST_F(ControllerCoreTest, SilentMonitorLatchesAStopThatOnlyAnAcceptedClearReleases) {
  enter_rcm();
  monitor_on_ = false;  // last verdict at step 0; timeout 0.5 s = 250 steps
  int ticks = 0;
  while (core_->mode() == ControllerMode::kRcm && ticks < 1000) {
    publish_tool_motion(0.01);
    step();
    ++ticks;
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_GE(ticks, 240);
  EXPECT_LE(ticks, 250);
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_MONITOR_LOST);
  const JointVector held = q_arm_;
  for (int i = 0; i < 50; ++i) step();
  EXPECT_LT((q_arm_ - held).norm(), kTol);
  EXPECT_EQ(status_.stop_cause, safety_t::CAUSE_MONITOR_LOST);
  monitor_on_ = true;  // back, saying OK: not enough
  safety(safety_t::STATE_OK);
  for (int i = 0; i < 100; ++i) step();
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  clear_accepted();
  safety(safety_t::STATE_OK);
  EXPECT_FALSE(core_->latch().latched());
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
}

// Finding: a restarted monitor (seq back) was not noticed; its OK is no evidence of safety.
TEST_F(ControllerCoreTest, RestartedMonitorLatchesAStopAndItsOkAloneReleasesNothing) {
  monitor_seq_ = 500;
  enter_rcm();
  for (int i = 0; i < 100; ++i) step();
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  monitor_seq_ = 0;  // a new monitor process, counting from 0, naming no clear
  accepted_ = ClearId{};
  safety(safety_t::STATE_OK);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_MONITOR_LOST);
  for (int i = 0; i < 200; ++i) step();
  EXPECT_TRUE(core_->latch().latched());
  clear_accepted();  // the new monitor accepts a clear sent after the restart
  for (int i = 0; i < 50; ++i) step();
  EXPECT_FALSE(core_->latch().latched());
}

// A clear the monitor refused releases nothing, whatever comes after it.
TEST_F(ControllerCoreTest, RefusedClearReleasesNothingInAnyOrderOfLaterMessages) {
  for (int i = 0; i < 5; ++i) step();
  clear_accepted();  // C0: accepted before the stop, named by every later verdict
  const ClearId c0 = accepted_;
  safety(safety_t::STATE_STOP);
  ASSERT_TRUE(core_->latch().latched());
  const safety_command_t c1 = operator_command(safety_command_t::REQUEST_CLEAR);  // refused by the monitor
  EXPECT_TRUE(core_->on_safety_command(c1, now_, wall()).ok());
  safety(safety_t::STATE_OK);  // the cause went away on its own; the monitor still names C0
  for (int i = 0; i < 100; ++i) step();
  EXPECT_TRUE(core_->latch().latched());
  accepted_ = ClearId{};  // ... or the monitor restarts and names none
  monitor_seq_ = 0;
  safety(safety_t::STATE_OK);
  for (int i = 0; i < 100; ++i) step();
  EXPECT_TRUE(core_->latch().latched());
  accepted_ = c0;  // ... or a verdict names C0 again
  safety(safety_t::STATE_OK);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(request(controller_request_t::MODE_HOLD).reason, Reject::kNone);  // HOLD is always allowed
}

TEST_F(ControllerCoreTest, ClearSentBeforeTheStopReleasesNothing) {
  for (int i = 0; i < 5; ++i) step();
  clear_accepted();  // the monitor accepts it with nothing latched and names it from now on
  safety(safety_t::STATE_STOP);
  safety(safety_t::STATE_OK);  // an OK naming the clear from before the stop
  for (int i = 0; i < 100; ++i) step();
  EXPECT_TRUE(core_->latch().latched());
}

TEST_F(ControllerCoreTest, MonitorOkNamingAClearBeforeTheClearArrivesReleasesOnlyOnceBothAreIn) {
  for (int i = 0; i < 5; ++i) step();
  safety(safety_t::STATE_STOP);
  const safety_command_t clear = operator_command(safety_command_t::REQUEST_CLEAR);
  accepted_ = ClearId{clear.utime, clear.seq};  // the monitor got the clear first
  safety(safety_t::STATE_OK);
  EXPECT_TRUE(core_->latch().latched());  // this controller has not seen that clear yet
  EXPECT_TRUE(core_->on_safety_command(clear, now_, wall()).ok());
  EXPECT_TRUE(core_->latch().latched());
  safety(safety_t::STATE_OK);  // the next verdict names it: released
  EXPECT_FALSE(core_->latch().latched());
}

TEST_F(ControllerCoreTest, AStopOrALatchedVerdictNamingTheClearDoesNotRelease) {
  for (int i = 0; i < 5; ++i) step();
  safety(safety_t::STATE_STOP);
  clear_accepted();
  EXPECT_TRUE(verdict(safety_t::STATE_STOP, monitor_seq_++).ok());  // a STOP naming the clear
  EXPECT_TRUE(core_->latch().latched());
  safety_t latched{};
  latched.utime = wall();
  latched.seq = monitor_seq_++;
  latched.state = safety_t::STATE_WARN;
  latched.latched = true;
  latched.source = "distance_monitor";
  latched.clear_utime = accepted_.utime;
  latched.clear_seq = accepted_.seq;
  EXPECT_TRUE(core_->on_safety(latched, now_, wall()).ok());
  EXPECT_TRUE(core_->latch().latched());
  safety(safety_t::STATE_OK);
  EXPECT_FALSE(core_->latch().latched());
}

TEST_F(ControllerCoreTest, MotionRequestsAreRefusedUntilTheMonitorIsHeard) {
  monitor_on_ = false;
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  EXPECT_STREQ(core_->safety_word(now_), "missing");
  EXPECT_FALSE(core_->allows_motion(now_));
  for (int i = 0; i < 30; ++i) step();
  EXPECT_EQ(status_.safety_state, safety_t::STATE_STOP);  // a silent required channel reads as a stop
  EXPECT_FALSE(status_.stop_latched);                     // but nothing is latched: it was never there
  safety(safety_t::STATE_OK);
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
  EXPECT_STREQ(core_->safety_word(now_), "ok");
}

TEST_F(ControllerCoreTest, WithoutRequireSafetyMotionRunsWithNoMonitorButAStopStillLatches) {
  config_.require_safety = false;
  make_core();
  monitor_on_ = false;
  enter_rcm();
  for (int i = 0; i < 500; ++i) step();  // 1 s: no safety timeout
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  EXPECT_STREQ(core_->safety_word(now_), "ok");
  safety(safety_t::STATE_STOP);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
}

TEST_F(ControllerCoreTest, SafetyFromAnotherSourceIsRejectedAndCannotClearOrCauseAStop) {
  enter_rcm();
  safety_t intruder{};
  intruder.utime = wall();
  intruder.seq = 1'000'000;  // far ahead of the monitor's seq: must not block it
  intruder.state = safety_t::STATE_STOP;
  intruder.source = "teleop";
  EXPECT_EQ(core_->on_safety(intruder, now_, wall()).reason, Reject::kOutOfRange);
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  safety(safety_t::STATE_STOP);  // the monitor's own stop is obeyed
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  clear_accepted();
  intruder.state = safety_t::STATE_OK;
  intruder.clear_utime = accepted_.utime;
  intruder.clear_seq = accepted_.seq;
  for (const char* source : {"teleop", ""}) {
    intruder.source = source;
    ++intruder.seq;
    EXPECT_EQ(core_->on_safety(intruder, now_, wall()).reason, Reject::kOutOfRange);
  }
  EXPECT_TRUE(core_->latch().latched());  // not cleared by others
  safety(safety_t::STATE_OK);
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
}

TEST_F(ControllerCoreTest, MotionIsRefusedWhileTheMonitorIsNotEvaluatingTheClearance) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  safety_t warn{};
  warn.utime = wall();
  warn.seq = monitor_seq_++;
  warn.state = safety_t::STATE_WARN;
  warn.cause = safety_t::CAUSE_STALE_INPUT;
  warn.source = "distance_monitor";
  warn.clear_seq = -1;
  ASSERT_TRUE(core_->on_safety(warn, now_, wall()).ok());
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  safety(safety_t::STATE_OK);
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
}

// --- configuration ----------------------------------------------------------------------------------

TEST_F(ControllerCoreTest, ConfigValuesOutOfRangeAreRejectedNamingTheField) {
  auto message = [](const ControllerConfig& c) {
    try {
      c.validate();
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  ControllerConfig c;
  c.min_rcm_gain = 0.0;
  EXPECT_NE(message(c).find("rcm_controller: min_rcm_gain = 0"), std::string::npos) << message(c);
  c = ControllerConfig{};
  c.max_rcm_error = 5e-4;  // below rcm_entry_tolerance
  EXPECT_NE(message(c).find("max_rcm_error"), std::string::npos) << message(c);
  c = ControllerConfig{};
  c.max_incision_drift = -1.0;
  EXPECT_NE(message(c).find("max_incision_drift"), std::string::npos) << message(c);
  c = ControllerConfig{};
  c.rcm_gain = 200.0;  // x 1/500 s = 0.4 > 0.25
  EXPECT_NE(message(c).find("K*dt"), std::string::npos) << message(c);
  c = ControllerConfig{};
  c.ramp_speed_scale = 0.0;
  EXPECT_NE(message(c).find("ramp_speed_scale"), std::string::npos) << message(c);
  EXPECT_EQ(message(ControllerConfig{}), "accepted");
}

}  // namespace
}  // namespace trocar
