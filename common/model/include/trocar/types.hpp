#pragma once

#include <cstddef>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "trocar/name_in.hpp"  // name_in(), used with Status and the services' enums

namespace trocar {

//! Largest number of joints any arm model may have; fixes the size of every hot-path buffer.
inline constexpr int kMaxJoints = 8;

//! Joint-space vector (angles [rad], rates [rad/s]); stack storage, never allocates.
using JointVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxJoints, 1>;

//! Geometric Jacobian, 6 rows (linear then angular) by n joints; stack storage, never allocates.
using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::ColMajor, 6, kMaxJoints>;

//! Rigid transform in metres.
using Pose = Eigen::Isometry3d;

//! Result of a hot-path computation; hot paths return this instead of throwing.
enum class Status {
  kOk,                //!< result is valid
  kInvalidInput,      //!< an input was NaN, infinite or of the wrong size
  kSingular,          //!< the problem is singular; the result is a damped best effort
  kLimitReached,      //!< the result was limited by joint position or speed limits
  kNotConverged,      //!< an iterative method stopped before meeting its tolerance
};

//! Short lower-case name of a status, for logs and JSON.
const char* to_string(Status status);

}  // namespace trocar
