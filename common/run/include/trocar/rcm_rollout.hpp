#pragma once

// The one kinematic rollout of the RCM law: q̇ = f(q), f the RcmLaw for an operator motion v_u about a
// fixed incision point, integrated at a fixed rate from a start configuration. `trocar demo
// --kinematic` runs it at 1 kHz to show what the law itself achieves; the approach planner runs it
// coarsely to score candidate approach poses by the joint margin the runs leave.

#include <Eigen/Core>

#include "trocar/kinematics.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/scenario.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Integration scheme of RcmRollout.
enum class Integrator {
  kEuler,  //!< q += dt f(q): one law evaluation per step
  kRk4,    //!< classical Runge–Kutta, four evaluations per step: the figures show the law, not the integrator
};

//! Settings of RcmRollout.
struct RolloutSettings {
  double rate = 1000.0;                      //!< integration rate, in [1, 1e6] [Hz]
  Integrator integrator = Integrator::kRk4;  //!< integration scheme
};

//! Integrates the RCM law over one v_u run; start() and step() neither allocate nor throw. Holds
//! references to the kinematics and the law, which must outlive it.
class RcmRollout {
 public:
  //! @throw InvalidArgument when settings.rate is outside [1, 1e6] Hz or the law is for another arm.
  RcmRollout(const Kinematics& kinematics, const RcmLaw& law, RolloutSettings settings = {});

  //! Starts at `q` [rad] with operator motion `v_u` [m/s, rad/s x3] about `incision_point` [m], time 0.
  //! kInvalidInput when q does not fit the arm or is not finite.
  Status start(const JointVector& q, const Eigen::Vector3d& incision_point, const Eigen::Vector4d& v_u);
  //! Advances by 1/rate; kInvalidInput (and no motion) when the law cannot be evaluated on the way.
  Status step();

  //! Number of steps a run of `duration` [s] takes at this rate [-].
  int steps(double duration) const;
  //! Runs `run` from `q` about `incision_point`: calls `visit(*this)` at the start and after every
  //! step until the run's duration, until `visit` returns false or until a step fails. Returns the
  //! status of the last start() or step().
  template <typename Visit>
  Status run(const JointVector& q, const Eigen::Vector3d& incision_point, const RunSpec& run, Visit&& visit);

  //! Current configuration [rad].
  const JointVector& q() const { return q_; }
  //! Frames of the current configuration.
  const ArmFrames& frames() const { return frames_; }
  //! RCM error and insertion depth of the current configuration [m].
  const RcmState& rcm() const { return rcm_; }
  //! Time since start() [s].
  double time() const { return index_ * dt_; }
  //! Steps since start() [-].
  int index() const { return index_; }
  //! The settings in use.
  const RolloutSettings& settings() const { return settings_; }

 private:
  Status rate(const JointVector& q, JointVector& qdot);
  Status settle();

  const Kinematics& kin_;
  const RcmLaw& law_;
  RolloutSettings settings_;
  double dt_ = 0.0;
  RcmInput input_;
  JointVector q_;
  ArmFrames frames_;
  RcmState rcm_;
  int index_ = 0;
  // Scratch of the law evaluations (stack storage; kept here so that step() does not rebuild it).
  ArmFrames stage_frames_;
  Jacobian jacobian_;
  RcmOutput output_;
  JointVector k1_, k2_, k3_, k4_;
};

template <typename Visit>
Status RcmRollout::run(const JointVector& q, const Eigen::Vector3d& incision_point, const RunSpec& run, Visit&& visit) {
  Status status = start(q, incision_point, run.v_u);
  const int n = steps(run.duration);
  while (status != Status::kInvalidInput && visit(static_cast<const RcmRollout&>(*this)) && index_ < n) {
    status = step();
  }
  return status;
}

}  // namespace trocar
