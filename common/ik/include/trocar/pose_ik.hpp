#pragma once

#include <cstdint>

#include "trocar/clearance.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/types.hpp"

namespace trocar {

namespace ik_detail {
struct Task;  // what a solve drives to zero; defined beside the sources
}  // namespace ik_detail

//! Settings of PoseIk.
struct PoseIkOptions {
  //! Wall-clock budget of one solve(), restarts included (std::chrono::steady_clock) [s].
  double time_limit = 5e-3;
  //! A solution's tool-tip position error must be at most this [m].
  double position_tolerance = 1e-5;
  //! A solution's tool rotation error (or tool axis angle for solve_axis()) must be at most this [rad].
  double rotation_tolerance = 1e-5;
  //! Cap on the total Newton iterations of one solve(), restarts included; 0 = no cap [-].
  int max_iterations = 0;
  //! Constant part w̄ of the damping λ = ½‖ē‖² + w̄ (ē: position scaled by the arm's reach) [-].
  double damping_bias = 1e-9;
  //! Restart from a random configuration after this many iterations without a 1 % error decrease [-].
  int stall_iterations = 6;
  //! Restart from a random configuration after this many iterations in one attempt [-].
  int attempt_iterations = 60;
  //! Seed of the restart generator; each solve() starts it afresh, so results are repeatable [-].
  std::uint64_t random_seed = 0x7472'6f63'6172ULL;
  //! Weight of the orientation residual against position/reach in solve_with_clearance()'s objective [-].
  double clearance_orientation_weight = 1.0;
  //! Wall-clock budget of one solve_with_clearance() over all its starts [s].
  double clearance_time_limit = 0.5;
  //! Objective evaluations allowed to each NLopt run of solve_with_clearance() [-].
  int clearance_max_evaluations = 400;

  //! Checks every field (finite, > 0 where a budget or tolerance, budgets ≤ one day, ≥ 0 for the
  //! damping, counts ≥ 1 except max_iterations ≥ 0).
  //! @throw InvalidArgument naming the field, its value and what was expected.
  void validate() const;
};

//! Tool-tip position and tool axis (z of the tool frame) with the roll about the axis left free.
struct AxisTarget {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  //!< tool-tip position [m]
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();     //!< tool axis direction, normalised on use [-]
};

//! Outcome of PoseIk::solve() and PoseIk::solve_axis().
struct PoseIkResult {
  bool ok = false;  //!< both tolerances met inside the joint limits
  //! kOk when ok; kNotConverged when the time or iteration budget ran out (q is the best found, e.g.
  //! for an unreachable target); kInvalidInput for a non-finite target, a target rotation that is not
  //! a rotation (within 1e-6), a zero axis, or a seed of the wrong size or not finite.
  Status status = Status::kNotConverged;
  JointVector q;                //!< solution, or the best configuration found; inside the limits [rad]
  double position_error = 0.0;  //!< tool-tip position error at q [m]
  double rotation_error = 0.0;  //!< rotation (or tool-axis) error at q [rad]
  int iterations = 0;           //!< Newton iterations over all attempts [-]
  int restarts = 0;             //!< random restarts taken [-]
  double elapsed = 0.0;         //!< wall-clock time of the solve [s]
};

//! Outcome of PoseIk::solve_with_clearance() and PoseIk::solve_axis_with_clearance().
struct ClearanceIkResult {
  //! Tolerances met inside the joint limits with every capsule at least `margin` from the ring.
  bool ok = false;
  //! kOk when ok; kNotConverged when no start gave a clearance-feasible solution (q is the best
  //! found: feasible first, then smallest error); kInvalidInput for a target that solve() rejects, a
  //! non-finite margin, a ring that fails is_valid(), or starts < 1.
  Status status = Status::kNotConverged;
  JointVector q;                //!< solution or best configuration found [rad]
  double position_error = 0.0;  //!< tool-tip position error at q [m]
  double rotation_error = 0.0;  //!< rotation (or tool-axis) error at q [rad]
  double clearance = 0.0;       //!< smallest capsule–ring clearance at q [m]
  int clearance_link = 0;       //!< link that has that clearance (n+1 = tool) [-]
  int starts = 0;               //!< starts tried [-]
  int evaluations = 0;          //!< NLopt objective evaluations over all starts [-]
  double elapsed = 0.0;         //!< wall-clock time [s]
};

//! Fast joint-limited inverse kinematics of the tool-tip pose: Levenberg–Marquardt with the damping
//! λ = ½‖e‖² + w̄ (Sugihara 2011), held joints at active limits, random restarts inside the limits until
//! the time limit. solve() and solve_axis() do not allocate; an instance is safe to share between
//! threads (every call is const and keeps its state on the stack).
class PoseIk {
 public:
  //! Builds the solver for `kinematics` with `options`.
  //! @throw InvalidArgument if `options` is invalid (see PoseIkOptions::validate()).
  explicit PoseIk(Kinematics kinematics, PoseIkOptions options = {});
  //! Builds the solver for `model` with `options`.
  //! @throw ConfigError if the model is invalid; InvalidArgument if `options` is.
  explicit PoseIk(ArmModel model, PoseIkOptions options = {});

  //! The kinematics this solves for.
  const Kinematics& kinematics() const { return kinematics_; }
  //! The options in use.
  const PoseIkOptions& options() const { return options_; }

  //! Joint angles [rad] whose tool-tip pose is `target` [m], seeded from the mid-range; returns
  //! result.status.
  Status solve(const Pose& target, PoseIkResult& result) const {
    return solve(target, kinematics_.model().mid_range(), result);
  }
  //! Joint angles [rad] whose tool-tip pose is `target` [m], seeded from `seed` [rad] (clamped to
  //! the limits).
  Status solve(const Pose& target, const JointVector& seed, PoseIkResult& result) const;

  //! Joint angles [rad] putting the tool tip at `target.position` [m] with the tool axis along
  //! `target.axis`, roll free; seeded from the mid-range. rotation_error is the axis angle [rad].
  Status solve_axis(const AxisTarget& target, PoseIkResult& result) const {
    return solve_axis(target, kinematics_.model().mid_range(), result);
  }
  //! As solve_axis(target, result), seeded from `seed` [rad].
  Status solve_axis(const AxisTarget& target, const JointVector& seed, PoseIkResult& result) const;

  //! Pose IK with every arm capsule at least `margin` [m] clear of `ring`: the fast solver from
  //! `starts` seeds (mid-range, then random), and where its answer violates the clearance, NLopt SLSQP
  //! from there (joint limits as bounds, one clearance ≥ margin constraint per capsule), until a start
  //! succeeds or clearance_time_limit is spent; returns result.status. Allocates: for planning, not
  //! for control loops.
  Status solve_with_clearance(const Pose& target, const Ring& ring, double margin, int starts,
                              ClearanceIkResult& result) const;
  //! As solve_with_clearance() for an AxisTarget (roll about the tool axis free).
  Status solve_axis_with_clearance(const AxisTarget& target, const Ring& ring, double margin, int starts,
                                   ClearanceIkResult& result) const;

 private:
  Status run(const ik_detail::Task& task, const JointVector& seed, bool restarts, PoseIkResult& result) const;
  Status run_with_clearance(const ik_detail::Task& task, const Ring& ring, double margin, int starts,
                            ClearanceIkResult& result) const;

  Kinematics kinematics_;
  PoseIkOptions options_;
  double reach_ = 1.0;  // characteristic length that makes position and rotation residuals comparable [m]
};

}  // namespace trocar
