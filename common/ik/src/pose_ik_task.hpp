#pragma once

// PoseIk's task description, shared by the fast solver and the clearance-constrained one.

#include "ik_util.hpp"
#include "trocar/pose_ik.hpp"

namespace trocar {

namespace ik_detail {

using Vector6 = Eigen::Matrix<double, 6, 1>;

// What the solver drives to zero: a full tool pose, or a tool-tip position with a tool axis.
struct Task {
  bool axis_only = false;
  Pose pose = Pose::Identity();                        // full-pose target [m]
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // tool-tip target [m]
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();     // unit tool-axis target (axis_only)

  // Residual e = [Δp / reach; rotation vector] at `tool`, with the unscaled errors [m], [rad].
  void residual(const Pose& tool, double reach, Vector6& e, double& position_error, double& rotation_error) const {
    const Eigen::Vector3d dp = position - tool.translation();
    position_error = dp.norm();
    e.head<3>() = dp / reach;
    if (!axis_only) {
      const Eigen::Vector3d w = ik_detail::rotation_log(pose.linear() * tool.linear().transpose());
      e.tail<3>() = w;
      rotation_error = w.norm();
      return;
    }
    const Eigen::Vector3d z = tool.linear().col(2);
    const Eigen::Vector3d cross = z.cross(axis);
    const double s = cross.norm();
    const double angle = std::atan2(s, z.dot(axis));
    rotation_error = angle;
    if (s > 1e-12) {
      e.tail<3>() = (angle / s) * cross;
    } else if (angle > 1.0) {
      // Anti-parallel: any rotation about an axis normal to z will do; take the tool's own x axis.
      e.tail<3>() = angle * tool.linear().col(0);
    } else {
      e.tail<3>().setZero();
    }
  }

  // Task Jacobian matching residual(): position rows scaled by 1/reach; for an axis target the roll
  // about the tool axis is projected out of the angular rows.
  void jacobian(const Pose& tool, double reach, Jacobian& j) const {
    j.topRows<3>() /= reach;
    if (axis_only) {
      const Eigen::Vector3d z = tool.linear().col(2);
      const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - z * z.transpose();
      j.bottomRows<3>() = (projector * j.bottomRows<3>()).eval();
    }
  }
};

//! The task of reaching the full pose `target`; false when it is not finite or not a rotation.
inline bool pose_task(const Pose& target, Task& task) {
  if (!all_finite(target) || !is_rotation(target.linear())) return false;
  task.pose = target;
  task.position = target.translation();
  return true;
}

//! The task of putting the tip at target.position with the tool along target.axis; false when the
//! position is not finite or the axis is not a direction.
inline bool axis_task(const AxisTarget& target, Task& task) {
  constexpr double kMinAxisNorm = 1e-9;
  const double axis_norm = target.axis.norm();
  if (!target.position.allFinite() || !std::isfinite(axis_norm) || axis_norm < kMinAxisNorm) return false;
  task.axis_only = true;
  task.position = target.position;
  task.axis = target.axis / axis_norm;
  return true;
}

//! Resets `result` to a refused query answered with `q`; returns kInvalidInput.
template <typename Result>
Status refuse(Result& result, const JointVector& q) {
  result = Result{};
  result.status = Status::kInvalidInput;
  result.q = q;
  return result.status;
}

}  // namespace ik_detail
}  // namespace trocar
