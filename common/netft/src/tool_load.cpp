#include "trocar/netft/tool_load.hpp"

#include <yaml-cpp/yaml.h>

#include <unistd.h>
#include <Eigen/Geometry>
#include "trocar/decompositions.hpp"  // instantiated once
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "trocar/error.hpp"

namespace trocar::netft {
namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

std::string num(double v) {
  std::ostringstream out;
  out.precision(6);
  out << v;
  return out.str();
}

}  // namespace

std::array<double, 6> tool_weight(const ToolLoad& load, const Eigen::Matrix3d& rotation) {
  const Eigen::Vector3d f = load.mass * (rotation.transpose() * load.gravity);
  const Eigen::Vector3d t = load.center_of_mass.cross(f);
  return {f.x(), f.y(), f.z(), t.x(), t.y(), t.z()};
}

std::array<double, 6> tool_reading(const ToolLoad& load, const Eigen::Matrix3d& rotation) {
  std::array<double, 6> w = tool_weight(load, rotation);
  for (int i = 0; i < 3; ++i) {
    w[static_cast<std::size_t>(i)] += load.force_offset[i];
    w[static_cast<std::size_t>(i) + 3] += load.torque_offset[i];
  }
  return w;
}

ToolLoadFit fit_tool_load(const std::vector<ToolLoadSample>& samples, const ToolLoadFitLimits& limits,
                          const Eigen::Vector3d& gravity) {
  const int n = static_cast<int>(samples.size());
  if (n < limits.min_poses || n < 3) {
    throw ConfigError("tool_load fit: " + std::to_string(n) + " poses, expected at least " +
                      std::to_string(std::max(limits.min_poses, 3)) + " at distinct orientations");
  }
  if (!gravity.allFinite() || gravity.norm() < 1e-6)
    throw ConfigError("tool_load fit: gravity norm " + num(gravity.norm()) + ", expected > 0");
  // Unknowns x = [m, m c (3), f0 (3), t0 (3)]; per sample with gs = R^T g:
  //   f = gs m + f0,   t = (m c) x gs + t0 = -[gs]x (m c) + t0.
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(6 * n, 10);
  Eigen::VectorXd b(6 * n);
  for (int i = 0; i < n; ++i) {
    const ToolLoadSample& s = samples[static_cast<std::size_t>(i)];
    if (!s.rotation.allFinite() || !s.force.allFinite() || !s.torque.allFinite())
      throw ConfigError("tool_load fit: sample " + std::to_string(i) + " is not finite");
    if ((s.rotation.transpose() * s.rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6) {
      throw ConfigError("tool_load fit: sample " + std::to_string(i) +
                        " rotation is not orthonormal (max |R^T R - I| > 1e-6)");
    }
    const Eigen::Vector3d gs = s.rotation.transpose() * gravity;
    a.block<3, 1>(6 * i, 0) = gs;
    a.block<3, 3>(6 * i, 4) = Eigen::Matrix3d::Identity();
    a.block<3, 3>(6 * i + 3, 1) = -skew(gs);
    a.block<3, 3>(6 * i + 3, 7) = Eigen::Matrix3d::Identity();
    b.segment<3>(6 * i) = s.force;
    b.segment<3>(6 * i + 3) = s.torque;
  }
  // Scale the columns to unit norm so the condition number measures how distinct the
  // orientations are, not the units. A zero column (an unknown no pose excites) stays zero.
  Eigen::VectorXd scale = a.colwise().norm().transpose();
  for (int j = 0; j < 10; ++j) {
    if (!(scale[j] > 0)) scale[j] = 1;
    a.col(j) /= scale[j];
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  const double condition =
      sigma[sigma.size() - 1] > 0 ? sigma[0] / sigma[sigma.size() - 1] : std::numeric_limits<double>::infinity();
  if (!(condition <= limits.max_condition)) {
    throw ConfigError("tool_load fit: condition number " + num(condition) + " of " + std::to_string(n) +
                      " poses, expected <= " + num(limits.max_condition) +
                      ": the orientations are too alike (tilt the tool about two different axes)");
  }
  const Eigen::VectorXd x = svd.solve(b).cwiseQuotient(scale);
  ToolLoadFit fit;
  fit.poses = n;
  fit.condition = condition;
  fit.load.gravity = gravity;
  fit.load.mass = x[0];
  if (!(fit.load.mass > 0)) {
    throw ConfigError("tool_load fit: mass " + num(fit.load.mass) +
                      " kg, expected > 0 (are the force signs or the gravity direction wrong?)");
  }
  fit.load.center_of_mass = x.segment<3>(1) / fit.load.mass;
  fit.load.force_offset = x.segment<3>(4);
  fit.load.torque_offset = x.segment<3>(7);
  double sum_f = 0, sum_t = 0;
  for (int i = 0; i < n; ++i) {
    const ToolLoadSample& s = samples[static_cast<std::size_t>(i)];
    const std::array<double, 6> m = tool_reading(fit.load, s.rotation);
    const double ef = (s.force - Eigen::Vector3d(m[0], m[1], m[2])).norm();
    const double et = (s.torque - Eigen::Vector3d(m[3], m[4], m[5])).norm();
    sum_f += ef * ef;
    sum_t += et * et;
    fit.max_force_residual = std::max(fit.max_force_residual, ef);
    fit.max_torque_residual = std::max(fit.max_torque_residual, et);
  }
  fit.rms_force_residual = std::sqrt(sum_f / n);
  fit.rms_torque_residual = std::sqrt(sum_t / n);
  if (!(fit.max_force_residual <= limits.max_force_residual)) {
    throw ConfigError("tool_load fit: force residual " + num(fit.max_force_residual) + " N, expected <= " +
                      num(limits.max_force_residual) + " N (was the arm still? something touching the tool?)");
  }
  if (!(fit.max_torque_residual <= limits.max_torque_residual)) {
    throw ConfigError("tool_load fit: torque residual " + num(fit.max_torque_residual) + " N m, expected <= " +
                      num(limits.max_torque_residual) + " N m (was the arm still? something touching the tool?)");
  }
  return fit;
}

namespace {

Eigen::Vector3d read_vector(const YAML::Node& node, const std::string& path, const char* field) {
  const YAML::Node v = node[field];
  if (!v || !v.IsSequence() || v.size() != 3)
    throw ConfigError("tool_load: " + path + ": " + field + " must be a list of 3 numbers");
  Eigen::Vector3d out;
  for (std::size_t i = 0; i < 3; ++i) {
    try {
      out[static_cast<int>(i)] = v[i].as<double>();
    } catch (const YAML::Exception&) {
      throw ConfigError("tool_load: " + path + ": " + field + "[" + std::to_string(i) + "] is not a number");
    }
  }
  if (!out.allFinite()) throw ConfigError("tool_load: " + path + ": " + field + " is not finite");
  return out;
}

}  // namespace

ToolLoad load_tool_load(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw ConfigError("tool_load: cannot read " + path + ": " + e.what());
  }
  const YAML::Node node = root["tool_load"];
  if (!node || !node.IsMap()) throw ConfigError("tool_load: " + path + ": no tool_load map");
  ToolLoad load;
  try {
    load.mass = node["mass"].as<double>();
  } catch (const YAML::Exception&) {
    throw ConfigError("tool_load: " + path + ": mass missing or not a number");
  }
  if (!(std::isfinite(load.mass) && load.mass > 0))
    throw ConfigError("tool_load: " + path + ": mass " + num(load.mass) + " kg, expected > 0");
  load.center_of_mass = read_vector(node, path, "center_of_mass");
  load.force_offset = read_vector(node, path, "force_offset");
  load.torque_offset = read_vector(node, path, "torque_offset");
  if (node["gravity"]) load.gravity = read_vector(node, path, "gravity");
  if (load.center_of_mass.norm() > 2.0)
    throw ConfigError("tool_load: " + path + ": center_of_mass " + num(load.center_of_mass.norm()) +
                      " m from the sensor, expected <= 2 m");
  return load;
}

void save_tool_load(const std::string& path, const ToolLoadFit& fit, const std::string& origin) {
  YAML::Emitter out;
  out.SetDoublePrecision(9);
  auto vec = [&out](const char* key, const Eigen::Vector3d& v, const char* unit) {
    out << YAML::Key << key << YAML::Value << YAML::Flow << YAML::BeginSeq << v.x() << v.y() << v.z() << YAML::EndSeq
        << YAML::Comment(unit);
  };
  out << YAML::Comment("trocar tool load calibration (services/ft_sensor/README.md); " + origin);
  out << YAML::BeginMap << YAML::Key << "tool_load" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "mass" << YAML::Value << fit.load.mass << YAML::Comment("kg");
  vec("center_of_mass", fit.load.center_of_mass, "m, sensor frame");
  vec("force_offset", fit.load.force_offset, "N");
  vec("torque_offset", fit.load.torque_offset, "N m");
  vec("gravity", fit.load.gravity, "m/s^2, base frame");
  out << YAML::EndMap;
  out << YAML::Key << "fit" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "poses" << YAML::Value << fit.poses;
  out << YAML::Key << "condition" << YAML::Value << fit.condition;
  out << YAML::Key << "rms_force_residual" << YAML::Value << fit.rms_force_residual;
  out << YAML::Key << "max_force_residual" << YAML::Value << fit.max_force_residual;
  out << YAML::Key << "rms_torque_residual" << YAML::Value << fit.rms_torque_residual;
  out << YAML::Key << "max_torque_residual" << YAML::Value << fit.max_torque_residual;
  out << YAML::EndMap << YAML::EndMap;

  // Same folder as the target so that rename() is atomic (one file system).
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream file(tmp, std::ios::trunc);
    file << out.c_str() << "\n";
    file.flush();
    if (!file) {
      std::remove(tmp.c_str());
      throw Error("tool_load: cannot write " + tmp);
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw Error("tool_load: cannot rename " + tmp + " to " + path + ": " + ec.message());
  }
}

}  // namespace trocar::netft
