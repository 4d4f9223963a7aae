// PoseIk's second stage: joint-limited IK that keeps every arm capsule clear of the incision ring,
// for the planner's approach. NLopt SLSQP (joint limits as bounds, one clearance constraint per
// capsule) started from the fast solver's answer wherever that answer touches the ring.

#include <nlopt.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "pose_ik_task.hpp"
#include "trocar/clearance.hpp"
#include "trocar/pose_ik.hpp"

namespace trocar {
namespace {

using Clock = std::chrono::steady_clock;

// The constraint is imposed at margin + this, so that the solver's constraint tolerance cannot leave
// the reported clearance below the caller's margin [m].
constexpr double kConstraintSafety = 1e-6;
// Forward-difference step of the clearance gradients [rad].
constexpr double kFiniteDifferenceStep = 1e-7;
// Feasibility tolerance handed to NLopt for each clearance constraint [m].
constexpr double kConstraintTolerance = 1e-9;

struct ClearanceProblem {
  ClearanceProblem(const Kinematics& kinematics_in, const ik_detail::Task& task_in, const Ring& ring_in)
      : kinematics(kinematics_in), task(task_in), ring(ring_in) {}

  const Kinematics& kinematics;
  const ik_detail::Task& task;
  const Ring& ring;
  double bound = 0.0;   // clearance every capsule must keep [m]
  double reach = 1.0;   // position scale of the objective [m]
  double weight = 1.0;  // orientation weight of the objective [-]
  int evaluations = 0;
  ArmFrames frames;
  Jacobian jacobian;
  ArmCapsules capsules;
};

JointVector to_joints(const double* x, int n) {
  JointVector q(n);
  for (int i = 0; i < n; ++i) q[i] = x[i];
  return q;
}

// ‖Δp‖²/reach² + w (3 − tr(R_dᵀ R_e)) for a pose, ‖Δp‖²/reach² + 2w (1 − z_eᵀ a_d) for an axis: both
// ≈ (position/reach)² + w θ², smooth, with an exact gradient from the geometric Jacobian.
double objective(unsigned n, const double* x, double* grad, void* data) {
  auto& p = *static_cast<ClearanceProblem*>(data);
  ++p.evaluations;
  const int dof = static_cast<int>(n);
  if (p.kinematics.forward(to_joints(x, dof), p.frames) != Status::kOk) {
    return std::numeric_limits<double>::max();
  }
  const Pose& tool = p.frames.tool();
  const Eigen::Vector3d dp = (p.task.position - tool.translation()) / p.reach;
  double f = dp.squaredNorm();
  Eigen::Vector3d rotation_gradient;  // d f_rotation / dq_i = ω_iᵀ rotation_gradient
  if (!p.task.axis_only) {
    const Eigen::Matrix3d m = tool.linear() * p.task.pose.linear().transpose();
    f += p.weight * (3.0 - m.trace());
    // d tr(M)/dq_i = tr(S(ω_i) M) = ω_iᵀ (M₁₂ − M₂₁, M₂₀ − M₀₂, M₀₁ − M₁₀).
    const Eigen::Vector3d vee(m(1, 2) - m(2, 1), m(2, 0) - m(0, 2), m(0, 1) - m(1, 0));
    rotation_gradient = -p.weight * vee;
  } else {
    const Eigen::Vector3d z = tool.linear().col(2);
    f += 2.0 * p.weight * (1.0 - z.dot(p.task.axis));
    // dz/dq_i = ω_i × z, so d(zᵀa)/dq_i = ω_iᵀ (z × a).
    rotation_gradient = -2.0 * p.weight * z.cross(p.task.axis);
  }
  if (grad != nullptr) {
    p.kinematics.jacobian(p.frames, p.jacobian);
    for (int i = 0; i < dof; ++i) {
      grad[i] =
          -2.0 / p.reach * dp.dot(p.jacobian.col(i).head<3>()) + rotation_gradient.dot(p.jacobian.col(i).tail<3>());
    }
  }
  return f;
}

// Clearance of every capsule to the ring at q [m]; `out` has one entry per capsule.
void capsule_clearances(ClearanceProblem& p, const JointVector& q, double* out, int count) {
  p.kinematics.forward(q, p.frames);
  p.kinematics.capsules(p.frames, p.capsules);
  ArmCapsules single;
  single.count = 1;
  for (int k = 0; k < count; ++k) {
    single.items[0] = p.capsules.items[static_cast<std::size_t>(k)];
    ArmClearance clearance{};
    if (arm_clearance(single, p.ring, clearance) != Status::kOk || !std::isfinite(clearance.clearance)) {
      out[k] = -std::numeric_limits<double>::max();
    } else {
      out[k] = clearance.clearance;
    }
  }
}

// c_k(q) = bound − clearance_k(q) ≤ 0, gradients by forward differences.
void constraints(unsigned m, double* result, unsigned n, const double* x, double* grad, void* data) {
  auto& p = *static_cast<ClearanceProblem*>(data);
  const int count = static_cast<int>(m);
  const int dof = static_cast<int>(n);
  JointVector q = to_joints(x, dof);
  std::vector<double> base(m);
  capsule_clearances(p, q, base.data(), count);
  for (int k = 0; k < count; ++k) result[k] = p.bound - base[static_cast<std::size_t>(k)];
  if (grad == nullptr) return;
  std::vector<double> shifted(m);
  for (int i = 0; i < dof; ++i) {
    const double saved = q[i];
    q[i] = saved + kFiniteDifferenceStep;
    capsule_clearances(p, q, shifted.data(), count);
    q[i] = saved;
    for (int k = 0; k < count; ++k) {
      const auto index = static_cast<std::size_t>(k);
      grad[k * dof + i] = -(shifted[index] - base[index]) / kFiniteDifferenceStep;
    }
  }
}

// Clearance of the whole arm at q, and the link that has it.
ArmClearance arm_clearance_at(const Kinematics& kinematics, const Ring& ring, const JointVector& q) {
  ArmFrames frames;
  ArmCapsules capsules;
  ArmClearance clearance{};
  kinematics.forward(q, frames);
  kinematics.capsules(frames, capsules);
  if (arm_clearance(capsules, ring, clearance) != Status::kOk) {
    clearance.clearance = -std::numeric_limits<double>::infinity();
  }
  return clearance;
}

// A candidate configuration with everything needed to rank it.
struct Candidate {
  JointVector q;
  double position_error = std::numeric_limits<double>::infinity();
  double rotation_error = std::numeric_limits<double>::infinity();
  ArmClearance clearance{};
  bool converged = false;
  bool feasible = false;

  // Ranking: solutions before feasible misses before infeasible ones; then the smaller residual, or
  // for infeasible candidates the larger clearance.
  bool better_than(const Candidate& other, double reach) const {
    const bool ok = converged && feasible;
    const bool other_ok = other.converged && other.feasible;
    if (ok != other_ok) return ok;
    if (feasible != other.feasible) return feasible;
    if (!feasible) return clearance.clearance > other.clearance.clearance;
    return std::hypot(position_error / reach, rotation_error) <
           std::hypot(other.position_error / reach, other.rotation_error);
  }
};

}  // namespace

Status PoseIk::solve_with_clearance(const Pose& target, const Ring& ring, double margin, int starts,
                                    ClearanceIkResult& result) const {
  ik_detail::Task task;
  if (!ik_detail::pose_task(target, task)) return ik_detail::refuse(result, kinematics_.model().mid_range());
  return run_with_clearance(task, ring, margin, starts, result);
}

Status PoseIk::solve_axis_with_clearance(const AxisTarget& target, const Ring& ring, double margin, int starts,
                                         ClearanceIkResult& result) const {
  ik_detail::Task task;
  if (!ik_detail::axis_task(target, task)) return ik_detail::refuse(result, kinematics_.model().mid_range());
  return run_with_clearance(task, ring, margin, starts, result);
}

Status PoseIk::run_with_clearance(const ik_detail::Task& task, const Ring& ring, double margin, int starts,
                                  ClearanceIkResult& result) const {
  const auto start = Clock::now();
  const auto seconds_left = [&] {
    return options_.clearance_time_limit - std::chrono::duration<double>(Clock::now() - start).count();
  };
  const ArmModel& model = kinematics_.model();
  const int n = kinematics_.dof();
  result = ClearanceIkResult{};
  result.q = model.mid_range();
  if (!is_valid(ring) || !std::isfinite(margin) || starts < 1) {
    result.status = Status::kInvalidInput;
    return result.status;
  }

  ClearanceProblem problem(kinematics_, task, ring);
  problem.bound = margin + kConstraintSafety;
  problem.reach = reach_;
  problem.weight = options_.clearance_orientation_weight;
  {
    ArmFrames frames;
    kinematics_.forward(model.mid_range(), frames);
    kinematics_.capsules(frames, problem.capsules);
  }
  const int capsule_count = problem.capsules.count;

  auto evaluate = [&](const JointVector& q) {
    Candidate c;
    c.q = q;
    ArmFrames frames;
    kinematics_.forward(q, frames);
    ik_detail::Vector6 e;
    task.residual(frames.tool(), reach_, e, c.position_error, c.rotation_error);
    c.converged = c.position_error <= options_.position_tolerance && c.rotation_error <= options_.rotation_tolerance;
    c.clearance = arm_clearance_at(kinematics_, ring, q);
    c.feasible = c.clearance.clearance >= margin;
    return c;
  };

  std::vector<double> lower(static_cast<std::size_t>(n));
  std::vector<double> upper(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    lower[static_cast<std::size_t>(i)] = model.joints[static_cast<std::size_t>(i)].q_min;
    upper[static_cast<std::size_t>(i)] = model.joints[static_cast<std::size_t>(i)].q_max;
  }
  const std::vector<double> tolerances(static_cast<std::size_t>(capsule_count), kConstraintTolerance);
  // Stop once the objective is well inside both tolerances.
  const double stop_value = 0.01 * std::min(std::pow(options_.position_tolerance / reach_, 2.0),
                                            problem.weight * std::pow(options_.rotation_tolerance, 2.0));

  // Restart seeds: the mid-range first, then a fixed pseudo-random sequence inside the limits.
  std::uint64_t state = options_.random_seed ^ 0x636c656172616e63ULL;
  auto next_uniform = [&state] {
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  };

  Candidate best;
  best.clearance.clearance = -std::numeric_limits<double>::infinity();
  for (int s = 0; s < starts && seconds_left() > 0.0; ++s) {
    ++result.starts;
    JointVector seed = model.mid_range();
    if (s > 0) {
      for (int i = 0; i < n; ++i) {
        const auto& joint = model.joints[static_cast<std::size_t>(i)];
        seed[i] = joint.q_min + next_uniform() * (joint.q_max - joint.q_min);
      }
    }
    // Stage 1: the fast solver; without a clearance problem its answer is the answer.
    PoseIkResult fast;
    run(task, seed, /*restarts=*/true, fast);
    Candidate candidate = evaluate(fast.q);
    if (candidate.better_than(best, reach_)) best = candidate;
    if (best.converged && best.feasible) break;

    // Stage 2: SLSQP from there with the clearance constraints.
    std::unique_ptr<nlopt_opt_s, decltype(&nlopt_destroy)> opt(nlopt_create(NLOPT_LD_SLSQP, static_cast<unsigned>(n)),
                                                               &nlopt_destroy);
    if (!opt) break;
    nlopt_set_lower_bounds(opt.get(), lower.data());
    nlopt_set_upper_bounds(opt.get(), upper.data());
    nlopt_set_min_objective(opt.get(), objective, &problem);
    nlopt_add_inequality_mconstraint(opt.get(), static_cast<unsigned>(capsule_count), constraints, &problem,
                                     tolerances.data());
    nlopt_set_xtol_rel(opt.get(), 1e-12);
    nlopt_set_ftol_abs(opt.get(), 1e-18);
    nlopt_set_stopval(opt.get(), stop_value);
    nlopt_set_maxeval(opt.get(), options_.clearance_max_evaluations);
    nlopt_set_maxtime(opt.get(), std::max(seconds_left(), 1e-3));
    std::vector<double> x(fast.q.data(), fast.q.data() + n);
    double f = 0.0;
    nlopt_optimize(opt.get(), x.data(), &f);  // any return code: x is judged on its own below
    JointVector q = to_joints(x.data(), n);
    ik_detail::clamp_to_limits(model, q);
    candidate = evaluate(q);

    // SLSQP stops on its own tolerances; when it stopped close but not inside ours, a few Newton
    // iterations finish the job unless they bring the arm back onto the ring.
    if (candidate.feasible && !candidate.converged) {
      PoseIkResult polish;
      run(task, q, /*restarts=*/false, polish);
      const Candidate polished = evaluate(polish.q);
      if (polished.better_than(candidate, reach_)) candidate = polished;
    }
    if (candidate.better_than(best, reach_)) best = candidate;
    if (best.converged && best.feasible) break;
  }

  result.ok = best.converged && best.feasible;
  result.status = result.ok ? Status::kOk : Status::kNotConverged;
  result.q = best.q.size() == n ? best.q : model.mid_range();
  result.position_error = best.position_error;
  result.rotation_error = best.rotation_error;
  result.clearance = best.clearance.clearance;
  result.clearance_link = best.clearance.link;
  result.evaluations = problem.evaluations;
  result.elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  return result.status;
}

}  // namespace trocar
