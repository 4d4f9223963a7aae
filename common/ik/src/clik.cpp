#include "trocar/clik.hpp"

#include "trocar/decompositions.hpp"  // instantiated once
#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "ik_util.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

[[noreturn]] void reject(const std::string& field, double value, const std::string& expected) {
  std::ostringstream out;
  out.precision(10);
  out << "clik: option " << field << " = " << value << " (expected " << expected << ")";
  throw InvalidArgument(out.str());
}

// Damped least-squares solution of J x = v with the columns in `held` removed; returns the
// smallest singular value of the reduced J and the damping used.
void damped_solve(const Jacobian& jacobian, const std::array<bool, kMaxJoints>& held, int free_count, const Vector6d& v,
                  const ClikOptions& options, JointVector& x, double& sigma_min, double& damping) {
  const int n = static_cast<int>(jacobian.cols());
  Jacobian reduced = jacobian;
  for (int i = 0; i < n; ++i) {
    if (held[static_cast<std::size_t>(i)]) reduced.col(i).setZero();
  }
  const Eigen::JacobiSVD<Jacobian> svd(reduced, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& sigma = svd.singularValues();
  // Singular values are sorted in decreasing order; the held (zero) columns only add zeros at the
  // end, so the task's smallest singular value is the one at index min(6, free) − 1.
  const int rank_bound = std::min(6, free_count);
  sigma_min = rank_bound > 0 ? sigma[rank_bound - 1] : 0.0;
  const double eps = options.singular_threshold;
  double lambda2 = 0.0;
  if (sigma_min < eps) {
    const double ratio = sigma_min / eps;
    lambda2 = (1.0 - ratio * ratio) * options.max_damping * options.max_damping;
  }
  damping = std::sqrt(lambda2);
  x.setZero(n);
  const Eigen::Matrix<double, 6, 1> projected = svd.matrixU().transpose() * v;
  for (int k = 0; k < rank_bound; ++k) {
    const double s = sigma[k];
    const double denominator = s * s + lambda2;
    if (denominator <= 0.0 || s <= 0.0) continue;  // undamped and exactly singular: drop direction
    x.noalias() += svd.matrixV().col(k) * (s / denominator * projected[k]);
  }
}

}  // namespace

void ClikOptions::validate() const {
  for (int i = 0; i < 6; ++i) {
    const std::string field = "gains[" + std::to_string(i) + "]";
    if (!std::isfinite(gains[i]) || gains[i] < 0.0) reject(field, gains[i], "finite and >= 0 [1/s]");
    if (std::isfinite(dt) && dt > 0.0 && gains[i] * dt >= 2.0) {
      reject(field + " * dt", gains[i] * dt, "< 2 for a stable Euler integration");
    }
  }
  if (!std::isfinite(dt) || dt <= 0.0) reject("dt", dt, "finite and > 0 [s]");
  if (!std::isfinite(singular_threshold) || singular_threshold <= 0.0) {
    reject("singular_threshold", singular_threshold, "finite and > 0");
  }
  if (!std::isfinite(max_damping) || max_damping < 0.0) reject("max_damping", max_damping, "finite and >= 0");
  if (!std::isfinite(position_tolerance) || position_tolerance <= 0.0) {
    reject("position_tolerance", position_tolerance, "finite and > 0 [m]");
  }
  if (!std::isfinite(rotation_tolerance) || rotation_tolerance <= 0.0) {
    reject("rotation_tolerance", rotation_tolerance, "finite and > 0 [rad]");
  }
  if (max_iterations < 1) reject("max_iterations", max_iterations, ">= 1");
}

Eigen::Vector3d quaternion_error(const Eigen::Quaterniond& desired, const Eigen::Quaterniond& actual) {
  // q and −q are the same rotation; pick the desired sign that makes the error rotation the short one.
  const double sign = desired.dot(actual) < 0.0 ? -1.0 : 1.0;
  const double eta_d = sign * desired.w();
  const Eigen::Vector3d eps_d = sign * desired.vec();
  const double eta_e = actual.w();
  const Eigen::Vector3d eps_e = actual.vec();
  return eta_e * eps_d - eta_d * eps_e - eps_d.cross(eps_e);
}

Status clik_step(const Kinematics& kinematics, const Pose& target, const ClikOptions& options, JointVector& q,
                 ClikStepInfo& info) {
  using ik_detail::kAtLimit;
  const int n = kinematics.dof();
  if (q.size() != n || !ik_detail::all_finite(q) || !ik_detail::all_finite(target) ||
      !ik_detail::is_rotation(target.linear())) {
    return Status::kInvalidInput;
  }
  ArmFrames frames;
  if (kinematics.forward(q, frames) != Status::kOk) return Status::kInvalidInput;
  const Pose& tool = frames.tool();

  Eigen::Quaterniond desired(target.linear());
  Eigen::Quaterniond actual(tool.linear());
  desired.normalize();
  actual.normalize();
  info.error.head<3>() = target.translation() - tool.translation();
  info.error.tail<3>() = quaternion_error(desired, actual);
  info.position_error = info.error.head<3>().norm();
  info.rotation_error = 2.0 * std::atan2(info.error.tail<3>().norm(), std::abs(desired.dot(actual)));

  Jacobian jacobian;
  kinematics.jacobian(frames, jacobian);
  const Vector6d v = options.gains.cwiseProduct(info.error);

  const ArmModel& model = kinematics.model();
  std::array<bool, kMaxJoints> held{};
  int free_count = n;
  info.blocked_joints = 0;
  // Active set: a joint on a limit whose rate points outward is held and the others re-solved, so the
  // remaining joints do the held joint's share instead of the step being clipped away.
  for (int pass = 0; pass <= n; ++pass) {
    damped_solve(jacobian, held, free_count, v, options, info.qdot, info.min_singular_value, info.damping);
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      const auto index = static_cast<std::size_t>(i);
      if (held[index]) continue;
      const auto& joint = model.joints[index];
      const bool pushes_low = q[i] <= joint.q_min + kAtLimit && info.qdot[i] < 0.0;
      const bool pushes_high = q[i] >= joint.q_max - kAtLimit && info.qdot[i] > 0.0;
      if (pushes_low || pushes_high) {
        held[index] = true;
        --free_count;
        ++info.blocked_joints;
        changed = true;
      }
    }
    if (!changed) break;
  }
  for (int i = 0; i < n; ++i) {
    if (held[static_cast<std::size_t>(i)]) info.qdot[i] = 0.0;
  }

  info.velocity_scaled = false;
  if (options.limit_velocity) {
    double worst = 0.0;
    for (int i = 0; i < n; ++i) {
      const double limit = model.joints[static_cast<std::size_t>(i)].max_velocity;
      if (limit > 0.0) worst = std::max(worst, std::abs(info.qdot[i]) / limit);
    }
    if (worst > 1.0) {
      info.qdot /= worst;
      info.velocity_scaled = true;
    }
  }

  q.noalias() += options.dt * info.qdot;
  info.clamped = ik_detail::clamp_to_limits(model, q);

  if (info.blocked_joints > 0 || info.clamped || info.velocity_scaled) return Status::kLimitReached;
  if (info.damping > 0.0) return Status::kSingular;
  return Status::kOk;
}

ClikResult solve_clik(const Kinematics& kinematics, const Pose& target, const JointVector& q0,
                      const ClikOptions& options) {
  options.validate();
  ClikResult result;
  result.q = q0;
  ClikStepInfo info;
  Status last = Status::kOk;
  for (int k = 0; k < options.max_iterations; ++k) {
    const JointVector before = result.q;
    const Status status = clik_step(kinematics, target, options, result.q, info);
    if (status == Status::kInvalidInput) {
      result.status = Status::kInvalidInput;
      result.position_error = std::numeric_limits<double>::quiet_NaN();
      result.rotation_error = std::numeric_limits<double>::quiet_NaN();
      return result;
    }
    result.position_error = info.position_error;
    result.rotation_error = info.rotation_error;
    if (info.position_error <= options.position_tolerance && info.rotation_error <= options.rotation_tolerance) {
      // The errors were measured at `before`: that is the converged configuration.
      result.q = before;
      result.iterations = k;
      result.status = Status::kOk;
      return result;
    }
    last = status;
    result.iterations = k + 1;
  }
  // Out of iterations: report the errors at the final q, not at the one before the last step.
  Pose tool;
  kinematics.tool_pose(result.q, tool);
  result.position_error = (target.translation() - tool.translation()).norm();
  result.rotation_error = ik_detail::rotation_log(target.linear() * tool.linear().transpose()).norm();
  result.status = last == Status::kLimitReached ? Status::kLimitReached : Status::kNotConverged;
  return result;
}

}  // namespace trocar
