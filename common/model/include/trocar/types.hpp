#pragma once

#include <cstddef>

#include <Eigen/Core>
#include <Eigen/Geometry>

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

//! names[value] for an enum or integer whose values 0..N-1 index a table of names (in enum
//! order), "unknown" for any other value: the one way trocar turns a value into its name.
template <std::size_t N, typename E>
constexpr const char* name_in(const char* const (&names)[N], E value) {
  const auto index = static_cast<long long>(value);
  return index >= 0 && index < static_cast<long long>(N) ? names[index] : "unknown";
}

}  // namespace trocar
