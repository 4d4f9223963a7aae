#include "trocar/rcm_law.hpp"

#include "trocar/decompositions.hpp"  // instantiated once

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "trocar/error.hpp"

namespace trocar {
namespace {

// Stack-only shapes of the step: 2 RCM rows, up to 6 singular values, up to kMaxJoints joints.
using ConstraintMatrix = Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::ColMajor, 2, kMaxJoints>;
using ConstraintPinv = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::ColMajor, kMaxJoints, 2>;
using SingularVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, 6, 1>;

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0.0, -v.z(), v.y(),  //
      v.z(), 0.0, -v.x(),   //
      -v.y(), v.x(), 0.0;
  return s;
}

template <typename Derived>
bool all_finite(const Eigen::MatrixBase<Derived>& m) {
  for (Eigen::Index j = 0; j < m.cols(); ++j) {
    for (Eigen::Index i = 0; i < m.rows(); ++i) {
      if (!std::isfinite(m(i, j))) return false;
    }
  }
  return true;
}

// Adaptive damping (Nakamura–Hanafusa, Chiaverini): λ² grows from 0 at σ_min = threshold to λ_max² at
// σ_min = 0, so the inverse is exact away from singularities and bounded at them.
double damping_squared(double sigma_min, double threshold, double max_damping) {
  if (sigma_min >= threshold) return 0.0;
  const double ratio = sigma_min / threshold;
  return (1.0 - ratio * ratio) * max_damping * max_damping;
}

std::string format_value(double value) {
  std::ostringstream out;
  out.precision(10);
  out << value;
  return out.str();
}

void require(bool ok, const std::string& option, double value, const std::string& expected) {
  if (!ok) {
    throw InvalidArgument("rcm_law: option " + option + " = " + format_value(value) + ": expected " + expected);
  }
}

// Gradient of ln w, w = √det(J Jᵀ), for a revolute arm's geometric Jacobian J (rows linear, angular),
// given M = (J Jᵀ + λ² I)⁻¹ J. ∂ln w/∂q_k = Σ_i ⟨∂J_i/∂q_k, m_i⟩ over the columns i, with (z_i = J_ω,i)
//   k ≤ i: ∂J_i/∂q_k = [z_k × J_v,i; z_k × z_i]  ->  z_k · (J_v,i × m_v,i + z_i × m_ω,i)
//   k > i: ∂J_i/∂q_k = [z_i × J_v,k; 0]          ->  J_v,k · (m_v,i × z_i)
// so a suffix sum and a prefix sum over i give every k in O(n): about 40 n flops.
void log_manipulability_gradient(const Jacobian& j, const Jacobian& m, JointVector& gradient) {
  const int n = static_cast<int>(j.cols());
  gradient.setZero(n);
  Eigen::Vector3d suffix = Eigen::Vector3d::Zero();
  for (int k = n - 1; k >= 0; --k) {
    const Eigen::Vector3d jv = j.block<3, 1>(0, k);
    const Eigen::Vector3d z = j.block<3, 1>(3, k);
    suffix += jv.cross(m.block<3, 1>(0, k)) + z.cross(m.block<3, 1>(3, k));
    gradient[k] = z.dot(suffix);
  }
  Eigen::Vector3d prefix = Eigen::Vector3d::Zero();
  for (int k = 0; k < n; ++k) {
    gradient[k] += j.block<3, 1>(0, k).dot(prefix);
    prefix += m.block<3, 1>(0, k).cross(j.block<3, 1>(3, k));
  }
}

}  // namespace

RcmState compute_rcm_state(const ArmFrames& frames, const Eigen::Vector3d& incision_point) {
  const Pose& tool = frames.tool();
  const Eigen::Vector3d r = tool.translation() - incision_point;
  RcmState state;
  state.x_c = tool.linear().leftCols<2>().transpose() * r;
  state.x_c_norm = state.x_c.norm();
  state.depth = tool.linear().col(2).dot(r);
  return state;
}

Eigen::Matrix<double, 2, 6> rcm_ax(const ArmFrames& frames, const Eigen::Vector3d& incision_point) {
  const Pose& tool = frames.tool();
  const Eigen::Vector3d r = tool.translation() - incision_point;
  const auto b_c_t = tool.linear().leftCols<2>().transpose();
  Eigen::Matrix<double, 2, 6> a_x;
  a_x.leftCols<3>() = b_c_t;
  a_x.rightCols<3>() = b_c_t * skew(r);
  return a_x;
}

double manipulability(const Jacobian& jacobian) {
  // J Jᵀ is symmetric positive semi-definite: its eigenvalues are σ², clamped at 0 against rounding.
  const Eigen::Matrix<double, 6, 6> jjt = jacobian * jacobian.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(jjt, Eigen::EigenvaluesOnly);
  return eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().prod();
}

Eigen::Matrix<double, 6, 4> rcm_zx(const ArmFrames& frames, const Eigen::Vector3d& incision_point) {
  const Pose& tool = frames.tool();
  const Eigen::Matrix3d& rotation = tool.linear();
  const Eigen::Vector3d r = tool.translation() - incision_point;
  Eigen::Matrix<double, 6, 4> z_x = Eigen::Matrix<double, 6, 4>::Zero();
  z_x.block<3, 1>(0, 0) = rotation.col(2);
  z_x.block<3, 3>(0, 1) = -skew(r) * rotation;
  z_x.block<3, 3>(3, 1) = rotation;
  return z_x;
}

RcmLaw::RcmLaw(const ArmModel& model, RcmOptions options) : model_(model), options_(std::move(options)) {
  model_.validate();
  const auto& o = options_;
  require(std::isfinite(o.gain) && o.gain >= 0.0, "gain", o.gain, "a finite value >= 0 [1/s]");
  require(std::isfinite(o.null_space_gain) && o.null_space_gain >= 0.0, "null_space_gain", o.null_space_gain,
          "a finite value >= 0 [rad^2/s]");
  require(std::isfinite(o.manipulability_gain) && o.manipulability_gain >= 0.0, "manipulability_gain",
          o.manipulability_gain, "a finite value >= 0 [rad^2/s]");
  require(std::isfinite(o.jacobian_singular_threshold) && o.jacobian_singular_threshold > 0.0,
          "jacobian_singular_threshold", o.jacobian_singular_threshold, "a finite value > 0");
  require(std::isfinite(o.jacobian_max_damping) && o.jacobian_max_damping > 0.0, "jacobian_max_damping",
          o.jacobian_max_damping, "a finite value > 0");
  require(std::isfinite(o.constraint_singular_threshold) && o.constraint_singular_threshold > 0.0,
          "constraint_singular_threshold", o.constraint_singular_threshold, "a finite value > 0 [m/rad]");
  require(std::isfinite(o.constraint_max_damping) && o.constraint_max_damping > 0.0, "constraint_max_damping",
          o.constraint_max_damping, "a finite value > 0 [m/rad]");
  const int n = model_.dof();
  if (options_.max_joint_speed.size() == 0) {
    options_.max_joint_speed = model_.velocity_limits();
  } else {
    require(options_.max_joint_speed.size() == n, "max_joint_speed size",
            static_cast<double>(options_.max_joint_speed.size()), "one entry per joint (" + std::to_string(n) + ")");
  }
  for (int i = 0; i < n; ++i) {
    const double limit = options_.max_joint_speed[i];
    require(std::isfinite(limit) && limit >= 0.0, "max_joint_speed[" + std::to_string(i) + "]", limit,
            "a finite value >= 0 [rad/s]");
  }
}

Status RcmLaw::step(const ArmFrames& frames, const Jacobian& jacobian, const RcmInput& input, RcmOutput& output) const {
  const int n = dof();
  const bool limit_avoidance = n > 6 && options_.null_space_gain > 0.0;
  const bool singularity_avoidance = n > 6 && options_.manipulability_gain > 0.0;
  output.joint_velocity.setZero(n);
  output.manipulability = 0.0;
  output.task_scale = 0.0;
  output.rcm_scale = 0.0;
  output.jacobian_min_singular_value = 0.0;
  output.constraint_min_singular_value = 0.0;

  const Pose& tool = frames.tool();
  const bool geometry_ok = frames.dof == n && all_finite(tool.matrix()) && all_finite(input.incision_point);
  if (geometry_ok) {
    output.state = compute_rcm_state(frames, input.incision_point);
  } else {
    constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
    output.state = RcmState{Eigen::Vector2d::Constant(kNaN), kNaN, kNaN};
  }
  const bool input_ok = geometry_ok && jacobian.cols() == n && all_finite(jacobian) &&
                        all_finite(input.incision_velocity) && all_finite(input.tool_motion) &&
                        (!limit_avoidance || (input.joint_positions.size() == n && all_finite(input.joint_positions)));
  if (!input_ok) {
    output.status = Status::kInvalidInput;
    return output.status;
  }

  const Eigen::Matrix3d& rotation = tool.linear();
  const auto b_c_t = rotation.leftCols<2>().transpose();

  // Desired rate of A q̇; a moving incision shifts x_c by −B_cᵀ ṗ_c, which the feed-forward cancels.
  Eigen::Vector2d desired = -options_.gain * output.state.x_c;
  if (options_.feed_forward) desired += b_c_t * input.incision_velocity;

  // A = A_x J and its damped pseudo-inverse Aᵀ (A Aᵀ + λ² I)⁻¹, σ_min from the 2×2 Gram matrix.
  const ConstraintMatrix a = rcm_ax(frames, input.incision_point) * jacobian;
  const Eigen::Matrix2d gram = a * a.transpose();
  const double half_trace = 0.5 * (gram(0, 0) + gram(1, 1));
  const double half_gap = std::hypot(0.5 * (gram(0, 0) - gram(1, 1)), gram(0, 1));
  const double sigma_a = std::sqrt(std::max(0.0, half_trace - half_gap));
  const double lambda_a2 =
      damping_squared(sigma_a, options_.constraint_singular_threshold, options_.constraint_max_damping);
  const Eigen::Matrix2d damped_gram = gram + lambda_a2 * Eigen::Matrix2d::Identity();
  const ConstraintPinv a_pinv = a.transpose() * damped_gram.inverse();

  // Priority 2: operator motion v_t = Z_x v_u, plus joint-limit avoidance in J's null space.
  const Eigen::Matrix<double, 6, 1> twist = rcm_zx(frames, input.incision_point) * input.tool_motion;
  JointVector task;
  double sigma_j = 0.0;
  double lambda_j2 = 0.0;
  if (n >= 6) {
    // Damped J⁺ = Jᵀ U diag(1/(σ²+λ²)) Uᵀ from the eigen-decomposition of the 6×6 Gram matrix J Jᵀ = U σ² Uᵀ:
    // the same operator as the SVD form, several times cheaper.
    const Eigen::Matrix<double, 6, 6> gram_j = jacobian * jacobian.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(gram_j);
    const Eigen::Matrix<double, 6, 1> sigma2 = eig.eigenvalues().cwiseMax(0.0);  // ascending
    sigma_j = std::sqrt(sigma2[0]);
    lambda_j2 = damping_squared(sigma_j, options_.jacobian_singular_threshold, options_.jacobian_max_damping);
    // A singular J without damping cannot occur: damping starts above σ = 0.
    const Eigen::Matrix<double, 6, 1> inverse = (sigma2.array() + lambda_j2).inverse().matrix();
    const Eigen::Matrix<double, 6, 6>& u = eig.eigenvectors();
    const Eigen::Matrix<double, 6, 1> weighted_twist = u * inverse.cwiseProduct(u.transpose() * twist);
    task = jacobian.transpose() * weighted_twist;
    output.manipulability = sigma2.cwiseSqrt().prod();
    if (limit_avoidance || singularity_avoidance) {
      // Self-motion (I − J⁺J) h of the secondary objectives h = −k₀ ∇L + k_m ∇ln w.
      JointVector objective = JointVector::Zero(n);
      JointVector gradient;
      if (limit_avoidance) {
        joint_limit_gradient(model_, input.joint_positions, gradient);
        objective -= options_.null_space_gain * gradient;
      }
      if (singularity_avoidance) {
        const Jacobian weighted = u * inverse.asDiagonal() * u.transpose() * jacobian;  // M = (J Jᵀ + λ²)⁻¹ J
        log_manipulability_gradient(jacobian, weighted, gradient);
        objective += options_.manipulability_gain * gradient;
      }
      const Eigen::Matrix<double, 6, 1> j_objective = jacobian * objective;
      const JointVector range_part = jacobian.transpose() * (u * inverse.cwiseProduct(u.transpose() * j_objective));
      task += objective - range_part;
    }
  } else {
    // Fewer joints than task dimensions: J Jᵀ is singular by construction, so use the SVD of J itself
    // (full U: a fixed 6×6 cannot hold a thin U when n < 6).
    const Eigen::JacobiSVD<Jacobian> svd(jacobian, Eigen::ComputeFullU | Eigen::ComputeThinV);
    const auto& sigma = svd.singularValues();
    const Eigen::Index k = sigma.size();
    sigma_j = k > 0 ? sigma[k - 1] : 0.0;
    output.manipulability = sigma.prod();
    lambda_j2 = damping_squared(sigma_j, options_.jacobian_singular_threshold, options_.jacobian_max_damping);
    const SingularVector inverse_gain = sigma.cwiseQuotient((sigma.array().square() + lambda_j2).matrix());
    const SingularVector u_twist = svd.matrixU().leftCols(k).transpose() * twist;
    task = svd.matrixV() * inverse_gain.cwiseProduct(u_twist);
  }
  // Remove what the task part would do to x_c, so that A q̇ = ẋ_c,d holds for the sum.
  const Eigen::Vector2d task_effect = a * task;
  task -= a_pinv * task_effect;

  // Priority 1: RCM correction.
  const JointVector correction = a_pinv * desired;

  // Speed limits: the largest s ∈ [0, 1] with |correction + s task| ≤ q̇_max elementwise; s = 0 is feasible
  // once the correction alone is within the limits, so only upper bounds on s arise.
  const JointVector& limit = options_.max_joint_speed;
  double rcm_scale = 1.0;
  for (int i = 0; i < n; ++i) {
    const double magnitude = std::abs(correction[i]);
    if (magnitude > limit[i]) rcm_scale = std::min(rcm_scale, limit[i] / magnitude);
  }
  double task_scale = 1.0;
  if (rcm_scale < 1.0) {
    task_scale = 0.0;
  } else {
    for (int i = 0; i < n; ++i) {
      const double b = task[i];
      if (b > 0.0) {
        task_scale = std::min(task_scale, (limit[i] - correction[i]) / b);
      } else if (b < 0.0) {
        task_scale = std::min(task_scale, (limit[i] + correction[i]) / -b);
      }
    }
    task_scale = std::clamp(task_scale, 0.0, 1.0);
  }

  output.joint_velocity = rcm_scale * correction + task_scale * task;
  output.task_scale = task_scale;
  output.rcm_scale = rcm_scale;
  output.jacobian_min_singular_value = sigma_j;
  output.constraint_min_singular_value = sigma_a;
  if (rcm_scale < 1.0) {
    output.status = Status::kLimitReached;
  } else if (lambda_a2 > 0.0 || lambda_j2 > 0.0) {
    output.status = Status::kSingular;
  } else {
    output.status = Status::kOk;
  }
  return output.status;
}

}  // namespace trocar
