#include "trocar/service/validation.hpp"

#include <cinttypes>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <initializer_list>
#include <vector>

#include "trocar/types.hpp"

namespace trocar::service {
namespace {

constexpr double kRotationTolerance = 1e-6;

int64_t to_i64(std::size_t n) { return static_cast<int64_t>(n); }

bool in_mode_range(int8_t mode) {
  return mode == joint_command_t::MODE_HOLD || mode == joint_command_t::MODE_TRACK ||
         mode == joint_command_t::MODE_RCM || mode == joint_command_t::MODE_HANDS_ON;
}

// One array of a message and its length, for check_lengths().
struct ArrayLength {
  const char* field;
  std::size_t length;
};

// Each of `arrays` holds `expected` elements, the count the message declares in `count_field`; the
// first that does not is the verdict.
Verdict check_lengths(int64_t expected, const char* count_field,
                      std::initializer_list<ArrayLength> arrays) {
  for (const ArrayLength& array : arrays) {
    const Verdict v = check_size(array.field, to_i64(array.length), expected, count_field);
    if (!v.ok()) return v;
  }
  return Verdict::accept();
}

// Joint positions [rad] and velocities [rad/s], every value finite.
Verdict check_finite_motion(const std::vector<double>& positions,
                            const std::vector<double>& velocities) {
  const Verdict v = check_finite("positions", positions.data(), positions.size(), "rad");
  if (!v.ok()) return v;
  return check_finite("velocities", velocities.data(), velocities.size(), "rad/s");
}

// Every safety_t.CAUSE_* value, those the controller and the bridge latch on included.
Verdict check_cause(const char* field, int8_t cause) {
  if (cause >= safety_t::CAUSE_NONE && cause <= safety_t::CAUSE_WRITER) return Verdict::accept();
  return Verdict::reject(Reject::kOutOfRange,
                         "%s = %d: expected CAUSE_NONE (0) .. CAUSE_WRITER (9)", field,
                         static_cast<int>(cause));
}

}  // namespace

const char* to_string(Reject reason) {
  static constexpr const char* kNames[] = {"none",       "undecodable",  "bad_length",   "decode_exception",
                                           "handler_exception", "non_finite", "size_mismatch", "out_of_range",
                                           "out_of_order", "stale",        "wrong_mode",
                                           "unsigned",     "bad_mac",      "replayed",     "second_writer"};  // enum order
  static_assert(sizeof kNames / sizeof kNames[0] == kRejectCount);
  return name_in(kNames, reason);
}

Verdict Verdict::reject(Reject reason, const char* format, ...) {
  Verdict verdict;
  verdict.reason = reason;
  va_list args;
  va_start(args, format);
  std::vsnprintf(verdict.text.data(), verdict.text.size(), format, args);
  va_end(args);
  return verdict;
}

Verdict check_finite(const char* field, const double* values, std::size_t n, const char* unit) {
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(values[i])) {
      return Verdict::reject(Reject::kNonFinite, "%s[%zu] = %g %s: expected a finite value", field,
                             i, values[i], unit);
    }
  }
  return Verdict::accept();
}

Verdict check_finite(const char* field, double value, const char* unit) {
  if (!std::isfinite(value)) {
    return Verdict::reject(Reject::kNonFinite, "%s = %g %s: expected a finite value", field, value,
                           unit);
  }
  return Verdict::accept();
}

Verdict check_size(const char* field, int64_t actual, int64_t expected, const char* what) {
  if (actual != expected) {
    return Verdict::reject(Reject::kSizeMismatch, "%s = %" PRId64 ": expected %" PRId64 " (%s)",
                           field, actual, expected, what);
  }
  return Verdict::accept();
}

Verdict check_joint_limits(const char* field, const double* q, std::size_t n, const ArmModel& arm,
                           double tolerance) {
  const std::size_t dof = arm.joints.size();
  for (std::size_t i = 0; i < n && i < dof; ++i) {
    const JointModel& joint = arm.joints[i];
    if (!(q[i] >= joint.q_min - tolerance && q[i] <= joint.q_max + tolerance)) {
      return Verdict::reject(Reject::kOutOfRange,
                             "%s[%zu] = %.6g rad: outside joint %zu limits [%.6g, %.6g] rad "
                             "(tolerance %.3g rad)",
                             field, i, q[i], i + 1, joint.q_min, joint.q_max, tolerance);
    }
  }
  return Verdict::accept();
}

Verdict check_joint_command(const joint_command_t& msg, const ArmModel& arm,
                            double limit_tolerance) {
  const int64_t dof = arm.dof();
  Verdict v = check_size("num_joints", msg.num_joints, dof, "arm dof");
  if (!v.ok()) return v;
  v = check_lengths(msg.num_joints, "num_joints",
                    {{"positions length", msg.positions.size()},
                     {"velocities length", msg.velocities.size()}});
  if (!v.ok()) return v;
  if (!in_mode_range(msg.mode)) {
    return Verdict::reject(Reject::kOutOfRange,
                           "mode = %d: expected MODE_HOLD (0), MODE_TRACK (1), "
                           "MODE_RCM (2) or MODE_HANDS_ON (3)",
                           static_cast<int>(msg.mode));
  }
  v = check_finite_motion(msg.positions, msg.velocities);
  if (!v.ok()) return v;
  return check_joint_limits("positions", msg.positions.data(), msg.positions.size(), arm,
                            limit_tolerance);
}

Verdict check_joint_state(const joint_state_t& msg, const ArmModel& arm) {
  Verdict v = check_size("num_joints", msg.num_joints, arm.dof(), "arm dof");
  if (!v.ok()) return v;
  v = check_lengths(msg.num_joints, "num_joints",
                    {{"names length", msg.names.size()},
                     {"positions length", msg.positions.size()},
                     {"velocities length", msg.velocities.size()}});
  if (!v.ok()) return v;
  return check_finite_motion(msg.positions, msg.velocities);
}

Verdict check_incision(const incision_t& msg) {
  Verdict v = check_finite("centre", msg.centre, 3, "m");
  if (!v.ok()) return v;
  v = check_finite("rotation", msg.rotation, 9, "");
  if (!v.ok()) return v;
  v = check_finite("radius", msg.radius, "m");
  if (!v.ok()) return v;
  v = check_finite("tube_radius", msg.tube_radius, "m");
  if (!v.ok()) return v;
  v = check_finite("linear_velocity", msg.linear_velocity, 3, "m/s");
  if (!v.ok()) return v;
  v = check_finite("angular_velocity", msg.angular_velocity, 3, "rad/s");
  if (!v.ok()) return v;
  if (!(msg.radius > 0.0)) {
    return Verdict::reject(Reject::kOutOfRange, "radius = %g m: expected > 0", msg.radius);
  }
  // Same bounds as make_ring() (common/distance), which the monitor builds from this message: a
  // tube as thick as the ring leaves no hole, and the monitor would fail on what passed here.
  if (!(msg.tube_radius >= 0.0 && msg.tube_radius < msg.radius)) {
    return Verdict::reject(Reject::kOutOfRange,
                           "tube_radius = %g m: expected 0 <= tube_radius < radius = %g m",
                           msg.tube_radius, msg.radius);
  }
  // R^T R = I, columns are rotation[3*i + j] over i.
  for (int a = 0; a < 3; ++a) {
    for (int b = a; b < 3; ++b) {
      double dot = 0.0;
      for (int i = 0; i < 3; ++i) dot += msg.rotation[3 * i + a] * msg.rotation[3 * i + b];
      const double expected = a == b ? 1.0 : 0.0;
      if (std::abs(dot - expected) > kRotationTolerance) {
        return Verdict::reject(Reject::kOutOfRange,
                               "rotation columns %d.%d = %.9g: expected %g (orthonormal within %g)",
                               a, b, dot, expected, kRotationTolerance);
      }
    }
  }
  const double* r = msg.rotation;
  const double det = r[0] * (r[4] * r[8] - r[5] * r[7]) - r[1] * (r[3] * r[8] - r[5] * r[6]) +
                     r[2] * (r[3] * r[7] - r[4] * r[6]);
  // Orthonormal within the tolerance leaves det = ±(1 ± 1.5e-6): the sign is what tells a
  // reflection, as in make_ring(); |det - 1| <= 1e-6 would reject rotations make_ring() accepts.
  if (!(det > 0.0)) {
    return Verdict::reject(Reject::kOutOfRange,
                           "rotation determinant = %.9g: expected +1 (a rotation, not a reflection)",
                           det);
  }
  return Verdict::accept();
}

Verdict check_tool_motion(const tool_motion_t& msg) {
  Verdict v = check_finite("insertion_speed", msg.insertion_speed, "m/s");
  if (!v.ok()) return v;
  return check_finite("angular_velocity", msg.angular_velocity, 3, "rad/s");
}

Verdict check_plan(const plan_t& msg, const ArmModel& arm, double limit_tolerance) {
  if (msg.num_points < 1 || msg.num_points > static_cast<int32_t>(plan_t::MAX_POINTS)) {
    return Verdict::reject(Reject::kSizeMismatch, "num_points = %d: expected 1..%d",
                           static_cast<int>(msg.num_points), static_cast<int>(plan_t::MAX_POINTS));
  }
  Verdict v = check_size("num_joints", msg.num_joints, arm.dof(), "arm dof");
  if (!v.ok()) return v;
  v = check_size("num_values", msg.num_values, int64_t{msg.num_points} * msg.num_joints,
                 "num_points * num_joints");
  if (!v.ok()) return v;
  v = check_size("time_from_start length", to_i64(msg.time_from_start.size()), msg.num_points,
                 "num_points");
  if (!v.ok()) return v;
  v = check_lengths(msg.num_values, "num_values",
                    {{"positions length", msg.positions.size()},
                     {"velocities length", msg.velocities.size()}});
  if (!v.ok()) return v;
  v = check_finite("time_from_start", msg.time_from_start.data(), msg.time_from_start.size(), "s");
  if (!v.ok()) return v;
  v = check_finite_motion(msg.positions, msg.velocities);
  if (!v.ok()) return v;
  if (msg.time_from_start[0] != 0.0) {
    return Verdict::reject(Reject::kOutOfRange, "time_from_start[0] = %g s: expected 0",
                           msg.time_from_start[0]);
  }
  for (std::size_t k = 1; k < msg.time_from_start.size(); ++k) {
    if (!(msg.time_from_start[k] > msg.time_from_start[k - 1])) {
      return Verdict::reject(Reject::kOutOfRange,
                             "time_from_start[%zu] = %g s: expected > time_from_start[%zu] = %g s",
                             k, msg.time_from_start[k], k - 1, msg.time_from_start[k - 1]);
    }
  }
  const auto n = static_cast<std::size_t>(msg.num_joints);
  for (std::size_t k = 0; k < static_cast<std::size_t>(msg.num_points); ++k) {
    v = check_joint_limits("positions", &msg.positions[k * n], n, arm, limit_tolerance);
    if (!v.ok()) {
      return Verdict::reject(Reject::kOutOfRange, "point %zu: %s", k, v.what());
    }
  }
  return Verdict::accept();
}

Verdict check_wrench(const wrench_t& msg) {
  if (msg.frame != wrench_t::FRAME_BASE && msg.frame != wrench_t::FRAME_TOOL) {
    return Verdict::reject(Reject::kOutOfRange, "frame = %d: expected FRAME_BASE (0) or FRAME_TOOL (1)",
                           static_cast<int>(msg.frame));
  }
  Verdict v = check_finite("point", msg.point, 3, "m");
  if (!v.ok()) return v;
  v = check_finite("force", msg.force, 3, "N");
  if (!v.ok()) return v;
  v = check_finite("torque", msg.torque, 3, "N m");
  if (!v.ok()) return v;
  if (msg.source.size() > 32) {
    return Verdict::reject(Reject::kOutOfRange, "source length = %zu: expected at most 32 characters",
                           msg.source.size());
  }
  return Verdict::accept();
}

Verdict check_tissue(const tissue_t& msg) {
  Verdict v = check_finite("tissue_point", msg.tissue_point, 3, "m");
  if (!v.ok()) return v;
  v = check_finite("deflection", msg.deflection, 3, "m");
  if (!v.ok()) return v;
  v = check_finite("lateral_force", msg.lateral_force, 3, "N");
  if (!v.ok()) return v;
  const double scalars[] = {msg.deflection_norm, msg.lateral_force_norm, msg.insertion_depth, msg.stiffness,
                            msg.damping};
  v = check_finite("deflection_norm, lateral_force_norm, insertion_depth, stiffness, damping", scalars, 5, "");
  if (!v.ok()) return v;
  if (msg.stiffness < 0.0 || msg.damping < 0.0) {
    return Verdict::reject(Reject::kOutOfRange, "stiffness = %g N/m, damping = %g N s/m: expected >= 0",
                           msg.stiffness, msg.damping);
  }
  return Verdict::accept();
}

Verdict check_hands_on(const hands_on_t& msg) {
  if (msg.law != hands_on_t::LAW_RCM && msg.law != hands_on_t::LAW_CARTESIAN) {
    return Verdict::reject(Reject::kOutOfRange, "law = %d: expected LAW_RCM (0) or LAW_CARTESIAN (1)",
                           static_cast<int>(msg.law));
  }
  Verdict v = check_finite("f_u", msg.f_u, 4, "");
  if (!v.ok()) return v;
  v = check_finite("v_u", msg.v_u, 4, "");
  if (!v.ok()) return v;
  v = check_finite("v_u_measured", msg.v_u_measured, 4, "");
  if (!v.ok()) return v;
  v = check_finite("wrench", msg.wrench, 6, "");
  if (!v.ok()) return v;
  const double scalars[] = {msg.wrench_age, msg.dt, msg.speed_scale, msg.energy_in, msg.kinetic_energy};
  v = check_finite("wrench_age, dt, speed_scale, energy_in, kinetic_energy", scalars, 5, "");
  if (!v.ok()) return v;
  for (int i = 0; i < 4; ++i) {
    if (!(msg.mass[i] > 0.0) || !std::isfinite(msg.mass[i])) {
      return Verdict::reject(Reject::kOutOfRange, "mass[%d] = %g: expected finite and > 0", i, msg.mass[i]);
    }
    if (!(msg.damping[i] >= 0.0) || !std::isfinite(msg.damping[i])) {
      return Verdict::reject(Reject::kOutOfRange, "damping[%d] = %g: expected finite and >= 0", i,
                             msg.damping[i]);
    }
  }
  if (msg.dt < 0.0) return Verdict::reject(Reject::kOutOfRange, "dt = %g s: expected >= 0", msg.dt);
  return Verdict::accept();
}

Verdict check_arm_model(const arm_model_t& msg) {
  if (msg.convention != arm_model_t::CONVENTION_STANDARD && msg.convention != arm_model_t::CONVENTION_MODIFIED) {
    return Verdict::reject(Reject::kOutOfRange,
                           "convention = %d: expected CONVENTION_STANDARD (0) or CONVENTION_MODIFIED (1)",
                           static_cast<int>(msg.convention));
  }
  if (msg.num_joints < 1 || msg.num_joints > arm_model_t::MAX_JOINTS) {
    return Verdict::reject(Reject::kSizeMismatch, "num_joints = %d: expected 1..%d", static_cast<int>(msg.num_joints),
                           static_cast<int>(arm_model_t::MAX_JOINTS));
  }
  if (msg.name.size() > 64) {
    return Verdict::reject(Reject::kOutOfRange, "name length = %zu: expected at most 64 characters", msg.name.size());
  }
  const std::size_t n = static_cast<std::size_t>(msg.num_joints);
  Verdict v = check_finite("base", msg.base, 16, "m");
  if (v.ok()) v = check_finite("a", msg.a, n, "m");
  if (v.ok()) v = check_finite("alpha", msg.alpha, n, "rad");
  if (v.ok()) v = check_finite("d", msg.d, n, "m");
  if (v.ok()) v = check_finite("theta_offset", msg.theta_offset, n, "rad");
  if (v.ok()) v = check_finite("q_min", msg.q_min, n, "rad");
  if (v.ok()) v = check_finite("q_max", msg.q_max, n, "rad");
  if (v.ok()) v = check_finite("link_radius", msg.link_radius, n, "m");
  const double tool[] = {msg.tool_length, msg.tool_radius, msg.tool_handle};
  if (v.ok()) v = check_finite("tool_length, tool_radius, tool_handle", tool, 3, "m");
  if (!v.ok()) return v;
  for (std::size_t i = 0; i < n; ++i) {
    if (!(msg.q_min[i] < msg.q_max[i])) {
      return Verdict::reject(Reject::kOutOfRange, "joint %zu limits q_min = %g rad, q_max = %g rad: expected q_min < q_max",
                             i, msg.q_min[i], msg.q_max[i]);
    }
    if (msg.link_radius[i] < 0.0) {
      return Verdict::reject(Reject::kOutOfRange, "link_radius[%zu] = %g m: expected >= 0", i, msg.link_radius[i]);
    }
  }
  if (msg.tool_length < 0.0 || msg.tool_radius < 0.0) {
    return Verdict::reject(Reject::kOutOfRange, "tool_length = %g m, tool_radius = %g m: expected >= 0",
                           msg.tool_length, msg.tool_radius);
  }
  return Verdict::accept();
}

Verdict check_controller_request(const controller_request_t& msg) {
  if (!in_mode_range(msg.mode)) {
    return Verdict::reject(Reject::kOutOfRange,
                           "mode = %d: expected MODE_HOLD (0), MODE_TRACK (1), "
                           "MODE_RCM (2) or MODE_HANDS_ON (3)",
                           static_cast<int>(msg.mode));
  }
  Verdict v = check_finite("time_scale", msg.time_scale, "");
  if (!v.ok()) return v;
  return check_finite("rcm_gain", msg.rcm_gain, "1/s");
}

Verdict check_safety_command(const safety_command_t& msg) {
  if (msg.request != safety_command_t::REQUEST_CLEAR &&
      msg.request != safety_command_t::REQUEST_STOP) {
    return Verdict::reject(Reject::kOutOfRange,
                           "request = %d: expected REQUEST_CLEAR (1) or REQUEST_STOP (2)",
                           static_cast<int>(msg.request));
  }
  return Verdict::accept();
}

Verdict check_safety(const safety_t& msg) {
  if (msg.state < safety_t::STATE_OK || msg.state > safety_t::STATE_STOP) {
    return Verdict::reject(Reject::kOutOfRange,
                           "state = %d: expected STATE_OK (0) .. STATE_STOP (2)",
                           static_cast<int>(msg.state));
  }
  return check_cause("cause", msg.cause);
}

Verdict check_heartbeat(const heartbeat_t& msg) {
  if (msg.service.empty() || msg.service.size() > 64) {
    return Verdict::reject(Reject::kOutOfRange,
                           "heartbeat service name of %zu characters: expected 1 to 64",
                           msg.service.size());
  }
  if (msg.state.empty()) {
    return Verdict::reject(Reject::kOutOfRange, "heartbeat state of %s is empty",
                           msg.service.c_str());
  }
  Verdict v = check_finite("period", msg.period, "s");
  if (!v.ok()) return v;
  if (msg.period < 0.0) {
    return Verdict::reject(Reject::kOutOfRange, "heartbeat period %g s: expected >= 0", msg.period);
  }
  return Verdict::accept();
}

Verdict check_rcm_status(const rcm_status_t& msg) {
  if (msg.mode < rcm_status_t::MODE_HOLD || msg.mode > rcm_status_t::MODE_HANDS_ON) {
    return Verdict::reject(Reject::kOutOfRange,
                           "mode %d: expected 0 (HOLD), 1 (TRACK), 2 (RCM) or 3 (HANDS_ON)",
                           msg.mode);
  }
  if (msg.safety_state < safety_t::STATE_OK || msg.safety_state > safety_t::STATE_STOP) {
    return Verdict::reject(Reject::kOutOfRange,
                           "safety_state = %d: expected STATE_OK (0) .. STATE_STOP (2)",
                           static_cast<int>(msg.safety_state));
  }
  Verdict v = check_cause("stop_cause", msg.stop_cause);
  if (!v.ok()) return v;
  // NaN is the controller's "not known yet" (no joint state); infinities are never valid.
  const struct {
    const char* field;
    const double* values;
    int n;
  } fields[] = {{"x_c", msg.x_c, 2},
                {"x_c_norm", &msg.x_c_norm, 1},
                {"insertion_depth", &msg.insertion_depth, 1},
                {"tip_position", msg.tip_position, 3},
                {"incision_point", msg.incision_point, 3}};
  for (const auto& f : fields) {
    for (int i = 0; i < f.n; ++i) {
      if (std::isinf(f.values[i])) {
        return Verdict::reject(Reject::kNonFinite,
                               "%s[%d] = %g m: expected a finite value (or NaN = unknown)", f.field,
                               i, f.values[i]);
      }
    }
  }
  return Verdict::accept();
}

Verdict check_clearance_summary(const clearance_t& msg) {
  Verdict v = check_size("link_clearances", to_i64(msg.link_clearances.size()), msg.num_links,
                         "num_links");
  if (v.ok()) {
    v = check_size("joint_limit_terms", to_i64(msg.joint_limit_terms.size()), msg.num_joints,
                   "num_joints");
  }
  if (v.ok()) v = check_finite("min_clearance", msg.min_clearance, "m");
  if (v.ok()) v = check_finite("min_joint_margin", msg.min_joint_margin, "rad");
  if (v.ok()) v = check_finite("joint_limit_metric", msg.joint_limit_metric, "-");
  return v;
}

Verdict check_scenario_status(const scenario_status_t& msg) {
  if (msg.state < scenario_status_t::STATE_WAITING || msg.state > scenario_status_t::STATE_ABORTED) {
    return Verdict::reject(Reject::kOutOfRange, "scenario state %d: expected 0 to 4", msg.state);
  }
  Verdict v = check_finite("v_u", msg.v_u, 4, "-");
  if (v.ok()) v = check_finite("step_elapsed", msg.step_elapsed, "s");
  if (v.ok()) v = check_finite("step_duration", msg.step_duration, "s");
  return v;
}

Verdict check_bridge_status(const bridge_status_t& msg) {
  if (msg.link_state < bridge_status_t::LINK_DISCONNECTED ||
      msg.link_state > bridge_status_t::LINK_FAULT) {
    return Verdict::reject(Reject::kOutOfRange,
                           "link_state = %d: expected LINK_DISCONNECTED (0) .. LINK_FAULT (3)",
                           static_cast<int>(msg.link_state));
  }
  Verdict v = check_cause("stop_cause", msg.stop_cause);
  if (v.ok()) v = check_finite("round_trip_time", msg.round_trip_time, "s");
  if (v.ok()) v = check_finite("round_trip_time_max", msg.round_trip_time_max, "s");
  return v;
}

Verdict FreshnessGate::check(int64_t writer, int64_t seq) const {
  if (has_last_ && writer == last_writer_ && seq <= last_seq_) {
    return Verdict::reject(Reject::kOutOfOrder,
                           "seq %" PRId64 " of writer %016" PRIx64 ": not newer than the last accepted seq %" PRId64,
                           seq, static_cast<uint64_t>(writer), last_seq_);
  }
  return Verdict::accept();
}

void FreshnessGate::accept(int64_t writer, int64_t seq) {
  has_last_ = true;
  last_writer_ = writer;
  last_seq_ = seq;
}

Verdict FreshnessGate::admit(int64_t writer, int64_t seq) {
  Verdict v = check(writer, seq);
  if (v.ok()) accept(writer, seq);
  return v;
}

}  // namespace trocar::service
