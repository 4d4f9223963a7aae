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
  config::check_range(component, "max_incision_rotation_jump", max_rotation_jump, 0.0, 0.5, "rad");
  config::check_range(component, "incision_size_tolerance", size_tolerance, 0.0, 1e-3, "m");
}

namespace {

Eigen::Matrix3d rotation_of(const incision_t& msg) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = msg.rotation[3 * i + j];
  }
  return r;
}

// Angle of the rotation a^T b [rad], robust near 0 and pi.
double turn_between(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::Matrix3d d = a.transpose() * b;
  const double c = std::clamp((d.trace() - 1.0) / 2.0, -1.0, 1.0);
  const Eigen::Vector3d axis(d(2, 1) - d(1, 2), d(0, 2) - d(2, 0), d(1, 0) - d(0, 1));
  return std::atan2(0.5 * axis.norm(), c);
}

}  // namespace

void IncisionGuard::reset(const incision_t& msg, int64_t now) {
  reset(Eigen::Vector3d(msg.centre[0], msg.centre[1], msg.centre[2]), rotation_of(msg), msg.radius, msg.tube_radius,
        now);
}

void IncisionGuard::reset(const Eigen::Vector3d& centre, const Eigen::Matrix3d& rotation, double radius,
                          double tube_radius, int64_t now) {
  reset(centre, now);
  has_shape_ = true;
  last_rotation_ = rotation;
  last_radius_ = radius;
  last_tube_ = tube_radius;
}

void IncisionGuard::reset(const Eigen::Vector3d& centre, int64_t now) {
  has_last_ = true;
  last_centre_ = centre;
  last_time_ = now;
  budget_ = limits_.max_jump;
  has_shape_ = false;
  turn_budget_ = limits_.max_rotation_jump;
}

double IncisionGuard::turn_budget_at(int64_t now) const {
  const double elapsed = std::max<int64_t>(0, now - last_time_) * 1e-6;
  return std::min(limits_.max_rotation_jump, turn_budget_ + limits_.max_angular_rate * elapsed);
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
  if (has_shape_) {
    if (std::abs(msg.radius - last_radius_) > limits_.size_tolerance ||
        std::abs(msg.tube_radius - last_tube_) > limits_.size_tolerance) {
      return Verdict::reject(Reject::kOutOfRange,
                             "radius %.6g m, tube_radius %.6g m: expected the size of the ring in use (%.6g m, "
                             "%.6g m): a live incision keeps its size",
                             msg.radius, msg.tube_radius, last_radius_, last_tube_);
    }
    const double turn = turn_between(last_rotation_, rotation_of(msg));
    const double allowed = turn_budget_at(now);
    if (turn > allowed + 1e-12) {
      return Verdict::reject(Reject::kOutOfRange,
                             "ring frame turned %.4g rad in %.4g s of receive time: expected <= %.4g rad "
                             "(max_incision_rotation_jump %.4g rad + max_incision_angular_rate %.4g rad/s x elapsed)",
                             turn, std::max<int64_t>(0, now - last_time_) * 1e-6, allowed, limits_.max_rotation_jump,
                             limits_.max_angular_rate);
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
  const Eigen::Matrix3d rotation = rotation_of(msg);
  if (has_last_) {
    budget_ = std::max(0.0, budget_at(now) - (centre - last_centre_).norm());
  } else {
    budget_ = limits_.max_jump;
  }
  turn_budget_ = has_shape_ ? std::max(0.0, turn_budget_at(now) - turn_between(last_rotation_, rotation))
                            : limits_.max_rotation_jump;
  has_shape_ = true;
  last_rotation_ = rotation;
  last_radius_ = msg.radius;
  last_tube_ = msg.tube_radius;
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
