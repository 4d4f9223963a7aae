#pragma once

// The one stop latch of trocar. The distance monitor holds it as the *authority*: it latches on a
// bound crossed or an operator's stop, and decides itself whether an operator's clear is accepted.
// The controller and the bridge hold it as *followers*: they latch on the monitor's STOP, on an
// operator's REQUEST_STOP (directly, not only through the monitor), on their own faults, and when
// the monitor goes silent or restarts; they release only when a monitor verdict names a clear
// that the monitor accepted and that the follower itself received after it latched. So a refused
// clear, a restarted monitor's OK, or a clear from before the stop releases nothing, whatever
// the order in which later messages arrive.
//
// Pure: inputs are decoded, validated messages with the receiver's monotonic receive time; no
// LCM, no logging, no clock, no allocation after construction.

#include <array>
#include <cstddef>
#include <cstdint>

#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/validation.hpp"

namespace trocar::service {

//! Window of the flood limit on operator clears, on the receiver's monotonic clock [us].
inline constexpr int64_t kSafetyCommandMaxAge = 1'000'000;

//! Identity of an operator's REQUEST_CLEAR: its writer (auth.writer) and seq.
struct ClearId {
  int64_t writer = 0;  //!< auth.writer of the safety_command_t [-]
  int64_t seq = -1;    //!< safety_command_t.seq, -1 = none [-]
  //! True when this names a clear.
  bool valid() const { return seq >= 0; }
  bool operator==(const ClearId&) const = default;
};

//! Admission of operator safety commands, the same in every service. No clock of the sender is
//! used (the bus orders each writer's messages and refuses replays; the monitor refuses a clear
//! that does not name its current latch). A REQUEST_STOP is checked for shape only: every stop
//! latches (again). A REQUEST_CLEAR must carry a seq >= 0 (verdicts name it by writer and seq) and
//! is decided once: the same (writer, seq) again is a replay (kOutOfOrder), also after the bus
//! forgot its writer. kFloodLimit clears within kSafetyCommandMaxAge of receive time are a flood
//! (out_of_range).
class SafetyCommandGate {
 public:
  //! Clears remembered for replay detection, the oldest forgotten first [-].
  static constexpr std::size_t kMemory = 1024;
  //! More clears than this within kSafetyCommandMaxAge of receive time are a flood [-].
  static constexpr std::size_t kFloodLimit = 64;
  //! Checks `cmd` from `writer` (its auth.writer) received at monotonic `now` [us] and records an
  //! accepted clear.
  Verdict admit(const safety_command_t& cmd, int64_t writer, int64_t now);

 private:
  struct Seen {
    ClearId id;
    int64_t time = 0;
  };
  std::array<Seen, kMemory> seen_{};
  std::size_t next_ = 0;  // ring: the oldest remembered clear is overwritten first
};

//! What a latch did with an input; for the caller's log line.
enum class LatchEvent : int8_t {
  kNone,      //!< nothing changed
  kLatched,   //!< the latch was set by this input
  kReleased,  //!< the latch was released by this input
  kRefused,   //!< (authority) a clear was refused: the cause persists or nothing names it
  kIgnored,   //!< (follower) a clear or an OK that does not release: waiting for an accepted clear
};

//! Short name of a latch event ("latched", ...).
const char* to_string(LatchEvent event);

//! Short snake_case name of a safety_t.CAUSE_* value ("clearance", "monitor_lost", ...).
const char* safety_cause_name(int8_t cause);

//! Settings of a follower's watch on the monitor.
struct MonitorWatchConfig {
  //! Without a verdict from the monitor for this long it is lost: a latched stop [us].
  int64_t timeout = 500'000;
  //! Without any verdict yet, motion is refused but nothing is latched: a service started before
  //! its monitor is not a fault, a monitor that was there and went away is.
  bool required = true;
};

//! A stop latch with its cause, reason and the clears that can release it.
class SafetyLatch {
 public:
  //! Longest reason kept, terminating NUL included [bytes].
  static constexpr std::size_t kReasonSize = 160;
  //! Clears remembered since the latch was set (a follower waits for the monitor to name one) [-].
  static constexpr std::size_t kClearMemory = 8;

  //! A follower watching its monitor with `watch`.
  explicit SafetyLatch(MonitorWatchConfig watch = {}) : watch_(watch) {}

  // --- both roles ----------------------------------------------------------------------------

  //! Sets the latch at monotonic `now` [us] with a safety_t.CAUSE_* and a reason (truncated); a
  //! latch already set keeps its first cause and time, and forgets the clears it remembered (a
  //! clear sent before this fault does not clear it). Returns kLatched or kNone.
  LatchEvent latch(int8_t cause, const char* reason, int64_t now);
  //! True while a stop is latched.
  bool latched() const { return latched_; }
  //! safety_t.CAUSE_* of the latched stop, CAUSE_NONE when not latched.
  int8_t cause() const { return latched_ ? cause_ : safety_t::CAUSE_NONE; }
  //! Reason of the latched stop, "" when not latched.
  const char* reason() const { return latched_ ? reason_.data() : ""; }
  //! Monotonic time the latch was set [us], 0 when not latched.
  int64_t latched_at() const { return latched_ ? latched_at_ : 0; }
  //! Times the latch was set [count].
  int64_t latches() const { return latches_; }
  //! Times the latch was released [count].
  int64_t releases() const { return releases_; }

  // --- authority (the monitor) ---------------------------------------------------------------

  //! The authority's own writer id (its LcmNode's), which a clear must name.
  void set_writer(int64_t writer) { writer_ = writer; }
  //! The authority's writer id (0 before set_writer()).
  int64_t writer() const { return writer_; }
  //! True when `cmd` names this authority's writer and its current latch_id (a REQUEST_CLEAR it
  //! may accept; any other is refused by authority_command()).
  bool names_this_latch(const safety_command_t& cmd) const {
    return cmd.target_writer == writer_ && cmd.target_latch == latches_;
  }
  //! Latches set so far: the latch_id a clear must name (safety_t.latch_id).
  int64_t latch_id() const { return latches_; }
  //! An operator's command from `writer` received at `now` [us] (validated, admitted).
  //! REQUEST_STOP latches (CAUSE_OPERATOR). REQUEST_CLEAR is refused (kRefused) when it does not
  //! name this authority's writer and latch_id (a replay, or a clear meant for another monitor)
  //! or when `cause_persists`; otherwise the latch (if any) is released and the clear becomes
  //! accepted_clear(). A clear with nothing latched is accepted too, so that followers that
  //! latched on their own can be released.
  LatchEvent authority_command(const safety_command_t& cmd, int64_t writer, bool cause_persists, int64_t now);
  //! Why the last refused clear was refused ("" before any).
  const char* refusal() const { return refusal_.data(); }
  //! The clear accepted last (named in every safety_t the authority publishes).
  const ClearId& accepted_clear() const { return accepted_clear_; }
  //! Clears refused [count].
  int64_t clears_refused() const { return clears_refused_; }

  // --- follower (controller, bridge) ---------------------------------------------------------

  //! An operator's command from `writer` received at `now` [us] (validated, admitted).
  //! REQUEST_STOP latches (CAUSE_OPERATOR) at once; REQUEST_CLEAR is remembered when it arrives
  //! while latched, and releases only once a monitor verdict names it (kIgnored until then).
  LatchEvent follower_command(const safety_command_t& cmd, int64_t writer, int64_t now);
  //! A verdict of the monitor, written by `writer`, received at `now` [us] (validated, from the
  //! obeyed source, in order). STATE_STOP latches with the monitor's cause; another writer than
  //! the last verdict's is a restarted monitor (CAUSE_MONITOR_LOST); a verdict that is not a stop
  //! and names a clear remembered since the latch releases it.
  LatchEvent follower_verdict(const safety_t& msg, int64_t writer, int64_t now);
  //! Time passes: a monitor seen before and silent for watch.timeout latches (CAUSE_MONITOR_LOST).
  LatchEvent follower_update(int64_t now);
  //! A monitor verdict arrived within watch.timeout of `now` [us].
  bool monitor_fresh(int64_t now) const { return has_monitor_ && now - monitor_time_ <= watch_.timeout; }
  //! A monitor verdict was ever received.
  bool has_monitor() const { return has_monitor_; }
  //! safety_t.state of the last monitor verdict (STATE_OK before any).
  int8_t monitor_state() const { return monitor_state_; }
  //! safety_t.cause of the last monitor verdict.
  int8_t monitor_cause() const { return monitor_cause_; }
  //! Why motion is not allowed at `now` [us], or nullptr when it is: latched, no monitor yet
  //! (when required), monitor silent, monitor STOP, or a monitor that is not evaluating (WARN
  //! with CAUSE_STALE_INPUT).
  const char* motion_refusal(int64_t now) const;
  //! motion_refusal(now) == nullptr.
  bool allows_motion(int64_t now) const { return motion_refusal(now) == nullptr; }
  //! The watch settings.
  const MonitorWatchConfig& watch() const { return watch_; }

 private:
  void release();
  //! latch() without forgetting the remembered clears (a monitor STOP that repeats).
  LatchEvent set(int8_t cause, const char* reason, int64_t now);

  MonitorWatchConfig watch_;
  bool latched_ = false;
  int8_t cause_ = safety_t::CAUSE_NONE;
  std::array<char, kReasonSize> reason_{};
  int64_t latched_at_ = 0;
  int64_t latches_ = 0;
  int64_t releases_ = 0;
  // authority
  int64_t writer_ = 0;
  ClearId accepted_clear_{};
  int64_t clears_refused_ = 0;
  std::array<char, kReasonSize> refusal_{};
  // follower
  std::array<ClearId, kClearMemory> clears_{};
  std::size_t clear_count_ = 0;  // valid entries in clears_ (ring, newest at clear_next_ - 1)
  std::size_t clear_next_ = 0;
  bool has_monitor_ = false;
  int64_t monitor_time_ = 0;
  int64_t monitor_writer_ = 0;
  int8_t monitor_state_ = safety_t::STATE_OK;
  int8_t monitor_cause_ = safety_t::CAUSE_NONE;
};

}  // namespace trocar::service
