// Hands-on RCM on the whole system (issue 11): `trocar demo` of the breathing hands-on scenario on
// lab_arm, every service its own process over UDP multicast: the planner's simulated hand at the
// handle -> trocar-arm-sim's incision wall and simulated Net F/T (hand + wall + weight, RDT over
// UDP) -> trocar-ft-sensor (weight removed) -> trocar-rcm-controller in HANDS_ON. What must hold
// whatever the machine's load: the scenario finishes, the closed loop is passive towards the hand
// at every recorded sample (recomputed from the recording by `trocar log hands-on`), the recording
// passes `trocar log check`, the wall's force and ‖x_c‖ stay far inside the controller's stop
// bound, and the tool moves the way the hand pushes it. The figures (0.5 mm, 0.5 N, the
// comparison laws) are measured by `trocar hands-on compare` (docs/hands_on.md), not asserted here.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "process.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;
const std::string kSource = TROCAR_SOURCE_DIR;

TEST(HandsOnSystem, BreathingHandsOnDemoIsPassiveKeepsTheToolOnTheIncisionAndFollowsTheHand) {
  const fs::path out = fs::path(TROCAR_TEST_LOG_DIR) / "hands_on_system_out";
  fs::remove_all(out);
  ChildProcess demo(TROCAR_EXE,
                    {"demo", "--lcm-url", udpm_url(unique_port()), "--out", out.string(), "--no-plots", "--scenario",
                     kSource + "/config/scenarios/hands_on_breathing.yaml"},
                    std::string(TROCAR_TEST_LOG_DIR) + "/hands_on_system_demo.log");
  const ExitStatus exit = demo.wait(400.0);
  std::cout << demo.log();
  ASSERT_TRUE(exit.exited) << "demo did not finish";
  EXPECT_EQ(exit.code, 0);
  std::ifstream file(out / "summary.json");
  ASSERT_TRUE(file) << "no summary.json in " << out;
  const nlohmann::json summary = nlohmann::json::parse(file);
  EXPECT_EQ(summary["outcome"], "done") << summary["detail"];
  EXPECT_EQ(summary["safety_stops"].get<int>(), 0);
  EXPECT_EQ(summary["log_check"]["verdict"], "pass");

  const nlohmann::json& h = summary["hands_on"];
  ASSERT_TRUE(h.is_object()) << "no hands_on figures in summary.json";
  EXPECT_EQ(h["law"], "rcm");
  EXPECT_GT(h["duration_s"].get<double>(), 55.0) << "60 s of hand input";
  EXPECT_GT(h["samples"].get<int>(), 20000) << "a hands_on_t per control step at 500 Hz";
  // Passive at every sample: an error of the target model would show here, not the machine's load.
  EXPECT_EQ(h["passivity"]["violations"].get<int>(), 0);
  EXPECT_GE(h["passivity"]["min_margin_J"].get<double>(), -1e-9);
  EXPECT_GE(h["passivity"]["controller_min_margin_J"].get<double>(), -1e-9);
  EXPECT_GT(h["passivity"]["max_energy_in_J"].get<double>(), 0.01) << "the hand did work on the tool";
  // The hand pushed as scripted and the sensor chain measured it (weight removed: about the hand).
  // The maxima are over the planner's 100 Hz hand samples, taken at its ticks' real times: a tick late
  // by j misses a peak of the 10 N, 1 Hz lateral profile by 10 (1 - cos(2 pi j / 1 s)), 4.9e-3 N for
  // half a period (5 ms); of the 5 N, 0.2 Hz axial one by 1e-4 N. (A CI run had every peak tick 0.14 ms late:
  // 9.999996 N.)
  EXPECT_NEAR(h["hand"]["max_axial_N"].get<double>(), 5.0, 1e-4);
  EXPECT_NEAR(h["hand"]["max_lateral_N"].get<double>(), 10.0, 5e-3);
  EXPECT_GT(h["hand"]["max_measured_force_N"].get<double>(), 9.0);
  EXPECT_LT(h["hand"]["max_measured_force_N"].get<double>(), 13.0);
  // The tool stayed on the incision and the wall was not pushed sideways: bounds at a few times the
  // measured figures (docs/hands_on.md), far below the controller's 3 mm stop.
  EXPECT_LT(h["rcm"]["max_rcm_error_m"].get<double>(), 1.5e-3);
  EXPECT_LT(h["wall"]["rms_lateral_force_N"].get<double>(), 0.5);
  EXPECT_GT(h["wall"]["samples"].get<int>(), 10000) << "the wall was in contact during HANDS_ON";
  // The tool moved the way the hand pushed: the hand's axial swing moved the depth by centimetres.
  EXPECT_GT(h["rcm"]["max_depth_m"].get<double>() - h["rcm"]["min_depth_m"].get<double>(), 0.01);
  EXPECT_LT(h["v_u"]["relative_error_50ms"].get<double>(), 0.5);
}

}  // namespace
}  // namespace trocar::integration
