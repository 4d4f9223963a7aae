#include "trocar/kinematics.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"
#include "trocar/decompositions.hpp"  // instantiated once

#include <cstdlib>
#include <numbers>
#include <random>
#include <string>

namespace trocar {
namespace {

constexpr double kTol = 1e-12;
constexpr double kFiniteDifferenceTol = 1e-7;

// Orientation difference as the rotation vector of R_b R_aᵀ.
Eigen::Vector3d rotation_delta(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::AngleAxisd aa(b * a.transpose());
  return aa.angle() * aa.axis();
}

TEST(Kinematics, LabArmAtZeroHasTheHandDerivedToolPose) {
  // q = 0: shoulder at z = 13 cm, upper arm 7 cm along x, forearm (8 cm) and tool (12 cm) point down.
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  ArmFrames frames;
  ASSERT_EQ(kin.forward(JointVector::Zero(6), frames), Status::kOk);
  EXPECT_TRUE(frames.tool().translation().isApprox(Eigen::Vector3d(0.07, 0.0, -0.07), kTol));
  EXPECT_TRUE(frames.tool().linear().col(2).isApprox(Eigen::Vector3d(0, 0, -1), kTol));
  EXPECT_TRUE(frames.frames[1].translation().isApprox(Eigen::Vector3d(0, 0, 0.13), kTol));
  EXPECT_TRUE(frames.frames[2].translation().isApprox(Eigen::Vector3d(0.07, 0, 0.13), kTol));
  EXPECT_TRUE(frames.frames[4].translation().isApprox(Eigen::Vector3d(0.07, 0, 0.05), kTol));
}

TEST(Kinematics, ReportArmShoulderTurnSwingsTheArmAboutTheVerticalAxis) {
  // q1 = 90°, q2 = 90°: the first link points up, joint 2 swings the (zero-length) upper arm and the
  // forearm so that with q3 = 0 the forearm stays vertical below the shoulder: tool tip at z = 13−8−12.
  const Kinematics kin(load_arm_model(arm_path("report_arm.yaml")));
  JointVector q = JointVector::Zero(6);
  ArmFrames frames;
  ASSERT_EQ(kin.forward(q, frames), Status::kOk);
  EXPECT_TRUE(frames.tool().translation().isApprox(Eigen::Vector3d(0, 0, -0.07), kTol));
  q[0] = std::numbers::pi / 2;
  q[2] = std::numbers::pi / 2;
  ASSERT_EQ(kin.forward(q, frames), Status::kOk);
  // q3 = 90° turns the forearm from straight down to horizontal, along the base y axis after q1 = 90°.
  EXPECT_NEAR(frames.tool().translation().z(), 0.13, 1e-12);
  EXPECT_NEAR(frames.tool().translation().norm(), std::hypot(0.13, 0.20), 1e-12);
}

TEST(Kinematics, ModifiedDhAtZeroMatchesFrankasPublishedHomeFlange) {
  // Panda at q = 0: flange at x = a4 − a5 + a7 = 0.088, z = 0.333 + 0.316 + 0.384 − 0.107 − tool.
  const Kinematics kin(load_arm_model(arm_path("panda.yaml")));
  ArmFrames frames;
  ASSERT_EQ(kin.forward(JointVector::Zero(7), frames), Status::kOk);
  EXPECT_NEAR(frames.tool().translation().x(), 0.088, kTol);
  EXPECT_NEAR(frames.tool().translation().y(), 0.0, kTol);
  EXPECT_NEAR(frames.tool().translation().z(), 0.333 + 0.316 + 0.384 - 0.357, kTol);
  EXPECT_TRUE(frames.tool().linear().col(2).isApprox(Eigen::Vector3d(0, 0, -1), kTol));
}

TEST(Kinematics, JacobianMatchesFiniteDifferencesOnRandomConfigurations) {
  std::mt19937 rng(7);
  const double h = 1e-6;
  for (const char* name : {"lab_arm.yaml", "report_arm.yaml", "iiwa14.yaml", "panda.yaml"}) {
    const Kinematics kin(load_arm_model(arm_path(name)));
    for (int c = 0; c < case_count(200); ++c) {
      const JointVector q = random_q(kin.model(), rng);
      ArmFrames frames;
      ASSERT_EQ(kin.forward(q, frames), Status::kOk);
      Jacobian jac;
      kin.jacobian(frames, jac);
      for (int i = 0; i < kin.dof(); ++i) {
        JointVector qp = q, qm = q;
        qp[i] += h;
        qm[i] -= h;
        Pose tp, tm;
        ASSERT_EQ(kin.tool_pose(qp, tp), Status::kOk);
        ASSERT_EQ(kin.tool_pose(qm, tm), Status::kOk);
        const Eigen::Vector3d linear = (tp.translation() - tm.translation()) / (2 * h);
        const Eigen::Vector3d angular = rotation_delta(tm.linear(), tp.linear()) / (2 * h);
        EXPECT_LT((linear - jac.col(i).head<3>()).norm(), kFiniteDifferenceTol) << name << " joint " << i + 1;
        EXPECT_LT((angular - jac.col(i).tail<3>()).norm(), kFiniteDifferenceTol) << name << " joint " << i + 1;
      }
    }
  }
}

ArmModel to_modified(const ArmModel& standard) {
  // A standard chain Π Rz Tz Tx Rx regroups as Rz(θ1)Tz(d1) Π [Tx(a_{i-1})Rx(α_{i-1}) Rz(θi)Tz(di)] · Tx(an)Rx(αn),
  // so row i of the modified table takes a_{i-1}, α_{i-1} of the standard one.
  ArmModel modified = standard;
  modified.convention = DhConvention::kModified;
  for (std::size_t i = 0; i < standard.joints.size(); ++i) {
    modified.joints[i].a = i == 0 ? 0.0 : standard.joints[i - 1].a;
    modified.joints[i].alpha = i == 0 ? 0.0 : standard.joints[i - 1].alpha;
  }
  return modified;
}

TEST(Kinematics, StandardAndModifiedTablesOfTheSameArmAgree) {
  // iiwa14's last row has a = α = 0, so both tables put the tool tip at the same place.
  const ArmModel standard = load_arm_model(arm_path("iiwa14.yaml"));
  const Kinematics std_kin(standard);
  const Kinematics mod_kin(to_modified(standard));
  std::mt19937 rng(11);
  for (int c = 0; c < case_count(500); ++c) {
    const JointVector q = random_q(standard, rng);
    ArmFrames fs, fm;
    ASSERT_EQ(std_kin.forward(q, fs), Status::kOk);
    ASSERT_EQ(mod_kin.forward(q, fm), Status::kOk);
    EXPECT_TRUE(fs.tool().matrix().isApprox(fm.tool().matrix(), 1e-12));
    // Joint origins coincide too because every a is zero.
    for (int i = 1; i <= 7; ++i) {
      EXPECT_LT((fs.frames[i].translation() - fm.frames[i].translation()).norm(), 1e-12);
    }
    Jacobian js, jm;
    std_kin.jacobian(fs, js);
    mod_kin.jacobian(fm, jm);
    EXPECT_LT((js - jm).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(Kinematics, RejectsNanAndWrongSize) {
  const Kinematics kin(load_arm_model(arm_path("lab_arm.yaml")));
  ArmFrames frames;
  JointVector q = JointVector::Zero(6);
  q[3] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(kin.forward(q, frames), Status::kInvalidInput);
  EXPECT_EQ(kin.forward(JointVector::Zero(5), frames), Status::kInvalidInput);
}

TEST(Kinematics, ReportArmJacobianIsRankDeficientBecauseA2IsZero) {
  const Kinematics kin(load_arm_model(arm_path("report_arm.yaml")));
  std::mt19937 rng(3);
  for (int c = 0; c < 50; ++c) {
    ArmFrames frames;
    ASSERT_EQ(kin.forward(random_q(kin.model(), rng), frames), Status::kOk);
    Jacobian jac;
    kin.jacobian(frames, jac);
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(jac);
    EXPECT_LT(svd.singularValues()[5], 1e-12);
  }
}

TEST(Kinematics, CapsulesFollowTheLinksAndEndAtTheToolTip) {
  const Kinematics kin(load_arm_model(arm_path("iiwa14.yaml")));
  ArmFrames frames;
  ASSERT_EQ(kin.forward(JointVector::Zero(7), frames), Status::kOk);
  ArmCapsules caps;
  kin.capsules(frames, caps);
  // Four nonzero d rows plus the tool; zero-length pieces are skipped.
  ASSERT_EQ(caps.count, 5);
  EXPECT_EQ(caps.items[4].link, 8);
  EXPECT_TRUE(caps.items[4].p1.isApprox(frames.tool().translation(), kTol));
  EXPECT_NEAR(caps.items[4].radius, 0.0025, kTol);
  double length = 0;
  for (int i = 0; i < caps.count; ++i) length += (caps.items[i].p1 - caps.items[i].p0).norm();
  EXPECT_NEAR(length, 0.36 + 0.42 + 0.40 + 0.126 + 0.30, kTol);
}

TEST(JointLimits, MetricIsZeroAtMidRangeAndQuarterAtALimit) {
  const ArmModel model = load_arm_model(arm_path("lab_arm.yaml"));
  EXPECT_NEAR(joint_limit_metric(model, model.mid_range()), 0.0, kTol);
  JointVector q = model.mid_range();
  q[1] = model.joints[1].q_max;
  EXPECT_NEAR(joint_limit_metric(model, q), 0.25, kTol);
  EXPECT_NEAR(min_joint_margin(model, q), 0.0, kTol);
}

TEST(JointLimits, GradientMatchesFiniteDifferences) {
  const ArmModel model = load_arm_model(arm_path("panda.yaml"));
  std::mt19937 rng(5);
  const JointVector q = random_q(model, rng);
  JointVector gradient;
  joint_limit_gradient(model, q, gradient);
  for (int i = 0; i < model.dof(); ++i) {
    JointVector qp = q, qm = q;
    qp[i] += 1e-6;
    qm[i] -= 1e-6;
    EXPECT_NEAR(gradient[i], (joint_limit_metric(model, qp) - joint_limit_metric(model, qm)) / 2e-6, 1e-7);
  }
}

}  // namespace
}  // namespace trocar
