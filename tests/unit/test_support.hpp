#pragma once

// Helpers shared by the unit tests: shipped model paths, temporary folders, the case count knob,
// random configurations and poses.

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <numbers>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "thrown_message.hpp"
#include "trocar/arm_model.hpp"

namespace trocar::test {

//! One degree [rad].
inline constexpr double kDeg = std::numbers::pi / 180.0;

//! Path of a shipped arm model, e.g. arm_path("lab_arm.yaml").
inline std::string arm_path(const std::string& name) {
  return std::string(TROCAR_SOURCE_DIR) + "/config/arms/" + name;
}

//! Path of a shipped scenario, e.g. scenario_path("report.yaml").
inline std::string scenario_path(const std::string& name) {
  return std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/" + name;
}

//! A new, empty folder <tmp>/trocar_<suite>_<pid>/<name> for one test.
inline std::filesystem::path temp_dir(const std::string& suite, const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("trocar_" + suite + "_" + std::to_string(::getpid())) / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

//! Number of randomized cases: TROCAR_TEST_CASES from the environment if set, else `fallback`.
inline int case_count(int fallback) {
  const char* text = std::getenv("TROCAR_TEST_CASES");
  return text ? std::max(1, std::atoi(text)) : fallback;
}

//! Uniform random configuration at least `margin` [rad] inside every joint limit.
inline JointVector random_q(const ArmModel& model, std::mt19937& rng, double margin = 0.0) {
  JointVector q(model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    const auto& joint = model.joints[static_cast<std::size_t>(i)];
    q[i] = std::uniform_real_distribution<double>(joint.q_min + margin, joint.q_max - margin)(rng);
  }
  return q;
}

//! Angle of the rotation between `a` and `b` [rad].
inline double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

//! Tool-tip pose of `q` [m] by `kin` (a Kinematics); a failed forward kinematics fails the test.
template <typename Kinematics>
Pose tool_pose(const Kinematics& kin, const JointVector& q) {
  Pose pose;
  EXPECT_EQ(kin.tool_pose(q, pose), Status::kOk);
  return pose;
}

}  // namespace trocar::test

namespace trocar {
// The unit tests live in namespace trocar and call these helpers unqualified.
using namespace test;
}  // namespace trocar
