// ScenarioRunner, the planner's pure decisions, driven with explicit times against a fake
// controller and arm (planner_fake_system.hpp); plan requests are answered with the real
// ApproachPlanner, as late as a test asks. No LCM.
#include "scenario_runner.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <functional>
#include <optional>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

#include "planner_fake_system.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

using namespace testing_planner;

constexpr double kDepthTol = 2e-4;                      // one tick of insertion at 1 cm/s, and then some [m]
constexpr int64_t kWallOffset = 1'700'000'000'000'000;  // wall = monotonic + this [us]

// What one tick published.
struct TickLog {
  int64_t now = 0;
  int incisions = 0, statuses = 0, plans = 0, requests = 0, motions = 0;
  bool planning = false;
};

struct Rig {
  Rig(const Rig&) = delete;  // `answer` holds `this`
  explicit Rig(const std::string& path, ScenarioRunnerConfig config = {}) : Rig(load_scenario(path), config) {}
  Rig(const Scenario& s, ScenarioRunnerConfig config)
      : arm(load_arm_model(s.arm_path)),
        runner(arm, s, config, now),
        fake(s.start),
        approach(make_approach_planner(arm, s, ApproachSettings{})),
        answer([this, runs = s.runs](const PlanRequest& r) { return plan_for(approach, runs, r); }) {}

  int64_t wall() const { return now + kWallOffset; }

  // One 50 Hz period: the fake moves and reports, a due plan is handed over, the runner ticks.
  void step() {
    now += kTick;
    fake.advance(now);
    if (fake.publish_state) {
      EXPECT_TRUE(runner.on_joint_state(fake.joint_state(wall()), now, wall()).ok());
      EXPECT_TRUE(runner.on_rcm_status(fake.status(wall()), now, wall()).ok());
    }
    if (fake.controller_alive && fake.heartbeat_due(now)) {
      runner.on_heartbeat(fake.heartbeat("rcm_controller", "running; mode=hold", fake.controller_pid, wall()), now,
                          wall());
      if (fake.monitor_alive) {
        runner.on_heartbeat(fake.heartbeat("distance_monitor", "running; safety=ok", 2, wall()), now, wall());
      }
    }
    if (fake.monitor_alive) runner.on_safety(fake.safety(wall()), now, wall());
    if (pending && now >= pending_due) {
      delivered.push_back(runner.on_plan_result(std::move(*pending)));
      pending.reset();
    }
    const RunnerOutput& out = runner.step(now, wall());
    TickLog log;
    log.now = now;
    for (const Publication& m : out.messages) {
      std::visit(
          [&](const auto& msg) {
            using T = std::decay_t<decltype(msg)>;
            if constexpr (std::is_same_v<T, incision_t>) ++log.incisions, fake.on_incision(msg);
            if constexpr (std::is_same_v<T, scenario_status_t>) ++log.statuses, fake.on_scenario(msg);
            if constexpr (std::is_same_v<T, plan_t>) ++log.plans, fake.on_plan(msg);
            if constexpr (std::is_same_v<T, controller_request_t>) ++log.requests, fake.on_request(msg, now);
            if constexpr (std::is_same_v<T, tool_motion_t>) ++log.motions, fake.on_motion(msg);
            if constexpr (std::is_same_v<T, wrench_t>) fake.on_hand(msg);
          },
          m);
    }
    if (out.plan_request) {
      ++plan_requests;
      pending = PlanResult{out.plan_request->id, answer(*out.plan_request)};
      pending_due = now + plan_delay_ticks * kTick;
    }
    log.planning = runner.planning();
    ticks.push_back(log);
  }
  // Steps until the scenario ends or `seconds` have passed.
  void run_for(double seconds) {
    for (int64_t t = 0; t < static_cast<int64_t>(seconds * 1e6) && !runner.finished(); t += kTick) step();
  }

  int64_t now = 1'000'000;
  ArmModel arm;
  ScenarioRunner runner;
  FakeSystem fake;
  ApproachPlanner approach;
  std::function<ApproachPlan(const PlanRequest&)> answer;  // the worker's job
  int plan_delay_ticks = 1;  // the result is handed over this many ticks after the request
  std::optional<PlanResult> pending;
  int64_t pending_due = 0;
  int plan_requests = 0;
  std::vector<bool> delivered;  // on_plan_result's answers
  std::vector<TickLog> ticks;
};

const char* kShortSteps = "runs: [{v_u: [1, 0, 0, 0], duration: 1}]\nsteps: [approach, {run: 0}, return]\n";
const char* kRunSteps = "runs: [{v_u: [1, 0, 0, 0], duration: 5}]\nsteps: [approach, {run: 0}]\n";

// The scenario ended in `state` with `text` in its reason, reported so, and the arm told to hold.
void expect_ended(const Rig& rig, ScenarioState state, const std::string& text) {
  EXPECT_EQ(rig.runner.state(), state);
  EXPECT_NE(rig.runner.detail().find(text), std::string::npos) << rig.runner.detail();
  ASSERT_FALSE(rig.fake.statuses.empty());
  EXPECT_EQ(rig.fake.statuses.back().state, static_cast<int8_t>(state));
  EXPECT_EQ(rig.fake.statuses.back().detail, rig.runner.detail());
  ASSERT_FALSE(rig.fake.requests.empty());
  EXPECT_EQ(rig.fake.requests.back(), controller_request_t::MODE_HOLD);
}

// Steps a kRunSteps scenario until its run is under way.
void run_into_the_run(Rig& rig) {
  rig.run_for(6.0);
  ASSERT_EQ(rig.runner.step_index(), 1);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kRunning) << rig.runner.detail();
}

// The multihost CI run (a rogue flooding the controller's socket) once lost the return's HOLD
// request, and the step waited for a HOLD that never came.
TEST(ScenarioRunner, AHoldRequestLostOnTheWayIsSentAgainAndTheReturnCompletes) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.lose_holds = 2;
  rig.run_for(120.0);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kDone) << rig.runner.detail();
  // The first return asked three times (two lost), the other returns once each.
  EXPECT_EQ(std::count(rig.fake.requests.begin(), rig.fake.requests.end(), int8_t{0}), 3 + 3);
}

TEST(ScenarioRunner, WaitsForJointStateAndControllerThenRunsTheReportScenarioToDone) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.publish_state = false;
  rig.fake.controller_alive = false;
  rig.run_for(1.0);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);
  ASSERT_FALSE(rig.fake.statuses.empty());
  EXPECT_EQ(rig.fake.statuses.back().state, scenario_status_t::STATE_WAITING);
  EXPECT_EQ(rig.fake.statuses.back().step_index, -1);
  EXPECT_NE(rig.fake.statuses.back().detail.find("joint_state_t"), std::string::npos)
      << rig.fake.statuses.back().detail;
  EXPECT_FALSE(rig.fake.incisions.empty());  // published from the start so the controller has it
  rig.fake.publish_state = true;
  rig.run_for(1.0);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);  // still no controller heartbeat
  EXPECT_NE(rig.fake.statuses.back().detail.find("rcm_controller heartbeat"), std::string::npos);
  EXPECT_TRUE(rig.fake.requests.empty());
  rig.fake.controller_alive = true;
  rig.run_for(120.0);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kDone) << rig.runner.detail();
  EXPECT_EQ(rig.fake.statuses.back().state, scenario_status_t::STATE_DONE);
  EXPECT_EQ(rig.fake.statuses.back().num_steps, 9);
  // Approach: TRACK then RCM; each return: HOLD, TRACK, RCM.
  const std::vector<int8_t> expected = {1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2};
  EXPECT_EQ(rig.fake.requests, expected);
  ASSERT_EQ(rig.fake.plans.size(), 5u);
  EXPECT_EQ(rig.plan_requests, 5);
  EXPECT_EQ(rig.fake.plans[0].name, "approach");
  // Every plan ends exactly at the approach pose.
  for (const plan_t& p : rig.fake.plans) {
    const auto last = static_cast<std::size_t>(p.num_points - 1) * static_cast<std::size_t>(p.num_joints);
    for (int j = 0; j < p.num_joints; ++j) {
      EXPECT_EQ(p.positions[last + static_cast<std::size_t>(j)], rig.runner.approach_pose()[j]) << p.name;
    }
  }
  EXPECT_LT(rig.runner.last_plan().position_error, 1e-6);
  EXPECT_GT(rig.fake.motions, 4 * 3 * 50 - 10);  // 50 Hz during four 3 s runs (and their retraces)
  // Each step reported its start and its end.
  int starts = 0;
  for (std::size_t k = 1; k < rig.fake.statuses.size(); ++k) {
    if (rig.fake.statuses[k].step_index != rig.fake.statuses[k - 1].step_index) ++starts;
  }
  EXPECT_EQ(starts, 9);
  // `run: K` is reported as a move of run K, the return after it as belonging to run K.
  for (const scenario_status_t& st : rig.fake.statuses) {
    if (st.state != scenario_status_t::STATE_RUNNING || st.step_index < 1) continue;
    const int k = (st.step_index - 1) / 2;
    EXPECT_EQ(st.step_kind, st.step_index % 2 == 1 ? "move" : "return") << st.step_index;
    EXPECT_EQ(st.run_index, k) << st.step_index;
  }
}

TEST(ScenarioRunner, LatePlanResultLeavesEveryTickOfTheWaitPublishingIncisionAndStatus) {
  Rig rig(write_scenario("late", kShortSteps));
  rig.plan_delay_ticks = 150;  // 3 s of planning, 150 ticks
  rig.run_for(60.0);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kDone) << rig.runner.detail();
  ASSERT_EQ(rig.plan_requests, 2);  // the approach and the move back of the return
  // The ticks while a plan was out: none waited, every one went on with what is due.
  std::size_t waiting = 0;
  int64_t last_incision = 0, last_status = 0;
  for (const TickLog& t : rig.ticks) {
    if (t.incisions > 0) last_incision = t.now;
    if (t.statuses > 0) last_status = t.now;
    if (!t.planning) continue;
    ++waiting;
    EXPECT_EQ(t.plans + t.requests + t.motions, 0) << "at " << t.now;  // nothing sent before the plan is there
    if (last_incision > 0) {
      EXPECT_LE(t.now - last_incision, 1'000'000) << "incision (1 Hz) missing at " << t.now;
    }
    if (last_status > 0) {
      EXPECT_LE(t.now - last_status, 500'000) << "scenario status (2 Hz) missing at " << t.now;
    }
  }
  EXPECT_GE(waiting, 2u * 149u);
  // What the operator saw meanwhile: the step running, its time going on, the reason.
  int planning_statuses = 0;
  double last_elapsed = -1.0;
  for (const scenario_status_t& st : rig.fake.statuses) {
    if (st.step_index != 0 || st.detail != "planning the approach") continue;
    ++planning_statuses;
    EXPECT_EQ(st.state, scenario_status_t::STATE_RUNNING);
    EXPECT_GT(st.step_elapsed, last_elapsed);
    last_elapsed = st.step_elapsed;
  }
  EXPECT_GE(planning_statuses, 6);  // 3 s at 2 Hz
  EXPECT_GT(last_elapsed, 2.5);
  EXPECT_EQ(rig.delivered, (std::vector<bool>{true, true}));
}

TEST(ScenarioRunner, PlanningFailureEndsTheScenarioAsFailedWithThePlannersMessage) {
  Rig rig(write_scenario("unplannable", kShortSteps));
  rig.plan_delay_ticks = 40;
  rig.answer = [](const PlanRequest&) {
    ApproachPlan plan;
    plan.failure = "no approach pose keeps 0.005 m clearance from the ring";
    return plan;
  };
  rig.run_for(10.0);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kFailed);
  EXPECT_EQ(rig.runner.step_index(), 0);
  EXPECT_EQ(rig.runner.detail(), "approach: no approach pose keeps 0.005 m clearance from the ring");
  ASSERT_FALSE(rig.fake.statuses.empty());
  EXPECT_EQ(rig.fake.statuses.back().state, scenario_status_t::STATE_FAILED);
  EXPECT_EQ(rig.fake.statuses.back().detail, rig.runner.detail());
  EXPECT_TRUE(rig.fake.plans.empty());
  EXPECT_EQ(rig.fake.requests, (std::vector<int8_t>{controller_request_t::MODE_HOLD}));  // stop where the arm is
}

TEST(ScenarioRunner, SafetyStopWhilePlanningAbortsAndTheLatePlanIsDropped) {
  Rig rig(write_scenario("stop_planning", kShortSteps));
  rig.fake.monitor_alive = true;
  rig.plan_delay_ticks = 100;
  rig.run_for(0.5);
  ASSERT_TRUE(rig.runner.planning());
  rig.fake.safety_state = safety_t::STATE_STOP;
  rig.run_for(3.0);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kAborted);
  EXPECT_NE(rig.runner.detail().find("clearance 0.001"), std::string::npos) << rig.runner.detail();
  for (int i = 0; i < 120; ++i) rig.step();  // the plan comes back after the abort
  EXPECT_EQ(rig.delivered, std::vector<bool>{false});
  EXPECT_TRUE(rig.fake.plans.empty());
  EXPECT_EQ(rig.fake.mode, rcm_status_t::MODE_HOLD);
}

TEST(ScenarioRunner, PlanNotBackWithinThePlanTimeoutFailsTheStep) {
  ScenarioRunnerConfig config;
  config.plan_timeout = 2.0;
  Rig rig(write_scenario("slow_plan", kShortSteps), config);
  rig.plan_delay_ticks = 1000;
  rig.run_for(10.0);
  expect_ended(rig, ScenarioState::kFailed, "approach: no plan from the planner after 2 s");
}

TEST(ScenarioRunner, ArmMovingWhilePlanningFailsInsteadOfSendingAPlanFromAnotherState) {
  Rig rig(write_scenario("moved", kShortSteps));
  rig.plan_delay_ticks = 20;
  rig.run_for(0.2);
  ASSERT_TRUE(rig.runner.planning());
  rig.fake.q()[1] += 3.0 * M_PI / 180.0;  // something else moves the arm by 3 deg
  rig.run_for(2.0);
  expect_ended(rig, ScenarioState::kFailed, "approach: the arm moved 3 deg while the plan was computed");
  EXPECT_TRUE(rig.fake.plans.empty());
}

TEST(ScenarioRunner, InsertStepStopsAtTheRequestedDepth) {
  Rig rig(write_scenario("insert",
                         "steps:\n  - approach\n  - insert: {depth: 2, speed: 1}\n  - hold: {duration: 0.5}\n"
                         "  - insert: {depth: 0.5, speed: 2}\n"));
  rig.run_for(60.0);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kDone) << rig.runner.detail();
  EXPECT_NEAR(rig.fake.depth, 0.005, 2 * 0.02 * kTick * 1e-6 + kDepthTol);
  EXPECT_NEAR(rig.fake.max_insertion_speed, 0.02, 1e-12);
}

TEST(ScenarioRunner, SafetyStopDuringAStepAbortsWithTheReason) {
  Rig rig(write_scenario("stop", kRunSteps));
  rig.fake.monitor_alive = true;
  ASSERT_NO_FATAL_FAILURE(run_into_the_run(rig));
  rig.fake.safety_state = safety_t::STATE_STOP;
  rig.run_for(1.0);
  expect_ended(rig, ScenarioState::kAborted, "safety stop from 'distance_monitor': link 3 clearance 0.001");
}

TEST(ScenarioRunner, StopLatchedInTheControllerAbortsTheRunningStepWithItsCause) {
  Rig rig(write_scenario("latched", kRunSteps));
  ASSERT_NO_FATAL_FAILURE(run_into_the_run(rig));
  rig.fake.stop_latched = true;  // e.g. the controller lost the monitor
  rig.step();
  expect_ended(rig, ScenarioState::kAborted, "stop latched in rcm_controller (monitor_lost)");
}

TEST(ScenarioRunner, WaitsWhileTheMonitorReportsAStopOrTheControllerHoldsALatchedStop) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.monitor_alive = true;
  rig.fake.safety_state = safety_t::STATE_STOP;
  rig.run_for(2.0);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);
  EXPECT_NE(rig.fake.statuses.back().detail.find("safety stop"), std::string::npos) << rig.fake.statuses.back().detail;
  rig.fake.safety_state = safety_t::STATE_OK;
  rig.fake.stop_latched = true;
  rig.run_for(1.0);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);
  EXPECT_NE(rig.fake.statuses.back().detail.find("stop latched in rcm_controller"), std::string::npos)
      << rig.fake.statuses.back().detail;
  rig.fake.stop_latched = false;
  rig.run_for(0.5);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kRunning);
}

// A restarted planner: the controller still names the dead planner's incision, then latches on the
// new planner's first one (a writer change). The step must not start in between.
TEST(ScenarioRunner, ARestartedPlannerStartsOnlyOnceTheControllerUsesItsIncision) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.old_incision_seq = 40;  // the dead planner ran for 40 s (a still incision: 1 Hz)
  rig.run_for(1.0);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);
  EXPECT_TRUE(rig.fake.requests.empty());
  EXPECT_NE(rig.fake.statuses.back().detail.find("rcm_controller to use this planner's incision"), std::string::npos)
      << rig.fake.statuses.back().detail;
  rig.fake.stop_latched = true;  // the latch on the writer change arrives
  rig.run_for(1.0);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);
  EXPECT_NE(rig.fake.statuses.back().detail.find("stop latched in rcm_controller"), std::string::npos)
      << rig.fake.statuses.back().detail;
  rig.fake.stop_latched = false;  // the operator's clear: the controller takes the new incisions
  rig.fake.old_incision_seq = -1;
  rig.run_for(0.5);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kRunning) << rig.runner.detail();
}

TEST(ScenarioRunner, DoesNotStartWhileTwoControllersSendHeartbeats) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  for (int i = 0; i < 25; ++i) {  // a second system's controller, pid 77, beside the fake's pid 1
    rig.runner.on_heartbeat(rig.fake.heartbeat("rcm_controller", "running", 77, rig.wall()), rig.now, rig.wall());
    rig.step();
  }
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);
  EXPECT_TRUE(rig.fake.requests.empty());
  EXPECT_NE(rig.fake.statuses.back().detail.find("a single rcm_controller (2 processes"), std::string::npos)
      << rig.fake.statuses.back().detail;
}

TEST(ScenarioRunner, ControllerRestartDuringAStepFailsTheScenario) {
  Rig rig(write_scenario("restart", kRunSteps));
  ASSERT_NO_FATAL_FAILURE(run_into_the_run(rig));
  // pid 1 stops, pid 2 starts at once: a new controller in HOLD that knows no plan.
  rig.runner.on_heartbeat(rig.fake.heartbeat("rcm_controller", "stopping", 1, rig.wall()), rig.now, rig.wall());
  rig.runner.on_heartbeat(rig.fake.heartbeat("rcm_controller", "running", 2, rig.wall()), rig.now, rig.wall());
  rig.fake.controller_pid = 2;
  rig.step();
  expect_ended(rig, ScenarioState::kFailed, "rcm_controller restarted (pid 2, was 1)");
}

TEST(ScenarioRunner, SecondControllerOnTheBusDuringAStepFailsTheScenario) {
  Rig rig(write_scenario("second_controller", kRunSteps));
  ASSERT_NO_FATAL_FAILURE(run_into_the_run(rig));
  rig.runner.on_heartbeat(rig.fake.heartbeat("rcm_controller", "running", 9, rig.wall()), rig.now, rig.wall());
  rig.step();
  expect_ended(rig, ScenarioState::kFailed, "2 rcm_controller processes on the bus");
}

TEST(ScenarioRunner, RefusedRcmEntryFailsTheScenarioWithTheReason) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.refuse_rcm = true;
  rig.run_for(30.0);
  expect_ended(rig, ScenarioState::kFailed, "did not enter RCM");
  EXPECT_EQ(rig.runner.step_index(), 0);
}

const char* kHandsOnSteps =
    "steps:\n  - approach\n  - insert: {depth: 2, speed: 1}\n  - hands_on:\n      duration: 2\n"
    "      forces:\n        - {axis: axial, amplitude: 5, frequency: 1}\n"
    "        - {axis: lateral_o, amplitude: -3, start: 0.5, duration: 1}\n"
    "        - {axis: twist, amplitude: 0.1, frequency: 0.5, phase: 90}\n"
    "  - insert: {depth: -1, speed: 1}\n";

TEST(ScenarioRunner, HandsOnStepEntersHandsOnPublishesTheHandProfileAtTheHandleAndReturnsToRcm) {
  Rig rig(write_scenario("hands_on", kHandsOnSteps));
  EXPECT_DOUBLE_EQ(rig.runner.tick_rate(), 100.0);  // the node ticks at the hand rate
  rig.run_for(60.0);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kDone) << rig.runner.detail();
  const std::vector<int8_t>& r = rig.fake.requests;
  const auto hands_on = std::find(r.begin(), r.end(), controller_request_t::MODE_HANDS_ON);
  ASSERT_NE(hands_on, r.end());
  ASSERT_NE(hands_on + 1, r.end());
  EXPECT_EQ(*(hands_on + 1), controller_request_t::MODE_RCM);
  const std::vector<wrench_t>& hands = rig.fake.hands;
  // 2 s at one sample per 20 ms tick (the test ticks at 50 Hz), plus the zeros around it.
  ASSERT_GE(hands.size(), 100u);
  const HandProfile& profile = rig.runner.scenario().steps[2].hand;
  double max_force = 0.0, max_torque = 0.0;
  for (std::size_t k = 0; k < hands.size(); ++k) {
    const wrench_t& w = hands[k];
    EXPECT_EQ(w.seq, static_cast<int64_t>(k));
    EXPECT_EQ(w.frame, wrench_t::FRAME_TOOL);
    EXPECT_EQ(w.point[0], 0.0);
    EXPECT_EQ(w.point[2], -rig.arm.tool_handle);
    EXPECT_TRUE(w.compensated);
    EXPECT_EQ(w.sensor_sequence, -1);
    EXPECT_EQ(w.source, "sim-hand");
    max_force = std::max(max_force, std::abs(w.force[2]));
    max_torque = std::max(max_torque, std::abs(w.torque[2]));
  }
  EXPECT_GT(max_force, 4.5);
  EXPECT_LT(max_force, 5.0 + 1e-9);
  EXPECT_GT(max_torque, 0.09);
  // The samples are the profile at the step time: find the sample with the largest lateral push.
  const auto strongest = std::min_element(hands.begin(), hands.end(),
                                          [](const wrench_t& a, const wrench_t& b) { return a.force[1] < b.force[1]; });
  EXPECT_NEAR(strongest->force[1], -3.0, 1e-9);
  EXPECT_NEAR(profile.wrench(1.0)[1], -3.0, 1e-12);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(hands.back().force[i], 0.0);
    EXPECT_EQ(hands.back().torque[i], 0.0);
    EXPECT_EQ(hands.front().force[i], 0.0);
  }
  // No scripted v_u under the hand: the controller's target model moves the tool.
  const auto hands_on_status = std::find_if(rig.fake.statuses.begin(), rig.fake.statuses.end(),
                                            [](const scenario_status_t& st) { return st.step_kind == "hands_on"; });
  ASSERT_NE(hands_on_status, rig.fake.statuses.end());
  EXPECT_EQ(hands_on_status->step_duration, 2.0);
  EXPECT_EQ(hands_on_status->v_u[0], 0.0);
}

TEST(ScenarioRunner, RefusedHandsOnEntryFailsTheStepWithTheReason) {
  Rig rig(write_scenario("hands_on_refused", kHandsOnSteps));
  rig.fake.refuse_hands_on = true;
  rig.run_for(60.0);
  expect_ended(rig, ScenarioState::kFailed, "did not enter HANDS_ON");
  EXPECT_EQ(rig.runner.step_index(), 2);
  ASSERT_FALSE(rig.fake.hands.empty());
  EXPECT_EQ(rig.fake.hands.back().force[2], 0.0);
}

TEST(ScenarioRunner, ControllerLeavingHandsOnDuringTheStepFailsItAndTheHandLetsGo) {
  Rig rig(write_scenario("hands_on_left", kHandsOnSteps));
  std::size_t last_drop = 0;
  for (int i = 0; i < 3000 && !rig.runner.finished(); ++i) {
    rig.step();
    // A stale wrench every 10 hand samples in HANDS_ON: the controller drops back to RCM each time.
    if (rig.fake.mode == rcm_status_t::MODE_HANDS_ON && rig.fake.hands.size() > last_drop + 10 &&
        rig.fake.hands.size() > 40) {
      rig.fake.mode = rcm_status_t::MODE_RCM;
      last_drop = rig.fake.hands.size();
    }
  }
  expect_ended(rig, ScenarioState::kFailed, "left HANDS_ON");
  EXPECT_NE(rig.runner.detail().find("3 re-entries"), std::string::npos) << rig.runner.detail();
  ASSERT_FALSE(rig.fake.hands.empty());
  for (int i = 0; i < 3; ++i) EXPECT_EQ(rig.fake.hands.back().force[i], 0.0);
}

TEST(ScenarioRunner, OneFallBackToRcmDuringHandsOnIsRiddenThroughByAskingForHandsOnAgain) {
  Rig rig(write_scenario("hands_on_once", kHandsOnSteps));
  bool dropped = false;
  std::size_t hands_at_drop = 0;
  int refused_until = -1;
  for (int i = 0; i < 20000 && !rig.runner.finished(); ++i) {
    rig.step();
    if (!dropped && rig.fake.mode == rcm_status_t::MODE_HANDS_ON && rig.fake.hands.size() > 40) {
      rig.fake.mode = rcm_status_t::MODE_RCM;  // one stale wrench ...
      rig.fake.refuse_hands_on = true;         // ... still stale when the planner first asks again
      refused_until = i + 40;
      dropped = true;
      hands_at_drop = rig.fake.hands.size();
    }
    if (i == refused_until) rig.fake.refuse_hands_on = false;
  }
  ASSERT_TRUE(dropped);
  EXPECT_EQ(rig.runner.state(), ScenarioState::kDone) << rig.runner.detail();
  // The hand let go (zeros) while the controller was asked again, then pushed on.
  bool zero_after_drop = false, force_after = false;
  for (std::size_t k = hands_at_drop; k < rig.fake.hands.size(); ++k) {
    const wrench_t& w = rig.fake.hands[k];
    const double f = std::abs(w.force[0]) + std::abs(w.force[1]) + std::abs(w.force[2]);
    if (f == 0.0 && !force_after) zero_after_drop = true;
    if (f > 0.0 && zero_after_drop) force_after = true;
  }
  EXPECT_TRUE(zero_after_drop);
  EXPECT_TRUE(force_after);
}

// The 7-joint hands-on scenarios: the start is inside the joint limits and the approach plans.
TEST(ScenarioRunner, SevenJointHandsOnScenariosStartInsideTheLimitsAndTheirApproachPlans) {
  for (const char* file : {"hands_on_iiwa14.yaml", "hands_on_panda.yaml", "hands_on.yaml"}) {
    const Scenario s = load_scenario(source_path(std::string("config/scenarios/") + file));
    const ArmModel arm = load_arm_model(s.arm_path);
    ASSERT_EQ(s.start.size(), arm.dof()) << file;
    for (int i = 0; i < arm.dof(); ++i) {
      EXPECT_GT(s.start[i], arm.joints[static_cast<std::size_t>(i)].q_min + 0.05) << file << " joint " << i;
      EXPECT_LT(s.start[i], arm.joints[static_cast<std::size_t>(i)].q_max - 0.05) << file << " joint " << i;
    }
    const ApproachPlanner planner = make_approach_planner(arm, s, ApproachSettings{});
    PlanRequest request;
    request.start = s.start;
    const ApproachPlan plan = plan_for(planner, s.runs, request);
    EXPECT_TRUE(plan.ok) << file << ": " << plan.failure;
    std::cout << file << ": approach " << plan.route << ", " << plan.trajectory.duration() << " s, min clearance "
              << plan.min_clearance << " m, goal error " << plan.position_error << " m\n";
  }
}

TEST(ScenarioRunner, BreathingIncisionMovesFromTheFirstRcmStepWithItsVelocity) {
  Rig rig(write_scenario("breathing", "runs: [{v_u: [1, 0, 0, 0], duration: 2}]\nsteps: [approach, {run: 0}, return]\n",
                         "  motion: {amplitude: 0.5, frequency: 0.25, direction: [0, 0, 2]}\n"));
  rig.run_for(60.0);
  ASSERT_EQ(rig.runner.state(), ScenarioState::kDone) << rig.runner.detail();
  const Eigen::Vector3d c = rig.runner.scenario().incision.center;
  double max_offset = 0.0;
  std::size_t first_moving = 0;
  for (std::size_t k = 0; k < rig.fake.incisions.size(); ++k) {
    const incision_t& m = rig.fake.incisions[k];
    EXPECT_NEAR(m.centre[0], c[0], 1e-12);  // only along z
    max_offset = std::max(max_offset, std::abs(m.centre[2] - c[2]));
    if (!first_moving && m.linear_velocity[2] != 0.0) first_moving = k;
  }
  ASSERT_GT(first_moving, 0u);
  // Still (1 Hz) during the approach, at the still centre; then the motion starts at sin(0) = 0.
  EXPECT_NEAR(rig.fake.incisions[first_moving].centre[2], c[2], 1e-12);
  EXPECT_NEAR(rig.fake.incisions[first_moving].linear_velocity[2], 0.005 * 2 * M_PI * 0.25, 1e-9);
  EXPECT_GT(max_offset, 0.004);
  EXPECT_LE(max_offset, 0.005 + 1e-12);
  // The return under a moving incision is the retrace only: no second plan.
  EXPECT_EQ(rig.fake.plans.size(), 1u);
}

TEST(ScenarioRunner, BadInputIsRejectedWithItsReasonAndNeverApplied) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  joint_state_t bad = rig.fake.joint_state(rig.wall());
  bad.positions[2] = std::nan("");
  EXPECT_EQ(rig.runner.on_joint_state(bad, rig.now, rig.wall()).reason, service::Reject::kNonFinite);
  heartbeat_t hb = rig.fake.heartbeat("rcm_controller", "running", 1, rig.wall());
  hb.period = -1.0;
  EXPECT_EQ(rig.runner.on_heartbeat(hb, rig.now, rig.wall()).reason, service::Reject::kOutOfRange);
  rcm_status_t st = rig.fake.status(rig.wall());
  st.mode = 7;
  EXPECT_EQ(rig.runner.on_rcm_status(st, rig.now, rig.wall()).reason, service::Reject::kOutOfRange);
  rig.runner.step(rig.now, rig.wall());
  EXPECT_EQ(rig.runner.state(), ScenarioState::kWaiting);  // none of them counts as seen
}

TEST(ScenarioRunner, ConfigOutOfRangeIsRefusedNamingTheFieldAndTheRange) {
  ScenarioRunnerConfig config;
  config.plan_timeout = 0.0;
  try {
    config.validate();
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("planner: plan_timeout = 0: expected a finite value in [0.1, 3600] s"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace trocar
