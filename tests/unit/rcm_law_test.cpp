#include "trocar/rcm_law.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <initializer_list>
#include <iostream>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include "trocar/decompositions.hpp"  // instantiated once

#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"

#include "allocation_counter.hpp"

namespace {
volatile double g_sink = 0.0;  // keeps the probe allocation from being optimised away
}  // namespace

namespace trocar {
namespace {

constexpr double kTol = 1e-12;                 // exact identities, values of order 1 [m]
constexpr double kFiniteDifferenceTol = 1e-7;  // central differences with h = 1e-6 [m/s]
constexpr double kRcmErrorBound = 1e-6;        // closed-loop RCM error bound of the brief [m]
constexpr double kDepthTol = 1e-4;             // insertion depth after 3 s [m]
constexpr double kDt = 1e-3;  // RK4 step of the closed-loop runs [s]

// The report's experiment (ARCHITECTURE.md §3): ring centre and ring axis +x.
Eigen::Vector3d report_incision() { return {0.1444, -0.10653, 0.15187}; }  // ring centre p_c [m]
Eigen::Vector3d report_ring_axis() { return Eigen::Vector3d::UnitX(); }    // ring axis a_c = +x

Eigen::Vector3d random_vector(std::mt19937& rng, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  return {u(rng), u(rng), u(rng)};
}

void evaluate(const Kinematics& kin, const JointVector& q, ArmFrames& frames, Jacobian& jacobian) {
  ASSERT_EQ(kin.forward(q, frames), Status::kOk);
  kin.jacobian(frames, jacobian);
}

// One arm at one configuration with its law, frames and Jacobian, for the single-step tests.
struct ArmAt {
  ArmAt(const std::string& arm, const std::function<JointVector(const Kinematics&)>& configuration)
      : kin(load_arm_model(arm_path(arm))), law(kin.model()), q(configuration(kin)) {
    evaluate(kin, q, frames, jacobian);
  }
  Kinematics kin;
  RcmLaw law;
  JointVector q;
  ArmFrames frames;
  Jacobian jacobian;
};

// A configuration given in degrees.
std::function<JointVector(const Kinematics&)> degrees(std::initializer_list<double> q_deg) {
  JointVector q(static_cast<Eigen::Index>(q_deg.size()));
  Eigen::Index i = 0;
  for (double v : q_deg) q[i++] = v * kDeg;
  return [q](const Kinematics&) { return q; };
}

// Incision point `depth` up the tool axis from the tip, pushed `lateral` off the axis.
Eigen::Vector3d incision_behind_tip(const ArmFrames& frames, double depth, const Eigen::Vector3d& lateral) {
  const Pose& tool = frames.tool();
  return tool.translation() - depth * tool.linear().col(2) + lateral;
}

// The law's input at `at`: the incision `depth` up the tool axis and `lateral` off it, operator motion `v_u`.
RcmInput input_at(const ArmAt& at, double depth, const Eigen::Vector3d& lateral, const Eigen::Vector4d& v_u) {
  RcmInput input;
  input.incision_point = incision_behind_tip(at.frames, depth, lateral);
  input.tool_motion = v_u;
  input.joint_positions = at.q;
  return input;
}

// Approach pose: tip at `target`, tool axis along `axis`, roll left free. Damped least squares on five
// rows (tip position; axis error in the a_t, o_t directions) from `q`. trocar::ik (PoseIk) did not
// exist yet when this was written; switch to it once it does.
JointVector solve_approach(const Kinematics& kin, const Eigen::Vector3d& target, const Eigen::Vector3d& axis,
                           JointVector q) {
  constexpr int kMaxIterations = 200;
  constexpr double kLambda = 1e-3;
  constexpr double kMaxStep = 0.2;  // [rad]
  constexpr double kConverged = 1e-14;
  ArmFrames frames;
  Jacobian jacobian;
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    kin.forward(q, frames);
    kin.jacobian(frames, jacobian);
    const Eigen::Matrix3d& rotation = frames.tool().linear();
    const auto b_t = rotation.leftCols<2>();
    Eigen::Matrix<double, 5, 1> error;
    error.head<3>() = target - frames.tool().translation();
    error.tail<2>() = b_t.transpose() * rotation.col(2).cross(axis.normalized());
    if (error.norm() < kConverged) break;
    Eigen::Matrix<double, 5, Eigen::Dynamic, 0, 5, kMaxJoints> rows(5, kin.dof());
    rows.topRows<3>() = jacobian.topRows<3>();
    rows.bottomRows<2>() = b_t.transpose() * jacobian.bottomRows<3>();
    const Eigen::Matrix<double, 5, 5> gram =
        rows * rows.transpose() + kLambda * kLambda * Eigen::Matrix<double, 5, 5>::Identity();
    const Eigen::Matrix<double, 5, 1> weights = gram.ldlt().solve(error);
    const JointVector step = rows.transpose() * weights;
    double step_squared = 0.0;  // by hand: GCC 12 flags Eigen's norm() of a max-size vector here
    for (int i = 0; i < kin.dof(); ++i) step_squared += step[i] * step[i];
    const double step_norm = std::sqrt(step_squared);
    q += (step_norm > kMaxStep ? kMaxStep / step_norm : 1.0) * step;
  }
  return q;
}

JointVector report_approach_pose(const Kinematics& kin) {
  JointVector q0(6);
  q0 << 5, 75, 20, 45, -30, 45;
  return solve_approach(kin, report_incision(), report_ring_axis(), q0 * kDeg);
}

//! Incision point p_c(t) [m] and velocity ṗ_c(t) [m/s].
using IncisionPath = std::function<void(double t, Eigen::Vector3d& point, Eigen::Vector3d& velocity)>;

IncisionPath fixed_incision(const Eigen::Vector3d& point) {
  return [point](double, Eigen::Vector3d& p, Eigen::Vector3d& v) {
    p = point;
    v.setZero();
  };
}

struct RunResult {
  double max_x_c_norm = 0.0;    // over every step [m]
  double final_x_c_norm = 0.0;  // [m]
  double depth_start = 0.0;     // [m]
  double depth_end = 0.0;       // [m]
  double min_task_scale = 1.0;
  double max_speed_ratio = 0.0;  // max |q̇_i| / q̇_max,i over every evaluation
  double metric_integral = 0.0;  // ∫ L dt [s]
  double final_metric = 0.0;
  double min_joint_margin = std::numeric_limits<double>::infinity();  // [rad]
  // Number of law evaluations (four per RK4 step) that reported each status.
  int limit_reached = 0;
  int singular = 0;
  int invalid = 0;
  JointVector q_end;
  Pose tool_end = Pose::Identity();
};

// Integrates q̇ = RcmLaw(q, p_c(t)) with RK4 from q for `duration`, recording the RCM error at every step.
RunResult run(const Kinematics& kin, const RcmLaw& law, JointVector q, const Eigen::Vector4d& tool_motion,
              const IncisionPath& path, double duration, double dt = kDt) {
  RunResult result;
  ArmFrames frames;
  Jacobian jacobian;
  RcmInput input;
  RcmOutput output;
  input.tool_motion = tool_motion;
  auto rate = [&](double t, const JointVector& at) {
    kin.forward(at, frames);
    kin.jacobian(frames, jacobian);
    path(t, input.incision_point, input.incision_velocity);
    input.joint_positions = at;
    law.step(frames, jacobian, input, output);
    result.min_task_scale = std::min(result.min_task_scale, output.task_scale);
    result.limit_reached += output.status == Status::kLimitReached;
    result.singular += output.status == Status::kSingular;
    result.invalid += output.status == Status::kInvalidInput;
    for (int i = 0; i < at.size(); ++i) {
      result.max_speed_ratio =
          std::max(result.max_speed_ratio, std::abs(output.joint_velocity[i]) / law.max_joint_speed()[i]);
    }
    return JointVector(output.joint_velocity);
  };
  auto observe = [&](double t, const JointVector& at) {
    kin.forward(at, frames);
    Eigen::Vector3d point, velocity;
    path(t, point, velocity);
    return compute_rcm_state(frames, point);
  };
  const int steps = static_cast<int>(std::lround(duration / dt));
  const RcmState start = observe(0.0, q);
  result.depth_start = start.depth;
  result.max_x_c_norm = start.x_c_norm;
  for (int k = 0; k < steps; ++k) {
    const double t = k * dt;
    const double metric = joint_limit_metric(kin.model(), q);
    const JointVector k1 = rate(t, q);
    const JointVector k2 = rate(t + 0.5 * dt, JointVector(q + 0.5 * dt * k1));
    const JointVector k3 = rate(t + 0.5 * dt, JointVector(q + 0.5 * dt * k2));
    const JointVector k4 = rate(t + dt, JointVector(q + dt * k3));
    q += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    const RcmState state = observe(t + dt, q);
    result.max_x_c_norm = std::max(result.max_x_c_norm, state.x_c_norm);
    result.final_x_c_norm = state.x_c_norm;
    result.depth_end = state.depth;
    result.metric_integral += 0.5 * dt * (metric + joint_limit_metric(kin.model(), q));
    result.min_joint_margin = std::min(result.min_joint_margin, min_joint_margin(kin.model(), q));
  }
  result.final_metric = joint_limit_metric(kin.model(), q);
  result.q_end = q;
  kin.forward(q, frames);
  result.tool_end = frames.tool();
  return result;
}

// ArmFrames holding only a tool pose (dof 0: frames[1] is the tool), for golden geometry tests.
ArmFrames frames_with_tool(const Pose& tool) {
  ArmFrames frames;
  frames.dof = 0;
  frames.frames[0] = Pose::Identity();
  frames.frames[1] = tool;
  return frames;
}

TEST(RcmLaw, RcmStateIsTheDistanceToTheToolAxisAndTheSignedDepthAlongIt) {
  // Tool tip at the origin, axis n_t = +x: an incision at (−0.03, 0.004, −0.003) is 5 mm off the axis and
  // 3 cm behind the tip, i.e. the tip is 3 cm deep.
  Pose tool = Pose::Identity();
  tool.linear() << 0, 0, 1,  //
      0, 1, 0,               //
      -1, 0, 0;              // a_t = −z, o_t = +y, n_t = +x
  const ArmFrames frames = frames_with_tool(tool);
  const RcmState inside = compute_rcm_state(frames, Eigen::Vector3d(-0.03, 0.004, -0.003));
  EXPECT_NEAR(inside.x_c_norm, 0.005, kTol);
  EXPECT_NEAR(inside.x_c.x(), -0.003, kTol);  // r = (0.03, −0.004, 0.003), a_tᵀ r = −r_z
  EXPECT_NEAR(inside.x_c.y(), -0.004, kTol);
  EXPECT_NEAR(inside.depth, 0.03, kTol);
  const RcmState outside = compute_rcm_state(frames, Eigen::Vector3d(0.02, 0.0, 0.0));
  EXPECT_NEAR(outside.depth, -0.02, kTol);
  EXPECT_NEAR(outside.x_c_norm, 0.0, kTol);
}

TEST(RcmLaw, ConstraintMatrixAnnihilatesTheNullSpaceBasisOnRandomConfigurations) {
  std::mt19937 rng(11);
  for (const char* name : {"lab_arm.yaml", "iiwa14.yaml", "panda.yaml", "report_arm.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(name)));
    ArmFrames frames;
    for (int c = 0; c < case_count(200); ++c) {
      ASSERT_EQ(kin.forward(random_q(kin.model(), rng), frames), Status::kOk);
      const Eigen::Vector3d incision = frames.tool().translation() + random_vector(rng, 0.3);
      const Eigen::Matrix<double, 2, 4> product = rcm_ax(frames, incision) * rcm_zx(frames, incision);
      EXPECT_LT(product.cwiseAbs().maxCoeff(), kTol) << name << " case " << c;
    }
  }
}

TEST(RcmLaw, ConstraintMatrixTimesJointRatesIsTheDerivativeOfTheRcmError) {
  std::mt19937 rng(12);
  const double h = 1e-6;
  for (const char* name : {"lab_arm.yaml", "iiwa14.yaml", "panda.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(name)));
    ArmFrames frames, plus, minus;
    Jacobian jacobian;
    for (int c = 0; c < case_count(100); ++c) {
      const JointVector q = random_q(kin.model(), rng);
      evaluate(kin, q, frames, jacobian);
      const Eigen::Vector3d incision = incision_behind_tip(frames, 0.05, random_vector(rng, 0.01));
      JointVector q_dot(kin.dof());
      for (int i = 0; i < kin.dof(); ++i) q_dot[i] = std::uniform_real_distribution<double>(-1, 1)(rng);
      const Eigen::Vector2d predicted = rcm_ax(frames, incision) * jacobian * q_dot;
      kin.forward(JointVector(q + h * q_dot), plus);
      kin.forward(JointVector(q - h * q_dot), minus);
      const Eigen::Vector2d numeric =
          (compute_rcm_state(plus, incision).x_c - compute_rcm_state(minus, incision).x_c) / (2.0 * h);
      EXPECT_LT((numeric - predicted).norm(), kFiniteDifferenceTol) << name << " case " << c;
    }
  }
}

TEST(RcmLaw, JointRatesMakeTheRcmErrorFollowTheDesiredRateToFirstOrder) {
  // The RCM part has priority: whatever J⁺ Z_x v_u and the self-motion do, ẋ_c = −K_c x_c, the incision's
  // own motion included (feed-forward on by default).
  std::mt19937 rng(13);
  const double h = 1e-6;
  for (const char* name : {"lab_arm.yaml", "iiwa14.yaml", "panda.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(name)));
    RcmOptions options;
    options.max_joint_speed = JointVector::Constant(kin.dof(), 1e6);  // no speed scaling here
    const RcmLaw law(kin.model(), options);
    ArmFrames frames, plus, minus;
    Jacobian jacobian;
    RcmInput input;
    RcmOutput output;
    int checked = 0;
    const int cases = case_count(100);
    for (int c = 0; c < cases; ++c) {
      const JointVector q = random_q(kin.model(), rng);
      evaluate(kin, q, frames, jacobian);
      input.incision_point = incision_behind_tip(frames, 0.05, random_vector(rng, 0.002));
      input.incision_velocity = random_vector(rng, 0.01);
      input.tool_motion << std::uniform_real_distribution<double>(-0.02, 0.02)(rng), random_vector(rng, 0.3);
      input.joint_positions = q;
      law.step(frames, jacobian, input, output);
      if (output.status != Status::kOk) continue;  // damped near a singularity: best effort only
      ++checked;
      const JointVector& q_dot = output.joint_velocity;
      kin.forward(JointVector(q + h * q_dot), plus);
      kin.forward(JointVector(q - h * q_dot), minus);
      const Eigen::Vector2d x_c_rate =
          (compute_rcm_state(plus, input.incision_point + h * input.incision_velocity).x_c -
           compute_rcm_state(minus, input.incision_point - h * input.incision_velocity).x_c) /
          (2.0 * h);
      const Eigen::Vector2d desired = -options.gain * compute_rcm_state(frames, input.incision_point).x_c;
      EXPECT_LT((x_c_rate - desired).norm(), kFiniteDifferenceTol) << name << " case " << c;
    }
    EXPECT_GT(checked, cases / 2) << name << ": too many configurations were damped";
  }
}

TEST(RcmLaw, OnTheConstraintTheToolTwistIsExactlyTheCommandedMotion) {
  std::mt19937 rng(14);
  constexpr double kTwistTol = 1e-9;  // [m/s, rad/s]
  for (const char* name : {"lab_arm.yaml", "iiwa14.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(name)));
    RcmOptions options;
    options.null_space_gain = 5.0;
    options.max_joint_speed = JointVector::Constant(kin.dof(), 1e6);
    const RcmLaw law(kin.model(), options);
    ArmFrames frames;
    Jacobian jacobian;
    RcmInput input;
    RcmOutput output;
    for (int c = 0; c < case_count(100); ++c) {
      const JointVector q = random_q(kin.model(), rng);
      evaluate(kin, q, frames, jacobian);
      input.incision_point = incision_behind_tip(frames, 0.04, Eigen::Vector3d::Zero());
      input.tool_motion << 0.01, random_vector(rng, 0.2);
      input.joint_positions = q;
      if (law.step(frames, jacobian, input, output) != Status::kOk) continue;
      const Eigen::Matrix<double, 6, 1> twist = jacobian * output.joint_velocity;
      const Eigen::Matrix<double, 6, 1> commanded = rcm_zx(frames, input.incision_point) * input.tool_motion;
      EXPECT_LT((twist - commanded).norm(), kTwistTol) << name << " case " << c;
    }
  }
}

TEST(RcmLaw, LabArmApproachPoseFromTheReportStartPutsTheTipAtTheIncisionAlongTheRingAxis) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  const JointVector q = report_approach_pose(kin);
  ArmFrames frames;
  ASSERT_EQ(kin.forward(q, frames), Status::kOk);
  EXPECT_LT((frames.tool().translation() - report_incision()).norm(), kTol);
  EXPECT_LT((frames.tool().linear().col(2) - report_ring_axis()).norm(), kTol);
  // Not asserted: none of lab_arm's eight IK branches for this pose is inside its joint limits (the nearest,
  // found here, has q3 = −14° < 0 and q4 = 100° > 90°; its twin q3 = −14°, q5 = 82° > 30°). The RCM law
  // does not need position limits; the runs below print their joint margins.
  std::cout << "approach pose q = [" << q.transpose() / kDeg << "] deg, min joint margin "
            << min_joint_margin(kin.model(), q) / kDeg << " deg\n";
}

TEST(RcmLaw, LabArmInsertsThroughTheReportIncisionInAllFourRunsKeepingTheRcmError) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  const RcmLaw law(kin.model());
  const JointVector q0 = report_approach_pose(kin);
  constexpr double kDuration = 3.0;  // [s]
  constexpr double kSpeed = 0.01;    // the report's 1 cm/s [m/s]
  const Eigen::Vector4d runs[] = {{kSpeed, 0, 0, 0}, {kSpeed, 0.1, 0, 0}, {kSpeed, 0, 0.1, 0}, {kSpeed, 0, 0, 0.1}};
  for (const Eigen::Vector4d& tool_motion : runs) {
    const RunResult r = run(kin, law, q0, tool_motion, fixed_incision(report_incision()), kDuration);
    std::cout << "lab_arm v_u = [" << tool_motion.transpose() << "]: max |x_c| = " << r.max_x_c_norm << " m, depth "
              << r.depth_start << " -> " << r.depth_end << " m (change " << r.depth_end - r.depth_start
              << "), min task scale " << r.min_task_scale << ", min joint margin " << r.min_joint_margin / kDeg
              << " deg, damped evaluations " << r.singular << "\n";
    EXPECT_LT(r.max_x_c_norm, kRcmErrorBound);
    EXPECT_EQ(r.invalid, 0);
    EXPECT_EQ(r.limit_reached, 0);
    EXPECT_LE(r.max_speed_ratio, 1.0 + kTol);
    if (r.min_task_scale == 1.0) {
      EXPECT_NEAR(r.depth_end - r.depth_start, kSpeed * kDuration, kDepthTol);
    } else {
      EXPECT_LT(r.depth_end - r.depth_start, kSpeed * kDuration + kDepthTol);  // scaled (reported): slower
    }
  }
}

TEST(RcmLaw, RcmErrorDecaysWithTheGainsTimeConstant) {
  // ẋ_c = −K_c x_c exactly while the RCM part is not speed-limited: 1 mm becomes 1 mm · e^(−5) after 5 τ.
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  const RcmLaw law(kin.model());
  const JointVector q0 = report_approach_pose(kin);
  constexpr double kOffset = 1e-3;  // [m]
  constexpr double kRelativeTol = 1e-3;
  const Eigen::Vector3d incision = report_incision() - 0.01 * report_ring_axis() + kOffset * Eigen::Vector3d::UnitZ();
  const double duration = 5.0 / law.options().gain;
  const RunResult r = run(kin, law, q0, Eigen::Vector4d(0.01, 0, 0.1, 0), fixed_incision(incision), duration);
  EXPECT_NEAR(r.final_x_c_norm, kOffset * std::exp(-5.0), kRelativeTol * kOffset * std::exp(-5.0));
  EXPECT_NEAR(r.max_x_c_norm, kOffset, kTol);
  EXPECT_EQ(r.min_task_scale, 1.0);
}

TEST(RcmLaw, FeedForwardTracksABreathingIncisionAtLeastTenTimesBetter) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  const JointVector q0 = report_approach_pose(kin);
  // Breathing: 5 mm amplitude at 0.25 Hz along +y, perpendicular to the tool axis (+x).
  constexpr double kAmplitude = 0.005;                      // [m]
  constexpr double kOmega = 2.0 * std::numbers::pi * 0.25;  // [rad/s]
  const IncisionPath breathing = [](double t, Eigen::Vector3d& p, Eigen::Vector3d& v) {
    p = report_incision() + kAmplitude * std::sin(kOmega * t) * Eigen::Vector3d::UnitY();
    v = kAmplitude * kOmega * std::cos(kOmega * t) * Eigen::Vector3d::UnitY();
  };
  const Eigen::Vector4d tool_motion(0.005, 0, 0, 0);
  RcmOptions with;
  with.feed_forward = true;
  RcmOptions without;
  without.feed_forward = false;
  const RunResult ff = run(kin, RcmLaw(kin.model(), with), q0, tool_motion, breathing, 4.0);
  const RunResult no_ff = run(kin, RcmLaw(kin.model(), without), q0, tool_motion, breathing, 4.0);
  std::cout << "breathing incision, K_c = " << with.gain << " 1/s: max |x_c| with feed-forward " << ff.max_x_c_norm
            << " m, without " << no_ff.max_x_c_norm << " m (lag bound v/K_c = " << kAmplitude * kOmega / with.gain
            << " m), ratio " << no_ff.max_x_c_norm / ff.max_x_c_norm << "\n";
  EXPECT_LT(ff.max_x_c_norm, kRcmErrorBound);
  EXPECT_LT(no_ff.max_x_c_norm, 2.0 * kAmplitude * kOmega / with.gain);  // bounded by the lag
  EXPECT_LT(10.0 * ff.max_x_c_norm, no_ff.max_x_c_norm);
  EXPECT_EQ(ff.invalid + no_ff.invalid + ff.limit_reached + no_ff.limit_reached, 0);
}

TEST(RcmLaw, RedundantArmSelfMotionLowersTheJointLimitMetricWithoutChangingTheToolPath) {
  const Kinematics kin(load_arm_model(arm_path("iiwa14.yaml")));
  JointVector q0(7);
  // Far from mid-range in a direction the self-motion can undo (in many poses the metric is mostly fixed by
  // the tool pose), and far enough from the stretched-elbow singularity (q4 = 0) that none of the four runs
  // is damped or speed-scaled, so the two tool paths must coincide.
  q0 << 10, 55, -63, -79, 109, 44, -76;  // [deg]
  q0 *= kDeg;
  ArmFrames frames;
  ASSERT_EQ(kin.forward(q0, frames), Status::kOk);
  const Eigen::Vector3d incision = incision_behind_tip(frames, 0.05, Eigen::Vector3d::Zero());
  RcmOptions avoiding;
  avoiding.null_space_gain = 5.0;
  avoiding.manipulability_gain = 0.0;  // this test is about the joint-limit objective alone
  RcmOptions plain;
  plain.null_space_gain = 0.0;
  plain.manipulability_gain = 0.0;
  const RcmLaw with_law(kin.model(), avoiding);
  const RcmLaw without_law(kin.model(), plain);
  constexpr double kPathTol = 1e-7;  // tool pose difference between the two runs [m], [-]
  // The report's four runs, 3 s each.
  const Eigen::Vector4d runs[] = {{0.01, 0, 0, 0}, {0.01, 0.1, 0, 0}, {0.01, 0, 0.1, 0}, {0.01, 0, 0, 0.1}};
  for (const Eigen::Vector4d& tool_motion : runs) {
    const RunResult with = run(kin, with_law, q0, tool_motion, fixed_incision(incision), 3.0);
    const RunResult without = run(kin, without_law, q0, tool_motion, fixed_incision(incision), 3.0);
    std::cout << "iiwa14 v_u = [" << tool_motion.transpose() << "]: joint-limit metric start "
              << joint_limit_metric(kin.model(), q0) << ", end " << with.final_metric << " (k0 = 5) vs "
              << without.final_metric << " (k0 = 0), integral " << with.metric_integral << " vs "
              << without.metric_integral << " s; max |x_c| " << with.max_x_c_norm << " vs " << without.max_x_c_norm
              << " m\n";
    EXPECT_LT(with.final_metric, 0.8 * without.final_metric);
    EXPECT_LT(with.metric_integral, 0.9 * without.metric_integral);
    EXPECT_LT(with.max_x_c_norm, kRcmErrorBound);
    EXPECT_LT(without.max_x_c_norm, kRcmErrorBound);
    EXPECT_EQ(with.min_task_scale, 1.0);
    EXPECT_EQ(without.min_task_scale, 1.0);
    EXPECT_EQ(with.singular + without.singular, 0);
    // Same tool motion: the self-motion only changes the joints.
    EXPECT_LT((with.tool_end.translation() - without.tool_end.translation()).norm(), kPathTol);
    EXPECT_LT((with.tool_end.linear() - without.tool_end.linear()).norm(), kPathTol);
    EXPECT_NEAR(with.depth_end - with.depth_start, 0.03, kDepthTol);
    EXPECT_GT((with.q_end - without.q_end).norm(), 0.1);
  }
}

TEST(RcmLaw, HugeOperatorMotionIsScaledToTheSpeedLimitsWhileTheRcmErrorConverges) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  const RcmLaw law(kin.model());
  const JointVector q0 = report_approach_pose(kin);
  // Start 1 mm off the axis and 1 cm deep, then ask for 1 m/s and 5 rad/s.
  ArmFrames frames;
  ASSERT_EQ(kin.forward(q0, frames), Status::kOk);
  const Eigen::Vector3d incision = report_incision() - 0.01 * report_ring_axis() + 0.001 * Eigen::Vector3d::UnitZ();
  const Eigen::Vector4d tool_motion(1.0, 5.0, -5.0, 5.0);
  const RunResult r = run(kin, law, q0, tool_motion, fixed_incision(incision), 0.3);
  std::cout << "huge v_u: min task scale " << r.min_task_scale << ", max |q_dot|/limit " << r.max_speed_ratio
            << ", |x_c| 1e-3 -> " << r.final_x_c_norm << " m\n";
  EXPECT_LT(r.min_task_scale, 0.1);
  EXPECT_LE(r.max_speed_ratio, 1.0 + kTol);
  EXPECT_LT(r.final_x_c_norm, kRcmErrorBound);
  EXPECT_EQ(r.invalid, 0);
}

TEST(RcmLaw, RcmCorrectionBeyondTheSpeedLimitsIsScaledAndReportsLimitReached) {
  const ArmAt at("lab_arm.yaml", report_approach_pose);
  const auto& [kin, law, q, frames, jacobian] = at;
  RcmInput input;
  input.incision_point = report_incision() - 0.02 * report_ring_axis() + 0.1 * Eigen::Vector3d::UnitZ();  // 10 cm off
  input.tool_motion << 0.01, 0, 0, 0;
  RcmOutput output;
  EXPECT_EQ(law.step(frames, jacobian, input, output), Status::kLimitReached);
  EXPECT_LT(output.rcm_scale, 1.0);
  EXPECT_EQ(output.task_scale, 0.0);
  const JointVector ratio = output.joint_velocity.cwiseAbs().cwiseQuotient(law.max_joint_speed());
  EXPECT_NEAR(ratio.maxCoeff(), 1.0, kTol);
  // Still a correction: x_c decreases along the commanded rates.
  const Eigen::Vector2d x_c_rate = rcm_ax(frames, input.incision_point) * jacobian * output.joint_velocity;
  EXPECT_LT(x_c_rate.dot(output.state.x_c), 0.0);
}

TEST(RcmLaw, NonFiniteOrMisSizedInputsAreRejectedWithZeroJointRates) {
  const ArmAt at("iiwa14.yaml", degrees({10, 30, -20, -60, 15, 40, 5}));
  const auto& [kin, law, q, frames, jacobian] = at;
  const RcmInput good = input_at(at, 0.05, Eigen::Vector3d(0.001, 0, 0), Eigen::Vector4d(0.01, 0.1, 0, 0));
  RcmOutput output;
  ASSERT_EQ(law.step(frames, jacobian, good, output), Status::kOk);
  ASSERT_GT(output.joint_velocity.norm(), 0.0);

  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  auto expect_rejected = [&](const ArmFrames& f, const Jacobian& j, const RcmInput& in, const char* what) {
    RcmOutput out;
    out.joint_velocity = JointVector::Constant(7, 1.0);
    EXPECT_EQ(law.step(f, j, in, out), Status::kInvalidInput) << what;
    EXPECT_EQ(out.joint_velocity.size(), 7) << what;
    EXPECT_EQ(out.joint_velocity.cwiseAbs().maxCoeff(), 0.0) << what;
    EXPECT_EQ(out.task_scale, 0.0) << what;
  };
  RcmInput in = good;
  in.incision_point.y() = nan;
  expect_rejected(frames, jacobian, in, "incision point");
  in = good;
  in.incision_velocity.z() = inf;
  expect_rejected(frames, jacobian, in, "incision velocity");
  in = good;
  in.tool_motion[2] = nan;
  expect_rejected(frames, jacobian, in, "tool motion");
  in = good;
  in.joint_positions[3] = nan;
  expect_rejected(frames, jacobian, in, "joint positions");
  in = good;
  in.joint_positions.resize(6);
  expect_rejected(frames, jacobian, in, "joint positions size");
  Jacobian bad_jacobian = jacobian;
  bad_jacobian(4, 2) = nan;
  expect_rejected(frames, bad_jacobian, good, "jacobian");
  expect_rejected(frames, Jacobian(jacobian.leftCols(6)), good, "jacobian size");
  ArmFrames bad_frames = frames;
  bad_frames.frames[8].translation().x() = nan;
  expect_rejected(bad_frames, jacobian, good, "tool pose");
  RcmOutput out;
  law.step(bad_frames, jacobian, good, out);
  EXPECT_TRUE(std::isnan(out.state.x_c_norm));
}

TEST(RcmLaw, WristSingularityIsDampedAndReportedWithBoundedRates) {
  const ArmAt at("lab_arm.yaml", degrees({5, 75, 20, 45, 0, 45}));  // q5 = 0: joints 4 and 6 aligned
  const auto& [kin, law, q, frames, jacobian] = at;
  RcmInput input;
  input.incision_point = incision_behind_tip(frames, 0.03, Eigen::Vector3d(0.0005, 0, 0));
  input.tool_motion << 0.01, 0.1, 0.1, 0.1;
  RcmOutput output;
  EXPECT_EQ(law.step(frames, jacobian, input, output), Status::kSingular);
  EXPECT_LT(output.jacobian_min_singular_value, law.options().jacobian_singular_threshold);
  EXPECT_TRUE(output.joint_velocity.allFinite());
  EXPECT_LE((output.joint_velocity.cwiseAbs().cwiseQuotient(law.max_joint_speed())).maxCoeff(), 1.0 + kTol);
}

TEST(RcmLaw, InvalidOptionsThrowNamingTheOptionAndItsValue) {
  const ArmModel model = load_arm_model(arm_path("lab_arm.yaml"));
  auto message = [&](const RcmOptions& options) -> std::string {
    try {
      const RcmLaw law(model, options);
    } catch (const InvalidArgument& e) {
      return e.what();
    }
    return "(no exception)";
  };
  RcmOptions options;
  options.gain = -1.0;
  EXPECT_NE(message(options).find("rcm_law: option gain = -1"), std::string::npos) << message(options);
  options = {};
  options.constraint_max_damping = 0.0;
  EXPECT_NE(message(options).find("constraint_max_damping = 0: expected a finite value > 0"), std::string::npos);
  options = {};
  options.max_joint_speed = JointVector::Constant(5, 1.0);
  EXPECT_NE(message(options).find("max_joint_speed size = 5: expected one entry per joint (6)"), std::string::npos)
      << message(options);
  options = {};
  options.max_joint_speed = JointVector::Constant(6, 1.0);
  options.max_joint_speed[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(options).find("max_joint_speed[3] = nan"), std::string::npos) << message(options);
}

TEST(RcmLaw, SpeedLimitsDefaultToTheModel) {
  const ArmModel model = load_arm_model(arm_path("iiwa14.yaml"));
  const RcmLaw law(model);
  EXPECT_TRUE(law.max_joint_speed().isApprox(model.velocity_limits(), kTol));
}

// Default options with the two self-motion gains k₀ and k_m [rad²/s].
RcmOptions self_motion_gains(double null_space_gain, double manipulability_gain) {
  RcmOptions options;
  options.null_space_gain = null_space_gain;
  options.manipulability_gain = manipulability_gain;
  return options;
}

//! det(J Jᵀ) from the Cholesky factor, the law's own formula aside (J Jᵀ is positive definite off singularities).
double gram_determinant(const Jacobian& jacobian) {
  const Eigen::Matrix<double, 6, 6> gram = jacobian * jacobian.transpose();
  const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(gram);
  const double diagonal = Eigen::Matrix<double, 6, 6>(llt.matrixL()).diagonal().prod();
  return diagonal * diagonal;
}

double log_manipulability(const Kinematics& kin, const JointVector& q) {
  ArmFrames frames;
  Jacobian jacobian;
  kin.forward(q, frames);
  kin.jacobian(frames, jacobian);
  return 0.5 * std::log(gram_determinant(jacobian));
}

TEST(RcmLaw, ManipulabilityIsTheProductOfTheJacobiansSingularValuesOnEveryArm) {
  std::mt19937 rng(21);
  for (const char* name : {"lab_arm.yaml", "iiwa14.yaml", "panda.yaml"}) {
    const ArmAt at(name, [&](const Kinematics& kin) { return random_q(kin.model(), rng, 0.2); });
    RcmOutput output;
    at.law.step(at.frames, at.jacobian, input_at(at, 0.05, Eigen::Vector3d::Zero(), Eigen::Vector4d::Zero()),
                output);
    const Eigen::JacobiSVD<Jacobian> svd(at.jacobian);
    EXPECT_NEAR(output.manipulability, svd.singularValues().prod(), 1e-9 * svd.singularValues().prod()) << name;
    EXPECT_NEAR(manipulability(at.jacobian), svd.singularValues().prod(), 1e-9 * svd.singularValues().prod()) << name;
    EXPECT_GT(output.manipulability, 0.0) << name;
  }
}

// With the tool on the incision, v_u = 0 and no joint-limit objective, q̇ = k_m P ∇ln w (P the self-motion
// projector, symmetric and idempotent), so d ln w/dt = ∇ln w · q̇ = ‖q̇‖² / k_m: central differences of
// ln w along q̇ check the analytic gradient, and J q̇ = 0 shows it is pure self-motion.
TEST(RcmLaw, SingularityObjectiveMovesAlongTheManipulabilityGradientInTheSelfMotion) {
  std::mt19937 rng(22);
  for (const char* name : {"iiwa14.yaml", "panda.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(name)));
    const RcmOptions options = self_motion_gains(0.0, 0.1);
    const RcmLaw law(kin.model(), options);
    int checked = 0;
    for (int trial = 0; trial < 20; ++trial) {
      const JointVector q = random_q(kin.model(), rng, 0.2);
      ArmFrames frames;
      Jacobian jacobian;
      evaluate(kin, q, frames, jacobian);
      RcmInput input;
      input.incision_point = incision_behind_tip(frames, 0.05, Eigen::Vector3d::Zero());
      input.joint_positions = q;
      RcmOutput output;
      if (law.step(frames, jacobian, input, output) != Status::kOk || output.task_scale < 1.0) continue;
      const JointVector qd = output.joint_velocity;
      ++checked;
      constexpr double kH = 1e-6;  // [s]
      const double rate =
          (log_manipulability(kin, JointVector(q + kH * qd)) - log_manipulability(kin, JointVector(q - kH * qd))) /
          (2 * kH);
      EXPECT_NEAR(rate, qd.squaredNorm() / options.manipulability_gain, 1e-6 + 1e-5 * std::abs(rate))
          << name << " trial " << trial;
      EXPECT_LT((jacobian * qd).norm(), 1e-12) << name;
    }
    EXPECT_GE(checked, 15) << name << ": most random poses are undamped and within the speed limits";
  }
}

struct PivotResult {
  double w_end = 0.0;            // manipulability at the end [m³]
  double w_start = 0.0;          // [m³]
  double max_x_c_norm = 0.0;     // [m]
  double min_task_scale = 1.0;   // [-]
  JointVector q_end;
  std::vector<Eigen::Vector4d> achieved;  // Z_x⁺ J q̇ at every step [m/s, rad/s]
};

// 20 s of pivoting about and insertion through a fixed incision at the 1 kHz control rate of the 7-joint
// arms (explicit Euler of q̇, as the controller commands): sinusoidal v_u on all four axes.
PivotResult pivot_and_insert(const Kinematics& kin, const RcmLaw& law, JointVector q, const Eigen::Vector3d& incision) {
  constexpr double kRate = 1000.0;  // [Hz]
  constexpr double kDuration = 20.0;  // [s]
  const double two_pi = 2.0 * std::numbers::pi;
  PivotResult result;
  ArmFrames frames;
  Jacobian jacobian;
  RcmInput input;
  RcmOutput output;
  input.incision_point = incision;
  const int steps = static_cast<int>(kRate * kDuration);
  result.achieved.reserve(static_cast<std::size_t>(steps));
  for (int k = 0; k < steps; ++k) {
    const double t = k / kRate;
    input.tool_motion << 0.01 * std::sin(two_pi * 0.1 * t), 0.15 * std::sin(two_pi * 0.2 * t),
        0.15 * std::cos(two_pi * 0.15 * t) - 0.15 * (t < 1e-9), 0.3 * std::sin(two_pi * 0.05 * t);
    evaluate(kin, q, frames, jacobian);
    input.joint_positions = q;
    law.step(frames, jacobian, input, output);
    if (k == 0) result.w_start = output.manipulability;
    result.max_x_c_norm = std::max(result.max_x_c_norm, output.state.x_c_norm);
    result.min_task_scale = std::min(result.min_task_scale, output.task_scale);
    const Eigen::Matrix<double, 6, 4> z_x = rcm_zx(frames, incision);
    const Eigen::Matrix<double, 6, 1> twist = jacobian * output.joint_velocity;
    // Least squares through the normal equations: Z_x has full column rank and the twist lies in
    // its range but for x_c (a decomposition with pivoting would cost this file seconds of compile).
    result.achieved.emplace_back((z_x.transpose() * z_x).ldlt().solve(z_x.transpose() * twist));
    q += output.joint_velocity / kRate;
  }
  evaluate(kin, q, frames, jacobian);
  result.w_end = std::sqrt(gram_determinant(jacobian));
  result.q_end = q;
  return result;
}

// Both self-motion objectives share the one-dimensional self-motion of a 7-joint arm: with the default
// joint-limit avoidance (k₀ = 5) the gain in w is small but certain; without it (k₀ = 0) it is large.
TEST(RcmLaw, SingularityObjectiveEndsALongPivotingRunWithAHigherManipulabilityAndTheSameToolMotion) {
  constexpr double kXcTol = 2e-6;  // max ‖x_c‖ of each run [m] (without the objective: 0.3 µm)
  constexpr double kVuTol = 2e-4;  // max |achieved v_u with − without| per axis [m/s, rad/s] (of 0.01 .. 0.3)
  struct Case {
    double null_space_gain;  // k₀ of both runs [rad²/s]
    double min_gain;         // w_end with / w_end without at least [-]
  };
  for (const char* arm : {"iiwa14.yaml", "panda.yaml"}) {
    for (const Case c : {Case{5.0, 1.001}, Case{0.0, 1.1}}) {
      const Kinematics kin(load_arm_model(arm_path(arm)));
      const JointVector q0 = degrees({20, 40, 50, -80, -30, 60, 10})(kin);  // elbow swung out, tool down-ish
      ArmFrames frames;
      ASSERT_EQ(kin.forward(q0, frames), Status::kOk);
      const Eigen::Vector3d incision = incision_behind_tip(frames, 0.05, Eigen::Vector3d::Zero());
      const RcmOptions on = self_motion_gains(c.null_space_gain, RcmOptions{}.manipulability_gain);  // the default k_m
      const RcmOptions off = self_motion_gains(c.null_space_gain, 0.0);
      const PivotResult with = pivot_and_insert(kin, RcmLaw(kin.model(), on), q0, incision);
      const PivotResult without = pivot_and_insert(kin, RcmLaw(kin.model(), off), q0, incision);
      double vu_error = 0.0;
      for (std::size_t k = 0; k < with.achieved.size(); ++k) {
        vu_error = std::max(vu_error, (with.achieved[k] - without.achieved[k]).cwiseAbs().maxCoeff());
      }
      std::cout << arm << " k0 = " << c.null_space_gain << ": manipulability start " << with.w_start << ", end "
                << with.w_end << " with k_m = " << on.manipulability_gain << " vs " << without.w_end
                << " without (+" << 100.0 * (with.w_end / without.w_end - 1.0) << " %); max |x_c| "
                << with.max_x_c_norm << " vs " << without.max_x_c_norm << " m; max achieved v_u difference "
                << vu_error << "; min task scale " << with.min_task_scale << " vs " << without.min_task_scale
                << "\n";
      EXPECT_GT(with.w_end, c.min_gain * without.w_end) << arm << " k0 " << c.null_space_gain;
      EXPECT_LT(with.max_x_c_norm, kXcTol) << arm;
      EXPECT_LT(without.max_x_c_norm, kXcTol) << arm;
      EXPECT_LT(vu_error, kVuTol) << arm;
      EXPECT_EQ(with.min_task_scale, 1.0) << arm;
    }
  }
}

TEST(RcmLaw, SingularityObjectiveLeavesSixJointArmsUnchanged) {
  std::mt19937 rng(23);
  for (const char* name : {"lab_arm.yaml", "report_arm.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(name)));
    const RcmLaw with(kin.model(), self_motion_gains(5.0, 10.0));
    const RcmLaw without(kin.model(), self_motion_gains(5.0, 0.0));
    for (int trial = 0; trial < 10; ++trial) {
      const ArmAt at(name, [&](const Kinematics& k) { return random_q(k.model(), rng, 0.2); });
      const RcmInput input = input_at(at, 0.05, Eigen::Vector3d(0.001, 0, 0), Eigen::Vector4d(0.01, 0.1, 0.1, 0.1));
      RcmOutput a, b;
      with.step(at.frames, at.jacobian, input, a);
      without.step(at.frames, at.jacobian, input, b);
      EXPECT_EQ(a.joint_velocity, b.joint_velocity) << name;
    }
  }
}

#if TROCAR_COUNT_ALLOCATIONS
TEST(RcmLaw, StepDoesNotAllocate) {
  for (const char* name : {"lab_arm.yaml", "iiwa14.yaml"}) {
    std::mt19937 rng(15);
    const ArmAt at(name, [&](const Kinematics& kin) { return random_q(kin.model(), rng); });
    const auto& [kin, law, q, frames, jacobian] = at;
    const RcmInput input = input_at(at, 0.05, Eigen::Vector3d(0.001, 0, 0), Eigen::Vector4d(0.01, 0.1, 0.1, 0.1));
    RcmOutput output;
    // The counter itself works: a heap matrix is seen.
    g_allocations = 0;
    g_counting = true;
    const Eigen::MatrixXd heap = Eigen::MatrixXd::Random(20, 20);
    g_sink = heap.sum();
    g_counting = false;
    EXPECT_GT(g_allocations.load(), 0);
    g_allocations = 0;
    g_counting = true;
    law.step(frames, jacobian, input, output);
    g_counting = false;
    EXPECT_EQ(g_allocations.load(), 0) << name;
  }
}
#endif

}  // namespace
}  // namespace trocar
