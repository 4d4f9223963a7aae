// `trocar ft calibrate`'s pose collector: a sample only after the arm has been still for the
// still time at a gravity direction far enough from every earlier sample, averaged over the
// readings taken while still; motion restarts the wait.
#include "ft_command.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "trocar/error.hpp"

namespace trocar {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr int64_t kSecond = 1'000'000;  // [us]

Eigen::Matrix3d tilt_about_x(double angle) { return Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()).matrix(); }

FtPoseCollector collector() { return FtPoseCollector(1.0, 15.0 * kDeg, 0.5 * kDeg, Eigen::Vector3d(0, 0, -9.81)); }

TEST(FtPoseCollector, GivesTheAverageOfTheReadingsOnlyAfterTheArmWasStillForTheStillTime) {
  FtPoseCollector c = collector();
  const std::vector<double> q = {0.1, 0.2, 0.3};
  c.on_joints(q, Eigen::Matrix3d::Identity(), 0);
  c.on_reading({1, 2, 3, 0.1, 0.2, 0.3}, kSecond / 2);
  c.on_reading({3, 2, 1, 0.3, 0.2, 0.1}, kSecond * 9 / 10);
  EXPECT_FALSE(c.poll(kSecond * 9 / 10)) << "still for 0.9 s only";
  const std::optional<netft::ToolLoadSample> s = c.poll(kSecond);
  ASSERT_TRUE(s);
  EXPECT_NEAR((s->force - Eigen::Vector3d(2, 2, 2)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((s->torque - Eigen::Vector3d(0.2, 0.2, 0.2)).norm(), 0.0, 1e-12);
  EXPECT_EQ(c.samples().size(), 1u);
  EXPECT_FALSE(c.poll(2 * kSecond)) << "the same pose again is no new sample";
}

TEST(FtPoseCollector, MotionRestartsTheWaitAndDropsTheReadingsTakenBeforeIt) {
  FtPoseCollector c = collector();
  c.on_joints({0.0, 0.0}, Eigen::Matrix3d::Identity(), 0);
  c.on_reading({100, 0, 0, 0, 0, 0}, kSecond / 2);
  c.on_joints({0.0, 0.1}, tilt_about_x(0.0), kSecond * 8 / 10);  // 5.7 deg: moved
  c.on_reading({4, 0, 0, 0, 0, 0}, kSecond);
  EXPECT_FALSE(c.poll(kSecond * 15 / 10)) << "0.7 s since the motion";
  const std::optional<netft::ToolLoadSample> s = c.poll(kSecond * 19 / 10);
  ASSERT_TRUE(s);
  EXPECT_DOUBLE_EQ(s->force.x(), 4.0) << "the reading before the motion is not averaged in";
  // A wobble within the still tolerance (0.5 deg) is still.
  c.on_joints({0.0, 0.1 + 0.4 * kDeg}, tilt_about_x(0.0), 2 * kSecond);
  EXPECT_EQ(c.samples().size(), 1u);
}

TEST(FtPoseCollector, ANewSampleNeedsAGravityDirectionFarFromEveryEarlierOneNotJustNewJoints) {
  FtPoseCollector c = collector();
  c.on_joints({0.0}, tilt_about_x(0.0), 0);
  c.on_reading({0, 0, -3, 0, 0, 0}, kSecond / 2);
  ASSERT_TRUE(c.poll(kSecond));
  // Turned about the vertical: other joints, same gravity in the sensor frame.
  const Eigen::Matrix3d yaw = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ()).matrix();
  c.on_joints({1.0}, yaw, 2 * kSecond);
  c.on_reading({0, 0, -3, 0, 0, 0}, 2 * kSecond + 1);
  EXPECT_NEAR(c.angle_to_samples(), 0.0, 1e-9);
  EXPECT_FALSE(c.poll(4 * kSecond)) << "a turn about gravity tells the fit nothing new";
  // Tilted 10 deg: still too close; 20 deg: a new sample.
  c.on_joints({2.0}, tilt_about_x(10.0 * kDeg), 5 * kSecond);
  c.on_reading({0, 0, -3, 0, 0, 0}, 5 * kSecond + 1);
  EXPECT_NEAR(c.angle_to_samples(), 10.0 * kDeg, 1e-9);
  EXPECT_FALSE(c.poll(7 * kSecond));
  c.on_joints({3.0}, tilt_about_x(20.0 * kDeg), 8 * kSecond);
  c.on_reading({0, 0, -3, 0, 0, 0}, 8 * kSecond + 1);
  EXPECT_TRUE(c.poll(10 * kSecond));
  EXPECT_EQ(c.samples().size(), 2u);
}

TEST(FtPoseCollector, NoSampleWithoutAJointStateOrWithoutAReading) {
  FtPoseCollector c = collector();
  c.on_reading({1, 1, 1, 0, 0, 0}, kSecond);
  EXPECT_FALSE(c.poll(5 * kSecond)) << "readings before any joint state";
  c.on_joints({0.0}, Eigen::Matrix3d::Identity(), 5 * kSecond);
  EXPECT_FALSE(c.poll(7 * kSecond)) << "still, but no reading since";
  EXPECT_DOUBLE_EQ(c.angle_to_samples(), std::numbers::pi);
}

TEST(FtPoseCollector, NonPositiveSettingsAreRefused) {
  const Eigen::Vector3d g(0, 0, -9.81);
  EXPECT_THROW(FtPoseCollector(0.0, 0.2, 0.01, g), InvalidArgument);
  EXPECT_THROW(FtPoseCollector(1.0, -0.2, 0.01, g), InvalidArgument);
  EXPECT_THROW(FtPoseCollector(1.0, 0.2, 0.0, g), InvalidArgument);
  EXPECT_THROW(FtPoseCollector(1.0, 0.2, 0.01, Eigen::Vector3d::Zero()), InvalidArgument);
}

}  // namespace
}  // namespace trocar
