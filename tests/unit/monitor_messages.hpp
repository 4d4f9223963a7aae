#pragma once

// The messages the distance monitor's tests feed it (monitor_core_test, distance_monitor_test),
// each filled as its writer fills it.

#include <cstdint>
#include <string>

#include "trocar/clearance.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/types.hpp"

namespace trocar::test {

// auth.writer of each of the monitor's inputs, as their LcmNode would sign them (the cores order
// by (writer, seq); LcmNode has already checked the MAC and which writers may write).
inline constexpr int64_t kArmWriter = 0x0a0a000000000001;         //!< arm_sim or the bridge
inline constexpr int64_t kControllerWriter = 0x0c0c000000000001;  //!< rcm_controller
inline constexpr int64_t kIncisionWriter = 0x1c1c000000000001;    //!< tracker or the planner
inline constexpr int64_t kOperatorWriter = 0x0b0b000000000001;    //!< one `trocar safety` invocation

//! Sets num_joints, positions = `q` [rad] and velocities = 0 of a joint state or command.
template <typename JointMessage>
void set_joints(JointMessage& msg, const JointVector& q) {
  msg.num_joints = static_cast<int32_t>(q.size());
  msg.positions.assign(q.data(), q.data() + q.size());
  msg.velocities.assign(static_cast<std::size_t>(q.size()), 0.0);
}

//! A joint state at `q` [rad], at rest, stamped `utime` [us] with `seq`.
inline joint_state_t joint_state(const JointVector& q, int64_t utime, int64_t seq) {
  joint_state_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.command_seq = -1;
  msg.auth.writer = kArmWriter;
  for (int i = 0; i < q.size(); ++i) msg.names.push_back("joint" + std::to_string(i + 1));
  set_joints(msg, q);
  return msg;
}

//! A HOLD command at `q` [rad], stamped `utime` [us] with `seq`.
inline joint_command_t joint_command(const JointVector& q, int64_t utime, int64_t seq) {
  joint_command_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.mode = joint_command_t::MODE_HOLD;
  msg.source_seq = -1;
  msg.auth.writer = kControllerWriter;
  set_joints(msg, q);
  return msg;
}

//! `ring` as a still incision_t stamped `utime` [us] with `seq`.
inline incision_t incision(const Ring& ring, int64_t utime, int64_t seq) {
  incision_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  for (int i = 0; i < 3; ++i) {
    msg.centre[i] = ring.center[i];
    for (int j = 0; j < 3; ++j) msg.rotation[3 * i + j] = ring.rotation(i, j);
  }
  msg.radius = ring.radius;
  msg.tube_radius = ring.tube_radius;
  msg.auth.writer = kIncisionWriter;
  return msg;
}

//! An operator's command stamped `utime` [us] with `seq`, from `writer`; a clear names the monitor
//! `target_writer` at latch `target_latch` (what the CLI read from the last safety_t it heard).
inline safety_command_t safety_command(int8_t request, int64_t utime, int64_t seq, const std::string& who,
                                       int64_t writer = kOperatorWriter, int64_t target_writer = 0,
                                       int64_t target_latch = 0) {
  safety_command_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.request = request;
  msg.who = who;
  msg.reason = "test";
  if (request == safety_command_t::REQUEST_CLEAR) {
    msg.target_writer = target_writer;
    msg.target_latch = target_latch;
  }
  msg.auth.writer = writer;
  return msg;
}

//! A heartbeat of rcm_controller (pid, period [s], state) stamped `utime` [us] with `seq`.
inline heartbeat_t controller_heartbeat(int32_t pid, double period, const std::string& state, int64_t utime,
                                        int64_t seq) {
  heartbeat_t hb{};
  hb.utime = utime;
  hb.seq = seq;
  hb.service = "rcm_controller";
  hb.pid = pid;
  hb.state = state;
  hb.period = period;
  hb.auth.writer = kControllerWriter + pid;  // a new process is a new writer
  return hb;
}

//! The monitor's inputs as their writers send them: one seq counter per writer, +1 per message.
class MonitorInputs {
 public:
  //! joint_state() with the next seq.
  joint_state_t state(const JointVector& q, int64_t utime) { return joint_state(q, utime, state_seq_++); }
  //! joint_command() with the next seq.
  joint_command_t command(const JointVector& q, int64_t utime) { return joint_command(q, utime, command_seq_++); }
  //! incision() with the next seq.
  incision_t incision_of(const Ring& ring, int64_t utime) { return incision(ring, utime, incision_seq_++); }
  //! safety_command() from "monitor_test" with the next seq, a clear naming `target_writer` at
  //! `target_latch`.
  safety_command_t operator_command(int8_t request, int64_t utime, int64_t target_writer = 0,
                                    int64_t target_latch = 0) {
    return safety_command(request, utime, safety_command_seq_++, "monitor_test", kOperatorWriter, target_writer,
                          target_latch);
  }
  //! controller_heartbeat() with the next seq.
  heartbeat_t heartbeat(int32_t pid, double period, const std::string& state, int64_t utime) {
    return controller_heartbeat(pid, period, state, utime, heartbeat_seq_++);
  }
  //! seq of the last joint state built, -1 before the first.
  int64_t last_state_seq() const { return state_seq_ - 1; }

 private:
  int64_t state_seq_ = 0;
  int64_t command_seq_ = 0;
  int64_t incision_seq_ = 0;
  int64_t safety_command_seq_ = 0;
  int64_t heartbeat_seq_ = 0;
};

}  // namespace trocar::test
