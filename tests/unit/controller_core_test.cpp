// ControllerCore driven directly with explicit times (no LCM, no clock): a tiny kinematic arm
// (joint state = last command, or following it with a first-order lag; optionally frozen or
// offset) and a stand-in distance monitor that publishes a verdict every 0.1 s naming the last
// clear it accepted. Modes, TRACK, RCM, incision bounds, the stop latch in its follower role,
// supervision, and the review's findings (issue 9 and review 1): incision walk and drift (also
// during HOLD), rcm_gain floor and RCM error supervision (in every mode while the tool is in),
// TRACK refused with the tool inserted, a command continuous on every start and stop (lagging
// arm), a stale state freezes the command, operator stop from any clock, monitor lost or
// restarted, clears in every order, configuration ranges, no allocation in step().
#include "controller_core.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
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
    return core_->on_safety(test::monitor_verdict(state, wall(), seq, accepted_, "distance_monitor", monitor_writer_),
                            now_, wall());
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
    accepted_ = ClearId{clear.auth.writer, clear.seq};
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
#if TROCAR_COUNT_ALLOCATIONS
    g_counting = count_allocations_;
#endif
    out_ = core_->step(now_, command_, status_);
#if TROCAR_COUNT_ALLOCATIONS
    g_counting = false;
#endif
    if (out_.command) {
      ++commands_;
      if (commands_ > 1) worst_step_ = std::max(worst_step_, last_step_speed_ratio());
      if (!frozen_) {
        // A servo with a first-order lag, or (lag_ = 0) an arm that is where it was commanded.
        const double follow = lag_ > 0.0 ? 1.0 - std::exp(-static_cast<double>(kStepUs) * 1e-6 / lag_) : 1.0;
        for (int i = 0; i < arm_.dof(); ++i) {
          const double target = command_.positions[static_cast<std::size_t>(i)];
          q_arm_[i] = lag_ > 0.0 ? q_arm_[i] + follow * (target - q_arm_[i]) : target;
        }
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

  //! In RCM: inserts at 4 cm/s until the arm is `depth` [m] past the incision point, then v_u = 0.
  void insert_to(double depth) {
    for (int i = 0; i < 5000 && rcm_at(q_arm_).depth < depth; ++i) run(1, 0.04);
    publish_tool_motion(0.0);
    step();
    ASSERT_GE(rcm_at(q_arm_).depth, depth - 1e-3);
    ASSERT_EQ(core_->mode(), ControllerMode::kRcm);
  }

  //! The tool axis n_t at `q`.
  Eigen::Vector3d tool_axis(const JointVector& q) const {
    const Kinematics kin(arm_);
    ArmFrames frames;
    kin.forward(q, frames);
    return frames.tool().linear().col(2);
  }

  //! Offset of joint 1 that moves the tool axis `x_c` [m] off the incision at the arm's pose [rad].
  double joint1_offset_for(double x_c) {
    JointVector probe = q_arm_;
    probe[0] += 1e-3;
    return x_c / (rcm_at(probe).x_c_norm / 1e-3);
  }

  //! With a 20 ms arm lag from here: a TRACK turning `joint` at 0.9 x its max_velocity toward its
  //! wider side, `points` points `segment` [s] apart, accepted.
  void start_fast_track(int joint, int points, double segment) {
    lag_ = 0.02;
    for (int i = 0; i < 5; ++i) step();
    const JointModel& j = arm_.joints[static_cast<std::size_t>(joint)];
    const double sign = q_arm_[joint] < 0.5 * (j.q_min + j.q_max) ? 1.0 : -1.0;
    ASSERT_TRUE(
        core_->on_plan(make_plan(points, joint, sign * 0.9 * j.max_velocity * segment, segment), now_, wall()).ok());
    ASSERT_TRUE(request(controller_request_t::MODE_TRACK).ok());
  }

  //! Steps until the stop latches (at most `limit` steps); returns the steps taken.
  int steps_until_latched(int limit) {
    int ticks = 0;
    while (!core_->latch().latched() && ticks < limit) {
      step();
      ++ticks;
    }
    return ticks;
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
  ClearId accepted_{};                             // the clear the stand-in monitor names
  int64_t monitor_writer_ = test::kMonitorWriter;  // auth.writer of the stand-in monitor
  bool monitor_on_ = true;                         // the stand-in monitor publishes at 10 Hz
  bool frozen_ = false;                            // the stand-in arm ignores its commands
  double lag_ = 0.0;                               // first-order lag of the stand-in arm, 0 = none [s]
  double worst_step_ = 0.0;                        // largest last_step_speed_ratio() since reset [-]
  bool count_allocations_ = false;                 // count heap allocations inside core_->step()
  int8_t monitor_state_ = safety_t::STATE_OK;      // what it publishes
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
  msg.seq = state_seq_ - 1;  // a replay of the last state's seq with other positions
  EXPECT_EQ(core_->on_state(msg, now_, wall()).reason, Reject::kOutOfOrder);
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

TEST_F(ControllerCoreTest, ArmThatStopsFollowingMakesTheControllerHoldWhereItIsReachedByARampFromTheCommand) {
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
  EXPECT_LT(ticks, 1000);  // the error bound plus the timeout: at 0.3 rad/s well under 2 s
  // Held where the arm is, not where it was commanded: catching up would sweep the tool sideways.
  // The command gets there by a ramp within the speed limits, not by a jump.
  worst_step_ = 0.0;
  for (int i = 0; i < 500; ++i) step();
  EXPECT_LE(worst_step_, config_.ramp_speed_scale + 1e-9);
  EXPECT_LT((core_->commanded() - stuck).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(core_->tracking_faults(), 1);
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
  // In HOLD with the tool still at the incision the bounds hold too (review 1.2).
  EXPECT_TRUE(core_->tool_engaged());
  EXPECT_EQ(publish_incision(offset + Eigen::Vector3d(0.02, 0, 0)).reason, Reject::kOutOfRange);
  EXPECT_NEAR(core_->incision_point()[0], scenario_.incision.center[0] + 0.003, kTol);
}

// Once the tool is out of the incision (withdrawn under RCM, then HOLD), a moved incision is a new one
// to approach: the bounds kept since RCM entry are released.
TEST_F(ControllerCoreTest, WithdrawnToolReleasesTheIncisionBoundsAndAMovedIncisionIsANewOne) {
  enter_rcm();
  run(250, -0.02);  // 5 mm back out
  request(controller_request_t::MODE_HOLD);
  EXPECT_TRUE(core_->tool_engaged());  // RCM was left, but the tool's state is not evaluated yet
  step();
  EXPECT_FALSE(core_->tool_engaged());
  EXPECT_TRUE(publish_incision(Eigen::Vector3d(0.03, 0, 0)).ok());
  EXPECT_NEAR(core_->incision_point()[0], scenario_.incision.center[0] + 0.03, kTol);
  EXPECT_FALSE(core_->latch().latched());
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

// Finding (RCM start): RCM integrated from an older hold the arm was not at. RCM now starts from the
// command (so the command stays continuous, review 1.6), and only when the command, not only the
// measured arm, is on the incision.
TEST_F(ControllerCoreTest, RcmIsRefusedWhenTheCommandIsOffTheIncisionEvenWithTheMeasuredArmOnIt) {
  const JointVector approach = approach_pose();
  q_arm_ = approach;
  q_arm_[0] += 0.5 * kDeg;  // the hold is set here ...
  for (int i = 0; i < 5; ++i) step();
  frozen_ = true;  // ... and the arm then reports the approach pose (it settled elsewhere)
  q_arm_ = approach;
  for (int i = 0; i < 5; ++i) step();
  EXPECT_EQ(core_->tracking_faults(), 0);  // 0.5° is within the tracking bound
  const JointVector held = core_->commanded();
  const Verdict v = request(controller_request_t::MODE_RCM);
  EXPECT_EQ(v.reason, Reject::kWrongMode);
  EXPECT_NE(std::string(v.what()).find("at the commanded state"), std::string::npos) << v.what();
  step();
  EXPECT_LT((core_->commanded() - held).cwiseAbs().maxCoeff(), 1e-12);  // no jump to the measured state
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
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
  worst_step_ = 0.0;
  for (int i = 0; i < 200; ++i) step();  // 6° at half the joint speed: 0.2 s
  EXPECT_LE(worst_step_, config_.ramp_speed_scale + 1e-9);
  EXPECT_LT((core_->commanded() - q_arm_).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_EQ(core_->tracking_faults(), 1);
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

TEST_F(ControllerCoreTest, OperatorStopIsAppliedWhateverItsSendersClockSays) {
  // The old gate refused a stop more than 1 s old by its utime: an operator host whose clock is
  // behind could not stop the arm. The sender's clock is not looked at any more.
  for (int i = 0; i < 5; ++i) step();
  safety_command_t stop = operator_command(safety_command_t::REQUEST_STOP);
  stop.utime = wall() - 3'600'000'000;  // an hour behind
  EXPECT_TRUE(core_->on_safety_command(stop, now_, wall()).ok());
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_OPERATOR);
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

// Finding: a restarted monitor was not noticed; its OK is no evidence of safety. A restart is a new
// writer on the safety channel, whatever its seq does.
TEST_F(ControllerCoreTest, RestartedMonitorLatchesAStopAndItsOkAloneReleasesNothing) {
  monitor_seq_ = 500;
  enter_rcm();
  for (int i = 0; i < 100; ++i) step();
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  monitor_seq_ = 0;  // a new monitor process, counting from 0, naming no clear
  ++monitor_writer_;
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

// A restart is told by the writer id: a new monitor (or a key holder posing as one) whose seq goes
// on upward from the old one's is still a new writer on the safety channel, and a stop.
TEST_F(ControllerCoreTest, RestartedMonitorIsANewWriterEvenWhenItsSeqContinuesUpward) {
  enter_rcm();
  for (int i = 0; i < 100; ++i) step();
  ASSERT_EQ(core_->mode(), ControllerMode::kRcm);
  ++monitor_writer_;  // monitor_seq_ goes on counting up
  safety(safety_t::STATE_OK);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
}

// The LcmNode saw a second live writer (or a new one) on an input channel: a latched stop that
// holds the arm until a monitor verdict names a clear this controller received after it.
TEST_F(ControllerCoreTest, WriterFaultLatchesCauseWriterAndHoldsUntilAVerdictNamesAnAcceptedClear) {
  enter_rcm();
  run(20, 0.01);
  publish_state();
  const JointVector measured = q_arm_;
  core_->on_writer_fault(
      "TROCAR_TOOL_MOTION: second live writer 00000000000000b2 besides the authorised "
      "00000000000000a1",
      now_);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_WRITER);
  EXPECT_NE(std::string(core_->latch().reason()).find("00000000000000b2"), std::string::npos)
      << core_->latch().reason();
  run(100, 0.02);  // v_u keeps coming, the monitor keeps saying OK (naming no clear)
  EXPECT_LT((q_arm_ - measured).norm(), kTol) << "no motion while the writer stop is latched";
  EXPECT_TRUE(status_.stop_latched);
  EXPECT_EQ(status_.stop_cause, safety_t::CAUSE_WRITER);
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  clear_accepted();
  EXPECT_TRUE(core_->latch().latched()) << "the clear alone releases nothing";
  safety(safety_t::STATE_OK);
  EXPECT_FALSE(core_->latch().latched());
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
}

// Issue 10: a joint state dated 0.9 s ahead (a host whose clock runs ahead, or a forger with the key)
// made every real state after it "out of order" and held the controller. Order is (writer, seq).
TEST_F(ControllerCoreTest, JointStateDatedInTheFutureDoesNotHoldBackTheOnesAfterIt) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  joint_state_t ahead = test::controller_state(q_arm_, wall() + 900'000, state_seq_++);
  EXPECT_TRUE(core_->on_state(ahead, now_, wall()).ok());
  for (int i = 0; i < 50; ++i) step();  // 100 ms of states stamped by a correct clock
  EXPECT_EQ(core_->state_seq(), state_seq_ - 1);
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok()) << "the states are fresh: motion is allowed";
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
  ++monitor_writer_;
  safety(safety_t::STATE_OK);
  for (int i = 0; i < 100; ++i) step();
  EXPECT_TRUE(core_->latch().latched());
  // ... or (review 1.10) a restarted monitor names the clear the old one refused: the controller
  // received it before the restart, and a new monitor's acceptance of it is no evidence of safety.
  accepted_ = ClearId{c1.auth.writer, c1.seq};
  monitor_seq_ = 0;
  ++monitor_writer_;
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
  accepted_ = ClearId{clear.auth.writer, clear.seq};  // the monitor got the clear first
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
  latched.clear_writer = accepted_.writer;
  latched.clear_seq = accepted_.seq;
  latched.auth.writer = monitor_writer_;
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
  intruder.auth.writer = 0x7e1e000000000001;
  EXPECT_EQ(core_->on_safety(intruder, now_, wall()).reason, Reject::kOutOfRange);
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  safety(safety_t::STATE_STOP);  // the monitor's own stop is obeyed
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  clear_accepted();
  intruder.state = safety_t::STATE_OK;
  intruder.clear_writer = accepted_.writer;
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
  warn.auth.writer = monitor_writer_;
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

// --- review 1: TRACK at depth, |x_c| in every mode, HOLD keeps the incision bounds -------------------

// Finding (review 1.1): TRACK was accepted with the tool inserted and swept it sideways: RCM, 6 cm in,
// then a plan turning joint 1 by 10° that starts within the 2° start tolerance (|x_c| reached 31 mm).
TEST_F(ControllerCoreTest, TrackIsRefusedWhileTheToolIsInsertedFromRcmAndFromHold) {
  enter_rcm();
  insert_to(0.06);
  ASSERT_TRUE(core_->on_plan(make_plan(2, 0, 10.0 * kDeg, 1.0), now_, wall()).ok());
  Verdict v = request(controller_request_t::MODE_TRACK);
  EXPECT_EQ(v.reason, Reject::kWrongMode);
  EXPECT_NE(std::string(v.what()).find("past the incision point"), std::string::npos) << v.what();
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  request(controller_request_t::MODE_HOLD);
  for (int i = 0; i < 5; ++i) step();
  EXPECT_EQ(request(controller_request_t::MODE_TRACK).reason, Reject::kWrongMode);
  double worst = 0.0;
  for (int i = 0; i < 600; ++i) {
    step();
    worst = std::max(worst, rcm_at(q_arm_).x_c_norm);
  }
  EXPECT_LT(worst, 1e-4);
  EXPECT_FALSE(core_->latch().latched());
}

// Finding (review 1.1): TRACK is an approach in free space; a plan that carries the tool into the
// incision is held as soon as the tool is past the incision point by more than the tolerance.
TEST_F(ControllerCoreTest, TrackThatCarriesTheToolIntoTheIncisionHoldsAtTheDepthTolerance) {
  q_arm_ = approach_pose();
  for (int i = 0; i < 5; ++i) step();
  // The joint that moves the tip furthest along the tool axis, turned so that the tool goes in.
  int joint = 0;
  double rate = 0.0;  // depth per rad [m/rad]
  for (int j = 0; j < arm_.dof(); ++j) {
    JointVector probe = q_arm_;
    probe[j] += 1e-4;
    const double d = (rcm_at(probe).depth - rcm_at(q_arm_).depth) / 1e-4;
    if (std::abs(d) > std::abs(rate)) {
      rate = d;
      joint = j;
    }
  }
  const double dq = std::copysign(0.01 / std::abs(rate), rate);  // 1 cm of depth in 1 s
  ASSERT_TRUE(core_->on_plan(make_plan(2, joint, dq, 1.0), now_, wall()).ok());
  ASSERT_TRUE(request(controller_request_t::MODE_TRACK).ok());
  double deepest = 0.0;
  for (int i = 0; i < 600; ++i) {
    step();
    deepest = std::max(deepest, rcm_at(q_arm_).depth);
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_LT(deepest, 2e-3 + 1e-4);  // the default depth tolerance plus one step
}

// Finding (review 1.1): |x_c| was supervised in RCM only: in HOLD with the tool 3 cm in, a tool axis
// 5 mm off the incision went unnoticed.
TEST_F(ControllerCoreTest, RcmErrorIsSupervisedInHoldWhileTheToolIsInserted) {
  enter_rcm();
  insert_to(0.03);
  request(controller_request_t::MODE_HOLD);
  for (int i = 0; i < 5; ++i) step();
  offset_[0] = joint1_offset_for(0.005);
  const int ticks = steps_until_latched(500);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_RCM_ERROR);
  EXPECT_GE(ticks, 50);  // the 0.1 s timeout
  EXPECT_LE(ticks, 52);
}

// Finding (review 1.1): a CAUSE_RCM_ERROR latch was released by any clear the monitor accepted while the
// controller's own |x_c| was still above the bound.
TEST_F(ControllerCoreTest, ClearDoesNotReleaseAnRcmErrorStopWhileTheErrorPersists) {
  enter_rcm();
  insert_to(0.03);
  offset_[0] = joint1_offset_for(0.005);
  steps_until_latched(500);
  ASSERT_EQ(core_->latch().cause(), safety_t::CAUSE_RCM_ERROR);
  clear_accepted();
  safety(safety_t::STATE_OK);  // the monitor accepted the clear and names it
  for (int i = 0; i < 10; ++i) step();
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(status_.stop_cause, safety_t::CAUSE_RCM_ERROR);
  EXPECT_NE(status_.stop_reason.find("still above max_rcm_error"), std::string::npos) << status_.stop_reason;
  EXPECT_EQ(request(controller_request_t::MODE_RCM).reason, Reject::kWrongMode);
  offset_[0] = 0.0;  // the tool is back on the incision: the next accepted clear releases
  for (int i = 0; i < 10; ++i) step();
  clear_accepted();
  safety(safety_t::STATE_OK);
  EXPECT_FALSE(core_->latch().latched());
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
}

// Finding (review 1.2): outside RCM every incision reset the guard, HOLD dropped the drift anchor and the
// next RCM entry anchored anew: RCM, HOLD (as the planner's return step), then 125 incisions at 4 cm/s
// along the tool axis were all accepted and RCM was re-entered about a point 10 cm away.
TEST_F(ControllerCoreTest, IncisionWalkAlongTheToolAxisDuringHoldIsBoundedByTheDriftSinceRcmEntry) {
  enter_rcm();
  request(controller_request_t::MODE_HOLD);
  const Eigen::Vector3d axis = tool_axis(q_arm_);
  int accepted = 0;
  for (int k = 1; k <= 125; ++k) {  // 50 Hz, 0.8 mm each: 4 cm/s, within max_incision_speed
    if (publish_incision(axis * 0.0008 * k, axis * 0.04).ok()) ++accepted;
    for (int i = 0; i < 10; ++i) step();
  }
  EXPECT_LE(accepted, 25);  // 2 cm at 0.8 mm per message
  EXPECT_LE((core_->incision_point() - scenario_.incision.center).norm(), config_.max_incision_drift + kTol);
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_INCISION);
  clear_accepted();
  safety(safety_t::STATE_OK);
  ASSERT_FALSE(core_->latch().latched());
  if (request(controller_request_t::MODE_RCM).ok()) {  // the point it pivots about is the bounded one
    EXPECT_LE((core_->incision_point() - scenario_.incision.center).norm(), config_.max_incision_drift + kTol);
  }
}

// Finding (review 1.2): a HOLD between two RCM entries reset the drift anchor to where the incision had
// walked to; the drift is bounded from the first entry until the tool is out again.
TEST_F(ControllerCoreTest, HoldBetweenTwoRcmEntriesDoesNotResetTheIncisionDriftAnchor) {
  enter_rcm();
  insert_to(0.01);
  const Eigen::Vector3d v(0.0, 0.0, 0.02);  // 2 cm/s along base z, 0.4 mm per 20 ms message
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  for (int k = 0; k < 38; ++k) {  // 1.5 cm, followed by the RCM law
    offset += v * 0.02;
    ASSERT_TRUE(publish_incision(offset, v).ok()) << k;
    for (int i = 0; i < 10; ++i) step();
  }
  ASSERT_TRUE(publish_incision(offset).ok());
  for (int i = 0; i < 200; ++i) step();
  request(controller_request_t::MODE_HOLD);
  for (int i = 0; i < 50; ++i) step();
  ASSERT_TRUE(request(controller_request_t::MODE_RCM).ok());
  bool rejected = false;
  for (int k = 0; k < 30 && !rejected; ++k) {
    offset += v * 0.02;
    const Verdict verdict = publish_incision(offset, v);
    if (!verdict.ok()) {
      rejected = true;
      EXPECT_NE(std::string(verdict.what()).find("max_incision_drift"), std::string::npos) << verdict.what();
    }
    for (int i = 0; i < 10; ++i) step();
  }
  EXPECT_TRUE(rejected);
  EXPECT_LE((core_->incision_point() - scenario_.incision.center).norm(), config_.max_incision_drift + kTol);
}

// --- review 1: safety commands, continuity, stale states -----------------------------------------------

// Finding (review 1.4): safety commands were ordered by utime across every writer (1 s into the future
// allowed): after a clear from a host whose clock is 0.5 s ahead, a stop 0.1 s later from a correct clock
// was out of order and nothing latched.
TEST_F(ControllerCoreTest, OperatorStopLatchesAfterAClearFromAHostWhoseClockIsAhead) {
  for (int i = 0; i < 5; ++i) step();
  safety_command_t clear = operator_command(safety_command_t::REQUEST_CLEAR);
  clear.utime = wall() + 500'000;
  EXPECT_TRUE(core_->on_safety_command(clear, now_, wall()).ok());
  for (int i = 0; i < 50; ++i) step();
  const Verdict stop = core_->on_safety_command(operator_command(safety_command_t::REQUEST_STOP), now_, wall());
  EXPECT_TRUE(stop.ok()) << stop.what();
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_EQ(core_->latch().cause(), safety_t::CAUSE_OPERATOR);
  // A clear is applied once: the same one again is a replay, and cannot release the new stop.
  EXPECT_EQ(core_->on_safety_command(clear, now_, wall()).reason, Reject::kOutOfOrder);
  accepted_ = ClearId{clear.auth.writer, clear.seq};
  safety(safety_t::STATE_OK);
  EXPECT_TRUE(core_->latch().latched());
}

// Finding (review 1.5): with the joint state late, a latched stop set the command to the last measured
// state (behind the arm) and a stale state then ramped toward it: TRACK at 0.9 v_max with a 20 ms lag,
// telemetry lost while the arm still follows, the monitor's STOP: the command jumped and moved on.
TEST_F(ControllerCoreTest, StopLatchedWhileTheJointStateIsLateFreezesTheCommand) {
  start_fast_track(0, 2, 1.0);
  for (int i = 0; i < 150; ++i) step();
  for (int i = 0; i < 25; ++i) step(false);  // telemetry lost for 50 ms; the arm still follows
  worst_step_ = 0.0;
  safety(safety_t::STATE_STOP);
  ASSERT_TRUE(core_->latch().latched());
  const JointVector frozen = core_->commanded();
  double moved = 0.0;
  for (int i = 0; i < 150; ++i) {  // past the state timeout, with more stops
    if (i == 50) core_->on_safety_command(operator_command(safety_command_t::REQUEST_STOP), now_, wall());
    step(false);
    moved = std::max(moved, (commanded_positions() - frozen).cwiseAbs().maxCoeff());
  }
  EXPECT_LE(worst_step_, 1.0);
  EXPECT_LT(moved, 1e-12);
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  for (int i = 0; i < 100; ++i) step();  // states return: the arm reached the frozen command
  EXPECT_EQ(core_->tracking_faults(), 0);
  EXPECT_LT((q_arm_ - frozen).cwiseAbs().maxCoeff(), 1e-6);
}

// Finding (review 1.5): a stale joint state ramped the command blind toward the last measured position;
// now it freezes the command, and an arm found elsewhere when states return is re-synced by the
// not-following check, by a ramp within the speed limits.
TEST_F(ControllerCoreTest, StaleJointStateFreezesTheCommandAndTheNotFollowingCheckResyncsWhenStatesReturn) {
  for (int i = 0; i < 5; ++i) step();
  ASSERT_TRUE(core_->on_plan(make_plan(2, 0, 0.5, 1.0), now_, wall()).ok());  // 0.5 rad/s
  ASSERT_TRUE(request(controller_request_t::MODE_TRACK).ok());
  for (int i = 0; i < 50; ++i) step();
  frozen_ = true;  // the arm stalls and its state stops
  int ticks = 0;
  while (core_->mode() == ControllerMode::kTrack && ticks < 1000) {
    step(false);
    ++ticks;
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
  EXPECT_LE(ticks, std::lround(config_.state_timeout / 0.002) + 1);
  const JointVector frozen = core_->commanded();
  EXPECT_GT((frozen - q_arm_).cwiseAbs().maxCoeff(), 0.05);  // the command ran ahead of the stalled arm
  for (int i = 0; i < 200; ++i) {
    step(false);
    ASSERT_LT((core_->commanded() - frozen).cwiseAbs().maxCoeff(), 1e-12) << i;  // no blind motion
  }
  worst_step_ = 0.0;
  for (int i = 0; i < 400; ++i) step();  // states return, the arm where it stalled
  EXPECT_EQ(core_->tracking_faults(), 1);
  EXPECT_LE(worst_step_, config_.ramp_speed_scale + 1e-9);
  EXPECT_LT((core_->commanded() - q_arm_).cwiseAbs().maxCoeff(), 1e-12);  // where the arm is
  EXPECT_EQ(command_.mode, joint_command_t::MODE_HOLD);
}

// Finding (review 1.6): an RCM request while the arm moved set the command to the measured state: TRACK
// turning joint 6 at 0.9 v_max with a 20 ms lag, then RCM: the command jumped 9 x v_max dt back.
TEST_F(ControllerCoreTest, RcmRequestWhileTrackMovesTheArmIsRefusedAndTheCommandStaysContinuous) {
  q_arm_ = approach_pose();
  start_fast_track(5, 3, 0.5);
  for (int i = 0; i < 250; ++i) step();
  ASSERT_LT(rcm_at(q_arm_).x_c_norm, config_.rcm_entry_tolerance);  // turning about the tool axis
  worst_step_ = 0.0;
  const Verdict v = request(controller_request_t::MODE_RCM);
  EXPECT_EQ(v.reason, Reject::kWrongMode) << v.what();
  for (int i = 0; i < 400; ++i) step();  // the plan ends, the arm settles
  EXPECT_LE(worst_step_, 1.0 + config_.plan_speed_tolerance);
  ASSERT_TRUE(request(controller_request_t::MODE_RCM).ok());
  for (int i = 0; i < 250; ++i) {
    if (i % 10 == 0) publish_tool_motion(0.01);
    step();
  }
  EXPECT_LE(worst_step_, 1.0 + config_.plan_speed_tolerance);
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
}

// The planner asks for RCM when its own clock says the plan ended and the arm settled; the
// controller's plan clock starts later (message latency, start ramp). A request that arrives shortly
// before the plan's end is entered at the end (continuous), unless something stops the arm first.
TEST_F(ControllerCoreTest, RcmRequestedJustBeforeTheTrackEndsIsEnteredAtThePlansEndUnlessAStopComesFirst) {
  q_arm_ = approach_pose();
  start_fast_track(5, 2, 0.2);
  for (int i = 0; i < 80; ++i) step();  // 0.16 s of 0.2 s
  worst_step_ = 0.0;
  const Verdict v = request(controller_request_t::MODE_RCM);
  EXPECT_TRUE(v.ok()) << v.what();
  EXPECT_EQ(core_->mode(), ControllerMode::kTrack);  // the plan is played to its end first
  int ticks = 0;
  while (core_->mode() == ControllerMode::kTrack && ticks < 100) {
    step();
    ++ticks;
  }
  EXPECT_EQ(core_->mode(), ControllerMode::kRcm);
  EXPECT_NEAR(ticks, 20, 2);  // at the plan's end
  for (int i = 0; i < 100; ++i) step();
  EXPECT_LE(worst_step_, 1.0 + config_.plan_speed_tolerance);
  EXPECT_EQ(core_->refused(), 0);
  // The same, but a HOLD request comes before the plan's end: no RCM after it.
  request(controller_request_t::MODE_HOLD);
  ASSERT_TRUE(core_->on_plan(make_plan(2, 5, -0.9 * arm_.joints[5].max_velocity * 0.2, 0.2), now_, wall()).ok());
  for (int i = 0; i < 20; ++i) step();
  ASSERT_TRUE(request(controller_request_t::MODE_TRACK).ok());
  for (int i = 0; i < 80; ++i) step();
  EXPECT_TRUE(request(controller_request_t::MODE_RCM).ok());
  request(controller_request_t::MODE_HOLD);
  for (int i = 0; i < 100; ++i) step();
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
}

// Finding (review 1.6): a HOLD request or a stop while the arm moved set the command to the lagging
// measured state, and a TRACK request ramped from it: every start and stop now continues from the
// command, no step larger than max_velocity x dt.
TEST_F(ControllerCoreTest, HoldTrackAndStopsWhileTheArmMovesKeepTheCommandWithinOneSpeedLimitStep) {
  start_fast_track(1, 3, 0.5);
  for (int i = 0; i < 100; ++i) step();
  worst_step_ = 0.0;
  const double back = (core_->commanded_velocity()[1] > 0.0 ? -0.45 : 0.45) * arm_.joints[1].max_velocity;
  request(controller_request_t::MODE_HOLD);  // mid-plan, the arm 1° behind
  for (int i = 0; i < 5; ++i) step();
  EXPECT_LE(worst_step_, 1.0) << "HOLD request";
  ASSERT_TRUE(core_->on_plan(make_plan(3, 1, back * 0.5, 0.5), now_, wall()).ok());  // from where the arm is
  const Verdict track = request(controller_request_t::MODE_TRACK);                   // the arm still settling
  EXPECT_TRUE(track.ok()) << track.what();
  for (int i = 0; i < 150; ++i) step();
  EXPECT_LE(worst_step_, 1.0 + config_.plan_speed_tolerance) << "TRACK request";
  worst_step_ = 0.0;
  safety(safety_t::STATE_STOP);  // mid-plan
  for (int i = 0; i < 5; ++i) step();
  EXPECT_LE(worst_step_, 1.0) << "monitor stop";
  EXPECT_EQ(core_->mode(), ControllerMode::kHold);
}

// --- review 1: configuration, allocation, a restarted monitor -------------------------------------------

// Finding (review 1.7): configuration could switch supervision off: min_rcm_gain down to 1e-3,
// max_rcm_error up to 50 mm, rcm_error_timeout and safety_timeout up to 10 s, drift up to 0.5 m, jump up
// to 0.1 m (and joint state, tool motion and tracking timeouts up to 10 s, a 180° plan start tolerance).
TEST_F(ControllerCoreTest, ConfigurationThatWouldSwitchSupervisionOffIsRejectedNamingTheField) {
  struct Case {
    const char* field;
    double ControllerConfig::*member;
    double value;
  };
  const Case cases[] = {
      {"min_rcm_gain", &ControllerConfig::min_rcm_gain, 1e-3},
      {"max_rcm_error", &ControllerConfig::max_rcm_error, 0.05},
      {"rcm_error_timeout", &ControllerConfig::rcm_error_timeout, 10.0},
      {"safety_timeout", &ControllerConfig::safety_timeout, 10.0},
      {"max_incision_drift", &ControllerConfig::max_incision_drift, 0.5},
      {"max_incision_jump", &ControllerConfig::max_incision_jump, 0.1},
      {"max_incision_speed", &ControllerConfig::max_incision_speed, 1.0},
      {"state_timeout", &ControllerConfig::state_timeout, 10.0},
      {"tool_motion_timeout", &ControllerConfig::tool_motion_timeout, 10.0},
      {"tracking_timeout", &ControllerConfig::tracking_timeout, 10.0},
      {"max_tracking_error", &ControllerConfig::max_tracking_error, 1.0},
      {"plan_start_tolerance", &ControllerConfig::plan_start_tolerance, 3.0},
      {"rcm_entry_tolerance", &ControllerConfig::rcm_entry_tolerance, 0.04},
  };
  for (const Case& c : cases) {
    ControllerConfig config;
    config.*c.member = c.value;
    if (c.member == &ControllerConfig::min_rcm_gain) config.rcm_gain = 1.0;
    if (c.member == &ControllerConfig::rcm_entry_tolerance) config.max_rcm_error = 0.045;
    std::string message = "accepted";
    try {
      config.validate();
    } catch (const ConfigError& e) {
      message = e.what();
    }
    EXPECT_NE(message.find(std::string("rcm_controller: ") + c.field), std::string::npos)
        << c.field << " = " << c.value << ": " << message;
  }
}

#if TROCAR_COUNT_ALLOCATIONS
// Finding (review 1.10): no test showed that ControllerCore::step() does not allocate (hot path).
TEST_F(ControllerCoreTest, StepDoesNotAllocateInHoldTrackRcmOrWhenAStopLatches) {
  q_arm_ = approach_pose();
  g_allocations = 0;
  count_allocations_ = true;
  start_fast_track(5, 2, 0.5);           // HOLD, then TRACK turning the tool about its axis
  for (int i = 0; i < 400; ++i) step();  // TRACK, then its end
  ASSERT_TRUE(request(controller_request_t::MODE_RCM).ok());
  run(300, 0.02, 0.1);  // RCM, inserting and pivoting
  offset_[0] = joint1_offset_for(0.005);
  steps_until_latched(100);  // the RCM error supervision latches a stop inside step()
  ASSERT_TRUE(core_->latch().latched());
  for (int i = 0; i < 100; ++i) step(i % 2 == 0);  // HOLD under the latch, with states missing
  count_allocations_ = false;
  EXPECT_EQ(g_allocations.load(), 0);
}
#endif

}  // namespace
}  // namespace trocar
