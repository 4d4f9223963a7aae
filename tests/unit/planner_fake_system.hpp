#pragma once

// Stand-in for rcm_controller, the arm and the safety monitor, as the planner's tests see them:
// joint states that follow the plan under TRACK, an rcm_status_t with the mode and an insertion
// depth integrated from the tool motion, heartbeats and safety verdicts. No LCM: the pure
// ScenarioRunner test hands the messages over directly, the PlannerNode test over memq://.

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/tool_motion_t.hpp"
#include "trocar/types.hpp"
#include "trocar/wrench_t.hpp"

namespace trocar::testing_planner {

constexpr int64_t kTick = 20'000;  // 50 Hz [us]

inline std::string source_path(const std::string& rel) { return std::string(TROCAR_SOURCE_DIR) + "/" + rel; }

// The report's ring and lab_arm with the given extra YAML (steps:, runs:, incision motion).
inline std::string write_scenario(const std::string& name, const std::string& extra, const std::string& motion = "") {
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

// The controller, the arm and the monitor, moved on by advance() and told the planner's outputs.
class FakeSystem {
 public:
  explicit FakeSystem(JointVector start) : q_(std::move(start)) {}

  // The controller's reaction to the planner's messages.
  void on_plan(const plan_t& msg) { plans.push_back(msg); }
  void on_request(const controller_request_t& msg, int64_t now) {
    requests.push_back(msg.mode);
    if (lose_holds > 0 && msg.mode == controller_request_t::MODE_HOLD) {
      --lose_holds;  // lost on the way (a flooded socket)
      return;
    }
    if (msg.mode == controller_request_t::MODE_TRACK) {
      mode = rcm_status_t::MODE_TRACK;
      track_start_ = now;
    } else if (msg.mode == controller_request_t::MODE_RCM) {
      if (!refuse_rcm) mode = rcm_status_t::MODE_RCM;
    } else if (msg.mode == controller_request_t::MODE_HANDS_ON) {
      if (!refuse_hands_on && mode == rcm_status_t::MODE_RCM) mode = rcm_status_t::MODE_HANDS_ON;
    } else {
      mode = rcm_status_t::MODE_HOLD;
      v_insert_ = 0.0;
    }
  }
  void on_hand(const wrench_t& msg) { hands.push_back(msg); }
  void on_motion(const tool_motion_t& msg) {
    ++motions;
    v_insert_ = msg.insertion_speed;
    max_insertion_speed = std::max(max_insertion_speed, std::abs(msg.insertion_speed));
  }
  void on_scenario(const scenario_status_t& msg) { statuses.push_back(msg); }
  void on_incision(const incision_t& msg) { incisions.push_back(msg); }

  // The arm moves for one tick ending at monotonic `now` [us].
  void advance(int64_t now) {
    if (mode == rcm_status_t::MODE_TRACK && !plans.empty()) follow_plan(now);
    if (mode == rcm_status_t::MODE_RCM) depth += v_insert_ * static_cast<double>(kTick) * 1e-6;
  }

  joint_state_t joint_state(int64_t wall) {
    joint_state_t js = stamped<joint_state_t>(wall, state_seq_);
    js.command_seq = -1;
    js.num_joints = static_cast<int32_t>(q_.size());
    for (int i = 0; i < q_.size(); ++i) {
      js.names.push_back("joint" + std::to_string(i + 1));
      js.positions.push_back(q_[i]);
      js.velocities.push_back(0.0);
    }
    return js;
  }
  rcm_status_t status(int64_t wall) {
    rcm_status_t st = stamped<rcm_status_t>(wall, status_seq_);
    st.mode = mode;
    st.joint_state_seq = state_seq_ - 1;
    // As the controller: the last incision it accepted, or the one a dead planner left behind.
    st.incision_seq = old_incision_seq >= 0 ? old_incision_seq : incisions.empty() ? -1 : incisions.back().seq;
    st.x_c_norm = 1e-5;
    st.insertion_depth = depth;
    st.stop_latched = stop_latched;
    st.stop_cause = stop_latched ? safety_t::CAUSE_MONITOR_LOST : safety_t::CAUSE_NONE;
    st.stop_reason = stop_latched ? "distance_monitor silent for 0.6 s" : "";
    return st;
  }
  heartbeat_t heartbeat(const std::string& service, const std::string& state, int32_t pid, int64_t wall) {
    heartbeat_t hb = stamped<heartbeat_t>(wall, heartbeat_seq_);
    hb.service = service;
    hb.pid = pid;
    hb.state = state;
    hb.period = 0.5;
    return hb;
  }
  safety_t safety(int64_t wall) {
    safety_t sf = stamped<safety_t>(wall, safety_seq_);
    sf.state = safety_state;
    sf.cause = safety_state == safety_t::STATE_STOP ? safety_t::CAUSE_CLEARANCE : safety_t::CAUSE_NONE;
    sf.reason = safety_state == safety_t::STATE_STOP ? "link 3 clearance 0.001 m < 0.002 m" : "";
    sf.source = "distance_monitor";
    sf.clear_seq = -1;
    return sf;
  }
  // True when the heartbeats are due at `now` (every 0.5 s) [us].
  bool heartbeat_due(int64_t now) {
    if (now - last_heartbeat_ < 500'000) return false;
    last_heartbeat_ = now;
    return true;
  }

  // What the fake does.
  bool publish_state = true;
  bool controller_alive = true;
  int32_t controller_pid = 1;
  bool monitor_alive = false;
  bool refuse_rcm = false;
  bool refuse_hands_on = false;  // a MODE_HANDS_ON request is ignored
  int lose_holds = 0;            // this many MODE_HOLD requests never arrive
  std::vector<wrench_t> hands;   // the simulated hand's samples, in order
  bool stop_latched = false;
  int64_t old_incision_seq = -1;  // >= 0: the status names this seq of a previous planner's incision
  int8_t safety_state = safety_t::STATE_OK;
  // What it saw and where it is.
  std::vector<int8_t> requests;
  std::vector<plan_t> plans;
  std::vector<scenario_status_t> statuses;
  std::vector<incision_t> incisions;
  int64_t motions = 0;
  double max_insertion_speed = 0.0;
  double depth = 0.0;
  int8_t mode = rcm_status_t::MODE_HOLD;
  JointVector& q() { return q_; }

 private:
  // A message stamped with wall time `wall` [us] and the next number of its own sequence `seq`.
  template <typename T>
  static T stamped(int64_t wall, int64_t& seq) {
    T msg{};
    msg.utime = wall;
    msg.seq = seq++;
    return msg;
  }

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

  JointVector q_;
  int64_t state_seq_ = 0, status_seq_ = 0, heartbeat_seq_ = 0, safety_seq_ = 0;
  int64_t last_heartbeat_ = -1'000'000'000;
  int64_t track_start_ = 0;
  double v_insert_ = 0.0;
};

}  // namespace trocar::testing_planner
