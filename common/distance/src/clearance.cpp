#include "trocar/clearance.hpp"

#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "segment_circle_core.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

//! make_ring() accepts rotations this far from orthonormal and then repairs them [-].
constexpr double kRotationInputTolerance = 1e-6;
//! is_valid() and the hot path accept rotations this far from orthonormal [-].
constexpr double kRotationTolerance = 1e-9;

double orthonormality_error(const Eigen::Matrix3d& rotation) {
  return (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
}

[[noreturn]] void reject(const std::string& what) { throw InvalidArgument("ring: " + what); }

std::string format(double value) {
  std::ostringstream out;
  out.precision(9);
  out << value;
  return out.str();
}

Eigen::Vector3d point_on_segment(const Capsule& capsule, const detail::LocalClosest& c) {
  if (c.lambda <= 0.0) {
    return capsule.p0;
  }
  if (c.lambda >= 1.0) {
    return capsule.p1;
  }
  return capsule.p0 + c.lambda * (capsule.p1 - capsule.p0);
}

}  // namespace

Ring make_ring(const Eigen::Vector3d& center, const Eigen::Matrix3d& rotation, double radius, double tube_radius) {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(center[i])) {
      reject("center[" + std::to_string(i) + "] is " + format(center[i]) + ", expected a finite value [m]");
    }
  }
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) {
      if (!std::isfinite(rotation(row, col))) {
        reject("rotation(" + std::to_string(row) + "," + std::to_string(col) + ") is " + format(rotation(row, col)) +
               ", expected a finite value");
      }
    }
  }
  if (const double error = orthonormality_error(rotation); error > kRotationInputTolerance) {
    reject("rotation is not orthonormal: max |R^T R - I| = " + format(error) +
           ", expected <= " + format(kRotationInputTolerance));
  }
  if (const double det = rotation.determinant(); det <= 0.0) {
    reject("rotation has determinant " + format(det) + " (a reflection), expected +1");
  }
  if (!std::isfinite(radius) || !(radius > 0.0)) {
    reject("radius " + format(radius) + " m, expected a finite value > 0");
  }
  if (!std::isfinite(tube_radius) || !(tube_radius >= 0.0) || !(tube_radius < radius)) {
    reject("tube_radius " + format(tube_radius) + " m, expected 0 <= tube_radius < radius " + format(radius) + " m");
  }

  // Keep the axis exactly and rebuild the in-plane axes around it, so the hot path can rely on
  // an orthonormal frame to rounding.
  const Eigen::Vector3d axis = rotation.col(2).normalized();
  const Eigen::Vector3d n_c = (rotation.col(0) - rotation.col(0).dot(axis) * axis).normalized();
  Ring ring;
  ring.center = center;
  ring.rotation.col(0) = n_c;
  ring.rotation.col(1) = axis.cross(n_c);
  ring.rotation.col(2) = axis;
  ring.radius = radius;
  ring.tube_radius = tube_radius;
  return ring;
}

Ring make_ring(const IncisionSpec& incision) {
  return make_ring(incision.center, incision.rotation, incision.radius, incision.tube_radius);
}

bool is_valid(const Ring& ring) noexcept {
  return ring.center.allFinite() && ring.rotation.allFinite() && std::isfinite(ring.radius) && ring.radius > 0.0 &&
         std::isfinite(ring.tube_radius) && ring.tube_radius >= 0.0 && ring.tube_radius < ring.radius &&
         orthonormality_error(ring.rotation) <= kRotationTolerance && ring.rotation.determinant() > 0.0;
}

Status arm_clearance(const ArmCapsules& capsules, const Ring& ring, ArmClearance& out) noexcept {
  constexpr double kInfinity = std::numeric_limits<double>::infinity();
  const auto fail = [&out] {
    out.clearance = std::numeric_limits<double>::quiet_NaN();
    out.link = -1;
    out.capsule_index = -1;
    out.count = 0;
    return Status::kInvalidInput;
  };
  if (!is_valid(ring) || capsules.count < 1 || capsules.count > kMaxCapsules) {
    return fail();
  }

  const detail::CircleFrame frame{ring.center, ring.rotation.col(0), ring.rotation.col(1), ring.rotation.col(2),
                                  ring.radius};
  double best = kInfinity;
  int best_index = 0;
  detail::LocalClosest best_closest{};
  for (int i = 0; i < capsules.count; ++i) {
    const Capsule& capsule = capsules.items[static_cast<std::size_t>(i)];
    if (!capsule.p0.allFinite() || !capsule.p1.allFinite() || !std::isfinite(capsule.radius) ||
        !(capsule.radius >= 0.0)) {
      return fail();
    }
    const detail::LocalClosest c = detail::closest_segment_circle(capsule.p0, capsule.p1, frame);
    const double clearance = c.distance - capsule.radius - ring.tube_radius;
    out.per_capsule[static_cast<std::size_t>(i)] = clearance;
    if (clearance < best) {
      best = clearance;
      best_index = i;
      best_closest = c;
    }
  }
  for (int i = capsules.count; i < kMaxCapsules; ++i) {
    out.per_capsule[static_cast<std::size_t>(i)] = kInfinity;
  }

  const Capsule& capsule = capsules.items[static_cast<std::size_t>(best_index)];
  const Eigen::Vector3d axis_point = point_on_segment(capsule, best_closest);
  const Eigen::Vector3d circle_point =
      best_closest.rho > 0.0 ? Eigen::Vector3d(ring.center + (ring.radius / best_closest.rho) *
                                                                 (best_closest.x * frame.u + best_closest.y * frame.v))
                             : Eigen::Vector3d(ring.center + ring.radius * frame.u);
  Eigen::Vector3d direction = circle_point - axis_point;  // from the arm towards the ring
  const double length = direction.norm();
  direction = length > 0.0 ? Eigen::Vector3d(direction / length) : frame.n;

  out.clearance = best;
  out.link = capsule.link;
  out.capsule_index = best_index;
  out.arm_point = axis_point + capsule.radius * direction;
  out.ring_point = circle_point - ring.tube_radius * direction;
  out.count = capsules.count;
  return Status::kOk;
}

}  // namespace trocar
