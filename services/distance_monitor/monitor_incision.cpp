// MonitorCore's incision handling: an incision_t bounded by service::IncisionGuard (shape,
// velocities, motion over receive time, drift while the tool is inserted), and the operator's
// clear that confirms the newest rejected one within max_incision_drift.
#include <cstdio>
#include <exception>

#include "monitor_core.hpp"

namespace trocar {

MonitorOutput MonitorCore::on_incision(const incision_t& msg, int64_t now, int64_t now_wall) {
  MonitorOutput out;
  out.verdict = service::check_incision(msg);
  if (!out.verdict.ok()) return out;
  Ring ring;
  try {
    Eigen::Matrix3d rotation;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) rotation(i, j) = msg.rotation[static_cast<std::size_t>(3 * i + j)];
    }
    ring =
        make_ring(Eigen::Vector3d(msg.centre[0], msg.centre[1], msg.centre[2]), rotation, msg.radius, msg.tube_radius);
  } catch (const std::exception& e) {
    // make_ring is the authority on what a ring is; check_incision applies the same bounds, and
    // this keeps any future disagreement a counted rejection (before the gate, so the ring in use
    // and the latch stay) instead of an exception.
    out.verdict = service::Verdict::reject(service::Reject::kOutOfRange, "%s", e.what());
    return out;
  }
  out.verdict = incision_gate_.check(msg.auth.writer, msg.seq);
  if (!out.verdict.ok()) return out;
  const service::Verdict bounded = incision_guard_.check(msg, now);
  if (!bounded.ok()) {
    // A well-formed, current report of an incision elsewhere: the ring in use stays (a walk or a
    // jump is not followed), but the clearance is measured against a ring that may be wrong.
    ++incisions_bounded_;
    incision_refused_ = true;
    pending_ring_ = ring;
    pending_writer_ = msg.auth.writer;
    pending_seq_ = msg.seq;
    incision_condition_.set(safety_t::STATE_STOP, safety_t::CAUSE_INCISION, "incision rejected: %s", bounded.what());
    event(MonitorEventKind::kIncisionRejected, safety_t::CAUSE_INCISION, "%s (rejected: %lld)", bounded.what(),
          static_cast<long long>(incisions_bounded_));
    out.verdict = bounded;
    publish(out, now, now_wall, true);
    return out;
  }
  incision_gate_.accept(msg.auth.writer, msg.seq);
  incision_guard_.accept(msg, now);
  if (!ring_) {
    event(MonitorEventKind::kIncisionFirst, safety_t::CAUSE_NONE, "from %s: centre (%.4f, %.4f, %.4f) m, radius %.6g m",
          config_.incision_channel.c_str(), ring.center.x(), ring.center.y(), ring.center.z(), ring.radius);
  }
  ring_ = ring;
  incision_refused_ = false;
  publish(out, now, now_wall, false);
  return out;
}

bool MonitorCore::confirm_pending(const safety_command_t& msg, int64_t now, Condition& why) {
  const double max_drift = config_.incision_limits.max_drift;
  constexpr double kSlack = 1e-12;  // [m]
  if (!ring_) {
    why.set(safety_t::STATE_STOP, safety_t::CAUSE_INCISION, "no ring in use to confirm the rejected incision against");
    return false;
  }
  // A clear confirms where a tracker says the incision is now; it is not a way to move the ring
  // anywhere: farther than a drift the guard would allow needs the incision back within the
  // bounds, or a monitor restarted with the ring configured.
  const double moved = (pending_ring_.center - ring_->center).norm();
  if (moved > max_drift + kSlack) {
    why.set(safety_t::STATE_STOP, safety_t::CAUSE_INCISION,
            "the rejected incision is %.4g m from the ring in use: a clear confirms at most max_incision_drift %.4g m",
            moved, max_drift);
    return false;
  }
  const double drift = (pending_ring_.center - anchor_).norm();
  if (anchored_ && drift > max_drift + kSlack) {
    why.set(safety_t::STATE_STOP, safety_t::CAUSE_INCISION,
            "the rejected incision is %.4g m from where the tool went in: beyond max_incision_drift %.4g m", drift,
            max_drift);
    return false;
  }
  ring_ = pending_ring_;
  incision_guard_.reset(pending_ring_.center, pending_ring_.rotation, pending_ring_.radius, pending_ring_.tube_radius,
                        now);
  incision_gate_.accept(pending_writer_, pending_seq_);
  incision_refused_ = false;
  event(MonitorEventKind::kIncisionConfirmed, safety_t::CAUSE_INCISION,
        "by the clear from '%.40s': centre (%.4f, %.4f, %.4f) m, %.4g m from the ring it replaces", msg.who.c_str(),
        ring_->center.x(), ring_->center.y(), ring_->center.z(), moved);
  return true;
}

}  // namespace trocar
