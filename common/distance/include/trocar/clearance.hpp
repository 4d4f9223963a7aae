#pragma once

#include <array>

#include <Eigen/Core>

#include "trocar/kinematics.hpp"
#include "trocar/scenario.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! The incision ring: a solid torus around the circle c(t) = C + r (n_c cos t + s_c sin t).
struct Ring {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  //!< ring centre C [m]
  //! Orientation R_c = [n_c s_c a_c] (orthonormal, det +1); a_c is the ring axis [-].
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  double radius = 0.0;       //!< radius r of the core circle, > 0 [m]
  double tube_radius = 0.0;  //!< tube radius r_r of the torus, 0 ≤ r_r < r [m]
};

//! Smallest clearance between the arm's capsules and the ring, and where it occurs.
struct ArmClearance {
  //! Minimum over capsules of distance(axis, core circle) − capsule radius − tube radius; negative
  //! when a capsule penetrates the torus [m].
  double clearance = 0.0;
  int link = -1;           //!< Capsule::link of the closest capsule (−1 on error)
  int capsule_index = -1;  //!< index of the closest capsule in ArmCapsules::items (−1 on error)
  //! Point on the closest capsule's surface, on the line of the closest axis–circle pair [m].
  Eigen::Vector3d arm_point = Eigen::Vector3d::Zero();
  //! Point on the torus surface, on the same line [m]. When the capsule axis touches the core
  //! circle that line is undefined and both points are offset along the ring axis a_c.
  Eigen::Vector3d ring_point = Eigen::Vector3d::Zero();
  //! Clearance of every capsule, same order as ArmCapsules::items; the first `count` are valid, the rest +∞ [m].
  std::array<double, kMaxCapsules> per_capsule{};
  int count = 0;  //!< number of valid entries in per_capsule
};

//! Validated ring; the rotation is re-orthonormalised (a_c kept, n_c made orthogonal to it).
//! @throw InvalidArgument naming the field, its value and the expectation, when a value is NaN or
//! infinite, the rotation is not a rotation within 1e-6, radius ≤ 0, or tube_radius ∉ [0, radius).
Ring make_ring(const Eigen::Vector3d& center, const Eigen::Matrix3d& rotation, double radius, double tube_radius);

//! The ring of a scenario's incision (its still centre), validated as above.
//! @throw InvalidArgument as make_ring() above.
Ring make_ring(const IncisionSpec& incision);

//! True when `ring` satisfies make_ring()'s checks, with the rotation orthonormal within 1e-9.
bool is_valid(const Ring& ring) noexcept;

//! Clearance of every capsule to the ring and the minimum; no allocation, no exceptions.
//! Returns kInvalidInput (clearance NaN, link −1) when the ring is not valid (see is_valid()),
//! `capsules.count` is not in [1, kMaxCapsules], or a capsule is non-finite or has radius < 0.
Status arm_clearance(const ArmCapsules& capsules, const Ring& ring, ArmClearance& out) noexcept;

}  // namespace trocar
