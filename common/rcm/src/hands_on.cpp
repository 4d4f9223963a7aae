#include "trocar/hands_on.hpp"

#include <Eigen/Cholesky>
#include "trocar/decompositions.hpp"  // instantiated once

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "trocar/error.hpp"
#include "trocar/rcm_law.hpp"

namespace trocar {
namespace {

void require(bool ok, const char* component, const char* field, int axis, double value, const char* expected) {
  if (ok) return;
  std::ostringstream out;
  out.precision(10);
  out << component << ": " << field;
  if (axis >= 0) out << '[' << axis << ']';
  out << " = " << value << ": expected " << expected;
  throw InvalidArgument(out.str());
}

// One backward-Euler step of M v' + D v + c sign(v) = F on every axis (see hands_on.hpp for why it is
// passive), then one common factor s ∈ [0, 1] for the speed bounds of the linear axes [0, split) and
// the angular axes [split, N). Adds F·v dt with the v returned. Returns s.
template <int N>
double admittance_step(Eigen::Matrix<double, N, 1>& v, const Eigen::Matrix<double, N, 1>& force, double dt,
                       const AdmittanceConfig<N>& config, const Eigen::Matrix<double, N, 1>& damping, int split,
                       double& energy_in) {
  if (!(dt > 0.0)) return 1.0;  // no time: no change, no energy
  for (int i = 0; i < N; ++i) {
    const double m = config.mass[i];
    const double momentum = m * v[i] + dt * force[i];
    const double friction = dt * config.deadband[i];
    if (std::abs(momentum) <= friction) {
      v[i] = 0.0;
    } else {
      v[i] = (momentum - std::copysign(friction, momentum)) / (m + dt * std::max(damping[i], 0.0));
    }
  }
  const double linear = v.head(split).norm();
  const double angular = v.tail(N - split).norm();
  double scale = 1.0;
  if (linear > config.max_linear_speed) scale = std::min(scale, config.max_linear_speed / linear);
  if (angular > config.max_angular_rate) scale = std::min(scale, config.max_angular_rate / angular);
  v *= scale;
  energy_in += force.dot(v) * dt;
  return scale;
}

}  // namespace

template <int N>
void AdmittanceConfig<N>::validate(const char* component) const {
  for (int i = 0; i < N; ++i) {
    require(std::isfinite(mass[i]) && mass[i] > 0.0, component, "mass", i, mass[i], "a finite value > 0");
    require(std::isfinite(damping[i]) && damping[i] >= 0.0, component, "damping", i, damping[i], "a finite value >= 0");
    require(std::isfinite(deadband[i]) && deadband[i] >= 0.0, component, "deadband", i, deadband[i],
            "a finite value >= 0");
  }
  require(std::isfinite(max_linear_speed) && max_linear_speed >= 0.0, component, "max_linear_speed", -1,
          max_linear_speed, "a finite value >= 0 [m/s]");
  require(std::isfinite(max_angular_rate) && max_angular_rate >= 0.0, component, "max_angular_rate", -1,
          max_angular_rate, "a finite value >= 0 [rad/s]");
}

template struct AdmittanceConfig<4>;
template struct AdmittanceConfig<6>;

Eigen::Matrix<double, 6, 1> tip_wrench(const Pose& tool, const WrenchInput& wrench) {
  const Eigen::Matrix3d& rotation = tool.linear();
  const Eigen::Vector3d& tip = tool.translation();
  Eigen::Vector3d force = wrench.force;
  Eigen::Vector3d torque = wrench.torque;
  Eigen::Vector3d lever = wrench.point - tip;  // point − p_t, base frame
  if (wrench.tool_frame) {
    force = rotation * wrench.force;
    torque = rotation * wrench.torque;
    lever = rotation * wrench.point;
  }
  Eigen::Matrix<double, 6, 1> w;
  w.head<3>() = force;
  w.tail<3>() = torque + lever.cross(force);  // moment about p_t
  return w;
}

Eigen::Vector4d hands_on_force(const ArmFrames& frames, const Eigen::Vector3d& incision_point,
                               const Eigen::Matrix<double, 6, 1>& tip_wrench) {
  return rcm_zx(frames, incision_point).transpose() * tip_wrench;
}

Eigen::Vector4d twist_to_tool_motion(const ArmFrames& frames, const Eigen::Vector3d& incision_point,
                                     const Eigen::Matrix<double, 6, 1>& twist) {
  const Eigen::Matrix<double, 6, 4> z_x = rcm_zx(frames, incision_point);
  // Z_xᵀ Z_x is positive definite (the angular block R_t has full rank), whatever r is.
  const Eigen::Matrix4d gram = z_x.transpose() * z_x;
  return gram.ldlt().solve(z_x.transpose() * twist);
}

HandsOnModel::HandsOnModel(const AdmittanceConfig<4>& config) : config_(config), damping_used_(config.damping) {
  config_.validate("hands_on");
}

void HandsOnModel::reset() {
  v_.setZero();
  speed_scale_ = 1.0;
  energy_in_ = 0.0;
  damping_used_ = config_.damping;
}

void HandsOnModel::stop() {
  v_.setZero();
  speed_scale_ = 1.0;
}

const HandsOnModel::Vector& HandsOnModel::step(const Vector& force, double dt, const Vector& damping) {
  damping_used_ = damping.cwiseMax(0.0);
  speed_scale_ = admittance_step<4>(v_, force, dt, config_, damping_used_, 1, energy_in_);
  return v_;
}

double HandsOnModel::kinetic_energy() const { return 0.5 * v_.dot(config_.mass.cwiseProduct(v_)); }

CartesianAdmittance::CartesianAdmittance(const AdmittanceConfig<6>& config) : config_(config) {
  config_.validate("hands_on cartesian");
}

void CartesianAdmittance::reset() {
  v_.setZero();
  speed_scale_ = 1.0;
  energy_in_ = 0.0;
}

void CartesianAdmittance::stop() {
  v_.setZero();
  speed_scale_ = 1.0;
}

const CartesianAdmittance::Vector& CartesianAdmittance::step(const Vector& wrench, double dt) {
  speed_scale_ = admittance_step<6>(v_, wrench, dt, config_, config_.damping, 3, energy_in_);
  return v_;
}

double CartesianAdmittance::kinetic_energy() const { return 0.5 * v_.dot(config_.mass.cwiseProduct(v_)); }

AdmittanceConfig<6> cartesian_config(const AdmittanceConfig<4>& u) {
  AdmittanceConfig<6> c;
  for (int i = 0; i < 3; ++i) {
    c.mass[i] = u.mass[0];
    c.damping[i] = u.damping[0];
    c.deadband[i] = u.deadband[0];
    c.mass[3 + i] = u.mass[1 + i];
    c.damping[3 + i] = u.damping[1 + i];
    c.deadband[3 + i] = u.deadband[1 + i];
  }
  c.max_linear_speed = u.max_linear_speed;
  c.max_angular_rate = u.max_angular_rate;
  return c;
}

void damped_least_squares(const Jacobian& jacobian, const Eigen::Matrix<double, 6, 1>& twist, double threshold,
                          double max_damping, JointVector& joint_velocity) {
  const Eigen::Matrix<double, 6, 6> gram = jacobian * jacobian.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(gram);
  const Eigen::Matrix<double, 6, 1> sigma2 = eig.eigenvalues().cwiseMax(0.0);  // ascending
  const double sigma = std::sqrt(sigma2[0]);
  double lambda2 = 0.0;
  if (sigma < threshold) {
    const double ratio = sigma / threshold;
    lambda2 = (1.0 - ratio * ratio) * max_damping * max_damping;
  }
  const Eigen::Matrix<double, 6, 6>& u = eig.eigenvectors();
  // With n < 6 the smallest eigenvalues are 0 and, undamped at σ = 0 only when threshold is 0, skipped.
  Eigen::Matrix<double, 6, 1> inverse;
  for (int i = 0; i < 6; ++i) {
    const double d = sigma2[i] + lambda2;
    inverse[i] = d > 0.0 ? 1.0 / d : 0.0;
  }
  joint_velocity = jacobian.transpose() * (u * inverse.cwiseProduct(u.transpose() * twist));
}

PassivityReport passivity_margin(std::span<const PassivitySample> samples, double tolerance) {
  PassivityReport report;
  double energy = 0.0;
  bool first = true;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const PassivitySample& s = samples[k];
    if (s.restart) energy = 0.0;
    if (std::isfinite(s.resume_energy)) energy = s.resume_energy;
    energy += s.force.dot(s.velocity) * s.dt;
    const double kinetic = 0.5 * s.velocity.dot(s.mass.cwiseProduct(s.velocity));
    const double margin = energy - kinetic;
    if (first || margin < report.min_margin) {
      report.min_margin = margin;
      report.min_index = k;
      first = false;
    }
    if (margin < -tolerance) ++report.violations;
    report.max_energy_in = std::max(report.max_energy_in, energy);
    ++report.samples;
  }
  return report;
}

}  // namespace trocar
