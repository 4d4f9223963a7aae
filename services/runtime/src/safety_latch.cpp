#include "trocar/service/safety_latch.hpp"

#include <cstdio>

namespace trocar::service {

const char* to_string(LatchEvent event) {
  switch (event) {
    case LatchEvent::kNone:
      return "none";
    case LatchEvent::kLatched:
      return "latched";
    case LatchEvent::kReleased:
      return "released";
    case LatchEvent::kRefused:
      return "refused";
    case LatchEvent::kIgnored:
      return "ignored";
  }
  return "unknown";
}

const char* safety_cause_name(int8_t cause) {
  switch (cause) {
    case safety_t::CAUSE_NONE:
      return "none";
    case safety_t::CAUSE_CLEARANCE:
      return "clearance";
    case safety_t::CAUSE_JOINT_LIMIT:
      return "joint_limit";
    case safety_t::CAUSE_STALE_INPUT:
      return "stale_input";
    case safety_t::CAUSE_OPERATOR:
      return "operator";
    case safety_t::CAUSE_INTERNAL:
      return "internal";
    case safety_t::CAUSE_MONITOR_LOST:
      return "monitor_lost";
    case safety_t::CAUSE_RCM_ERROR:
      return "rcm_error";
    case safety_t::CAUSE_INCISION:
      return "incision";
    default:
      return "unknown";
  }
}

LatchEvent SafetyLatch::latch(int8_t cause, const char* reason, int64_t now) {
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

LatchEvent SafetyLatch::authority_command(const safety_command_t& cmd, bool cause_persists, int64_t now) {
  if (cmd.request == safety_command_t::REQUEST_STOP) {
    char text[kReasonSize];
    std::snprintf(text, sizeof text, "operator stop from '%.40s': %.80s", cmd.who.c_str(), cmd.reason.c_str());
    return latch(safety_t::CAUSE_OPERATOR, text, now);
  }
  if (cmd.request != safety_command_t::REQUEST_CLEAR) return LatchEvent::kNone;
  if (cause_persists) {
    ++clears_refused_;
    return LatchEvent::kRefused;
  }
  accepted_clear_ = ClearId{cmd.utime, cmd.seq};
  if (!latched_) return LatchEvent::kNone;
  release();
  return LatchEvent::kReleased;
}

LatchEvent SafetyLatch::follower_command(const safety_command_t& cmd, int64_t now) {
  if (cmd.request == safety_command_t::REQUEST_STOP) {
    char text[kReasonSize];
    std::snprintf(text, sizeof text, "operator stop from '%.40s': %.80s", cmd.who.c_str(), cmd.reason.c_str());
    return latch(safety_t::CAUSE_OPERATOR, text, now);
  }
  if (cmd.request != safety_command_t::REQUEST_CLEAR || !latched_) return LatchEvent::kNone;
  clears_[clear_next_] = ClearId{cmd.utime, cmd.seq};
  clear_next_ = (clear_next_ + 1) % kClearMemory;
  if (clear_count_ < kClearMemory) ++clear_count_;
  return LatchEvent::kIgnored;
}

LatchEvent SafetyLatch::follower_verdict(const safety_t& msg, int64_t now) {
  const bool restarted = has_monitor_ && msg.seq < monitor_seq_;
  has_monitor_ = true;
  monitor_time_ = now;
  monitor_seq_ = msg.seq;
  monitor_state_ = msg.state;
  monitor_cause_ = msg.cause;
  if (restarted) {
    // A new monitor knows nothing of what the old one latched: its OK is no evidence of safety.
    return latch(safety_t::CAUSE_MONITOR_LOST, "the monitor restarted (its seq went back)", now);
  }
  if (msg.state == safety_t::STATE_STOP) {
    char text[kReasonSize];
    std::snprintf(text, sizeof text, "monitor stop (%s): %.120s", safety_cause_name(msg.cause), msg.reason.c_str());
    return latch(msg.cause, text, now);
  }
  if (!latched_) return LatchEvent::kNone;
  const ClearId named{msg.clear_utime, msg.clear_seq};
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
