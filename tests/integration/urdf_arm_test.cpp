// URDF arms in the running system (issue 13, docs/arm_models.md "URDF arms"):
//  - `trocar demo --arm config/arms/panda.urdf` on a short panda scenario: every service loads the
//    URDF (load_arm_model dispatches on .urdf), the approach meets the issue's bounds, one RCM run
//    holds the incision, and the demo's own `log check` of the recording passes;
//  - `trocar model export-urdf` writes a URDF and side file that load back with the DH arm's FK.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

#include "process.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/kinematics.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

const std::string kSource = TROCAR_SOURCE_DIR;
constexpr double kApproachPositionTol = 0.5e-3;  // the issue's bound [m]
constexpr double kRcmTol = 0.5e-3;               // the issue's bound on a run's max |x_c| [m]

// hands_on_panda.yaml's port and start, one 2 s run instead of the hands-on minute.
constexpr const char* kScenario = R"(name: urdf_panda
arm: ARM
units: {length: cm, angle: deg}
start: [0, -10, 0, -130, 0, 120, 45]
incision:
  center: [55, 0, 15]
  rotation:
    - [1, 0, 0]
    - [0, -1, 0]
    - [0, 0, -1]
  radius: 2.0
  tube_radius: 0.1
approach:
  standoff: 4.0
  clearance_margin: 0.5
runs:
  - {v_u: [1, 0.1, 0, 0], duration: 2}
)";

TEST(UrdfArm, DemoRunsWithAUrdfArmGivenByArm) {
  TempDir dir("urdf_arm_demo");
  std::string scenario = kScenario;
  // The scenario names the DH file; --arm replaces it with the URDF, as a user would.
  scenario.replace(scenario.find("ARM"), 3, kSource + "/config/arms/panda.yaml");
  const fs::path scenario_path = dir.path() / "urdf_panda.yaml";
  std::ofstream(scenario_path) << scenario;
  const fs::path out = dir.path() / "out";
  const std::string urdf = kSource + "/config/arms/panda.urdf";
  ChildProcess demo(TROCAR_EXE,
                    {"demo", "--lcm-url", udpm_url(unique_port()), "--out", out.string(), "--no-plots", "--scenario",
                     scenario_path.string(), "--arm", urdf},
                    std::string(TROCAR_TEST_LOG_DIR) + "/urdf_arm_demo.log");
  const ExitStatus exit = demo.wait(120.0);
  ASSERT_TRUE(exit.exited && exit.code == 0) << demo.log();
  ASSERT_TRUE(fs::exists(out / "summary.json")) << demo.log();
  const nlohmann::json summary = nlohmann::json::parse(std::ifstream(out / "summary.json"));
  EXPECT_EQ(summary["arm"], "panda");
  EXPECT_EQ(summary["arm_path"], urdf);
  EXPECT_EQ(summary["outcome"], "done") << summary["detail"];
  EXPECT_LT(summary["approach"]["position_error_m"].get<double>(), kApproachPositionTol);
  ASSERT_EQ(summary["runs"].size(), 1u);
  EXPECT_LT(summary["runs"][0]["max_rcm_error_m"].get<double>(), kRcmTol);
  EXPECT_GT(summary["runs"][0]["min_joint_margin_rad"].get<double>(), 0.0);
  EXPECT_EQ(summary["safety_stops"].get<int>(), 0);
  EXPECT_EQ(summary["log_check"]["verdict"], "pass");  // `log check` read the recording with the URDF arm
}

TEST(UrdfArm, ExportUrdfCommandWritesAUrdfThatLoadsBackWithTheSameFk) {
  TempDir dir("urdf_arm_export");
  const fs::path urdf = dir.path() / "lab_arm.urdf";
  const std::string dh_path = kSource + "/config/arms/lab_arm.yaml";
  ChildProcess cmd(TROCAR_EXE, {"model", "export-urdf", dh_path, "-o", urdf.string()},
                   std::string(TROCAR_TEST_LOG_DIR) + "/urdf_arm_export.log");
  const ExitStatus exit = cmd.wait(30.0);
  ASSERT_TRUE(exit.exited) << cmd.log();
  EXPECT_EQ(exit.code, 0) << cmd.log();
  ASSERT_TRUE(fs::exists(dir.path() / "lab_arm.trocar.yaml")) << cmd.log();
  const Kinematics dh(load_arm_model(dh_path)), back(load_arm_model(urdf.string()));
  std::mt19937 rng(5);
  for (int c = 0; c < 100; ++c) {
    JointVector q(dh.dof());
    for (int i = 0; i < dh.dof(); ++i) {
      const auto& j = dh.model().joints[static_cast<std::size_t>(i)];
      q[i] = std::uniform_real_distribution<double>(j.q_min, j.q_max)(rng);
    }
    Pose a, b;
    ASSERT_EQ(dh.tool_pose(q, a), Status::kOk);
    ASSERT_EQ(back.tool_pose(q, b), Status::kOk);
    ASSERT_LT((a.matrix() - b.matrix()).norm(), 1e-12);
  }
}

}  // namespace
}  // namespace trocar::integration
