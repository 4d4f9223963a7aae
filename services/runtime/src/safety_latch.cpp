#include "trocar/service/safety_latch.hpp"

#include <cstdio>
#include <iterator>

#include "trocar/types.hpp"

namespace trocar::service {

const char* to_string(LatchEvent event) {
  static constexpr const char* kNames[] = {"none", "latched", "released", "refused", "ignored"};  // enum order
  return name_in(kNames, event);
}

const char* safety_cause_name(int8_t cause) {
  static constexpr const char* kNames[] = {"none",     "clearance",    "joint_limit", "stale_input", "operator",
                                           "internal", "monitor_lost", "rcm_error",   "incision",
                                           "writer"};  // CAUSE_* order
  static_assert(std::size(kNames) == safety_t::CAUSE_WRITER + 1);
  return name_in(kNames, cause);
}

Verdict SafetyCommandGate::admit(const safety_command_t& cmd, int64_t writer, int64_t now) {
  Verdict v = check_safety_command(cmd);
  if (!v.ok()) return v;
  if (cmd.request == safety_command_t::REQUEST_STOP) return Verdict::accept();
  if (cmd.seq < 0) {
    return Verdict::reject(Reject::kOutOfRange, "clear seq = %lld: expected >= 0 (a verdict names the clear by its seq)",
                           static_cast<long long>(cmd.seq));
  }
  const ClearId id{writer, cmd.seq};
  std::size_t recent = 0;
  for (const Seen& seen : seen_) {
    if (!seen.id.valid()) continue;
    if (seen.id == id) {
      return Verdict::reject(Reject::kOutOfOrder, "clear seq %lld of writer %016llx from '%.40s' already decided: a replay",
                             static_cast<long long>(cmd.seq), static_cast<unsigned long long>(writer), cmd.who.c_str());
    }
    if (now - seen.time <= kSafetyCommandMaxAge) ++recent;
  }
  if (recent >= kFloodLimit) {
    return Verdict::reject(Reject::kOutOfRange, "more than %zu clears within %.1f s: refused (a flood, not an operator)",
                           kFloodLimit, static_cast<double>(kSafetyCommandMaxAge) * 1e-6);
  }
  // Remembered by count, not by age: a clear decided once (accepted or refused) is never decided
  // again while 1024 later clears have not pushed it out, whatever the bus tables forgot.
  seen_[next_] = Seen{id, now};
  next_ = (next_ + 1) % kMemory;
  return Verdict::accept();
}

LatchEvent SafetyLatch::latch(int8_t cause, const char* reason, int64_t now) {
  if (latched_) {
    // A fault of this service while latched: a clear the operator sent before it did not clear it.
    clear_count_ = 0;
    clear_next_ = 0;
    return LatchEvent::kNone;
  }
  return set(cause, reason, now);
}

LatchEvent SafetyLatch::set(int8_t cause, const char* reason, int64_t now) {
  if (latched_) return LatchEvent::kNone;
  latched_ = true;
  cause_ = cause;
  std::snprintf(reason_.data(), reason_.size(), "%s", reason != nullptr ? reason : "");
  latched_at_ = now;
  ++latches_;
  // Only clears that arrive from now on may release this latch.
  clear_count_ = 0;
  clear_next_ = 0;
  return LatchEvent::kLatched;
}

void SafetyLatch::release() {
  latched_ = false;
  cause_ = safety_t::CAUSE_NONE;
  reason_[0] = '\0';
  latched_at_ = 0;
  clear_count_ = 0;
  clear_next_ = 0;
  ++releases_;
}

LatchEvent SafetyLatch::authority_command(const safety_command_t& cmd, int64_t writer, bool cause_persists,
                                          int64_t now) {
  if (cmd.request == safety_command_t::REQUEST_STOP) {
    char text[kReasonSize];
    std::snprintf(text, sizeof text, "operator stop from '%.40s': %.80s", cmd.who.c_str(), cmd.reason.c_str());
    return latch(safety_t::CAUSE_OPERATOR, text, now);
  }
  if (cmd.request != safety_command_t::REQUEST_CLEAR) return LatchEvent::kNone;
  if (!names_this_latch(cmd)) {
    ++clears_refused_;
    std::snprintf(refusal_.data(), refusal_.size(),
                  "the clear names monitor %016llx latch %lld: this monitor is %016llx at latch %lld (a replayed "
                  "clear, or one meant for another monitor)",
                  static_cast<unsigned long long>(cmd.target_writer), static_cast<long long>(cmd.target_latch),
                  static_cast<unsigned long long>(writer_), static_cast<long long>(latches_));
    return LatchEvent::kRefused;
  }
  if (cause_persists) {
    ++clears_refused_;
    std::snprintf(refusal_.data(), refusal_.size(), "the stop's cause persists");
    return LatchEvent::kRefused;
  }
  accepted_clear_ = ClearId{writer, cmd.seq};
  if (!latched_) return LatchEvent::kNone;
  release();
  return LatchEvent::kReleased;
}

LatchEvent SafetyLatch::follower_command(const safety_command_t& cmd, int64_t writer, int64_t now) {
  if (cmd.request == safety_command_t::REQUEST_STOP) {
    char text[kReasonSize];
    std::snprintf(text, sizeof text, "operator stop from '%.40s': %.80s", cmd.who.c_str(), cmd.reason.c_str());
    return latch(safety_t::CAUSE_OPERATOR, text, now);
  }
  if (cmd.request != safety_command_t::REQUEST_CLEAR || !latched_) return LatchEvent::kNone;
  clears_[clear_next_] = ClearId{writer, cmd.seq};
  clear_next_ = (clear_next_ + 1) % kClearMemory;
  if (clear_count_ < kClearMemory) ++clear_count_;
  return LatchEvent::kIgnored;
}

LatchEvent SafetyLatch::follower_verdict(const safety_t& msg, int64_t writer, int64_t now) {
  // A silence is a stop even when the next verdict is handled before any follower_update().
  const LatchEvent silence = follower_update(now);
  const bool restarted = has_monitor_ && writer != monitor_writer_;
  has_monitor_ = true;
  monitor_time_ = now;
  monitor_writer_ = writer;
  monitor_state_ = msg.state;
  monitor_cause_ = msg.cause;
  if (restarted) {
    // A new monitor knows nothing of what the old one latched or refused: its OK is no evidence
    // of safety, and a clear the old one refused must not be released by the new one's verdict.
    const LatchEvent event = latch(safety_t::CAUSE_MONITOR_LOST, "the monitor restarted (a new writer on the safety channel)", now);
    clear_count_ = 0;
    clear_next_ = 0;
    return event;
  }
  if (msg.state == safety_t::STATE_STOP) {
    char text[kReasonSize];
    std::snprintf(text, sizeof text, "monitor stop (%s): %.120s", safety_cause_name(msg.cause), msg.reason.c_str());
    const LatchEvent event = set(msg.cause, text, now);  // the monitor's verdict repeats: keep the clears
    return silence == LatchEvent::kLatched ? silence : event;
  }
  if (silence == LatchEvent::kLatched) return silence;
  if (!latched_) return LatchEvent::kNone;
  const ClearId named{msg.clear_writer, msg.clear_seq};
  if (!named.valid() || msg.latched) return LatchEvent::kIgnored;
  for (std::size_t i = 0; i < clear_count_; ++i) {
    if (clears_[i] == named) {
      release();
      return LatchEvent::kReleased;
    }
  }
  return LatchEvent::kIgnored;
}

LatchEvent SafetyLatch::follower_update(int64_t now) {
  if (!has_monitor_ || now - monitor_time_ <= watch_.timeout) return LatchEvent::kNone;
  return latch(safety_t::CAUSE_MONITOR_LOST, "the monitor went silent (no safety_t within the timeout)", now);
}

const char* SafetyLatch::motion_refusal(int64_t now) const {
  if (latched_) return "safety stop latched (released only by a clear the monitor accepted)";
  if (!watch_.required) return nullptr;
  if (!has_monitor_) return "no safety_t from the monitor received yet";
  if (!monitor_fresh(now)) return "no safety_t from the monitor within the timeout";
  if (monitor_state_ == safety_t::STATE_STOP) return "the monitor says STOP";
  // A WARN for missing input means the monitor is not evaluating the clearance.
  if (monitor_state_ == safety_t::STATE_WARN && monitor_cause_ == safety_t::CAUSE_STALE_INPUT) {
    return "the monitor is not evaluating the clearance (WARN, stale input)";
  }
  return nullptr;
}

}  // namespace trocar::service
