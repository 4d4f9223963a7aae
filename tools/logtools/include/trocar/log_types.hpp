#pragma once

// The trocar message types as the log tools see them: a table of the 17 types keyed by their LCM
// fingerprint (getHash()), a checked decode (DecodeGuard's length-field pre-check, then decode()
// inside try/catch, so a corrupt recording can neither crash nor exhaust memory), and a field
// visitor per type that the CSV export and the plots walk.

#include <cstddef>
#include <cstdint>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "trocar/arm_model_t.hpp"
#include "trocar/bridge_status_t.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/hands_on_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/tissue_t.hpp"
#include "trocar/tool_motion_t.hpp"
#include "trocar/wrench_t.hpp"

namespace trocar::log {

//! Index of a known type in the table below, or kUnknownType.
using TypeId = int;
//! A fingerprint no trocar type has.
inline constexpr TypeId kUnknownType = -1;
//! Number of trocar message types.
inline constexpr int kNumTypes = 17;

//! Name (`trocar.joint_state_t`) of type `id`, "unknown" for kUnknownType.
const char* type_name(TypeId id);
//! Type whose fingerprint the first 8 bytes of `data` are; kUnknownType when none (or size < 8).
TypeId find_type(const uint8_t* data, std::size_t size);
//! Fingerprint of type `id`.
int64_t type_hash(TypeId id);

//! Calls `f(std::type_identity<T>{})` with the generated type T of `id`; returns false (no call)
//! for kUnknownType.
template <typename F>
bool with_type(TypeId id, F&& f);

//! Why a message could not be decoded.
enum class DecodeError { kNone, kBadLength, kUndecodable, kException };
//! "bad_length", "undecodable", "decode_exception", "none".
const char* to_string(DecodeError e);

//! Decodes `size` bytes into `msg` (reused: no allocation once its arrays have grown). Checks the
//! length fields first (service::DecodeGuard<T>), then decode() inside try/catch; `why` (optional)
//! gets the reason. Never throws.
template <typename T>
DecodeError decode_checked(const uint8_t* data, std::size_t size, T& msg, std::string* why = nullptr);

// ---- Field visitors ----------------------------------------------------------------------------
// fields(msg, v) calls, in declaration order of the .lcm file:
//   v.value(name, x)           scalar (int8..int64, bool, double)
//   v.text(name, s)            string
//   v.fixed(name, p, n)        fixed-size double array
//   v.list(name, vec)          variable-size array (std::vector<double> or std::vector<std::string>)
// The length fields (num_*) are visited as ordinary scalars too; auth.writer and auth.counter come
// last as auth_writer and auth_counter.

//! auth_t's writer and counter, last in every row as in every message (the MAC is not exported):
//! who wrote each row, e.g. to match joint_state_t.command_writer with the command's writer.
//! A visitor with an `auth(name, const auth_t&)` member (the MCAP export's JSON) gets the whole
//! block instead, MAC included, under its .lcm name.
template <typename M, typename V> void auth_fields(const M& m, V& v) {
  if constexpr (requires { v.auth("auth", m.auth); }) {
    v.auth("auth", m.auth);
  } else {
    v.value("auth_writer", m.auth.writer); v.value("auth_counter", m.auth.counter);
  }
}

template <typename V> void fields(const bridge_status_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("link_state", m.link_state); v.text("port", m.port);
  v.value("round_trip_time", m.round_trip_time); v.value("round_trip_time_max", m.round_trip_time_max);
  v.value("frames_sent", m.frames_sent); v.value("frames_received", m.frames_received);
  v.value("crc_errors", m.crc_errors); v.value("framing_errors", m.framing_errors);
  v.value("dropped_frames", m.dropped_frames); v.value("late_frames", m.late_frames);
  v.value("watchdog_trips", m.watchdog_trips); v.value("reconnects", m.reconnects); v.value("armed", m.armed);
  v.value("stop_latched", m.stop_latched); v.value("stop_cause", m.stop_cause); v.text("stop_reason", m.stop_reason);
  auth_fields(m, v);
}
template <typename V> void fields(const clearance_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("joint_state_seq", m.joint_state_seq);
  v.value("min_clearance", m.min_clearance); v.value("min_link", m.min_link);
  v.fixed("arm_point", m.arm_point, 3); v.fixed("ring_point", m.ring_point, 3);
  v.value("num_links", m.num_links); v.list("link_clearances", m.link_clearances);
  v.value("joint_limit_metric", m.joint_limit_metric); v.value("num_joints", m.num_joints);
  v.list("joint_limit_terms", m.joint_limit_terms); v.value("min_joint_margin", m.min_joint_margin);
  v.value("min_margin_joint", m.min_margin_joint);
  auth_fields(m, v);
}
template <typename V> void fields(const controller_request_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("mode", m.mode); v.value("plan_seq", m.plan_seq);
  v.value("time_scale", m.time_scale); v.value("rcm_gain", m.rcm_gain); v.text("who", m.who);
  auth_fields(m, v);
}
template <typename V> void fields(const heartbeat_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.text("service", m.service); v.value("pid", m.pid);
  v.text("state", m.state); v.text("rejections", m.rejections); v.value("period", m.period);
  auth_fields(m, v);
}
template <typename V> void fields(const incision_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.fixed("centre", m.centre, 3); v.fixed("rotation", m.rotation, 9);
  v.value("radius", m.radius); v.value("tube_radius", m.tube_radius);
  v.fixed("linear_velocity", m.linear_velocity, 3); v.fixed("angular_velocity", m.angular_velocity, 3);
  auth_fields(m, v);
}
template <typename V> void fields(const joint_command_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("mode", m.mode); v.value("source_seq", m.source_seq);
  v.value("num_joints", m.num_joints); v.list("positions", m.positions); v.list("velocities", m.velocities);
  auth_fields(m, v);
}
template <typename V> void fields(const joint_state_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("command_seq", m.command_seq);
  v.value("command_writer", m.command_writer); v.value("num_joints", m.num_joints); v.list("names", m.names); v.list("positions", m.positions);
  v.list("velocities", m.velocities);
  auth_fields(m, v);
}
template <typename V> void fields(const plan_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.text("name", m.name); v.value("joint_state_seq", m.joint_state_seq);
  v.value("num_points", m.num_points); v.value("num_joints", m.num_joints); v.list("time_from_start", m.time_from_start);
  v.value("num_values", m.num_values); v.list("positions", m.positions); v.list("velocities", m.velocities);
  auth_fields(m, v);
}
template <typename V> void fields(const rcm_status_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("mode", m.mode); v.value("safety_state", m.safety_state);
  v.value("stop_latched", m.stop_latched); v.value("stop_cause", m.stop_cause); v.text("stop_reason", m.stop_reason);
  v.fixed("x_c", m.x_c, 2); v.value("x_c_norm", m.x_c_norm); v.value("insertion_depth", m.insertion_depth);
  v.fixed("tip_position", m.tip_position, 3); v.fixed("incision_point", m.incision_point, 3);
  v.value("joint_state_seq", m.joint_state_seq); v.value("incision_seq", m.incision_seq);
  v.value("tool_motion_seq", m.tool_motion_seq); v.value("rejected_non_finite", m.rejected_non_finite);
  v.value("rejected_size_mismatch", m.rejected_size_mismatch); v.value("rejected_out_of_range", m.rejected_out_of_range);
  v.value("rejected_out_of_order", m.rejected_out_of_order); v.value("rejected_stale", m.rejected_stale);
  v.value("rejected_wrong_mode", m.rejected_wrong_mode);
  auth_fields(m, v);
}
template <typename V> void fields(const safety_command_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("request", m.request); v.text("who", m.who);
  v.text("reason", m.reason); v.value("target_writer", m.target_writer); v.value("target_latch", m.target_latch);
  auth_fields(m, v);
}
template <typename V> void fields(const safety_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("state", m.state); v.value("latched", m.latched);
  v.value("cause", m.cause); v.text("reason", m.reason); v.text("source", m.source);
  v.value("latched_utime", m.latched_utime); v.value("clear_writer", m.clear_writer); v.value("clear_seq", m.clear_seq);
  v.value("latch_id", m.latch_id);
  auth_fields(m, v);
}
template <typename V> void fields(const scenario_status_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.text("scenario", m.scenario); v.value("state", m.state);
  v.value("step_index", m.step_index); v.value("num_steps", m.num_steps); v.text("step_kind", m.step_kind);
  v.value("run_index", m.run_index); v.fixed("v_u", m.v_u, 4); v.value("step_elapsed", m.step_elapsed);
  v.value("step_duration", m.step_duration); v.text("detail", m.detail);
  auth_fields(m, v);
}
template <typename V> void fields(const tool_motion_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("insertion_speed", m.insertion_speed);
  v.fixed("angular_velocity", m.angular_velocity, 3);
  auth_fields(m, v);
}

template <typename V> void fields(const wrench_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("frame", m.frame); v.fixed("point", m.point, 3);
  v.fixed("force", m.force, 3); v.fixed("torque", m.torque, 3); v.value("compensated", m.compensated);
  v.value("sensor_sequence", m.sensor_sequence); v.value("sensor_status", m.sensor_status); v.text("source", m.source);
  auth_fields(m, v);
}
template <typename V> void fields(const tissue_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("in_contact", m.in_contact);
  v.fixed("tissue_point", m.tissue_point, 3); v.fixed("deflection", m.deflection, 3);
  v.value("deflection_norm", m.deflection_norm); v.fixed("lateral_force", m.lateral_force, 3);
  v.value("lateral_force_norm", m.lateral_force_norm); v.value("insertion_depth", m.insertion_depth);
  v.value("stiffness", m.stiffness); v.value("damping", m.damping);
  auth_fields(m, v);
}
template <typename V> void fields(const hands_on_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.value("law", m.law); v.value("wrench_seq", m.wrench_seq);
  v.value("wrench_age", m.wrench_age); v.value("wrench_fresh", m.wrench_fresh); v.value("dt", m.dt);
  v.fixed("f_u", m.f_u, 4); v.fixed("v_u", m.v_u, 4); v.fixed("v_u_measured", m.v_u_measured, 4);
  v.fixed("mass", m.mass, 4); v.fixed("damping", m.damping, 4); v.value("speed_scale", m.speed_scale);
  v.value("energy_in", m.energy_in); v.value("kinetic_energy", m.kinetic_energy); v.fixed("wrench", m.wrench, 6);
  auth_fields(m, v);
}

template <typename V> void fields(const arm_model_t& m, V& v) {
  v.value("utime", m.utime); v.value("seq", m.seq); v.text("name", m.name); v.value("convention", m.convention);
  v.fixed("base", m.base, 16); v.value("num_joints", m.num_joints); v.fixed("a", m.a, 8);
  v.fixed("alpha", m.alpha, 8); v.fixed("d", m.d, 8); v.fixed("theta_offset", m.theta_offset, 8);
  v.fixed("q_min", m.q_min, 8); v.fixed("q_max", m.q_max, 8); v.fixed("link_radius", m.link_radius, 8);
  v.value("tool_length", m.tool_length); v.value("tool_radius", m.tool_radius); v.value("tool_handle", m.tool_handle);
  auth_fields(m, v);
}

// ---- Implementation of the templates -------------------------------------------------------------

//! Type table order (TypeId = position).
using TypeList = std::tuple<bridge_status_t, clearance_t, controller_request_t, heartbeat_t, incision_t,
                            joint_command_t, joint_state_t, plan_t, rcm_status_t, safety_command_t, safety_t,
                            scenario_status_t, tool_motion_t, wrench_t, tissue_t, hands_on_t, arm_model_t>;

namespace detail {
template <typename F, std::size_t... I>
bool with_type_impl(TypeId id, F&& f, std::index_sequence<I...>) {
  bool called = false;
  ((id == static_cast<TypeId>(I) ? (f(std::type_identity<std::tuple_element_t<I, TypeList>>{}), called = true) : false),
   ...);
  return called;
}
//! DecodeGuard<T>::check() as a reason string, empty when it passes (keeps the service headers out).
std::string guard_check(TypeId id, const uint8_t* data, std::size_t size);
template <typename T, std::size_t... I>
constexpr TypeId id_of(std::index_sequence<I...>) {
  TypeId id = kUnknownType;
  ((std::is_same_v<T, std::tuple_element_t<I, TypeList>> ? (id = static_cast<TypeId>(I)) : 0), ...);
  return id;
}
}  // namespace detail

//! TypeId of generated type T.
template <typename T>
constexpr TypeId type_id_of() {
  return detail::id_of<T>(std::make_index_sequence<kNumTypes>{});
}

template <typename F>
bool with_type(TypeId id, F&& f) {
  return detail::with_type_impl(id, std::forward<F>(f), std::make_index_sequence<kNumTypes>{});
}

template <typename T>
DecodeError decode_checked(const uint8_t* data, std::size_t size, T& msg, std::string* why) {
  if (size < 8 || size > static_cast<std::size_t>(INT32_MAX)) {
    if (why) *why = "message of " + std::to_string(size) + " bytes";
    return DecodeError::kUndecodable;
  }
  std::string reason = detail::guard_check(type_id_of<T>(), data, size);
  if (!reason.empty()) {
    if (why) *why = std::move(reason);
    return DecodeError::kBadLength;
  }
  try {
    if (msg.decode(data, 0, static_cast<int>(size)) < 0) {
      if (why) *why = "decode() failed: truncated or wrong type (" + std::to_string(size) + " bytes)";
      return DecodeError::kUndecodable;
    }
  } catch (const std::exception& e) {
    if (why) *why = std::string("decode() threw: ") + e.what();
    return DecodeError::kException;
  }
  return DecodeError::kNone;
}

}  // namespace trocar::log
