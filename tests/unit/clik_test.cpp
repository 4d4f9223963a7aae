#include "trocar/clik.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

#include "trocar/decompositions.hpp"  // instantiated once
#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <random>
#include <string>

#include "trocar/error.hpp"

#include "allocation_counter.hpp"

namespace trocar {
namespace {

constexpr double kExactTol = 1e-12;      // identities that hold to rounding
constexpr double kPositionTol = 1e-5;    // solve_clik()'s default position tolerance [m]
constexpr double kRotationTol = 1e-5;    // solve_clik()'s default rotation tolerance [rad]
constexpr double kSmallAngleTol = 1e-9;  // sin(θ/2) vs. the quaternion error, θ = 1e-3 [-]

TEST(Clik, QuaternionErrorVanishesForTheSameRotationWhicheverSignTheQuaternionHas) {
  std::mt19937 rng(3);
  for (int k = 0; k < case_count(50); ++k) {
    const Eigen::Quaterniond q = Eigen::Quaterniond::UnitRandom();
    EXPECT_LT(quaternion_error(q, q).norm(), kExactTol);
    const Eigen::Quaterniond negated(-q.w(), -q.x(), -q.y(), -q.z());
    EXPECT_LT(quaternion_error(negated, q).norm(), kExactTol);
  }
}

TEST(Clik, QuaternionErrorIsHalfAngleSineAboutTheRotationAxis) {
  // Q_d = rotation by θ about `axis` applied to Q_e: error = sin(θ/2) axis, in base coordinates.
  const Eigen::Vector3d axis = Eigen::Vector3d(1, -2, 0.5).normalized();
  const Eigen::Quaterniond actual(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, 0.1, 1).normalized()));
  for (double theta : {1e-3, 0.5, 3.0}) {
    const Eigen::Quaterniond desired = Eigen::Quaterniond(Eigen::AngleAxisd(theta, axis)) * actual;
    const Eigen::Vector3d error = quaternion_error(desired, actual);
    EXPECT_TRUE(error.isApprox(std::sin(theta / 2) * axis, kSmallAngleTol)) << "theta " << theta;
  }
}

TEST(Clik, StepAtTheTargetSeesZeroErrorAndLeavesTheArmWhereItIs) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  std::mt19937 rng(11);
  ClikOptions options;
  for (int k = 0; k < case_count(50); ++k) {
    JointVector q = random_q(kin.model(), rng, 5 * kDeg);
    const JointVector before = q;
    ClikStepInfo info;
    clik_step(kin, tool_pose(kin, q), options, q, info);
    EXPECT_LT(info.error.norm(), kExactTol);
    EXPECT_LT(info.rotation_error, kExactTol);
    EXPECT_LT((q - before).norm(), kExactTol);
  }
}

TEST(Clik, ConvergesOnReachableTargetsOnTheLabArm) {
  // CLIK is local: from a start near a well-conditioned target it converges; near the wrist
  // singularity (slow, damped) or where the path runs into a limit (the report's slow orientation
  // gains let the position converge first) it may not, which PoseIk's restarts handle.
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  std::mt19937 rng(5);
  constexpr double kPerturbation = 0.1;    // start this far from the target configuration, per joint [rad]
  constexpr double kMinSigma = 0.005;      // targets at least this far from singular [-]
  constexpr double kMinSuccessRate = 0.9;  // measured 98 % over 400 cases
  std::uniform_real_distribution<double> offset(-kPerturbation, kPerturbation);
  const int cases = case_count(30);
  int converged = 0;
  for (int k = 0; k < cases; ++k) {
    JointVector q_target;
    for (;;) {
      q_target = random_q(kin.model(), rng, 10 * kDeg);
      ArmFrames frames;
      kin.forward(q_target, frames);
      Jacobian jacobian;
      kin.jacobian(frames, jacobian);
      if (Eigen::JacobiSVD<Jacobian>(jacobian).singularValues()[5] >= kMinSigma) break;
    }
    JointVector q0 = q_target;
    for (int i = 0; i < q0.size(); ++i) {
      const auto& joint = kin.model().joints[static_cast<std::size_t>(i)];
      q0[i] = std::clamp(q0[i] + offset(rng), joint.q_min, joint.q_max);
    }
    const Pose target = tool_pose(kin, q_target);
    const ClikResult result = solve_clik(kin, target, q0);
    EXPECT_TRUE(kin.model().within_limits(result.q));
    if (result.status != Status::kOk) continue;
    ++converged;
    const Pose reached = tool_pose(kin, result.q);
    EXPECT_LE((reached.translation() - target.translation()).norm(), kPositionTol);
    EXPECT_LE(rotation_angle(reached.linear(), target.linear()), kRotationTol);
    EXPECT_LE(result.position_error, kPositionTol);
    EXPECT_LE(result.rotation_error, kRotationTol);
    EXPECT_GT(result.iterations, 0);
  }
  EXPECT_GE(converged, kMinSuccessRate * cases) << converged << " of " << cases << " converged";
}

TEST(Clik, ReachesAWellConditionedTargetFromTheReportsStartConfiguration) {
  // From the report's q0 = [5, 75, 20, 45, −30, 45]° to a nearby pose on the lab arm.
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  JointVector q0(6);
  q0 << 5 * kDeg, 75 * kDeg, 20 * kDeg, 45 * kDeg, -30 * kDeg, 45 * kDeg;
  JointVector q_target(6);
  q_target << 20 * kDeg, 60 * kDeg, 40 * kDeg, 30 * kDeg, -45 * kDeg, 60 * kDeg;
  const Pose target = tool_pose(kin, q_target);
  const ClikResult result = solve_clik(kin, target, q0);
  ASSERT_EQ(result.status, Status::kOk);
  EXPECT_LE(result.position_error, kPositionTol);
  EXPECT_LE(result.rotation_error, kRotationTol);
  EXPECT_LT((result.q - q_target).norm(), 1e-3);
}

TEST(Clik, NeverLeavesTheJointLimitsWhenTheTargetNeedsAJointBeyondThem) {
  // The target's configuration has joint 2 at −30° (limit 0°) and joint 5 at 50° (limit 30°).
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  JointVector q_outside(6);
  q_outside << 10 * kDeg, -30 * kDeg, 60 * kDeg, 20 * kDeg, 50 * kDeg, 90 * kDeg;
  const Pose target = tool_pose(kin, q_outside);
  JointVector q(6);
  q << 0, 20 * kDeg, 60 * kDeg, 0, 0, 90 * kDeg;
  ClikOptions options;
  ClikStepInfo info;
  bool held_or_clamped = false;
  constexpr int kSteps = 3000;
  for (int k = 0; k < kSteps; ++k) {
    const Status status = clik_step(kin, target, options, q, info);
    ASSERT_NE(status, Status::kInvalidInput);
    ASSERT_TRUE(kin.model().within_limits(q)) << "step " << k;
    held_or_clamped = held_or_clamped || info.blocked_joints > 0 || info.clamped;
  }
  EXPECT_TRUE(held_or_clamped);
  const ClikResult result = solve_clik(kin, target, q);
  EXPECT_NE(result.status, Status::kOk);
  EXPECT_TRUE(kin.model().within_limits(result.q));
}

TEST(Clik, JointOnItsLimitIsHeldWhenTheStepWouldPushItOut) {
  // Joint 6 (the roll about the tool axis) sits on its lower limit 0° and the target is rolled to
  // −20°: only joint 6 can deliver that roll, so it is held and the others do what they can.
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  JointVector q(6);
  q << 10 * kDeg, 50 * kDeg, 45 * kDeg, 20 * kDeg, -45 * kDeg, 0;
  JointVector q_outside = q;
  q_outside[5] = -20 * kDeg;
  const Pose target = tool_pose(kin, q_outside);
  ClikOptions options;
  options.gains.setOnes();  // the report's uneven orientation gains would turn the commanded rotation
  ClikStepInfo info;
  EXPECT_EQ(clik_step(kin, target, options, q, info), Status::kLimitReached);
  EXPECT_EQ(info.blocked_joints, 1);
  EXPECT_EQ(q[5], 0.0);
  EXPECT_EQ(info.qdot[5], 0.0);
  EXPECT_GT(info.qdot.norm(), 0.0);
}

TEST(Clik, DampedLeastSquaresStaysFiniteAtASingularConfiguration) {
  // lab_arm with q5 = 0 lines up the axes of joints 4 and 6 (wrist singularity); report_arm is
  // singular everywhere (a2 = 0 puts joints 2 and 3 on one axis). Also just off the singularity.
  for (const char* arm : {"lab_arm.yaml", "report_arm.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(arm)));
    for (double q5 : {0.0, 1e-9, 1e-4}) {
      JointVector q(6);
      q << 10 * kDeg, 40 * kDeg, 50 * kDeg, 0, q5, 90 * kDeg;
      JointVector q_target = q;
      q_target[3] += 0.2;  // a wrist rotation that the singular direction cannot deliver
      q_target[5] -= 0.3;
      q_target[1] += 0.1;
      const Pose target = tool_pose(kin, q_target);
      ClikOptions options;
      options.limit_velocity = false;  // judge the raw DLS rates
      ClikStepInfo info;
      const Status status = clik_step(kin, target, options, q, info);
      SCOPED_TRACE(std::string(arm) + " q5 = " + std::to_string(q5));
      EXPECT_EQ(status, Status::kSingular);
      EXPECT_LT(info.min_singular_value, options.singular_threshold);
      EXPECT_GT(info.damping, 0.0);
      ASSERT_TRUE(info.qdot.allFinite());
      ASSERT_TRUE(q.allFinite());
      // σ/(σ² + λ²) ≤ 1/(2λ) on the damped directions and ≤ 1/ε on the others.
      const double gain_bound = std::max(1.0 / options.singular_threshold, 1.0 / (2.0 * info.damping));
      EXPECT_LE(info.qdot.norm(), gain_bound * options.gains.cwiseProduct(info.error).norm() * (1 + 1e-9));
    }
  }
}

TEST(Clik, RatesAreScaledToTheSpeedLimits) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  JointVector q(6);
  q << 0, 40 * kDeg, 50 * kDeg, 0, -20 * kDeg, 90 * kDeg;
  JointVector q_far = q;
  q_far[0] += 1.2;
  q_far[3] += 1.0;
  const Pose target = tool_pose(kin, q_far);
  ClikOptions options;
  options.gains.setConstant(10.0);
  ClikStepInfo info;
  clik_step(kin, target, options, q, info);
  EXPECT_TRUE(info.velocity_scaled);
  for (int i = 0; i < 6; ++i) {
    EXPECT_LE(std::abs(info.qdot[i]), kin.model().joints[static_cast<std::size_t>(i)].max_velocity * (1 + 1e-12));
  }
}

TEST(Clik, NonFiniteInputIsRejectedAndLeavesQUnchanged) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  JointVector q = kin.model().mid_range();
  const JointVector before = q;
  ClikOptions options;
  ClikStepInfo info;
  Pose target = tool_pose(kin, q);
  target.translation().x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(clik_step(kin, target, options, q, info), Status::kInvalidInput);
  EXPECT_EQ(q, before);
  JointVector q_nan = q;
  q_nan[2] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(clik_step(kin, tool_pose(kin, before), options, q_nan, info), Status::kInvalidInput);
  JointVector wrong_size = JointVector::Zero(5);
  EXPECT_EQ(clik_step(kin, tool_pose(kin, before), options, wrong_size, info), Status::kInvalidInput);
  EXPECT_EQ(solve_clik(kin, target, before).status, Status::kInvalidInput);
}

TEST(Clik, InvalidOptionsThrowNamingTheField) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  const Pose target = tool_pose(kin, kin.model().mid_range());
  ClikOptions options;
  options.dt = 0.0;
  try {
    solve_clik(kin, target, kin.model().mid_range(), options);
    FAIL() << "expected InvalidArgument";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("clik: option dt = 0"), std::string::npos) << e.what();
  }
  options = ClikOptions{};
  options.gains[0] = 30.0;  // 30 × 0.1 s ≥ 2: the Euler integration would diverge
  EXPECT_THROW(options.validate(), InvalidArgument);
}

#if TROCAR_COUNT_ALLOCATIONS
TEST(Clik, StepDoesNotAllocate) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  JointVector q(6);
  q << 10 * kDeg, 40 * kDeg, 50 * kDeg, 0, 0, 0;  // singular and on joint 6's limit: every branch
  JointVector q_target = q;
  q_target[0] += 0.3;
  q_target[5] -= 0.3;
  const Pose target = tool_pose(kin, q_target);
  const ClikOptions options;
  ClikStepInfo info;
  g_allocations = 0;
  g_counting = true;
  for (int k = 0; k < 100; ++k) clik_step(kin, target, options, q, info);
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
}
#endif

}  // namespace
}  // namespace trocar
