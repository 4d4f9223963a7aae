#include "trocar/arm_model.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <numbers>
#include <vector>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"
#include "trocar/urdf_model.hpp"

namespace trocar {
namespace {

struct Units {
  double length = 1.0;  // metres per file unit
  double angle = 1.0;   // radians per file unit
};

constexpr const char* kComponent = "arm_model";

[[noreturn]] void fail(const std::string& source, const std::string& field, const std::string& what) {
  config::fail(kComponent, source, field, what);
}

std::string node_text(const YAML::Node& node) {
  if (!node.IsDefined() || node.IsNull()) return "(missing)";
  if (node.IsScalar()) return "'" + node.Scalar() + "'";
  return node.IsSequence() ? "(a list)" : "(a map)";
}

void reject_unknown_keys(const YAML::Node& map, const std::vector<std::string>& allowed, const std::string& source,
                         const std::string& where) {
  config::reject_unknown_keys(map, allowed, kComponent, source, where);
}

double read_number(const YAML::Node& node, const std::string& source, const std::string& field) {
  return config::yaml_number(node, kComponent, source, field);
}

Units read_units(const YAML::Node& node, const std::string& source) {
  Units units;
  if (!node.IsDefined()) return units;
  if (!node.IsMap()) fail(source, "units", node_text(node) + " (expected {length: m|cm|mm, angle: rad|deg})");
  reject_unknown_keys(node, {"length", "angle"}, source, "units.");
  if (node["length"]) {
    const auto text = node["length"].as<std::string>();
    if (text == "m") units.length = 1.0;
    else if (text == "cm") units.length = 0.01;
    else if (text == "mm") units.length = 0.001;
    else fail(source, "units.length", "'" + text + "' (expected m, cm or mm)");
  }
  if (node["angle"]) {
    const auto text = node["angle"].as<std::string>();
    if (text == "rad") units.angle = 1.0;
    else if (text == "deg") units.angle = std::numbers::pi / 180.0;
    else fail(source, "units.angle", "'" + text + "' (expected rad or deg)");
  }
  return units;
}

Pose read_base(const YAML::Node& node, const Units& units, const std::string& source) {
  Pose base = Pose::Identity();
  if (!node.IsDefined()) return base;
  if (!node.IsMap()) fail(source, "base", node_text(node) + " (expected {position: [x,y,z], rpy: [r,p,y]})");
  reject_unknown_keys(node, {"position", "rpy"}, source, "base.");
  auto read_triple = [&](const char* key, double scale) {
    const YAML::Node n = node[key];
    if (!n.IsDefined()) return Eigen::Vector3d::Zero().eval();
    const std::vector<double> v = config::yaml_numbers(n, kComponent, source, std::string("base.") + key, 3, scale);
    return Eigen::Vector3d(v[0], v[1], v[2]);
  };
  const Eigen::Vector3d position = read_triple("position", units.length);
  const Eigen::Vector3d rpy = read_triple("rpy", units.angle);
  base.linear() = (Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) *
                   Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
                   Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX()))
                      .toRotationMatrix();
  base.translation() = position;
  return base;
}

}  // namespace

JointVector ArmModel::lower_limits() const {
  JointVector v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = joints[static_cast<std::size_t>(i)].q_min;
  return v;
}

JointVector ArmModel::upper_limits() const {
  JointVector v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = joints[static_cast<std::size_t>(i)].q_max;
  return v;
}

JointVector ArmModel::mid_range() const { return 0.5 * (lower_limits() + upper_limits()); }

JointVector ArmModel::velocity_limits() const {
  JointVector v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = joints[static_cast<std::size_t>(i)].max_velocity;
  return v;
}

bool ArmModel::within_limits(const JointVector& q, double tolerance) const {
  if (q.size() != dof()) return false;
  for (int i = 0; i < dof(); ++i) {
    const auto& joint = joints[static_cast<std::size_t>(i)];
    if (!std::isfinite(q[i]) || q[i] < joint.q_min - tolerance || q[i] > joint.q_max + tolerance) {
      return false;
    }
  }
  return true;
}

void ArmModel::validate() const {
  const std::string where = source.empty() ? std::string("(model)") : source;
  if (joints.empty() || dof() > kMaxJoints) {
    fail(where, "joints", "has " + std::to_string(joints.size()) + " entries (expected 1 to " +
                              std::to_string(kMaxJoints) + ")");
  }
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const auto& j = joints[i];
    const std::string field = "joints[" + std::to_string(i) + "] (joint " + std::to_string(i + 1) + ")";
    const double values[] = {j.a, j.alpha, j.d, j.theta_offset, j.q_min, j.q_max, j.max_velocity, j.link_radius};
    for (double v : values) {
      if (!std::isfinite(v)) fail(where, field, "has a non-finite value (expected finite numbers)");
    }
    if (!(j.q_min < j.q_max)) {
      fail(where, field + ".limits",
           "min " + config::format(j.q_min) + " >= max " + config::format(j.q_max) + " [rad] (expected min < max)");
    }
    if (j.max_velocity <= 0.0) {
      fail(where, field + ".max_velocity", config::format(j.max_velocity) + " [rad/s] (expected > 0)");
    }
    if (j.link_radius < 0.0) {
      fail(where, field + ".link_radius", config::format(j.link_radius) + " [m] (expected >= 0)");
    }
  }
  if (!std::isfinite(tool_length) || tool_length < 0.0) {
    fail(where, "tool.length", config::format(tool_length) + " [m] (expected finite and >= 0)");
  }
  if (!std::isfinite(tool_radius) || tool_radius < 0.0) {
    fail(where, "tool.radius", config::format(tool_radius) + " [m] (expected finite and >= 0)");
  }
  if (!std::isfinite(tool_handle) || tool_handle < 0.0) {
    fail(where, "tool.handle", config::format(tool_handle) + " [m] (expected finite and >= 0)");
  }
}

ArmModel parse_arm_model(const std::string& yaml_text, const std::string& source) {
  const YAML::Node root =
      config::parse_yaml_map(yaml_text, kComponent, source, "a map with name, convention, joints, tool");
  try {
    reject_unknown_keys(root, {"name", "description", "convention", "units", "base", "joints", "tool", "references"},
                        source, "");
    ArmModel model;
    model.source = source;
    model.name = root["name"] ? root["name"].as<std::string>() : source;
    const Units units = read_units(root["units"], source);

    const std::string convention = root["convention"] ? root["convention"].as<std::string>() : "(missing)";
    if (convention == "standard") model.convention = DhConvention::kStandard;
    else if (convention == "modified") model.convention = DhConvention::kModified;
    else fail(source, "convention", "'" + convention + "' (expected standard or modified)");

    model.base = read_base(root["base"], units, source);

    const YAML::Node joints = root["joints"];
    if (!joints.IsDefined() || !joints.IsSequence()) {
      fail(source, "joints", node_text(joints) + " (expected a list of joints)");
    }
    for (std::size_t i = 0; i < joints.size(); ++i) {
      const std::string field = "joints[" + std::to_string(i) + "]";
      const YAML::Node j = joints[i];
      if (!j.IsMap()) fail(source, field, node_text(j) + " (expected a map with a, alpha, d, limits)");
      reject_unknown_keys(j, {"name", "a", "alpha", "d", "theta_offset", "limits", "max_velocity", "link_radius"},
                          source, field + ".");
      JointModel joint;
      joint.a = units.length * read_number(j["a"], source, field + ".a");
      joint.alpha = units.angle * read_number(j["alpha"], source, field + ".alpha");
      joint.d = units.length * read_number(j["d"], source, field + ".d");
      if (j["theta_offset"]) joint.theta_offset = units.angle * read_number(j["theta_offset"], source, field + ".theta_offset");
      const YAML::Node limits = j["limits"];
      if (!limits.IsDefined() || !limits.IsSequence() || limits.size() != 2) {
        fail(source, field + ".limits", node_text(limits) + " (expected [min, max])");
      }
      joint.q_min = units.angle * read_number(limits[0], source, field + ".limits[0]");
      joint.q_max = units.angle * read_number(limits[1], source, field + ".limits[1]");
      if (j["max_velocity"]) {
        joint.max_velocity = units.angle * read_number(j["max_velocity"], source, field + ".max_velocity");
      }
      if (j["link_radius"]) {
        joint.link_radius = units.length * read_number(j["link_radius"], source, field + ".link_radius");
      }
      model.joints.push_back(joint);
    }

    const YAML::Node tool = root["tool"];
    if (tool.IsDefined()) {
      if (!tool.IsMap()) fail(source, "tool", node_text(tool) + " (expected {length, radius})");
      reject_unknown_keys(tool, {"length", "radius", "handle", "description"}, source, "tool.");
      if (tool["length"]) model.tool_length = units.length * read_number(tool["length"], source, "tool.length");
      model.tool_handle = model.tool_length;
      if (tool["handle"]) model.tool_handle = units.length * read_number(tool["handle"], source, "tool.handle");
      if (tool["radius"]) model.tool_radius = units.length * read_number(tool["radius"], source, "tool.radius");
    }
    model.validate();
    return model;
  } catch (const YAML::Exception& e) {
    throw ConfigError("arm_model: " + source + ": line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
}

ArmModel load_arm_model(const std::string& path) {
  if (path.ends_with(".urdf")) return load_urdf_arm_model(path);
  std::ifstream file(path);
  if (!file) throw ConfigError("arm_model: " + path + ": cannot open file (expected a readable YAML arm model)");
  return parse_arm_model(std::string(std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>()), path);
}

}  // namespace trocar
