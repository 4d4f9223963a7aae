// Planner driven with memq:// and a ManualClock against a fake controller and arm: joint states that
// follow the plan under TRACK, an rcm_status_t with the mode and an integrated insertion depth.
#include "planner.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <string>
#include <vector>

#include "trocar/service/clock.hpp"

namespace trocar {
namespace {

constexpr int64_t kTick = 20'000;  // 50 Hz [us]
constexpr double kDepthTol = 2e-4;  // one tick of insertion at 1 cm/s, and then some [m]

std::string source_path(const std::string& rel) { return std::string(TROCAR_SOURCE_DIR) + "/" + rel; }

// The report's ring and lab_arm with the given extra YAML (steps:, runs:, incision motion).
std::string write_scenario(const std::string& name, const std::string& extra, const std::string& motion = "") {
  const auto path = std::filesystem::temp_directory_path() /
                    ("trocar_planner_test_" + name + "_" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(path) << "name: " << name << "\narm: " << source_path("config/arms/lab_arm.yaml")
                      << "\nunits: {length: cm, angle: deg}\nstart: [5, 75, 20, 45, -30, 45]\n"
                         "incision:\n  center: [14.44, -10.653, 15.187]\n  rotation:\n"
                         "    - [-0.439385042, 0.642787610, 0.627506872]\n"
                         "    - [0.368687826, 0.766044443, -0.526540785]\n"
                         "    - [-0.819152044, 0.000000000, -0.573576436]\n"
                         "  radius: 4.5\n  tube_radius: 0.1\n"
                      << motion << "approach: {standoff: 4.0, clearance_margin: 0.5}\n"
                      << extra;
  return path.string();
}

// Stands in for rcm_controller and the arm on the planner's memq:// instance.
class FakeSystem {
 public:
  FakeSystem(Planner& planner, service::ManualClock& clock) : planner_(planner), clock_(clock) {
    const Scenario& s = planner.scenario();
    q_ = s.start;
    lcm::LCM& lcm = planner.node().lcm();
    lcm.subscribe("TROCAR_PLAN", &FakeSystem::on_plan, this);
    lcm.subscribe("TROCAR_CONTROLLER_REQUEST", &FakeSystem::on_request, this);
    lcm.subscribe("TROCAR_TOOL_MOTION", &FakeSystem::on_motion, this);
    lcm.subscribe("TROCAR_SCENARIO_STATUS", &FakeSystem::on_scenario, this);
    lcm.subscribe("TROCAR_INCISION", &FakeSystem::on_incision, this);
  }

  // One 50 Hz period: the fake moves, publishes, then the planner ticks.
  void step() {
    clock_.advance(kTick);
    const int64_t now = clock_.now();
    if (mode_ == rcm_status_t::MODE_TRACK) follow_plan(now);
    if (mode_ == rcm_status_t::MODE_RCM) depth_ += v_insert_ * static_cast<double>(kTick) * 1e-6;
    lcm::LCM& lcm = planner_.node().lcm();
    if (publish_state) {
      joint_state_t js{};
      js.utime = clock_.wall_utime();
      js.seq = state_seq_++;
      js.command_seq = -1;
      js.num_joints = static_cast<int32_t>(q_.size());
      for (int i = 0; i < q_.size(); ++i) {
        js.names.push_back("joint" + std::to_string(i + 1));
        js.positions.push_back(q_[i]);
        js.velocities.push_back(0.0);
      }
      lcm.publish("TROCAR_JOINT_STATE", &js);
      rcm_status_t st{};
      st.utime = clock_.wall_utime();
      st.seq = status_seq_++;
      st.mode = mode_;
      st.joint_state_seq = js.seq;
      st.x_c_norm = 1e-5;
      st.insertion_depth = depth_;
      lcm.publish("TROCAR_RCM_STATUS", &st);
    }
    if (controller_alive && now - last_heartbeat_ >= 500'000) {
      last_heartbeat_ = now;
      heartbeat("rcm_controller", "running; mode=hold");
      if (monitor_alive) heartbeat("distance_monitor", "running; safety=ok");
    }
    if (monitor_alive) {
      safety_t sf{};
      sf.utime = clock_.wall_utime();
      sf.seq = safety_seq_++;
      sf.state = safety_state;
      sf.cause = safety_state == safety_t::STATE_STOP ? safety_t::CAUSE_CLEARANCE : safety_t::CAUSE_NONE;
      sf.reason = safety_state == safety_t::STATE_STOP ? "link 3 clearance 0.001 m < 0.002 m" : "";
      sf.source = "distance_monitor";
      lcm.publish("TROCAR_SAFETY", &sf);
    }
    planner_.node().handle_pending();
    planner_.tick();
    planner_.node().handle_pending();  // the planner's outputs reach the fake
  }

  bool finished() const {
    return planner_.state() == ScenarioState::kDone || planner_.state() == ScenarioState::kFailed ||
           planner_.state() == ScenarioState::kAborted;
  }
  // Steps until the scenario ends or `seconds` of manual time have passed.
  void run_for(double seconds) {
    for (int64_t t = 0; t < static_cast<int64_t>(seconds * 1e6) && !finished(); t += kTick) step();
  }

  void heartbeat(const std::string& service, const std::string& state) {
    heartbeat_t hb{};
    hb.utime = clock_.wall_utime();
    hb.seq = heartbeat_seq_++;
    hb.service = service;
    hb.pid = 1;
    hb.state = state;
    hb.period = 0.5;
    planner_.node().lcm().publish("TROCAR_HEARTBEAT", &hb);
  }

  bool publish_state = true;
  bool controller_alive = true;
  bool monitor_alive = false;
  bool refuse_rcm = false;
  int8_t safety_state = safety_t::STATE_OK;
  std::vector<int8_t> requests;
  std::vector<plan_t> plans;
  std::vector<scenario_status_t> statuses;
  std::vector<incision_t> incisions;
  int64_t motions = 0;
  double max_insertion_speed = 0.0;
  double depth_ = 0.0;
  int8_t mode_ = rcm_status_t::MODE_HOLD;
  JointVector q_;

 private:
  void follow_plan(int64_t now) {
    const plan_t& p = plans.back();
    const double t = static_cast<double>(now - track_start_) * 1e-6;
    const auto nj = static_cast<std::size_t>(p.num_joints);
    std::size_t k = 0;
    while (k + 1 < static_cast<std::size_t>(p.num_points) && p.time_from_start[k + 1] <= t) ++k;
    const std::size_t k1 = std::min(k + 1, static_cast<std::size_t>(p.num_points) - 1);
    const double span = p.time_from_start[k1] - p.time_from_start[k];
    const double s = span > 0 ? std::clamp((t - p.time_from_start[k]) / span, 0.0, 1.0) : 1.0;
    for (std::size_t j = 0; j < nj; ++j) {
      q_[static_cast<int>(j)] = p.positions[k * nj + j] + s * (p.positions[k1 * nj + j] - p.positions[k * nj + j]);
    }
  }
  void on_plan(const lcm::ReceiveBuffer*, const std::string&, const plan_t* msg) { plans.push_back(*msg); }
  void on_request(const lcm::ReceiveBuffer*, const std::string&, const controller_request_t* msg) {
    requests.push_back(msg->mode);
    if (msg->mode == controller_request_t::MODE_TRACK) {
      mode_ = rcm_status_t::MODE_TRACK;
      track_start_ = clock_.now();
    } else if (msg->mode == controller_request_t::MODE_RCM) {
      if (!refuse_rcm) mode_ = rcm_status_t::MODE_RCM;
    } else {
      mode_ = rcm_status_t::MODE_HOLD;
      v_insert_ = 0.0;
    }
  }
  void on_motion(const lcm::ReceiveBuffer*, const std::string&, const tool_motion_t* msg) {
    ++motions;
    v_insert_ = msg->insertion_speed;
    max_insertion_speed = std::max(max_insertion_speed, std::abs(msg->insertion_speed));
  }
  void on_scenario(const lcm::ReceiveBuffer*, const std::string&, const scenario_status_t* msg) {
    statuses.push_back(*msg);
  }
  void on_incision(const lcm::ReceiveBuffer*, const std::string&, const incision_t* msg) { incisions.push_back(*msg); }

  Planner& planner_;
  service::ManualClock& clock_;
  int64_t state_seq_ = 0, status_seq_ = 0, heartbeat_seq_ = 0, safety_seq_ = 0;
  int64_t last_heartbeat_ = -1'000'000'000;
  int64_t track_start_ = 0;
  double v_insert_ = 0.0;
};

struct Rig {
  explicit Rig(const std::string& scenario_path) : Rig(load_scenario(scenario_path)) {}
  explicit Rig(Scenario s)
      : clock(1'000'000), planner(load_arm_model(s.arm_path), s, PlannerConfig{}, memq_options(), clock),
        fake(planner, clock) {}
  static service::ServiceOptions memq_options() {
    service::ServiceOptions o;
    o.lcm_url = "memq://";
    return o;
  }
  service::ManualClock clock;
  Planner planner;
  FakeSystem fake;
};

TEST(Planner, WaitsForJointStateAndControllerThenRunsTheReportScenarioToDone) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.publish_state = false;
  rig.fake.controller_alive = false;
  rig.fake.run_for(1.0);
  EXPECT_EQ(rig.planner.state(), ScenarioState::kWaiting);
  ASSERT_FALSE(rig.fake.statuses.empty());
  EXPECT_EQ(rig.fake.statuses.back().state, scenario_status_t::STATE_WAITING);
  EXPECT_EQ(rig.fake.statuses.back().step_index, -1);
  EXPECT_NE(rig.fake.statuses.back().detail.find("joint state"), std::string::npos) << rig.fake.statuses.back().detail;
  EXPECT_FALSE(rig.fake.incisions.empty());  // published from the start so the controller has it
  rig.fake.publish_state = true;
  rig.fake.run_for(1.0);
  EXPECT_EQ(rig.planner.state(), ScenarioState::kWaiting);  // still no controller heartbeat
  EXPECT_TRUE(rig.fake.requests.empty());
  rig.fake.controller_alive = true;
  rig.fake.run_for(120.0);
  ASSERT_EQ(rig.planner.state(), ScenarioState::kDone) << rig.planner.detail();
  EXPECT_EQ(rig.fake.statuses.back().state, scenario_status_t::STATE_DONE);
  EXPECT_EQ(rig.fake.statuses.back().num_steps, 9);
  // Approach: TRACK then RCM; each return: HOLD, TRACK, RCM.
  const std::vector<int8_t> expected = {1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2};
  EXPECT_EQ(rig.fake.requests, expected);
  ASSERT_EQ(rig.fake.plans.size(), 5u);
  EXPECT_EQ(rig.fake.plans[0].name, "approach");
  // Every plan ends exactly at the approach pose.
  for (const plan_t& p : rig.fake.plans) {
    const auto last = static_cast<std::size_t>(p.num_points - 1) * static_cast<std::size_t>(p.num_joints);
    for (int j = 0; j < p.num_joints; ++j) {
      EXPECT_EQ(p.positions[last + static_cast<std::size_t>(j)], rig.planner.approach_pose()[j]) << p.name;
    }
  }
  EXPECT_LT(rig.planner.last_plan().position_error, 1e-6);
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

TEST(Planner, InsertStepStopsAtTheRequestedDepth) {
  Rig rig(write_scenario("insert", "steps:\n  - approach\n  - insert: {depth: 2, speed: 1}\n  - hold: {duration: 0.5}\n"
                                   "  - insert: {depth: 0.5, speed: 2}\n"));
  rig.fake.run_for(60.0);
  ASSERT_EQ(rig.planner.state(), ScenarioState::kDone) << rig.planner.detail();
  EXPECT_NEAR(rig.fake.depth_, 0.005, 2 * 0.02 * kTick * 1e-6 + kDepthTol);
  EXPECT_NEAR(rig.fake.max_insertion_speed, 0.02, 1e-12);
}

TEST(Planner, SafetyStopDuringAStepAbortsWithTheReason) {
  Rig rig(write_scenario("stop", "runs: [{v_u: [1, 0, 0, 0], duration: 5}]\nsteps: [approach, {run: 0}]\n"));
  rig.fake.monitor_alive = true;
  rig.fake.run_for(6.0);  // approach done, run under way
  ASSERT_EQ(rig.planner.state(), ScenarioState::kRunning) << rig.planner.detail();
  ASSERT_EQ(rig.planner.step_index(), 1);
  rig.fake.safety_state = safety_t::STATE_STOP;
  rig.fake.run_for(1.0);
  EXPECT_EQ(rig.planner.state(), ScenarioState::kAborted);
  EXPECT_NE(rig.planner.detail().find("safety stop"), std::string::npos) << rig.planner.detail();
  EXPECT_NE(rig.planner.detail().find("clearance 0.001"), std::string::npos) << rig.planner.detail();
  EXPECT_EQ(rig.fake.statuses.back().state, scenario_status_t::STATE_ABORTED);
  EXPECT_EQ(rig.fake.requests.back(), controller_request_t::MODE_HOLD);
}

TEST(Planner, WaitsWhileTheMonitorReportsAStop) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.monitor_alive = true;
  rig.fake.safety_state = safety_t::STATE_STOP;
  rig.fake.run_for(2.0);
  EXPECT_EQ(rig.planner.state(), ScenarioState::kWaiting);
  EXPECT_NE(rig.fake.statuses.back().detail.find("safety stop"), std::string::npos) << rig.fake.statuses.back().detail;
  rig.fake.safety_state = safety_t::STATE_OK;
  rig.fake.run_for(0.5);
  EXPECT_EQ(rig.planner.state(), ScenarioState::kRunning);
}

TEST(Planner, RefusedRcmEntryFailsTheScenarioWithTheReason) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  rig.fake.refuse_rcm = true;
  rig.fake.run_for(30.0);
  EXPECT_EQ(rig.planner.state(), ScenarioState::kFailed);
  EXPECT_EQ(rig.planner.step_index(), 0);
  EXPECT_NE(rig.planner.detail().find("did not enter RCM"), std::string::npos) << rig.planner.detail();
  EXPECT_EQ(rig.fake.statuses.back().state, scenario_status_t::STATE_FAILED);
}

TEST(Planner, BadInputIsCountedAndNeverApplied) {
  Rig rig(source_path("config/scenarios/report.yaml"));
  const char garbage[] = "\x01\x02 not an lcm message";
  rig.planner.node().lcm().publish("TROCAR_JOINT_STATE", garbage, sizeof garbage);
  joint_state_t bad{};
  bad.utime = rig.clock.wall_utime();
  bad.num_joints = 6;
  bad.names.assign(6, "j");
  bad.positions.assign(6, std::nan(""));
  bad.velocities.assign(6, 0.0);
  rig.planner.node().lcm().publish("TROCAR_JOINT_STATE", &bad);
  heartbeat_t hb{};
  hb.utime = rig.clock.wall_utime();
  hb.service = "rcm_controller";
  hb.state = "running";
  hb.period = -1.0;
  rig.planner.node().lcm().publish("TROCAR_HEARTBEAT", &hb);
  rig.planner.node().handle_pending();
  rig.planner.tick();
  EXPECT_EQ(rig.planner.node().rejected("TROCAR_JOINT_STATE", service::Reject::kUndecodable), 1);
  EXPECT_EQ(rig.planner.node().rejected("TROCAR_JOINT_STATE", service::Reject::kNonFinite), 1);
  EXPECT_EQ(rig.planner.node().rejected("TROCAR_HEARTBEAT", service::Reject::kOutOfRange), 1);
  EXPECT_EQ(rig.planner.state(), ScenarioState::kWaiting);
  EXPECT_NE(rig.planner.status().find("rejected=3"), std::string::npos) << rig.planner.status();
}

TEST(Planner, BreathingIncisionMovesFromTheFirstRcmStepWithItsVelocity) {
  Rig rig(write_scenario("breathing", "runs: [{v_u: [1, 0, 0, 0], duration: 2}]\nsteps: [approach, {run: 0}, return]\n",
                         "  motion: {amplitude: 0.5, frequency: 0.25, direction: [0, 0, 2]}\n"));
  rig.fake.run_for(60.0);
  ASSERT_EQ(rig.planner.state(), ScenarioState::kDone) << rig.planner.detail();
  const Eigen::Vector3d c = rig.planner.scenario().incision.center;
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

}  // namespace
}  // namespace trocar
