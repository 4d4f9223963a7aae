#pragma once

// The one check of incision_t that the distance monitor and the controller both apply: shape
// (check_incision), announced velocities within bounds, and how far the centre may move for the
// *receive* time that passed. The centre's motion is bounded like a token bucket: over any
// interval T the accepted centres move at most max_jump + max_speed x T, so a burst of messages
// each a little further (a walk) is rejected as soon as their sum exceeds the bound, whatever
// their utimes and seqs say; the ring frame's turn is bounded the same way (max_rotation_jump +
// max_angular_rate x T), and its size (radius, tube) does not change. A drift bound relative to
// an anchor (the centre at RCM entry) caps how far the incision may go in all.
//
// Pure: no LCM, no clock, no allocation.

#include <cstdint>

#include <Eigen/Core>

#include "trocar/incision_t.hpp"
#include "trocar/service/validation.hpp"

namespace trocar::service {

//! Bounds on a live incision.
struct IncisionLimits {
  double max_speed = 0.05;         //!< |linear_velocity| and the centre's speed over receive time [m/s]
  double max_angular_rate = 1.0;   //!< |angular_velocity| [rad/s]
  double max_jump = 5e-3;          //!< motion allowed at once on top of max_speed x elapsed [m]
  double max_drift = 0.02;         //!< distance from the anchor (RCM entry) allowed in all [m]
  //! Turn of the ring frame allowed at once on top of max_angular_rate x elapsed [rad].
  double max_rotation_jump = 0.05;
  //! A live incision keeps its size: radius and tube_radius may change by this much at most [m].
  double size_tolerance = 1e-6;

  //! @throw trocar::ConfigError naming `component`, the field, the value and the expected range.
  void validate(const char* component) const;
};

//! Validates incisions and bounds the motion of their centre.
class IncisionGuard {
 public:
  //! A guard with `limits`; the first incision it sees is bounded by shape and speed only.
  explicit IncisionGuard(IncisionLimits limits = {}) : limits_(limits) {}

  //! Restarts the bound from the whole incision `msg` (centre, frame, size) at monotonic `now` [us]
  //! (the configured incision at start, or one an operator confirmed).
  void reset(const incision_t& msg, int64_t now);
  //! The same from a ring's centre [m], frame R_c, radius and tube radius [m].
  void reset(const Eigen::Vector3d& centre, const Eigen::Matrix3d& rotation, double radius, double tube_radius,
             int64_t now);
  //! Restarts the centre's bound from `centre` [m] at `now` [us]; frame and size are bounded from
  //! the first incision accepted after it.
  void reset(const Eigen::Vector3d& centre, int64_t now);
  //! Checks `msg` received at monotonic `now` [us]; does not record it. kOutOfRange names the
  //! field, the value and the bound (shape, velocity, motion for the time elapsed, drift).
  Verdict check(const incision_t& msg, int64_t now) const;
  //! Records an accepted incision received at `now` [us].
  void accept(const incision_t& msg, int64_t now);
  //! Bounds the drift from `centre` [m] from now on (RCM entry).
  void anchor(const Eigen::Vector3d& centre);
  //! Stops bounding the drift (RCM left).
  void release_anchor() { anchored_ = false; }
  //! Distance of the last accepted centre from the anchor, 0 when not anchored [m].
  double drift() const;
  //! The limits in use.
  const IncisionLimits& limits() const { return limits_; }

 private:
  double budget_at(int64_t now) const;
  double turn_budget_at(int64_t now) const;

  IncisionLimits limits_;
  bool has_last_ = false;
  Eigen::Vector3d last_centre_ = Eigen::Vector3d::Zero();
  int64_t last_time_ = 0;
  double budget_ = 0.0;  // motion still allowed at last_time_ [m]
  bool has_shape_ = false;  // last_rotation_, last_radius_, last_tube_ hold an accepted incision
  Eigen::Matrix3d last_rotation_ = Eigen::Matrix3d::Identity();
  double last_radius_ = 0.0;
  double last_tube_ = 0.0;
  double turn_budget_ = 0.0;  // turn still allowed at last_time_ [rad]
  bool anchored_ = false;
  Eigen::Vector3d anchor_ = Eigen::Vector3d::Zero();
};

}  // namespace trocar::service
