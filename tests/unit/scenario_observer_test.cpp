#include "scenario_observer.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <limits>
#include <string>

#include "test_support.hpp"
#include "trocar/service/clock.hpp"

namespace trocar {
namespace {

// The incision is put exactly at the tool tip of a known pose, so the expected figures follow from
// geometry, not from the code under test: at that pose ‖x_c‖ = 0, depth 0, position error 0.
class ScenarioObserverTest : public ::testing::Test {
 protected:
  ScenarioObserverTest()
      : arm_(load_arm_model(arm_path("lab_arm.yaml"))), kin_(arm_), node_("memq://", clock_) {
    q_ = arm_.mid_range();
    kin_.forward(q_, frames_);
    const Pose& tool = frames_.tool();
    incision_.center = tool.translation();
    incision_.rotation = tool.linear();  // ring axis a_c = tool axis n_t
    incision_.radius = 0.045;
    incision_.tube_radius = 0.001;
    observer_ = std::make_unique<ScenarioObserver>(arm_, incision_, node_);
  }

  void publish_state(const JointVector& q) {
    joint_state_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = ++state_seq_;
    msg.command_seq = -1;
    msg.num_joints = kin_.dof();
    for (int i = 0; i < kin_.dof(); ++i) {
      msg.names.emplace_back(1, static_cast<char>('a' + i));
      msg.positions.push_back(q[i]);
      msg.velocities.push_back(0.0);
    }
    node_.publish("TROCAR_JOINT_STATE", msg);
    node_.handle_pending();
    clock_.advance(10'000);
  }

  void publish_status(int8_t state, int step, const std::string& kind, int run, double elapsed = 0.0) {
    scenario_status_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = ++status_seq_;
    msg.scenario = "test";
    msg.state = state;
    msg.step_index = step;
    msg.num_steps = 3;
    msg.step_kind = kind;
    msg.run_index = run;
    msg.v_u[0] = run >= 0 ? 0.01 : 0.0;
    msg.step_elapsed = elapsed;
    msg.step_duration = 1.0;
    msg.detail = kind;
    node_.publish("TROCAR_SCENARIO_STATUS", msg);
    node_.handle_pending();
  }

  void publish_safety(int8_t state) {
    safety_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = ++safety_seq_;
    msg.state = state;
    msg.latched = state == safety_t::STATE_STOP;
    msg.cause = state == safety_t::STATE_STOP ? safety_t::CAUSE_OPERATOR : safety_t::CAUSE_NONE;
    msg.reason = "test";
    msg.source = "distance_monitor";
    node_.publish("TROCAR_SAFETY", msg);
    node_.handle_pending();
  }

  service::ManualClock clock_{0};
  ArmModel arm_;
  Kinematics kin_;
  service::LcmNode node_;
  JointVector q_;
  ArmFrames frames_;
  IncisionSpec incision_;
  std::unique_ptr<ScenarioObserver> observer_;
  int64_t state_seq_ = 0, status_seq_ = 0, safety_seq_ = 0;
};

TEST_F(ScenarioObserverTest, StatesBeforeTheFirstStepBelongToNoStep) {
  publish_state(q_);
  publish_status(scenario_status_t::STATE_WAITING, -1, "", -1);
  publish_state(q_);
  EXPECT_TRUE(observer_->observed().steps.empty());
  EXPECT_EQ(observer_->observed().joint_states, 2);
  EXPECT_FALSE(observer_->finished());
}

TEST_F(ScenarioObserverTest, FiguresOfAStepComeFromTheMeasuredStates) {
  publish_status(scenario_status_t::STATE_RUNNING, 0, "approach", -1);
  publish_state(q_);
  publish_status(scenario_status_t::STATE_RUNNING, 1, "move", 0);
  // Move the tip 2 mm sideways (along a_t) and 5 mm deeper (along n_t) by shifting the incision the
  // other way: ‖x_c‖ = 2 mm, depth = 5 mm.
  incision_t incision{};
  incision.utime = clock_.wall_utime();
  incision.seq = 1;
  const Eigen::Vector3d a_t = frames_.tool().linear().col(0);
  const Eigen::Vector3d n_t = frames_.tool().linear().col(2);
  const Eigen::Vector3d centre = incision_.center - 0.002 * a_t - 0.005 * n_t;
  for (int i = 0; i < 3; ++i) {
    incision.centre[i] = centre[i];
    for (int j = 0; j < 3; ++j) incision.rotation[3 * i + j] = incision_.rotation(i, j);
  }
  incision.radius = 0.045;
  incision.tube_radius = 0.001;
  node_.publish("TROCAR_INCISION", incision);
  node_.handle_pending();
  publish_state(q_);
  publish_status(scenario_status_t::STATE_RUNNING, 1, "move", 0, 0.75);
  publish_status(scenario_status_t::STATE_DONE, 1, "move", 0, 1.0);
  publish_state(q_);  // after DONE: not counted in any step

  const ObservedScenario& seen = observer_->observed();
  ASSERT_EQ(seen.steps.size(), 2u);
  const StepFigures& approach = seen.steps[0];
  EXPECT_EQ(approach.kind, "approach");
  EXPECT_EQ(approach.result, "done");
  EXPECT_EQ(approach.samples, 1);
  EXPECT_NEAR(approach.position_error, 0.0, 1e-12);
  EXPECT_NEAR(approach.rotation_error, 0.0, 1e-6);
  EXPECT_NEAR(approach.max_rcm_error, 0.0, 1e-12);
  EXPECT_NEAR(approach.min_joint_margin, min_joint_margin(arm_, q_), 1e-15);
  const StepFigures& move = seen.steps[1];
  EXPECT_EQ(move.kind, "move");
  EXPECT_EQ(move.run_index, 0);
  EXPECT_EQ(move.samples, 1);
  EXPECT_NEAR(move.max_rcm_error, 0.002, 1e-12);
  EXPECT_NEAR(move.depth_start, 0.005, 1e-12);
  EXPECT_DOUBLE_EQ(move.duration, 1.0);
  EXPECT_EQ(move.result, "done");
  EXPECT_TRUE(observer_->finished());
  EXPECT_TRUE(observer_->succeeded());
  EXPECT_EQ(seen.joint_states, 3);
}

TEST_F(ScenarioObserverTest, MovingIncisionIsExtrapolatedToEachStateTime) {
  publish_status(scenario_status_t::STATE_RUNNING, 0, "move", 0);
  incision_t incision{};
  incision.utime = clock_.wall_utime();
  incision.seq = 1;
  const Eigen::Vector3d a_t = frames_.tool().linear().col(0);
  for (int i = 0; i < 3; ++i) {
    incision.centre[i] = incision_.center[i];
    incision.linear_velocity[i] = 0.01 * a_t[i];  // 1 cm/s sideways
    for (int j = 0; j < 3; ++j) incision.rotation[3 * i + j] = incision_.rotation(i, j);
  }
  incision.radius = 0.045;
  node_.publish("TROCAR_INCISION", incision);
  node_.handle_pending();
  clock_.advance(100'000);  // the state is 0.1 s younger than the incision: centre 1 mm away
  publish_state(q_);
  EXPECT_NEAR(observer_->observed().steps[0].max_rcm_error, 0.001, 1e-9);
}

TEST_F(ScenarioObserverTest, BadJointStatesAreRejectedAndNotEvaluated) {
  publish_status(scenario_status_t::STATE_RUNNING, 0, "move", 0);
  JointVector bad = q_;
  bad[2] = std::numeric_limits<double>::quiet_NaN();
  publish_state(bad);
  EXPECT_EQ(observer_->observed().joint_states, 0);
  EXPECT_EQ(node_.rejected("TROCAR_JOINT_STATE", service::Reject::kNonFinite), 1);
}

TEST_F(ScenarioObserverTest, SafetyStopsAreCountedOncePerTransitionAndInTheirStep) {
  publish_status(scenario_status_t::STATE_RUNNING, 0, "move", 0);
  publish_safety(safety_t::STATE_OK);
  publish_safety(safety_t::STATE_STOP);
  publish_safety(safety_t::STATE_STOP);
  publish_safety(safety_t::STATE_OK);
  publish_safety(safety_t::STATE_STOP);
  publish_status(scenario_status_t::STATE_ABORTED, 0, "move", 0);
  EXPECT_EQ(observer_->observed().safety_stops, 2);
  EXPECT_EQ(observer_->observed().steps[0].safety_stops, 2);
  EXPECT_EQ(observer_->observed().steps[0].result.rfind("aborted", 0), 0u);
  EXPECT_TRUE(observer_->finished());
  EXPECT_FALSE(observer_->succeeded());
}

TEST_F(ScenarioObserverTest, SummaryListsRunsOnlyForScenarioRunSteps) {
  publish_status(scenario_status_t::STATE_RUNNING, 0, "approach", -1);
  publish_state(q_);
  publish_status(scenario_status_t::STATE_RUNNING, 1, "move", 0);
  publish_state(q_);
  publish_status(scenario_status_t::STATE_RUNNING, 2, "return", 0);
  publish_state(q_);
  publish_status(scenario_status_t::STATE_DONE, 2, "return", 0);
  const nlohmann::json summary = nlohmann::json::parse(summary_json(to_summary(observer_->observed(), arm_.name, "/tmp/x.lcm")));
  EXPECT_EQ(summary["arm"], arm_.name);
  EXPECT_EQ(summary["outcome"], "done");
  EXPECT_EQ(summary["log"], "/tmp/x.lcm");
  ASSERT_EQ(summary["runs"].size(), 1u);
  EXPECT_EQ(summary["runs"][0]["v_u"].size(), 4u);
  EXPECT_EQ(summary["steps"].size(), 3u);
  for (const char* key : {"position_error_m", "rotation_error_rad", "min_clearance_m"}) {
    EXPECT_TRUE(summary["approach"].contains(key)) << key;
  }
  for (const char* key : {"duration_s", "max_rcm_error_m", "rms_rcm_error_m", "min_clearance_m", "depth_start_m",
                          "depth_end_m", "min_joint_margin_rad", "safety_stops"}) {
    EXPECT_TRUE(summary["runs"][0].contains(key)) << key;
  }
}

}  // namespace
}  // namespace trocar
