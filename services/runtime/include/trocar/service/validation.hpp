#pragma once

// Input validation for trocar's LCM messages. Every check returns a Verdict (a reason and a
// fixed-size text naming the field, the value and the expectation); none throws or allocates, so a
// service can reject a message inside its loop and count the reason.

#include <array>
#include <cstddef>
#include <cstdint>

#include "trocar/arm_model.hpp"
#include "trocar/bridge_status_t.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/arm_model_t.hpp"
#include "trocar/hands_on_t.hpp"
#include "trocar/tissue_t.hpp"
#include "trocar/tool_motion_t.hpp"
#include "trocar/wrench_t.hpp"

namespace trocar::service {

//! Why an input message was dropped; also the index of the per-channel counters in LcmNode.
enum class Reject : int {
  kNone = 0,          //!< accepted
  kUndecodable,       //!< decode() failed: garbage, truncated, or another type (fingerprint)
  kBadLength,         //!< a length field is negative or larger than the datagram can hold
  kDecodeException,   //!< decode() threw (e.g. std::length_error on a corrupt string length)
  kHandlerException,  //!< the service's handler threw; the message was not applied
  kNonFinite,         //!< a value is NaN or infinite
  kSizeMismatch,      //!< an array length or num_* field does not match the arm or the other fields
  kOutOfRange,        //!< a value is beyond its bounds (joint limits, enum values, radii, ...)
  kOutOfOrder,        //!< utime/seq not newer than the last accepted message
  kStale,             //!< older than the configured timeout
  kWrongMode,         //!< not allowed in the receiver's current mode
  kUnsigned,          //!< no auth tail: too short, or writer 0 (a sender without trocar's LcmNode)
  kBadMac,            //!< the MAC does not match: no key, another key, or altered on the way
  kReplayed,          //!< counter not above the writer's last one, or a writer that went away
  kSecondWriter,      //!< a second live writer on a channel that has one authorised writer
};

//! Number of Reject values, kNone included.
inline constexpr int kRejectCount = static_cast<int>(Reject::kSecondWriter) + 1;

//! Short snake_case name of a reason ("non_finite"), as used in status strings and logs.
const char* to_string(Reject reason);

//! Outcome of a check: kNone, or a reason with a text naming field, value and expectation.
struct Verdict {
  //! Longest text kept, terminating NUL included [bytes]; longer texts are truncated.
  static constexpr std::size_t kTextSize = 200;

  Reject reason = Reject::kNone;       //!< kNone = accepted
  std::array<char, kTextSize> text{};  //!< NUL-terminated explanation, empty when accepted

  //! True when the input was accepted.
  bool ok() const { return reason == Reject::kNone; }
  //! The explanation ("" when accepted).
  const char* what() const { return text.data(); }

  //! An accepting verdict.
  static Verdict accept() { return Verdict{}; }
  //! A rejecting verdict with a printf-formatted explanation (truncated to kTextSize - 1).
  static Verdict reject(Reject reason, const char* format, ...)
      __attribute__((format(printf, 2, 3)));
};

//! Rejects (kNonFinite) the first non-finite value of `values[0..n)`; `field` and `unit` name it.
Verdict check_finite(const char* field, const double* values, std::size_t n, const char* unit);

//! Rejects (kNonFinite) a non-finite `value`.
Verdict check_finite(const char* field, double value, const char* unit);

//! Rejects (kSizeMismatch) when `actual` differs from `expected`; `what` says where expected
//! comes from, e.g. "arm dof of lab_arm" or "num_joints".
Verdict check_size(const char* field, int64_t actual, int64_t expected, const char* what);

//! Rejects (kOutOfRange) the first of `q[0..n)` outside the arm's joint limits widened by
//! `tolerance` [rad]; n must not exceed arm.dof().
Verdict check_joint_limits(const char* field, const double* q, std::size_t n, const ArmModel& arm,
                           double tolerance);

//! Joint command: num_joints = arm dof = array lengths, mode a MODE_* value, finite values,
//! positions within the joint limits ± `limit_tolerance` [rad].
Verdict check_joint_command(const joint_command_t& msg, const ArmModel& arm,
                            double limit_tolerance);

//! Joint state: num_joints = arm dof = array lengths, finite values. Limits are not checked: a
//! joint beyond its limit is a fact the monitor must see (use check_joint_limits to test it).
Verdict check_joint_state(const joint_state_t& msg, const ArmModel& arm);

//! Incision: finite, radius > 0, 0 <= tube_radius < radius, rotation orthonormal within 1e-6
//! (max |R^T R - I|) with det > 0: the same bounds as make_ring() in common/distance.
Verdict check_incision(const incision_t& msg);

//! Tool motion: finite; speed bounds are the receiver's configuration, not checked here.
Verdict check_tool_motion(const tool_motion_t& msg);

//! Wrench: frame a FRAME_* value; point, force and torque finite; source at most 32 characters.
//! Force and torque bounds are the receiver's configuration, not checked here.
Verdict check_wrench(const wrench_t& msg);

//! Tissue: every number finite, stiffness and damping >= 0.
Verdict check_tissue(const tissue_t& msg);

//! Hands-on state: law a LAW_* value, every number finite, mass > 0, damping >= 0, dt >= 0.
Verdict check_hands_on(const hands_on_t& msg);

//! Arm model announcement: convention a CONVENTION_* value, 1..MAX_JOINTS joints, every number
//! finite, q_min < q_max, radii and tool length >= 0, name at most 64 characters.
Verdict check_arm_model(const arm_model_t& msg);

//! Plan: 1..MAX_POINTS points, num_joints = arm dof, num_values = points x joints = array
//! lengths, finite, time_from_start starting at 0 and strictly increasing, positions within limits
//! ± `limit_tolerance` [rad].
Verdict check_plan(const plan_t& msg, const ArmModel& arm, double limit_tolerance);

//! Controller request: mode a MODE_* value, time_scale and rcm_gain finite.
Verdict check_controller_request(const controller_request_t& msg);

//! Safety command: request a REQUEST_* value.
Verdict check_safety_command(const safety_command_t& msg);

//! Safety verdict: state a STATE_* value, cause a CAUSE_* value.
Verdict check_safety(const safety_t& msg);

// Messages the tools read without an arm model (`trocar status`, `trocar safety`, the launcher).

//! Heartbeat: service 1..64 characters, state not empty, period finite and >= 0.
Verdict check_heartbeat(const heartbeat_t& msg);

//! Controller status: mode a MODE_* value, safety_state a STATE_*, stop_cause a CAUSE_* value,
//! x_c, |x_c|, depth and points finite or NaN (= not known yet).
Verdict check_rcm_status(const rcm_status_t& msg);

//! Clearance without an arm: lengths consistent with num_links/num_joints, finite minimum
//! clearance, joint margin and joint-limit metric.
Verdict check_clearance_summary(const clearance_t& msg);

//! Scenario progress: state a STATE_* value, finite v_u, step_elapsed and step_duration.
Verdict check_scenario_status(const scenario_status_t& msg);

//! Bridge status: link_state a LINK_* value, stop_cause a CAUSE_* value, finite round trips.
Verdict check_bridge_status(const bridge_status_t& msg);

//! Keeps a service's inputs in order per writer: a message is newer when it comes from another
//! writer than the last accepted one (LcmNode decides which writers may write) or has a larger seq
//! than that writer's last one. No clock is involved: the sender's utime is another host's wall
//! clock, kept for logs and plots only; freshness is the receiver's monotonic receive time.
class FreshnessGate {
 public:
  //! Checks a message of `writer` (its auth.writer) with `seq`; does not record it.
  Verdict check(int64_t writer, int64_t seq) const;
  //! Records a message as the last accepted one.
  void accept(int64_t writer, int64_t seq);
  //! check(), then accept() when it passes.
  Verdict admit(int64_t writer, int64_t seq);
  //! Forgets the last accepted message.
  void reset() { has_last_ = false; }
  //! True once a message was accepted.
  bool has_last() const { return has_last_; }
  //! Writer of the last accepted message.
  int64_t last_writer() const { return last_writer_; }
  //! seq of the last accepted message [-].
  int64_t last_seq() const { return last_seq_; }

 private:
  bool has_last_ = false;
  int64_t last_writer_ = 0;
  int64_t last_seq_ = 0;
};

}  // namespace trocar::service
