#include "trocar/pose_ik.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "trocar/error.hpp"

#include "allocation_counter.hpp"

namespace trocar {
namespace {

constexpr double kPositionTol = 1e-5;     // the benchmark protocol's position tolerance [m]
constexpr double kRotationTol = 1e-5;     // the benchmark protocol's rotation tolerance [rad]
constexpr double kCheckSlack = 1e-9;      // rounding between the solver's and the test's error [m, rad]
constexpr double kMinSuccessRate = 0.99;  // asserted; measured 100 % on 10,000 poses per arm
// The tests judge results, not speed: an iteration cap instead of the time limit makes every result
// independent of the machine's load.
constexpr int kTestIterations = 20000;
constexpr double kTestTimeLimit = 60.0;  // [s]

PoseIkOptions test_options() {
  PoseIkOptions options;
  options.time_limit = kTestTimeLimit;
  options.max_iterations = kTestIterations;
  options.clearance_time_limit = kTestTimeLimit;
  return options;
}

// The report's experiment: tool tip at the ring centre, tool axis (z) along the ring axis +x.
Pose report_target() {
  Pose target = Pose::Identity();
  target.translation() = Eigen::Vector3d(0.1444, -0.10653, 0.15187);
  Eigen::Matrix3d r_c;
  r_c << 0, 0, 1, 0, 1, 0, -1, 0, 0;
  target.linear() = r_c;
  return target;
}

class PoseIkOnEachArm : public ::testing::TestWithParam<const char*> {
 protected:
  PoseIkOnEachArm() : ik(load_arm_model(arm_path(GetParam())), test_options()), kin(ik.kinematics()) {}

  //! Tool poses of `count` configurations drawn uniformly inside the limits with generator `seed`.
  std::vector<Pose> reachable_poses(unsigned seed, int count) const {
    std::mt19937 rng(seed);
    std::vector<Pose> poses;
    for (int k = 0; k < count; ++k) poses.push_back(tool_pose(kin, random_q(kin.model(), rng)));
    return poses;
  }

  const PoseIk ik;
  const Kinematics& kin;
};

TEST_P(PoseIkOnEachArm, ForwardKinematicsOfTheSolutionReproducesRandomReachablePoses) {
  const std::vector<Pose> targets = reachable_poses(2024, case_count(300));
  const int cases = static_cast<int>(targets.size());
  int solved = 0;
  PoseIkResult result;
  for (int k = 0; k < cases; ++k) {
    const Pose& target = targets[static_cast<std::size_t>(k)];
    ik.solve(target, result);
    ASSERT_NE(result.status, Status::kInvalidInput);
    ASSERT_TRUE(kin.model().within_limits(result.q)) << "case " << k;
    if (!result.ok) continue;
    ++solved;
    EXPECT_EQ(result.status, Status::kOk);
    const Pose reached = tool_pose(kin, result.q);
    EXPECT_LE((reached.translation() - target.translation()).norm(), kPositionTol + kCheckSlack) << "case " << k;
    EXPECT_LE(rotation_angle(reached.linear(), target.linear()), kRotationTol + kCheckSlack) << "case " << k;
    EXPECT_LE(result.position_error, kPositionTol);
    EXPECT_LE(result.rotation_error, kRotationTol);
  }
  EXPECT_GE(solved, kMinSuccessRate * cases) << solved << " of " << cases << " solved";
}

TEST_P(PoseIkOnEachArm, AxisOnlySolutionPutsTheTipAndToolAxisOnTargetWithAnyRoll) {
  int solved = 0;
  PoseIkResult result;
  const std::vector<Pose> poses = reachable_poses(77, case_count(100));
  for (const Pose& pose : poses) {
    const AxisTarget target{pose.translation(), pose.linear().col(2)};
    ik.solve_axis(target, result);
    ASSERT_TRUE(kin.model().within_limits(result.q));
    if (!result.ok) continue;
    ++solved;
    const Pose reached = tool_pose(kin, result.q);
    EXPECT_LE((reached.translation() - target.position).norm(), kPositionTol + kCheckSlack);
    const Eigen::Vector3d z = reached.linear().col(2);
    EXPECT_LE(std::atan2(z.cross(target.axis).norm(), z.dot(target.axis)), kRotationTol + kCheckSlack);
  }
  EXPECT_GE(solved, kMinSuccessRate * poses.size()) << solved << " of " << poses.size() << " solved";
}

INSTANTIATE_TEST_SUITE_P(Arms, PoseIkOnEachArm, ::testing::Values("panda.yaml", "iiwa14.yaml", "lab_arm.yaml"),
                         [](const auto& param_info) {
                           std::string name = param_info.param;
                           return name.substr(0, name.find('.'));
                         });

TEST(PoseIk, ReportTargetIsUnreachableOnTheReportArmAndTheBestResidualIsReturned) {
  // Wrist centre = tip − 12 cm · x is 11.15 cm from the shoulder; with a2 = 0 it can be at most
  // d4 = 8 cm away, so the tip misses by at least 3.15 cm unless the tool axis tilts.
  PoseIkOptions options;  // the protocol's 5 ms
  const PoseIk ik(load_arm_model(arm_path("report_arm.yaml")), options);
  PoseIkResult result;
  EXPECT_EQ(ik.solve(report_target(), result), Status::kNotConverged);
  EXPECT_FALSE(result.ok);
  EXPECT_TRUE(ik.kinematics().model().within_limits(result.q));
  EXPECT_TRUE(std::isfinite(result.position_error));
  EXPECT_TRUE(std::isfinite(result.rotation_error));
  EXPECT_GT(std::max(result.position_error, result.rotation_error), 100 * kPositionTol);
  // The reported residual belongs to the returned configuration.
  const Pose reached = tool_pose(ik.kinematics(), result.q);
  EXPECT_NEAR((reached.translation() - report_target().translation()).norm(), result.position_error, 1e-12);

  // Free roll does not help: the wrist centre only depends on the tip and the axis.
  ik.solve_axis({report_target().translation(), Eigen::Vector3d::UnitX()}, result);
  EXPECT_FALSE(result.ok);
  EXPECT_EQ(result.status, Status::kNotConverged);
}

TEST(PoseIk, ReportTargetIsOutsideTheLabArmsJointLimitsNotOutsideItsReach) {
  // The report's ring axis (+x) cannot be reached inside the printed limits by the lab arm (see
  // config/scenarios/report.yaml). With every limit opened to ±180° the solver reaches it, at a
  // configuration outside the printed limits: the limits, not the solver, are what fails.
  ArmModel model = load_arm_model(arm_path("lab_arm.yaml"));
  const ArmModel printed = model;
  PoseIkResult result;
  {
    const PoseIk ik(model, test_options());
    ik.solve_axis({report_target().translation(), Eigen::Vector3d::UnitX()}, result);
    EXPECT_FALSE(result.ok);
    EXPECT_GT(std::max(result.position_error, result.rotation_error), 100 * kPositionTol);
  }
  for (auto& joint : model.joints) {
    joint.q_min = -std::numbers::pi;
    joint.q_max = std::numbers::pi;
  }
  const PoseIk opened(model, test_options());
  opened.solve_axis({report_target().translation(), Eigen::Vector3d::UnitX()}, result);
  ASSERT_TRUE(result.ok);
  EXPECT_FALSE(printed.within_limits(result.q));
}

// The scenario's incision (config/scenarios/report.yaml): the report's ring centre, its axis turned to
// Rz(−40°) Ry(35°) R_report, i.e. a_c = (0.6275, −0.5265, −0.5736).
Ring scenario_ring() {
  Ring ring;
  ring.center = report_target().translation();
  ring.rotation << -0.439385042, 0.642787610, 0.627506872, 0.368687826, 0.766044443, -0.526540785, -0.819152044, 0.0,
      -0.573576436;
  ring.radius = 0.045;
  ring.tube_radius = 0.001;
  return ring;
}

TEST(PoseIk, ScenarioIncisionIsReachableOnTheLabArmWithJointMarginWhenTheRollIsFree) {
  // Measured 18.6° of joint margin from the mid-range seed. (The full pose with the tool's x, y
  // axes on n_c, s_c is out of reach: it would need q6 past 180°; only the axis matters here.)
  constexpr double kMinJointMargin = 10 * kDeg;
  const PoseIk ik(load_arm_model(arm_path("lab_arm.yaml")), test_options());
  const Ring ring = scenario_ring();
  PoseIkResult result;
  ASSERT_EQ(ik.solve_axis({ring.center, ring.rotation.col(2)}, result), Status::kOk);
  EXPECT_GE(min_joint_margin(ik.kinematics().model(), result.q), kMinJointMargin);
  const Pose reached = tool_pose(ik.kinematics(), result.q);
  EXPECT_LE((reached.translation() - ring.center).norm(), kPositionTol + kCheckSlack);
  EXPECT_LE(std::acos(std::min(1.0, reached.linear().col(2).dot(ring.rotation.col(2)))), kRotationTol + kCheckSlack);
}

TEST(PoseIk, NonFiniteTargetOrBadSeedIsInvalidInput) {
  const PoseIk ik(load_arm_model(arm_path("panda.yaml")));
  PoseIkResult result;
  Pose target = report_target();
  target.translation().y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(ik.solve(target, result), Status::kInvalidInput);
  EXPECT_FALSE(result.ok);
  EXPECT_EQ(
      ik.solve_axis({Eigen::Vector3d(0.3, std::numeric_limits<double>::quiet_NaN(), 0.4), Eigen::Vector3d::UnitZ()},
                    result),
      Status::kInvalidInput);
  EXPECT_EQ(ik.solve_axis({Eigen::Vector3d(0.3, 0, 0.4), Eigen::Vector3d::Zero()}, result), Status::kInvalidInput);
  Pose not_a_rotation = report_target();
  not_a_rotation.linear() *= 2.0;
  EXPECT_EQ(ik.solve(not_a_rotation, result), Status::kInvalidInput);
  EXPECT_EQ(ik.solve(report_target(), JointVector::Zero(6), result), Status::kInvalidInput);
  JointVector nan_seed = ik.kinematics().model().mid_range();
  nan_seed[3] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(ik.solve(report_target(), nan_seed, result), Status::kInvalidInput);
}

TEST(PoseIk, SeedAtTheSolutionConvergesWithoutIterating) {
  const PoseIk ik(load_arm_model(arm_path("iiwa14.yaml")));
  std::mt19937 rng(9);
  const JointVector q = random_q(ik.kinematics().model(), rng);
  PoseIkResult result;
  ASSERT_EQ(ik.solve(tool_pose(ik.kinematics(), q), q, result), Status::kOk);
  EXPECT_EQ(result.iterations, 0);
  EXPECT_EQ(result.restarts, 0);
  EXPECT_EQ(result.q, q);
}

TEST(PoseIk, SameTargetGivesTheSameAnswer) {
  const PoseIk ik(load_arm_model(arm_path("panda.yaml")), test_options());
  std::mt19937 rng(10);
  for (int k = 0; k < 20; ++k) {
    const Pose target = tool_pose(ik.kinematics(), random_q(ik.kinematics().model(), rng));
    PoseIkResult first;
    PoseIkResult second;
    ik.solve(target, first);
    ik.solve(target, second);
    EXPECT_EQ(first.q, second.q);
    EXPECT_EQ(first.iterations, second.iterations);
  }
}

TEST(PoseIk, IterationCapStopsTheSearch) {
  PoseIkOptions options;
  options.max_iterations = 3;
  const PoseIk ik(load_arm_model(arm_path("report_arm.yaml")), options);
  PoseIkResult result;
  EXPECT_EQ(ik.solve(report_target(), result), Status::kNotConverged);
  EXPECT_EQ(result.iterations, 3);
}

TEST(PoseIk, InvalidOptionsThrowNamingTheField) {
  PoseIkOptions options;
  options.time_limit = -1.0;
  try {
    const PoseIk ik(load_arm_model(arm_path("panda.yaml")), options);
    FAIL() << "expected InvalidArgument";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("pose_ik: option time_limit = -1"), std::string::npos) << e.what();
  }
  options = PoseIkOptions{};
  options.rotation_tolerance = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(options.validate(), InvalidArgument);
}

#if TROCAR_COUNT_ALLOCATIONS
TEST(PoseIk, SolveDoesNotAllocate) {
  const PoseIk ik(load_arm_model(arm_path("panda.yaml")), test_options());
  std::mt19937 rng(4);
  constexpr int kTargets = 50;
  std::vector<Pose> targets;
  targets.reserve(kTargets + 1);
  for (int k = 0; k < kTargets; ++k)
    targets.push_back(tool_pose(ik.kinematics(), random_q(ik.kinematics().model(), rng)));
  targets.push_back(report_target());  // unreachable: runs restarts until the time limit
  PoseIkResult result;
  g_allocations = 0;
  g_counting = true;
  for (const Pose& target : targets) {
    ik.solve(target, result);
    ik.solve_axis({target.translation(), target.linear().col(2)}, result);
  }
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
}
#endif

ArmClearance clearance_at(const Kinematics& kin, const Ring& ring, const JointVector& q) {
  ArmFrames frames;
  ArmCapsules capsules;
  kin.forward(q, frames);
  kin.capsules(frames, capsules);
  ArmClearance clearance;
  EXPECT_EQ(arm_clearance(capsules, ring, clearance), Status::kOk);
  return clearance;
}

TEST(PoseIk, ClearanceConstrainedSolveMovesTheElbowOffARingThatTheFastAnswerTouches) {
  // Panda: the fast solver's answer for a pose, then a ring whose tube passes through that answer's
  // elbow; the constrained solve must keep the pose and use the self-motion to clear the ring.
  const PoseIk ik(load_arm_model(arm_path("panda.yaml")), test_options());
  const Kinematics& kin = ik.kinematics();
  constexpr double kMargin = 0.01;  // [m]
  JointVector q_pose(7);
  q_pose << 0.3, 0.4, -0.2, -1.8, 0.3, 1.9, 0.5;
  const Pose target = tool_pose(kin, q_pose);
  PoseIkResult fast;
  ASSERT_TRUE(ik.solve(target, fast) == Status::kOk);
  ArmFrames frames;
  kin.forward(fast.q, frames);
  const Eigen::Vector3d elbow = frames.frames[4].translation();
  Ring ring;
  ring.radius = 0.10;
  ring.tube_radius = 0.01;
  ring.center = elbow + Eigen::Vector3d(0, 0, ring.radius);  // the ring's core circle runs through the elbow
  ASSERT_LT(clearance_at(kin, ring, fast.q).clearance, 0.0);

  ClearanceIkResult result;
  ASSERT_EQ(ik.solve_with_clearance(target, ring, kMargin, 8, result), Status::kOk);
  EXPECT_TRUE(result.ok);
  EXPECT_GE(result.clearance, kMargin);
  EXPECT_GE(clearance_at(kin, ring, result.q).clearance, kMargin);
  EXPECT_NEAR(clearance_at(kin, ring, result.q).clearance, result.clearance, 1e-12);
  EXPECT_TRUE(kin.model().within_limits(result.q));
  const Pose reached = tool_pose(kin, result.q);
  EXPECT_LE((reached.translation() - target.translation()).norm(), kPositionTol + kCheckSlack);
  EXPECT_LE(rotation_angle(reached.linear(), target.linear()), kRotationTol + kCheckSlack);

  // The same with the roll about the tool axis left free.
  const AxisTarget axis_target{target.translation(), target.linear().col(2)};
  ASSERT_EQ(ik.solve_axis_with_clearance(axis_target, ring, kMargin, 8, result), Status::kOk);
  EXPECT_GE(clearance_at(kin, ring, result.q).clearance, kMargin);
  const Pose axis_reached = tool_pose(kin, result.q);
  EXPECT_LE((axis_reached.translation() - target.translation()).norm(), kPositionTol + kCheckSlack);
  EXPECT_LE(std::acos(std::min(1.0, axis_reached.linear().col(2).dot(axis_target.axis))), kRotationTol + kCheckSlack);
}

TEST(PoseIk, AxisApproachThroughARingKeepsEveryLinkClearOfIt) {
  // The planner's use: tool tip at the ring centre, tool along the ring axis, roll free, on poses
  // the lab arm can reach.
  const PoseIk ik(load_arm_model(arm_path("lab_arm.yaml")), test_options());
  const Kinematics& kin = ik.kinematics();
  constexpr double kMargin = 0.005;  // [m]
  std::mt19937 rng(31);
  const int cases = case_count(10);
  int solved = 0;
  for (int k = 0; k < cases; ++k) {
    const Pose pose = tool_pose(kin, random_q(kin.model(), rng));
    Ring ring;
    ring.center = pose.translation();
    ring.rotation = pose.linear();
    ring.radius = 0.045;
    ring.tube_radius = 0.005;
    ClearanceIkResult result;
    ik.solve_axis_with_clearance({pose.translation(), pose.linear().col(2)}, ring, kMargin, 8, result);
    ASSERT_NE(result.status, Status::kInvalidInput);
    ASSERT_TRUE(kin.model().within_limits(result.q));
    if (!result.ok) continue;
    ++solved;
    EXPECT_GE(result.clearance, kMargin);
    EXPECT_GE(clearance_at(kin, ring, result.q).clearance, kMargin);
    const Pose reached = tool_pose(kin, result.q);
    EXPECT_LE((reached.translation() - pose.translation()).norm(), kPositionTol + kCheckSlack);
  }
  // Some random poses put a link through the ring whatever the roll; most do not.
  EXPECT_GE(solved, cases / 2) << solved << " of " << cases;
}

TEST(PoseIk, ScenarioApproachPoseKeepsTheArmClearOfTheRing) {
  constexpr double kMargin = 0.005;  // the scenario's clearance_margin [m]
  const PoseIk ik(load_arm_model(arm_path("lab_arm.yaml")), test_options());
  const Ring ring = scenario_ring();
  ClearanceIkResult result;
  ASSERT_EQ(ik.solve_axis_with_clearance({ring.center, ring.rotation.col(2)}, ring, kMargin, 8, result), Status::kOk);
  EXPECT_GE(result.clearance, kMargin);
  EXPECT_GE(clearance_at(ik.kinematics(), ring, result.q).clearance, kMargin);
  EXPECT_TRUE(ik.kinematics().model().within_limits(result.q));
}

TEST(PoseIk, ClearanceSolveReportsTheUnreachableReportTarget) {
  PoseIkOptions options;
  options.clearance_time_limit = 0.2;
  const PoseIk ik(load_arm_model(arm_path("report_arm.yaml")), options);
  Ring ring;
  ring.center = report_target().translation();
  ring.rotation = report_target().linear();
  ring.radius = 0.045;
  ring.tube_radius = 0.005;
  ClearanceIkResult result;
  EXPECT_EQ(ik.solve_axis_with_clearance({ring.center, ring.rotation.col(2)}, ring, 0.005, 2, result),
            Status::kNotConverged);
  EXPECT_FALSE(result.ok);
  EXPECT_GT(result.position_error, 100 * kPositionTol);
  EXPECT_TRUE(ik.kinematics().model().within_limits(result.q));
  EXPECT_TRUE(std::isfinite(result.clearance));
}

TEST(PoseIk, ClearanceSolveRejectsNonFiniteInput) {
  const PoseIk ik(load_arm_model(arm_path("lab_arm.yaml")));
  Ring ring;
  ring.center = report_target().translation();
  ring.rotation = report_target().linear();
  ring.radius = 0.045;
  ring.tube_radius = 0.005;
  Pose target = report_target();
  target.translation().z() = std::numeric_limits<double>::quiet_NaN();
  ClearanceIkResult result;
  EXPECT_EQ(ik.solve_with_clearance(target, ring, 0.005, 2, result), Status::kInvalidInput);
  EXPECT_EQ(ik.solve_with_clearance(report_target(), ring, std::numeric_limits<double>::quiet_NaN(), 2, result),
            Status::kInvalidInput);
  EXPECT_EQ(ik.solve_with_clearance(report_target(), ring, 0.005, 0, result), Status::kInvalidInput);
  Ring bad_ring = ring;
  bad_ring.radius = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(ik.solve_axis_with_clearance({ring.center, Eigen::Vector3d::UnitX()}, bad_ring, 0.005, 2, result),
            Status::kInvalidInput);
  EXPECT_FALSE(result.ok);
}
}  // namespace
}  // namespace trocar
