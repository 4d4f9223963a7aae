#include "monitor_core.hpp"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <limits>
#include <utility>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

constexpr const char* kComponent = "distance_monitor";
//! Clears are refused for this long after two live writers were seen on one channel [us].
constexpr int64_t kWriterConflictHold = 1'000'000;
//! Longest heartbeat period accepted from the controller [s].
constexpr double kMaxHeartbeatPeriod = 60.0;

Ring ring_from(const IncisionSpec& spec) {
  return make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius);
}

const DistanceMonitorConfig& validated(const DistanceMonitorConfig& config, const ArmModel& arm) {
  arm.validate();
  config.validate();
  return config;
}

double seconds(int64_t us) { return static_cast<double>(us) * 1e-6; }

}  // namespace

void DistanceMonitorConfig::validate() const {
  // Ranges in which supervision still means something. A negative stop clearance lets a link sink
  // into the ring; a timeout beyond 1 s lets the arm move that long unwatched (60 deg at lab_arm's
  // joint speed); a safety rate below 5 Hz starves the followers' 0.5 s watch of the monitor; a
  // loop below 20 Hz notices a stale input 50 ms late or more; a joint 0.1 rad beyond its limit
  // is not a tolerance any more.
  config::check_range(kComponent, "clearance_stop", clearance_stop, 0.0, 0.2, "m");
  config::check_range(kComponent, "clearance_warn", clearance_warn, clearance_stop, 0.5, "m");
  config::check_range(kComponent, "joint_limit_tolerance", joint_limit_tolerance, 0.0, 0.1, "rad");
  config::check_range(kComponent, "stale_timeout", stale_timeout, 0.01, 1.0, "s");
  config::check_range(kComponent, "command_stale_timeout", command_stale_timeout, 0.01, 1.0, "s");
  config::check_range(kComponent, "safety_rate", safety_rate, 5.0, 1000.0, "Hz");
  config::check_range(kComponent, "loop_rate", loop_rate, 20.0, 10000.0, "Hz");
  config::check_range(kComponent, "insertion_tolerance", insertion_tolerance, 0.0, 0.01, "m");
  incision_limits.validate(kComponent);
  if (controller_service.empty()) {
    throw ConfigError("distance_monitor: controller_service is empty: expected a service name");
  }
  if (incision) {
    try {
      (void)ring_from(*incision);
    } catch (const Error& e) {
      throw ConfigError(std::string("distance_monitor: incision: ") + e.what());
    }
  }
  for (const std::string* channel : {&state_channel, &command_channel, &incision_channel, &safety_command_channel,
                                     &heartbeat_channel, &clearance_channel, &safety_channel}) {
    if (channel->empty()) throw ConfigError("distance_monitor: a channel name is empty: expected a name");
  }
}

void MonitorCore::Condition::set(int8_t new_state, int8_t new_cause, const char* format, ...) {
  state = new_state;
  cause = new_cause;
  va_list args;
  va_start(args, format);
  std::vsnprintf(reason.data(), reason.size(), format, args);
  va_end(args);
}

MonitorCore::MonitorCore(ArmModel arm, DistanceMonitorConfig config, int64_t now)
    : arm_(std::move(arm)),
      config_(validated(config, arm_)),
      kin_(arm_),
      // The monitor is the authority: it does not watch a monitor.
      latch_(service::MonitorWatchConfig{0, false}),
      incision_guard_(config_.incision_limits),
      start_time_(now),
      stale_us_(config::to_us(config_.stale_timeout)),
      command_stale_us_(config::to_us(config_.command_stale_timeout)),
      safety_period_us_(config::to_us(1.0 / config_.safety_rate)) {
  if (config_.incision) {
    ring_ = ring_from(*config_.incision);
    // The configured ring is where the incision is at start: the first incision_t may move it by
    // max_jump at most, as every later one.
    incision_guard_.reset(ring_->center, ring_->rotation, ring_->radius, ring_->tube_radius, now);
  }
  const int dof = arm_.dof();
  q_ = JointVector::Zero(dof);
  terms_ = JointVector::Zero(dof);
  clearance_msg_.num_links = dof + 1;
  clearance_msg_.link_clearances.assign(static_cast<std::size_t>(dof + 1), kNoCapsuleClearance);
  clearance_msg_.num_joints = dof;
  clearance_msg_.joint_limit_terms.assign(static_cast<std::size_t>(dof), 0.0);
  safety_.source = kDistanceMonitorService;
  safety_.reason.reserve(service::SafetyLatch::kReasonSize);
  safety_.clear_writer = 0;
  safety_.clear_seq = -1;
  safety_.latch_id = 0;
}

void MonitorCore::event(MonitorEventKind kind, int8_t cause, const char* format, ...) {
  if (event_count_ >= events_.size()) {
    ++events_dropped_;
    return;
  }
  MonitorEvent& e = events_[event_count_++];
  e.kind = kind;
  e.cause = cause;
  va_list args;
  va_start(args, format);
  std::vsnprintf(e.text.data(), e.text.size(), format, args);
  va_end(args);
}

void MonitorCore::note_latched(int64_t now_wall) {
  stop_wall_utime_ = now_wall;
  event(MonitorEventKind::kLatched, latch_.cause(), "%s", latch_.reason());
}

MonitorOutput MonitorCore::on_joint_state(const joint_state_t& msg, int64_t now, int64_t now_wall) {
  MonitorOutput out;
  out.verdict = service::check_joint_state(msg, arm_);
  if (out.verdict.ok()) out.verdict = state_gate_.admit(msg.auth.writer, msg.seq);
  if (!out.verdict.ok()) return out;
  last_state_time_ = now;
  const bool clearance = evaluate(msg);
  out.clearance = clearance;
  publish(out, now, now_wall, false);
  return out;
}

MonitorOutput MonitorCore::on_joint_command(const joint_command_t& msg, int64_t now, int64_t /*now_wall*/) {
  MonitorOutput out;
  // Only liveness matters here; the limits are the arm's business (the tolerance is generous).
  out.verdict = service::check_joint_command(msg, arm_, 0.1);
  if (out.verdict.ok()) out.verdict = command_gate_.admit(msg.auth.writer, msg.seq);
  if (out.verdict.ok()) last_command_time_ = now;
  return out;
}

MonitorOutput MonitorCore::on_safety_command(const safety_command_t& msg, int64_t now, int64_t now_wall) {
  MonitorOutput out;
  out.verdict = service::check_safety_command(msg);
  if (out.verdict.ok()) out.verdict = safety_command_gate_.admit(msg, msg.auth.writer, now);
  if (!out.verdict.ok()) return out;
  if (msg.request == safety_command_t::REQUEST_STOP) {
    event(MonitorEventKind::kOperatorStop, safety_t::CAUSE_OPERATOR, "from '%.40s': %.120s", msg.who.c_str(),
          msg.reason.c_str());
    if (latch_.authority_command(msg, msg.auth.writer, true, now) == service::LatchEvent::kLatched) note_latched(now_wall);
  } else {
    apply_clear(msg, now, out);
  }
  // At once: the followers wait for the verdict that names this clear (or carries this stop).
  publish(out, now, now_wall, true);
  return out;
}

MonitorOutput MonitorCore::on_writer_fault(const char* what, bool second_live, int64_t now, int64_t now_wall) {
  MonitorOutput out;
  if (second_live) writer_conflict_time_ = now;
  event(MonitorEventKind::kWriterFault, safety_t::CAUSE_WRITER, "%.150s", what);
  if (latch_.latch(safety_t::CAUSE_WRITER, what, now) == service::LatchEvent::kLatched) note_latched(now_wall);
  publish(out, now, now_wall, true);
  return out;
}

bool MonitorCore::clear_refused(const safety_command_t& msg, int64_t now, Condition& why, bool& reevaluated) {
  why = current_condition(now, /*with_incision=*/false);
  if (why.state == safety_t::STATE_STOP) return true;
  if (writer_conflict_time_ >= 0 && now - writer_conflict_time_ <= kWriterConflictHold) {
    why.set(safety_t::STATE_STOP, safety_t::CAUSE_WRITER, "two live writers on one channel %.2f s ago",
            static_cast<double>(now - writer_conflict_time_) * 1e-6);
    return true;
  }
  if (!pose_evaluated_) {
    // A monitor that has not measured the arm yet (just started or restarted, no ring, or a
    // first ring that arrived after the last joint state) has nothing to vouch for.
    why.set(safety_t::STATE_STOP, safety_t::CAUSE_STALE_INPUT,
            "no joint state evaluated against a ring yet (%s): the monitor vouches only for what it measured",
            last_state_time_ < 0 ? "none received" : (ring_ ? "the first ring came after it" : "no incision known"));
    return true;
  }
  if (incision_refused_) {
    // Only the rejected incision stops: the operator's clear confirms where it is now (within
    // max_incision_drift). The last joint state is measured against it before the clear is
    // judged, so a confirmed ring on the arm still refuses the clear.
    if (!confirm_pending(msg, now, why)) return true;
    reevaluated = evaluate_pose();
  }
  why = current_condition(now);
  return why.state == safety_t::STATE_STOP || !pose_evaluated_;
}

void MonitorCore::apply_clear(const safety_command_t& msg, int64_t now, MonitorOutput& out) {
  // The reason of the latch this clear would release, kept for the log line.
  std::array<char, service::SafetyLatch::kReasonSize> was{};
  std::snprintf(was.data(), was.size(), "%s", latch_.reason());
  const int8_t was_cause = latch_.cause();
  Condition why;
  bool reevaluated = false;
  // A clear that names another monitor or an older latch decides nothing, not even the rejected
  // incision it would confirm: the latch refuses it below, before anything else is judged.
  const bool refused = !latch_.names_this_latch(msg) || clear_refused(msg, now, why, reevaluated);
  out.clearance = reevaluated;
  const service::LatchEvent result = latch_.authority_command(msg, msg.auth.writer, refused, now);
  if (result == service::LatchEvent::kRefused) {
    // Refused for naming another monitor or latch, or for a cause that persists.
    const bool misdirected = std::strncmp(latch_.refusal(), "the clear names", 15) == 0;
    event(MonitorEventKind::kClearRefused, why.cause, "from '%.40s': %s (refused clears: %lld)", msg.who.c_str(),
          misdirected ? latch_.refusal() : why.reason.data(), static_cast<long long>(latch_.clears_refused()));
  } else if (result == service::LatchEvent::kReleased) {
    stop_wall_utime_ = 0;
    event(MonitorEventKind::kReleased, was_cause, "by the clear from '%.40s' (seq %lld); was: %s", msg.who.c_str(),
          static_cast<long long>(msg.seq), was.data());
  } else {
    event(MonitorEventKind::kClearAccepted, safety_t::CAUSE_NONE,
          "from '%.40s' (seq %lld): no stop latched; named as the clear accepted last", msg.who.c_str(),
          static_cast<long long>(msg.seq));
  }
}

MonitorOutput MonitorCore::on_heartbeat(const heartbeat_t& msg, int64_t now, int64_t now_wall) {
  MonitorOutput out;
  // Every service writes this channel; only the controller's heartbeats are evidence of anything.
  if (msg.service != config_.controller_service) return out;
  out.verdict = service::check_finite("period", msg.period, "s");
  if (!out.verdict.ok()) return out;
  if (msg.period <= 0.0 || msg.period > kMaxHeartbeatPeriod) {
    out.verdict =
        service::Verdict::reject(service::Reject::kOutOfRange, "heartbeat period %g s of %s: expected (0, %g] s",
                                 msg.period, msg.service.c_str(), kMaxHeartbeatPeriod);
    return out;
  }
  // A replayed or delayed heartbeat must not keep a dead controller alive.
  out.verdict = controller_hb_gate_.admit(msg.auth.writer, msg.seq);
  if (!out.verdict.ok()) return out;
  const int32_t previous_pid = peers_.peers().empty() ? -1 : peers_.peers().back().pid;
  const auto previous_writer = static_cast<unsigned long long>(peers_.peers().empty() ? 0 : peers_.peers().back().writer);
  const auto writer = static_cast<unsigned long long>(msg.auth.writer);
  const service::PeerEvent seen = peers_.observe(msg, now);
  controller_seen_ = true;
  // A restarted or second controller is a new writer of joint commands: a writer fault, named by
  // both writer ids (those `trocar status` shows), whichever of its heartbeat or its first command
  // arrives first.
  char reason[service::SafetyLatch::kReasonSize];
  if (seen == service::PeerEvent::kRestarted) {
    // A new controller knows nothing of the old one's state.
    std::snprintf(reason, sizeof reason, "controller restarted: %.40s pid %d writer %016llx after pid %d writer %016llx",
                  msg.service.c_str(), msg.pid, writer, previous_pid, previous_writer);
    event(MonitorEventKind::kControllerRestarted, safety_t::CAUSE_WRITER, "%s", reason);
  } else if (seen == service::PeerEvent::kDuplicate) {
    std::snprintf(reason, sizeof reason, "a second %.40s pid %d writer %016llx while pid %d writer %016llx is alive",
                  msg.service.c_str(), msg.pid, writer, previous_pid, previous_writer);
    event(MonitorEventKind::kControllerDuplicate, safety_t::CAUSE_WRITER, "%s: two writers of joint commands",
          reason);
  }
  // (A duplicate latches through controller_condition() while both are alive.)
  if (seen == service::PeerEvent::kRestarted &&
      latch_.latch(safety_t::CAUSE_WRITER, reason, now) == service::LatchEvent::kLatched) {
    note_latched(now_wall);
  }
  publish(out, now, now_wall, seen != service::PeerEvent::kKnown);
  return out;
}

MonitorOutput MonitorCore::update(int64_t now, int64_t now_wall) {
  MonitorOutput out;
  publish(out, now, now_wall, false);
  return out;
}

bool MonitorCore::controller_condition(int64_t now, Condition& out) const {
  if (!controller_seen_) return false;
  const std::string& name = config_.controller_service;
  const int live = peers_.live_count(name, now);
  if (live > 1) {
    const service::Peer* two[2] = {nullptr, nullptr};
    int n = 0;
    for (const service::Peer& p : peers_.peers()) {
      if (p.service == name && p.alive(now) && n < 2) two[n++] = &p;
    }
    out.set(safety_t::STATE_STOP, safety_t::CAUSE_WRITER,
            "two %.40s alive (pids %d and %d, writers %016llx and %016llx): two writers of joint commands",
            name.c_str(), two[0]->pid, two[1]->pid, static_cast<unsigned long long>(two[0]->writer),
            static_cast<unsigned long long>(two[1]->writer));
    return true;
  }
  if (live == 1) return false;
  const service::Peer* last = nullptr;
  for (const service::Peer& p : peers_.peers()) {
    if (p.service == name && (last == nullptr || p.last_seen >= last->last_seen)) last = &p;
  }
  if (last == nullptr) return false;
  if (last->stopping) {
    out.set(safety_t::STATE_STOP, safety_t::CAUSE_STALE_INPUT, "controller lost: %.40s (pid %d) is stopping",
            name.c_str(), last->pid);
  } else {
    out.set(safety_t::STATE_STOP, safety_t::CAUSE_STALE_INPUT,
            "controller lost: no %.40s heartbeat for %.6g s (%.6g periods of %.6g s)", name.c_str(),
            seconds(now - last->last_seen), service::kHeartbeatMissedPeriods,
            seconds(last->deadline_us) / service::kHeartbeatMissedPeriods);
  }
  return true;
}

MonitorCore::Condition MonitorCore::current_condition(int64_t now, bool with_incision) const {
  Condition c;
  const int64_t since = last_state_time_ < 0 ? now - start_time_ : now - last_state_time_;
  if (since > stale_us_) {
    c.set(safety_t::STATE_STOP, safety_t::CAUSE_STALE_INPUT, "%s%.6g s (timeout %.6g s)",
          last_state_time_ < 0 ? "no joint state received for " : "joint state stale: none for ", seconds(since),
          config_.stale_timeout);
    return c;
  }
  if (last_command_time_ >= 0 && now - last_command_time_ > command_stale_us_) {
    c.set(safety_t::STATE_STOP, safety_t::CAUSE_STALE_INPUT,
          "controller lost: no joint command for %.6g s (timeout %.6g s)", seconds(now - last_command_time_),
          config_.command_stale_timeout);
    return c;
  }
  if (controller_condition(now, c)) return c;
  if (incision_refused_ && with_incision) return incision_condition_;
  if (last_state_time_ < 0) {
    // Before the first joint state there is nothing to vouch for: not OK, but not yet stale.
    c.set(safety_t::STATE_WARN, safety_t::CAUSE_STALE_INPUT, "waiting for joint state on %.80s",
          config_.state_channel.c_str());
    return c;
  }
  return state_condition_;
}

void MonitorCore::publish(MonitorOutput& out, int64_t now, int64_t now_wall, bool force) {
  const Condition c = current_condition(now);
  if (c.state == safety_t::STATE_STOP) {
    if (latch_.latch(c.cause, c.reason.data(), now) == service::LatchEvent::kLatched) {
      note_latched(now_wall);
    } else if (c.cause != last_cause_ && c.cause != latch_.cause()) {
      event(MonitorEventKind::kAlsoStop, c.cause, "%s", c.reason.data());
    }
  }
  last_cause_ = c.cause;
  const bool latched = latch_.latched();
  const int8_t state = latched ? safety_t::STATE_STOP : c.state;
  const int8_t cause = latched ? latch_.cause() : c.cause;
  const service::ClearId& clear = latch_.accepted_clear();
  const bool changed = !safety_published_ || state != safety_.state || cause != safety_.cause ||
                       latched != safety_.latched || clear.seq != safety_.clear_seq ||
                       clear.writer != safety_.clear_writer || latch_.latch_id() != safety_.latch_id;
  if (changed && !latched && state != safety_.state) {
    if (state == safety_t::STATE_WARN) event(MonitorEventKind::kWarn, cause, "%s", c.reason.data());
    if (state == safety_t::STATE_OK && safety_published_)
      event(MonitorEventKind::kOk, cause, "%s", "every bound holds");
  }
  safety_.state = state;
  safety_.cause = cause;
  safety_.latched = latched;
  safety_.latched_utime = latched ? stop_wall_utime_ : 0;
  safety_.reason = latched ? latch_.reason() : c.reason.data();
  safety_.clear_writer = clear.valid() ? clear.writer : 0;
  safety_.latch_id = latch_.latch_id();
  safety_.clear_seq = clear.seq;
  const bool due = now - last_safety_publish_ >= safety_period_us_;
  if (force || changed || due) {
    safety_.utime = now_wall;
    safety_.seq = safety_seq_++;
    last_safety_publish_ = now;
    safety_published_ = true;
    out.safety = true;
  }
}

}  // namespace trocar
