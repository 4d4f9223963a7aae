#include "trocar/pose_ik.hpp"

#include <Eigen/Cholesky>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

#include "ik_util.hpp"
#include "pose_ik_task.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

using Clock = std::chrono::steady_clock;
using Matrix6 = Eigen::Matrix<double, 6, 6>;

[[noreturn]] void reject(const std::string& field, double value, const std::string& expected) {
  std::ostringstream out;
  out.precision(10);
  out << "pose_ik: option " << field << " = " << value << " (expected " << expected << ")";
  throw InvalidArgument(out.str());
}

// splitmix64: tiny, fast and good enough to scatter restarts over the joint box.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  double uniform() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  }

 private:
  std::uint64_t state_;
};

void random_configuration(const ArmModel& model, Rng& rng, JointVector& q) {
  q.resize(model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    const auto& joint = model.joints[static_cast<std::size_t>(i)];
    q[i] = joint.q_min + rng.uniform() * (joint.q_max - joint.q_min);
  }
}

// Sum of the link offsets and lengths plus the tool: the scale that turns a position residual [m] into
// one comparable to a rotation residual [rad].
double characteristic_length(const ArmModel& model) {
  double length = model.tool_length;
  for (const auto& joint : model.joints) length += std::abs(joint.a) + std::abs(joint.d);
  return length > 0.0 ? length : 1.0;
}

}  // namespace

void PoseIkOptions::validate() const {
  auto positive = [](const char* field, double value, const char* unit) {
    if (!std::isfinite(value) || value <= 0.0) reject(field, value, std::string("finite and > 0 ") + unit);
  };
  // A day caps the budgets so that the deadline cannot overflow the clock's tick count.
  constexpr double kMaxBudget = 86400.0;
  positive("time_limit", time_limit, "[s]");
  if (time_limit > kMaxBudget) reject("time_limit", time_limit, "<= 86400 [s]");
  positive("position_tolerance", position_tolerance, "[m]");
  positive("rotation_tolerance", rotation_tolerance, "[rad]");
  if (max_iterations < 0) reject("max_iterations", max_iterations, ">= 0 (0 = no cap)");
  if (!std::isfinite(damping_bias) || damping_bias < 0.0) reject("damping_bias", damping_bias, "finite and >= 0");
  if (stall_iterations < 1) reject("stall_iterations", stall_iterations, ">= 1");
  if (attempt_iterations < 1) reject("attempt_iterations", attempt_iterations, ">= 1");
  positive("clearance_orientation_weight", clearance_orientation_weight, "[-]");
  positive("clearance_time_limit", clearance_time_limit, "[s]");
  if (clearance_time_limit > kMaxBudget) reject("clearance_time_limit", clearance_time_limit, "<= 86400 [s]");
  if (clearance_max_evaluations < 1) reject("clearance_max_evaluations", clearance_max_evaluations, ">= 1");
}

PoseIk::PoseIk(Kinematics kinematics, PoseIkOptions options)
    : kinematics_(std::move(kinematics)), options_(options), reach_(characteristic_length(kinematics_.model())) {
  options_.validate();
}

PoseIk::PoseIk(ArmModel model, PoseIkOptions options) : PoseIk(Kinematics(std::move(model)), options) {}

Status PoseIk::solve(const Pose& target, const JointVector& seed, PoseIkResult& result) const {
  ik_detail::Task task;
  if (!ik_detail::pose_task(target, task)) return ik_detail::refuse(result, seed);
  return run(task, seed, true, result);
}

Status PoseIk::solve_axis(const AxisTarget& target, const JointVector& seed, PoseIkResult& result) const {
  ik_detail::Task task;
  if (!ik_detail::axis_task(target, task)) return ik_detail::refuse(result, seed);
  return run(task, seed, true, result);
}

Status PoseIk::run(const ik_detail::Task& task, const JointVector& seed, bool restarts, PoseIkResult& result) const {
  using ik_detail::kAtLimit;
  const auto start = Clock::now();
  const auto deadline =
      start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options_.time_limit));
  const ArmModel& model = kinematics_.model();
  const int n = kinematics_.dof();

  result.ok = false;
  result.iterations = 0;
  result.restarts = 0;
  if (seed.size() != n || !ik_detail::all_finite(seed)) {
    result.status = Status::kInvalidInput;
    result.q = seed;
    result.position_error = result.rotation_error = std::numeric_limits<double>::quiet_NaN();
    result.elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    return result.status;
  }

  JointVector q = seed;
  ik_detail::clamp_to_limits(model, q);
  Rng rng(options_.random_seed);
  ArmFrames frames;
  Jacobian jacobian;
  ik_detail::Vector6 e;
  double best_norm = std::numeric_limits<double>::infinity();
  double attempt_best = std::numeric_limits<double>::infinity();
  int attempt_iterations = 0;
  int since_progress = 0;
  constexpr double kProgress = 0.99;  // an iteration counts as progress when ‖e‖ drops below 99 %

  for (;;) {
    kinematics_.forward(q, frames);
    double position_error = 0.0;
    double rotation_error = 0.0;
    task.residual(frames.tool(), reach_, e, position_error, rotation_error);
    const double e_norm = e.norm();
    const bool converged =
        position_error <= options_.position_tolerance && rotation_error <= options_.rotation_tolerance;
    if (converged || e_norm < best_norm) {
      best_norm = e_norm;
      result.q = q;
      result.position_error = position_error;
      result.rotation_error = rotation_error;
    }
    if (converged) {
      result.ok = true;
      result.status = Status::kOk;
      break;
    }
    if ((options_.max_iterations > 0 && result.iterations >= options_.max_iterations) || Clock::now() >= deadline) {
      result.status = Status::kNotConverged;
      break;
    }

    if (e_norm < kProgress * attempt_best) {
      attempt_best = e_norm;
      since_progress = 0;
    } else {
      ++since_progress;
    }
    if (since_progress >= options_.stall_iterations || attempt_iterations >= options_.attempt_iterations) {
      if (!restarts) {
        result.status = Status::kNotConverged;
        break;
      }
      random_configuration(model, rng, q);
      ++result.restarts;
      attempt_best = std::numeric_limits<double>::infinity();
      attempt_iterations = 0;
      since_progress = 0;
      continue;
    }

    kinematics_.jacobian(frames, jacobian);
    task.jacobian(frames.tool(), reach_, jacobian);
    // Sugihara's damping: large far from the target (a short, gradient-like step), vanishing near
    // it (quadratic Gauss–Newton convergence); the bias keeps J Jᵀ + λI positive definite.
    const double lambda = 0.5 * e_norm * e_norm + options_.damping_bias;
    JointVector dq(n);
    std::array<bool, kMaxJoints> held{};
    for (int pass = 0; pass < 3; ++pass) {
      Matrix6 a = jacobian * jacobian.transpose();
      a.diagonal().array() += lambda;
      const Eigen::LLT<Matrix6> llt(a);
      dq.noalias() = jacobian.transpose() * llt.solve(e);
      // A joint on a limit that the step pushes outward is held and the rest re-solved.
      bool changed = false;
      for (int i = 0; i < n; ++i) {
        const auto index = static_cast<std::size_t>(i);
        if (held[index]) continue;
        const auto& joint = model.joints[index];
        if ((q[i] <= joint.q_min + kAtLimit && dq[i] < 0.0) || (q[i] >= joint.q_max - kAtLimit && dq[i] > 0.0)) {
          held[index] = true;
          jacobian.col(i).setZero();
          changed = true;
        }
      }
      if (!changed) break;
    }
    for (int i = 0; i < n; ++i) {
      if (held[static_cast<std::size_t>(i)]) dq[i] = 0.0;
    }
    q += dq;
    ik_detail::clamp_to_limits(model, q);
    ++result.iterations;
    ++attempt_iterations;
  }
  result.elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  return result.status;
}

}  // namespace trocar
