#include "trocar/service/incision_guard.hpp"

#include <algorithm>
#include <cmath>

#include "trocar/config_value.hpp"

namespace trocar::service {

void IncisionLimits::validate(const char* component) const {
  config::check_range(component, "max_incision_speed", max_speed, 0.0, 1.0, "m/s");
  config::check_range(component, "max_incision_angular_rate", max_angular_rate, 0.0, 10.0, "rad/s");
  config::check_range(component, "max_incision_jump", max_jump, 0.0, 0.1, "m");
  config::check_range(component, "max_incision_drift", max_drift, 0.0, 0.5, "m");
}

void IncisionGuard::reset(const Eigen::Vector3d& centre, int64_t now) {
  has_last_ = true;
  last_centre_ = centre;
  last_time_ = now;
  budget_ = limits_.max_jump;
}

double IncisionGuard::budget_at(int64_t now) const {
  const double elapsed = std::max<int64_t>(0, now - last_time_) * 1e-6;
  return std::min(limits_.max_jump, budget_ + limits_.max_speed * elapsed);
}

Verdict IncisionGuard::check(const incision_t& msg, int64_t now) const {
  Verdict v = check_incision(msg);
  if (!v.ok()) return v;
  const Eigen::Vector3d velocity(msg.linear_velocity[0], msg.linear_velocity[1], msg.linear_velocity[2]);
  if (velocity.norm() > limits_.max_speed) {
    return Verdict::reject(Reject::kOutOfRange, "linear_velocity |%.4g| m/s: expected <= max_incision_speed %.4g m/s",
                           velocity.norm(), limits_.max_speed);
  }
  const Eigen::Vector3d omega(msg.angular_velocity[0], msg.angular_velocity[1], msg.angular_velocity[2]);
  if (omega.norm() > limits_.max_angular_rate) {
    return Verdict::reject(Reject::kOutOfRange,
                           "angular_velocity |%.4g| rad/s: expected <= max_incision_angular_rate %.4g rad/s",
                           omega.norm(), limits_.max_angular_rate);
  }
  const Eigen::Vector3d centre(msg.centre[0], msg.centre[1], msg.centre[2]);
  if (has_last_) {
    const double moved = (centre - last_centre_).norm();
    const double allowed = budget_at(now);
    if (moved > allowed + 1e-12) {
      return Verdict::reject(Reject::kOutOfRange,
                             "centre moved %.4g m in %.4g s of receive time: expected <= %.4g m "
                             "(max_incision_jump %.4g m + max_incision_speed %.4g m/s x elapsed, minus recent motion)",
                             moved, std::max<int64_t>(0, now - last_time_) * 1e-6, allowed, limits_.max_jump,
                             limits_.max_speed);
    }
  }
  if (anchored_) {
    const double drift = (centre - anchor_).norm();
    if (drift > limits_.max_drift + 1e-12) {
      return Verdict::reject(Reject::kOutOfRange,
                             "centre %.4g m from where RCM began: expected <= max_incision_drift %.4g m", drift,
                             limits_.max_drift);
    }
  }
  return Verdict::accept();
}

void IncisionGuard::accept(const incision_t& msg, int64_t now) {
  const Eigen::Vector3d centre(msg.centre[0], msg.centre[1], msg.centre[2]);
  if (has_last_) {
    budget_ = std::max(0.0, budget_at(now) - (centre - last_centre_).norm());
  } else {
    budget_ = limits_.max_jump;
  }
  has_last_ = true;
  last_centre_ = centre;
  last_time_ = now;
}

void IncisionGuard::anchor(const Eigen::Vector3d& centre) {
  anchored_ = true;
  anchor_ = centre;
}

double IncisionGuard::drift() const { return anchored_ ? (last_centre_ - anchor_).norm() : 0.0; }

}  // namespace trocar::service
