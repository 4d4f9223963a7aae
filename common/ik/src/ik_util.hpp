#pragma once

// Small helpers shared by the CLIK and pose IK sources; not part of the public API.

#include <algorithm>
#include <cmath>

#include "trocar/arm_model.hpp"
#include "trocar/types.hpp"

namespace trocar::ik_detail {

//! Joints within this of a limit count as sitting on it [rad].
inline constexpr double kAtLimit = 1e-12;

inline bool all_finite(const JointVector& q) {
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    if (!std::isfinite(q[i])) return false;
  }
  return true;
}

inline bool all_finite(const Pose& pose) { return pose.matrix().allFinite(); }

//! True when `r` is orthonormal with determinant +1 (within 1e-6).
inline bool is_rotation(const Eigen::Matrix3d& r) {
  constexpr double kTol = 1e-6;
  return r.allFinite() && (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < kTol &&
         std::abs(r.determinant() - 1.0) < kTol;
}

//! Rotation vector (angle × axis) of the rotation `r` [rad]; robust at 0 and π.
inline Eigen::Vector3d rotation_log(const Eigen::Matrix3d& r) {
  Eigen::Quaterniond quat(r);
  if (quat.w() < 0.0) quat.coeffs() = -quat.coeffs();
  const double s = quat.vec().norm();
  if (s < 1e-12) return 2.0 * quat.vec();  // first-order: angle ≈ 2 s
  const double angle = 2.0 * std::atan2(s, quat.w());
  return (angle / s) * quat.vec();
}

//! Clamps every joint of `q` into [q_min, q_max]; returns true when any joint moved.
inline bool clamp_to_limits(const ArmModel& model, JointVector& q) {
  bool moved = false;
  for (int i = 0; i < model.dof(); ++i) {
    const auto& joint = model.joints[static_cast<std::size_t>(i)];
    const double clamped = std::clamp(q[i], joint.q_min, joint.q_max);
    moved = moved || clamped != q[i];
    q[i] = clamped;
  }
  return moved;
}

}  // namespace trocar::ik_detail
