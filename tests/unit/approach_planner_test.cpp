#include "trocar/approach_planner.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <string>

#include "test_support.hpp"
#include "trocar/error.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/validation.hpp"

namespace trocar {
namespace {

constexpr double kGoalTol = 1e-6;        // the bound on the approach pose error [m] / [rad]
constexpr double kSpeedTol = 1e-9;       // plan slopes may reach the speed bound, not exceed it [rad/s]

struct Fixture {
  Scenario scenario = load_scenario(std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml");
  Kinematics kin{load_arm_model(scenario.arm_path)};
  Ring ring = make_ring(scenario.incision);
  ApproachPlanner planner = ApproachPlanner::for_scenario(kin, scenario);
  ApproachSettings settings = planner.settings();
};

// Every property the controller and the safety monitor rely on.
void expect_valid_trajectory(const ApproachPlanner& planner, const ApproachPlan& plan) {
  const JointTrajectory& t = plan.trajectory;
  const ArmModel& model = planner.kinematics().model();
  const ApproachSettings& s = planner.settings();
  ASSERT_GE(t.size(), 2);
  ASSERT_LE(t.size(), plan_t::MAX_POINTS);
  EXPECT_EQ(t.time.front(), 0.0);
  EXPECT_TRUE(t.position.front().isApprox(plan.start, 1e-12));
  EXPECT_TRUE(t.position.back() == plan.goal);  // exactly: the controller holds this point
  EXPECT_EQ(t.velocity.front().cwiseAbs().maxCoeff(), 0.0);  // smooth start and stop
  EXPECT_EQ(t.velocity.back().cwiseAbs().maxCoeff(), 0.0);
  for (int k = 0; k < t.size(); ++k) {
    const auto i = static_cast<std::size_t>(k);
    EXPECT_TRUE(model.within_limits(t.position[i])) << "point " << k;
    EXPECT_GE(planner.clearance(t.position[i]), s.clearance_margin) << "point " << k;
    if (k == 0) continue;
    ASSERT_GT(t.time[i], t.time[i - 1]) << "point " << k;
    // The controller interpolates linearly: every segment's clearance and slope count.
    EXPECT_GE(planner.segment_clearance(t.position[i - 1], t.position[i]), s.clearance_margin) << "segment " << k;
    const JointVector slope = (t.position[i] - t.position[i - 1]) / (t.time[i] - t.time[i - 1]);
    for (int j = 0; j < model.dof(); ++j) {
      EXPECT_LE(std::abs(slope[j]), s.velocity_fraction * model.joints[static_cast<std::size_t>(j)].max_velocity + kSpeedTol)
          << "segment " << k << " joint " << j;
    }
  }
}

TEST(ApproachPlanner, ReportStartReachesTheRingCentreAlongTheAxisWithinAMicrometre) {
  Fixture f;
  const ApproachPlan plan = f.planner.plan(f.scenario.start, f.scenario.runs);
  ASSERT_TRUE(plan.ok) << plan.failure;
  EXPECT_LT(plan.position_error, kGoalTol);
  EXPECT_LT(plan.rotation_error, kGoalTol);
  Pose tip;
  f.kin.tool_pose(plan.goal, tip);
  EXPECT_LT((tip.translation() - f.ring.center).norm(), kGoalTol);
  EXPECT_GT(tip.linear().col(2).dot(f.ring.rotation.col(2)), 1.0 - kGoalTol);
  // The stand-off is on the axis, standoff before the centre.
  f.kin.tool_pose(plan.standoff, tip);
  const Eigen::Vector3d expected = f.ring.center - f.scenario.standoff * f.ring.rotation.col(2);
  EXPECT_LT((tip.translation() - expected).norm(), kGoalTol);
  EXPECT_GE(plan.min_clearance, f.scenario.clearance_margin);
}

TEST(ApproachPlanner, EveryPlanSampleKeepsTheMarginTheLimitsAndTheSpeedBound) {
  Fixture f;
  const ApproachPlan plan = f.planner.plan(f.scenario.start);
  ASSERT_TRUE(plan.ok) << plan.failure;
  expect_valid_trajectory(f.planner, plan);
}

TEST(ApproachPlanner, PackedPlanPassesTheControllersPlanCheck) {
  Fixture f;
  const ApproachPlan plan = f.planner.plan(f.scenario.start);
  ASSERT_TRUE(plan.ok) << plan.failure;
  plan_t msg{};
  const auto n = static_cast<std::size_t>(plan.trajectory.size());
  const auto nj = static_cast<std::size_t>(f.kin.dof());
  msg.num_points = static_cast<int32_t>(n);
  msg.num_joints = static_cast<int32_t>(nj);
  msg.num_values = static_cast<int32_t>(n * nj);
  msg.time_from_start = plan.trajectory.time;
  for (std::size_t k = 0; k < n; ++k) {
    for (std::size_t j = 0; j < nj; ++j) {
      msg.positions.push_back(plan.trajectory.position[k][static_cast<int>(j)]);
      msg.velocities.push_back(plan.trajectory.velocity[k][static_cast<int>(j)]);
    }
  }
  const service::Verdict v = service::check_plan(msg, f.kin.model(), 1e-9);
  EXPECT_TRUE(v.ok()) << v.what();
  EXPECT_LT(msg.getEncodedSize(), 64 * 1024);
}

TEST(ApproachPlanner, RandomStartsGiveValidPlansOrAReason) {
  Fixture f;
  std::mt19937 rng(7);
  const int cases = test::case_count(6);
  int planned = 0;
  for (int c = 0; c < cases; ++c) {
    const JointVector start = test::random_q(f.kin.model(), rng, 2 * kDeg);
    const ApproachPlan plan = f.planner.plan(start);
    if (!plan.ok) {
      EXPECT_FALSE(plan.failure.empty());
      continue;
    }
    ++planned;
    EXPECT_LT(plan.position_error, kGoalTol);
    expect_valid_trajectory(f.planner, plan);
  }
  EXPECT_GT(planned, 0);
}

TEST(ApproachPlanner, AStartWhoseStraightPathCrossesTheRingTakesAViaPoint) {
  Fixture f;
  // Seeded random starts clear of the ring: some of them see every stand-off only through the ring.
  std::mt19937 rng(11);
  int via = 0;
  for (int c = 0; c < 40 && via == 0; ++c) {
    const JointVector start = test::random_q(f.kin.model(), rng, 2 * kDeg);
    if (f.planner.clearance(start) < f.settings.clearance_margin) continue;
    const ApproachPlan plan = f.planner.plan(start);
    if (!plan.ok || plan.route == "direct") continue;
    ++via;
    EXPECT_GT(plan.pieces.size(), 2u);  // start → via → stand-off, then the advance
    expect_valid_trajectory(f.planner, plan);
  }
  EXPECT_GT(via, 0) << "no random start needed a via point";
}

TEST(ApproachPlanner, ReportArmAsPrintedCannotReachTheReportRingAndSaysWhy) {
  const Scenario scenario = load_scenario(std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report_verbatim.yaml");
  const ApproachPlanner planner =
      ApproachPlanner::for_scenario(Kinematics(load_arm_model(scenario.arm_path)), scenario);
  const ApproachPlan plan = planner.plan(scenario.start);
  EXPECT_FALSE(plan.ok);
  EXPECT_NE(plan.failure.find("no approach pose"), std::string::npos) << plan.failure;
  EXPECT_GT(plan.position_error, 1e-3);
}

TEST(ApproachPlanner, MoveToTheCurrentPoseIsAStillTwoPointPlan) {
  Fixture f;
  const ApproachPlan plan = f.planner.plan_move(f.scenario.start, f.scenario.start);
  ASSERT_TRUE(plan.ok) << plan.failure;
  ASSERT_EQ(plan.trajectory.size(), 2);
  EXPECT_GT(plan.trajectory.duration(), 0.0);
  EXPECT_TRUE(plan.trajectory.position.back() == f.scenario.start);
}

TEST(ApproachPlanner, ShortMoveStaysInsideTheSpeedBoundWithSmoothEnds) {
  Fixture f;
  JointVector goal = f.scenario.start;
  goal[0] += 10 * kDeg;
  const ApproachPlan plan = f.planner.plan_move(f.scenario.start, goal);
  ASSERT_TRUE(plan.ok) << plan.failure;
  expect_valid_trajectory(f.planner, plan);
  // 10° at half of 60°/s is 0.33 s at full speed, plus the 0.5 s ramp time when it can cruise.
  EXPECT_GT(plan.trajectory.duration(), 10.0 / 30.0);
}

TEST(ApproachPlanner, InvalidSettingNamesTheFieldAndTheRange) {
  ApproachSettings s;
  s.velocity_fraction = 1.5;
  const std::string message = thrown_message<ConfigError>([&] { s.validate(); });
  EXPECT_NE(message.find("velocity_fraction = 1.5"), std::string::npos) << message;
}

}  // namespace
}  // namespace trocar
