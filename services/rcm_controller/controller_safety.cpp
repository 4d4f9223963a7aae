// ControllerCore: the stop latch in its follower role. The monitor's verdicts and the operator's
// safety commands in, latched stops (with the controller's own causes) held as a frozen command,
// and the controller's refusal to let a clear release its own RCM error while it persists.
#include <cstdio>

#include "controller_core.hpp"

namespace trocar {

using service::LatchEvent;
using service::Reject;
using service::Verdict;

Verdict ControllerCore::on_safety(const safety_t& msg, int64_t now, int64_t /*wall*/) {
  Verdict v = service::check_safety(msg);
  // Before the gate: another writer's seq/utime must not block the monitor's messages.
  if (v.ok() && msg.source != config_.safety_source) {
    v = Verdict::reject(Reject::kOutOfRange, "source '%.40s': expected '%.40s' (safety_source)", msg.source.c_str(),
                        config_.safety_source.c_str());
  }
  if (v.ok()) v = safety_gate_.admit(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  const int8_t cause = latch_.cause();
  const LatchEvent event = latch_.follower_verdict(msg, msg.auth.writer, now);
  char reason[service::SafetyLatch::kReasonSize];
  if (event == LatchEvent::kReleased && rcm_error_persists(cause, now, reason, sizeof reason)) {
    // The monitor cannot see |x_c|: a clear it accepted does not release the controller's own cause.
    events_.add(EventLevel::kWarn, "the monitor accepted a clear, but the controller keeps its stop: %s", reason);
    on_latch_event(latch_.latch(safety_t::CAUSE_RCM_ERROR, reason, now));
    return v;
  }
  on_latch_event(event);
  return v;
}

bool ControllerCore::rcm_error_persists(int8_t cause, int64_t now, char* reason, std::size_t size) {
  const bool own = cause == safety_t::CAUSE_RCM_ERROR;
  if (!state_fresh(now)) {
    if (own) std::snprintf(reason, size, "clear refused by the controller: no fresh joint state to verify |x_c|");
    return own;
  }
  update_measured_rcm();
  update_engagement();
  // With the tool out of the tissue (depth within the tolerance) TRACK can take it away: no cause.
  if (!inserted_) return false;
  if (measured_rcm_.x_c_norm <= config_.max_rcm_error) return false;
  std::snprintf(reason, size,
                "clear refused by the controller: |x_c| %.3g m still above max_rcm_error %.3g m with the tool in "
                "the incision (depth %.3g m)",
                measured_rcm_.x_c_norm, config_.max_rcm_error, measured_rcm_.depth);
  return true;
}

Verdict ControllerCore::on_safety_command(const safety_command_t& msg, int64_t now, int64_t /*wall*/) {
  // Shape and age only: a stop is never out of order (any operator, any clock); a clear applies once.
  const Verdict v = safety_command_gate_.admit(msg, msg.auth.writer, now);
  if (!v.ok()) return v;
  const LatchEvent event = latch_.follower_command(msg, msg.auth.writer, now);
  if (event == LatchEvent::kIgnored) {
    events_.add(EventLevel::kInfo, "clear request from '%.40s' (seq %lld): released once the monitor names it",
                msg.who.c_str(), static_cast<long long>(msg.seq));
  } else {
    on_latch_event(event);
  }
  return v;
}

void ControllerCore::on_latch_event(LatchEvent event) {
  if (event == LatchEvent::kLatched) {
    ignored_logged_ = false;
    events_.add(EventLevel::kWarn, "stop latched (%s): %s; holding", service::safety_cause_name(latch_.cause()),
                latch_.reason());
    // The command freezes where it is (never back to a lagging or old measurement).
    freeze("safety stop");
  } else if (event == LatchEvent::kReleased) {
    events_.add(EventLevel::kInfo, "stop released: the monitor accepted a clear sent after it; requests accepted");
  } else if (event == LatchEvent::kIgnored && !ignored_logged_) {
    ignored_logged_ = true;
    events_.add(EventLevel::kWarn,
                "monitor verdict names no clear received since the stop (refused, older, or a restarted monitor): "
                "still latched (%s) until `trocar safety clear`",
                service::safety_cause_name(latch_.cause()));
  }
}

void ControllerCore::latch_stop(int8_t cause, const char* reason, int64_t now) {
  on_latch_event(latch_.latch(cause, reason, now));
  if (mode_ != ControllerMode::kHold) freeze(service::safety_cause_name(cause));
}

}  // namespace trocar
