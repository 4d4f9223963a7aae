#pragma once

// What the controller's tests (controller_core_test, rcm_controller_test) feed it, each message
// filled as its writer fills it, plus the approach pose and the RCM error of a configuration.

#include <gtest/gtest.h>

#include <cstdint>
#include <string>

#include "trocar/arm_model.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/pose_ik.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/tool_motion_t.hpp"
#include "trocar/types.hpp"

namespace trocar::test {

// auth.writer of the controller's inputs, as their LcmNode would sign them.
inline constexpr int64_t kMonitorWriter = 0x3030000000000001;   //!< distance_monitor
inline constexpr int64_t kOperatorWriter = 0x0b0b000000000001;  //!< one `trocar safety` invocation

//! Tool tip on the ring centre, tool axis along the ring axis (as tools/trocar/experiment.cpp).
inline JointVector approach_pose(const ArmModel& arm, const Scenario& scenario) {
  PoseIkOptions options;
  options.time_limit = 0.05;
  options.position_tolerance = 1e-10;
  options.rotation_tolerance = 1e-10;
  const PoseIk ik(arm, options);
  PoseIkResult result;
  const Eigen::Vector3d axis = scenario.incision.rotation.col(2);
  ik.solve_axis(AxisTarget{scenario.incision.center, axis}, scenario.start, result);
  EXPECT_TRUE(result.ok) << "position error " << result.position_error;
  return result.q;
}

//! RCM error and depth of `arm` at `q` for the incision point `centre` [m].
inline RcmState rcm_at(const ArmModel& arm, const JointVector& q, const Eigen::Vector3d& centre) {
  const Kinematics kin(arm);
  ArmFrames frames;
  kin.forward(q, frames);
  return compute_rcm_state(frames, centre);
}

//! A joint state at `q` [rad], at rest, stamped `utime` [us] with `seq`.
inline joint_state_t controller_state(const JointVector& q, int64_t utime, int64_t seq) {
  joint_state_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.command_seq = -1;
  msg.num_joints = static_cast<int32_t>(q.size());
  msg.names.assign(static_cast<std::size_t>(q.size()), "j");
  msg.positions.assign(q.data(), q.data() + q.size());
  msg.velocities.assign(static_cast<std::size_t>(q.size()), 0.0);
  return msg;
}

//! v_u = [speed m/s, wx, wy, wz rad/s] stamped `utime` [us] with `seq`.
inline tool_motion_t tool_motion(double speed, double wx, double wy, double wz, int64_t utime, int64_t seq) {
  tool_motion_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.insertion_speed = speed;
  msg.angular_velocity[0] = wx;
  msg.angular_velocity[1] = wy;
  msg.angular_velocity[2] = wz;
  return msg;
}

//! A mode request from "test" for the latest plan.
inline controller_request_t controller_request(int8_t mode, int64_t utime, int64_t seq, double rcm_gain = 0.0,
                                               double time_scale = 1.0) {
  controller_request_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.mode = mode;
  msg.plan_seq = -1;
  msg.time_scale = time_scale;
  msg.rcm_gain = rcm_gain;
  msg.who = "test";
  return msg;
}

//! A monitor verdict from `source` written by `writer`; a STOP is latched with CAUSE_CLEARANCE;
//! names `clear`.
inline safety_t monitor_verdict(int8_t state, int64_t utime, int64_t seq, const service::ClearId& clear,
                                const std::string& source = "distance_monitor", int64_t writer = kMonitorWriter) {
  safety_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.state = state;
  msg.latched = state == safety_t::STATE_STOP;
  msg.cause = state == safety_t::STATE_STOP ? safety_t::CAUSE_CLEARANCE : safety_t::CAUSE_NONE;
  msg.reason = state == safety_t::STATE_STOP ? "link 4 clearance 0.001 m" : "";
  msg.source = source;
  msg.clear_writer = clear.writer;
  msg.clear_seq = clear.seq;
  msg.auth.writer = writer;
  return msg;
}

//! An operator's command from "test", written by `writer`.
inline safety_command_t operator_command(int8_t request, int64_t utime, int64_t seq, int64_t writer = kOperatorWriter) {
  safety_command_t msg{};
  msg.utime = utime;
  msg.seq = seq;
  msg.request = request;
  msg.who = "test";
  msg.reason = request == safety_command_t::REQUEST_STOP ? "stop now" : "cause gone";
  msg.auth.writer = writer;
  return msg;
}

}  // namespace trocar::test
