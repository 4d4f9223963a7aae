#include "trocar/rcm_rollout.hpp"

#include <cmath>
#include <string>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"

namespace trocar {

RcmRollout::RcmRollout(const Kinematics& kinematics, const RcmLaw& law, RolloutSettings settings)
    : kin_(kinematics), law_(law), settings_(settings) {
  if (!std::isfinite(settings_.rate) || settings_.rate < 1.0 || settings_.rate > 1e6) {
    throw InvalidArgument("rcm_rollout: rate = " + config::format(settings_.rate) +
                          ": expected a finite value in [1, 1e+06] Hz");
  }
  if (law_.dof() != kin_.dof()) {
    throw InvalidArgument("rcm_rollout: the RCM law has " + std::to_string(law_.dof()) + " joints but arm " +
                          kin_.model().name + " has " + std::to_string(kin_.dof()));
  }
  dt_ = 1.0 / settings_.rate;
}

int RcmRollout::steps(double duration) const {
  return std::isfinite(duration) && duration > 0.0 ? static_cast<int>(std::lround(duration / dt_)) : 0;
}

Status RcmRollout::start(const JointVector& q, const Eigen::Vector3d& incision_point, const Eigen::Vector4d& v_u) {
  index_ = 0;
  input_.incision_point = incision_point;
  input_.incision_velocity.setZero();
  input_.tool_motion = v_u;
  q_ = q;
  return settle();
}

Status RcmRollout::settle() {
  if (kin_.forward(q_, frames_) != Status::kOk) {
    rcm_ = RcmState{};
    return Status::kInvalidInput;
  }
  rcm_ = compute_rcm_state(frames_, input_.incision_point);
  return Status::kOk;
}

// q̇ = f(q) at a stage configuration.
Status RcmRollout::rate(const JointVector& q, JointVector& qdot) {
  if (kin_.forward(q, stage_frames_) != Status::kOk) return Status::kInvalidInput;
  kin_.jacobian(stage_frames_, jacobian_);
  input_.joint_positions = q;
  const Status status = law_.step(stage_frames_, jacobian_, input_, output_);
  qdot = output_.joint_velocity;
  return status;
}

Status RcmRollout::step() {
  // k1 at the current configuration, whose frames settle() already holds.
  kin_.jacobian(frames_, jacobian_);
  input_.joint_positions = q_;
  if (law_.step(frames_, jacobian_, input_, output_) == Status::kInvalidInput) return Status::kInvalidInput;
  k1_ = output_.joint_velocity;
  if (settings_.integrator == Integrator::kEuler) {
    q_ += dt_ * k1_;
  } else {
    if (rate(q_ + 0.5 * dt_ * k1_, k2_) == Status::kInvalidInput) return Status::kInvalidInput;
    if (rate(q_ + 0.5 * dt_ * k2_, k3_) == Status::kInvalidInput) return Status::kInvalidInput;
    if (rate(q_ + dt_ * k3_, k4_) == Status::kInvalidInput) return Status::kInvalidInput;
    q_ += dt_ / 6.0 * (k1_ + 2.0 * k2_ + 2.0 * k3_ + k4_);
  }
  ++index_;
  return settle();
}

}  // namespace trocar
