// RunFigures (the one accumulator of a run's figures), evaluate_sample and summary.json's writer.
#include "trocar/run_figures.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.hpp"
#include "trocar/run_summary.hpp"

namespace trocar {
namespace {

constexpr double kTol = 1e-15;      // sums and extrema of a few numbers [m]
constexpr double kGeomTol = 1e-12;  // figures that follow from geometry [m] / [rad]

RcmState rcm(double x_c_norm, double depth) {
  RcmState s;
  s.x_c_norm = x_c_norm;
  s.depth = depth;
  return s;
}

TEST(RunFigures, KnownSeriesGivesItsMaxRmsMinimaAndDepthAtStartAndEnd) {
  RunFigures f;
  f.add(rcm(3e-3, -0.010), 0.020, 0.30);
  f.add(rcm(4e-3, 0.005), 0.012, 0.10);
  f.add(rcm(0.0, 0.020), 0.015, 0.20);
  EXPECT_EQ(f.samples, 3);
  EXPECT_NEAR(f.max_rcm_error, 4e-3, kTol);
  EXPECT_NEAR(f.rms_rcm_error, std::sqrt((9e-6 + 16e-6) / 3.0), kTol);
  EXPECT_NEAR(f.min_clearance, 0.012, kTol);
  EXPECT_NEAR(f.min_joint_margin, 0.10, kTol);
  EXPECT_NEAR(f.depth_start, -0.010, kTol);
  EXPECT_NEAR(f.depth_end, 0.020, kTol);
  EXPECT_EQ(f.safety_stops, 0);
  EXPECT_EQ(f.result, "running");
}

TEST(RunFigures, MinimaAreNoneBeforeTheFirstSampleAndANegativeMarginIsKept) {
  RunFigures f;
  EXPECT_EQ(f.min_clearance, RunFigures::kNone);
  EXPECT_EQ(f.min_joint_margin, RunFigures::kNone);
  f.add(rcm(0.0, 0.0), 0.03, -0.01);
  EXPECT_NEAR(f.min_clearance, 0.03, kTol);
  EXPECT_NEAR(f.min_joint_margin, -0.01, kTol);
}

TEST(RunFigures, ClearanceThatCouldNotBeComputedIsCountedNotTakenForNeverMeasured) {
  RunFigures f;
  f.add(rcm(0.0, 0.0), -std::numeric_limits<double>::infinity(), 0.1);  // clearance not computable
  EXPECT_EQ(f.clearance_failures, 1);
  EXPECT_EQ(f.min_clearance, RunFigures::kNone) << "the minimum holds only measured clearances";
  f.add(rcm(0.0, 0.0), std::nan(""), 0.1);
  f.add(rcm(0.0, 0.0), 0.02, 0.1);
  EXPECT_EQ(f.clearance_failures, 2);
  EXPECT_NEAR(f.min_clearance, 0.02, kTol);
}

class EvaluateSample : public testing::Test {
 protected:
  EvaluateSample() : kin_(load_arm_model(test::arm_path("lab_arm.yaml"))), q_(kin_.model().mid_range()) {
    kin_.forward(q_, frames_);
  }
  Ring ring_at(const Eigen::Vector3d& offset) const {
    const Pose& tool = frames_.tool();
    return make_ring(tool.translation() + offset, tool.linear(), 0.045, 0.001);  // ring axis = tool axis
  }
  Kinematics kin_;
  JointVector q_;
  ArmFrames frames_;
};

TEST_F(EvaluateSample, RingCentredOnTheTipHasNoErrorAndTheArmsClearanceAndMargin) {
  const Ring ring = ring_at(Eigen::Vector3d::Zero());
  SampleFigures s;
  evaluate_sample(kin_, ring, q_, frames_, s);
  EXPECT_NEAR(s.rcm.x_c_norm, 0.0, kGeomTol);
  EXPECT_NEAR(s.rcm.depth, 0.0, kGeomTol);
  EXPECT_NEAR(s.position_error, 0.0, kGeomTol);
  EXPECT_NEAR(s.rotation_error, 0.0, 1e-6);  // acos near 1
  ArmCapsules capsules;
  kin_.capsules(frames_, capsules);
  ArmClearance clearance;
  ASSERT_EQ(arm_clearance(capsules, ring, clearance), Status::kOk);
  EXPECT_EQ(s.clearance, clearance.clearance);
  EXPECT_EQ(s.clearance_link, clearance.link);
  EXPECT_EQ(s.joint_margin, min_joint_margin(kin_.model(), q_));
}

TEST_F(EvaluateSample, RingMovedAcrossAndAlongTheToolGivesThatErrorAndDepth) {
  const Eigen::Vector3d a_t = frames_.tool().linear().col(0);
  const Eigen::Vector3d n_t = frames_.tool().linear().col(2);
  SampleFigures s;
  evaluate_sample(kin_, ring_at(-0.002 * a_t - 0.005 * n_t), q_, frames_, s);
  EXPECT_NEAR(s.rcm.x_c_norm, 0.002, kGeomTol);
  EXPECT_NEAR(s.rcm.depth, 0.005, kGeomTol);
  EXPECT_NEAR(s.position_error, std::hypot(0.002, 0.005), kGeomTol);
  RunFigures f;
  f.add(s);
  EXPECT_EQ(f.position_error, s.position_error);
  EXPECT_EQ(f.max_rcm_error, s.rcm.x_c_norm);
}

StepFigures step(int index, const std::string& kind, int run_index) {
  StepFigures s;
  s.index = index;
  s.kind = kind;
  s.run_index = run_index;
  s.result = "done";
  return s;
}

TEST(RunSummary, RunsAreTheMoveStepsOfScenarioRunsAndUnmeasuredMinimaAreNull) {
  DemoSummary summary;
  summary.arm = "lab_arm";
  summary.outcome = "done";
  summary.steps = {step(0, "approach", -1), step(1, "move", 0), step(2, "return", 0), step(3, "move", -1)};
  summary.steps[1].add(rcm(1e-4, 0.0), 0.03, 0.2);
  const nlohmann::json j = nlohmann::json::parse(summary_json(summary));
  EXPECT_EQ(j["steps"].size(), 4u);
  ASSERT_EQ(j["runs"].size(), 1u);
  EXPECT_EQ(j["runs"][0]["max_rcm_error_m"], 1e-4);
  EXPECT_EQ(j["runs"][0]["samples"], 1);
  EXPECT_TRUE(j["approach"].is_object());
  EXPECT_TRUE(j["approach"]["min_clearance_m"].is_null());  // the approach step had no sample
  EXPECT_TRUE(j["log"].is_null());
  EXPECT_EQ(j["steps"][2]["kind"], "return");
}

TEST(RunSummary, RunTableListsOnlyRunsAndSaysWhyOneDidNotFinish) {
  std::vector<StepFigures> steps = {step(0, "approach", -1), step(1, "move", 0), step(2, "move", 1)};
  steps[1].v_u << 0.01, 0.0, 0.0, 0.0;
  steps[2].result = "stopped: joint limit";
  std::ostringstream out;
  print_run_table(steps, out);
  const std::string text = out.str();
  EXPECT_NE(text.find("[0.010, 0.000, 0.000, 0.000]"), std::string::npos) << text;
  EXPECT_NE(text.find("(stopped: joint limit)"), std::string::npos) << text;
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 4) << text;  // blank line, header, two runs
}

}  // namespace
}  // namespace trocar
