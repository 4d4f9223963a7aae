#include "trocar/urdf_model.hpp"

#include <console_bridge/console.h>
#include <tinyxml.h>
#include <urdf_parser/urdf_parser.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <iterator>
#include <mutex>
#include <numbers>
#include <set>
#include <sstream>
#include <vector>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

constexpr const char* kComponent = "arm_model";
//! Largest distance of the tool tip from the last joint axis still taken as on it [m].
constexpr double kOnAxisTolerance = 1e-9;
//! Below this |z_i x z_{i+1}| two joint axes are parallel (their common normal is not unique).
constexpr double kParallelTolerance = 1e-9;
//! Shorter vectors have no direction.
constexpr double kTinyLength = 1e-12;

[[noreturn]] void fail(const std::string& source, const std::string& field, const std::string& what) {
  config::fail(kComponent, source, field, what);
}

std::string quoted(const std::string& name) { return "'" + name + "'"; }

std::string format3(const Eigen::Vector3d& v) {
  std::string s = "(";  // appended, not "(" + ..., which trips GCC 12's -Wrestrict
  s += config::format(v.x());
  s += ", ";
  s += config::format(v.y());
  s += ", ";
  s += config::format(v.z());
  s += ")";
  return s;
}

// ---- structure, read with TinyXML because urdfdom accepts a detached cycle and reports a link with
// two parents as "two root links" -------------------------------------------------------------------

struct XmlJoint {
  std::string name, type, parent, child;
  bool has_limit = false;
};

struct XmlRobot {
  std::string name;
  std::vector<std::string> links;
  std::map<std::string, double> geometry_radius;  // largest collision cylinder/capsule/sphere radius
  std::vector<XmlJoint> joints;
  std::map<std::string, std::size_t> parent_joint;  // child link -> index into joints
};

std::string attribute(const TiXmlElement* e, const char* name) {
  const char* v = e->Attribute(name);
  return v ? std::string(v) : std::string();
}

XmlRobot read_structure(const std::string& text, const std::string& source) {
  TiXmlDocument doc;
  doc.Parse(text.c_str());
  if (doc.Error()) {
    fail(source, "xml", "line " + std::to_string(doc.ErrorRow()) + ": " + doc.ErrorDesc() + " (expected a URDF)");
  }
  const TiXmlElement* robot = doc.FirstChildElement("robot");
  if (!robot) fail(source, "robot", "(missing) (expected a <robot> element)");
  XmlRobot out;
  out.name = attribute(robot, "name");
  std::set<std::string> seen;
  for (const TiXmlElement* l = robot->FirstChildElement("link"); l; l = l->NextSiblingElement("link")) {
    const std::string name = attribute(l, "name");
    if (!seen.insert(name).second) fail(source, "link " + quoted(name), "is defined twice (expected unique names)");
    out.links.push_back(name);
    for (const TiXmlElement* c = l->FirstChildElement("collision"); c; c = c->NextSiblingElement("collision")) {
      const TiXmlElement* g = c->FirstChildElement("geometry");
      if (!g) continue;
      // urdfdom has no capsule and drops the element, so capsule radii are read here.
      for (const char* shape : {"cylinder", "capsule", "sphere"}) {
        const TiXmlElement* s = g->FirstChildElement(shape);
        double r = 0.0;
        if (s && s->QueryDoubleAttribute("radius", &r) == TIXML_SUCCESS) {
          out.geometry_radius[name] = std::max(out.geometry_radius[name], r);
        }
      }
    }
  }
  for (const TiXmlElement* j = robot->FirstChildElement("joint"); j; j = j->NextSiblingElement("joint")) {
    XmlJoint joint;
    joint.name = attribute(j, "name");
    joint.type = attribute(j, "type");
    const TiXmlElement* p = j->FirstChildElement("parent");
    const TiXmlElement* c = j->FirstChildElement("child");
    joint.parent = p ? attribute(p, "link") : std::string();
    joint.child = c ? attribute(c, "link") : std::string();
    joint.has_limit = j->FirstChildElement("limit") != nullptr;
    const std::string field = "joint " + quoted(joint.name);
    for (const auto& [role, link] : {std::pair{"parent", joint.parent}, std::pair{"child", joint.child}}) {
      if (!seen.count(link)) {
        fail(source, field,
             std::string(role) + " link " + quoted(link) + " is not defined (expected a <link> of that name)");
      }
    }
    if (joint.type == "revolute" && !joint.has_limit) {
      fail(source, field, "revolute joint has no <limit> (expected lower, upper and velocity)");
    }
    const auto it = out.parent_joint.find(joint.child);
    if (it != out.parent_joint.end()) {
      const XmlJoint& other = out.joints[it->second];
      fail(source, "link " + quoted(joint.child),
           "has two parents: joint " + quoted(other.name) + " from " + quoted(other.parent) + " and joint " +
               quoted(joint.name) + " from " + quoted(joint.parent) + " (expected a tree)");
    }
    out.parent_joint[joint.child] = out.joints.size();
    out.joints.push_back(joint);
  }
  // Every link has at most one parent now, so walking up from each link ends at a root or loops.
  for (const std::string& start : out.links) {
    std::vector<std::string> path{start};
    std::set<std::string> on_path{start};
    for (auto it = out.parent_joint.find(start); it != out.parent_joint.end();
         it = out.parent_joint.find(path.back())) {
      const std::string& up = out.joints[it->second].parent;
      if (on_path.count(up)) {
        std::string cycle = up;
        for (auto p = path.rbegin(); p != path.rend(); ++p) {
          cycle += " <- " + *p;
          if (*p == up) break;
        }
        fail(source, "link " + quoted(up), "is in a cycle: " + cycle + " (expected a tree)");
      }
      path.push_back(up);
      on_path.insert(up);
    }
  }
  return out;
}

// ---- urdfdom, with its console messages kept for our own error text --------------------------------

class CollectingHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) messages_ += (messages_.empty() ? "" : "; ") + text;
  }
  const std::string& messages() const { return messages_; }

 private:
  std::string messages_;
};

urdf::ModelInterfaceSharedPtr parse_with_urdfdom(const std::string& text, const std::string& source) {
  // console_bridge's handler is process-wide.
  static std::mutex mutex;
  const std::lock_guard lock(mutex);
  CollectingHandler handler;
  console_bridge::useOutputHandler(&handler);
  urdf::ModelInterfaceSharedPtr model = urdf::parseURDF(text);
  console_bridge::restorePreviousOutputHandler();
  if (!model) fail(source, "urdf", "urdfdom: " + handler.messages() + " (expected a valid URDF)");
  return model;
}

Pose to_pose(const urdf::Pose& p) {
  Pose out = Pose::Identity();
  out.linear() =
      Eigen::Quaterniond(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z).normalized().toRotationMatrix();
  out.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  return out;
}

//! A unit vector along `v` with the component along unit `axis` removed, or nullopt if none is left.
std::optional<Eigen::Vector3d> perpendicular(const Eigen::Vector3d& v, const Eigen::Vector3d& axis) {
  const Eigen::Vector3d p = v - v.dot(axis) * axis;
  if (p.norm() < kTinyLength) return std::nullopt;
  return p.normalized();
}

//! Signed angle from unit `from` to unit `to` about unit `axis` (both perpendicular to it) [rad].
double angle_about(const Eigen::Vector3d& from, const Eigen::Vector3d& to, const Eigen::Vector3d& axis) {
  return std::atan2(from.cross(to).dot(axis), from.dot(to));
}

struct AxisLine {
  std::string joint;           // URDF joint name
  Eigen::Vector3d point, dir;  // in base_link coordinates at q = 0 [m]
  JointModel limits;           // q_min, q_max, max_velocity filled
  double link_radius = 0.0;
};

}  // namespace

ArmModel parse_urdf_arm_model(const std::string& urdf_text, const UrdfArmOptions& options, const std::string& source) {
  const XmlRobot xml = read_structure(urdf_text, source);
  auto list_links = [&] {
    std::string s;
    for (const auto& l : xml.links) s += (s.empty() ? "" : ", ") + l;
    return s;
  };
  auto require_link = [&](const std::string& name, const char* field) {
    if (std::find(xml.links.begin(), xml.links.end(), name) == xml.links.end()) {
      fail(source, field, "unknown link " + quoted(name) + " (links: " + list_links() + ")");
    }
  };

  std::string base_link = options.base_link;
  if (base_link.empty()) {
    for (const auto& l : xml.links) {
      if (!xml.parent_joint.count(l)) {
        if (!base_link.empty())
          fail(source, "base_link",
               "the URDF has two roots " + quoted(base_link) + " and " + quoted(l) +
                   " (expected base_link in the side file)");
        base_link = l;
      }
    }
  }
  require_link(base_link, "base_link");

  std::string tip_link = options.tip_link;
  if (tip_link.empty()) {
    // The only leaf below base_link.
    std::vector<std::string> leaves;
    for (const auto& l : xml.links) {
      bool has_child = false;
      for (const auto& j : xml.joints) has_child = has_child || j.parent == l;
      if (has_child) continue;
      for (std::string up = l;;) {
        if (up == base_link) {
          leaves.push_back(l);
          break;
        }
        const auto it = xml.parent_joint.find(up);
        if (it == xml.parent_joint.end()) break;
        up = xml.joints[it->second].parent;
      }
    }
    if (leaves.size() != 1) {
      std::string s;
      for (const auto& l : leaves) s += (s.empty() ? "" : ", ") + l;
      fail(source, "tip_link",
           "not given and " + std::to_string(leaves.size()) + " leaves below " + quoted(base_link) + " (" + s +
               ") (expected tip_link in the side file)");
    }
    tip_link = leaves.front();
  }
  require_link(tip_link, "tip_link");

  // The chain, tip to base, then reversed.
  std::vector<const XmlJoint*> chain;
  for (std::string up = tip_link; up != base_link;) {
    const auto it = xml.parent_joint.find(up);
    if (it == xml.parent_joint.end()) {
      fail(source, "tip_link",
           quoted(tip_link) + " is not below base link " + quoted(base_link) + " (the chain up from it ends at root " +
               quoted(up) + ")");
    }
    chain.push_back(&xml.joints[it->second]);
    up = chain.back()->parent;
  }
  std::reverse(chain.begin(), chain.end());

  const urdf::ModelInterfaceSharedPtr urdf = parse_with_urdfdom(urdf_text, source);

  auto radius_of = [&](const std::string& link) -> std::optional<double> {
    if (const auto it = options.link_radius.find(link); it != options.link_radius.end()) return it->second;
    if (const auto it = xml.geometry_radius.find(link); it != xml.geometry_radius.end()) return it->second;
    return std::nullopt;
  };

  // Walk the chain at q = 0, folding fixed joints into the transforms.
  std::vector<AxisLine> axes;
  std::vector<std::string> links_since_axis{base_link};  // links carrying the next axis
  Pose link_pose = Pose::Identity();                     // current link in base_link coordinates
  Pose last_axis_link = Pose::Identity();                // child link of the last revolute joint
  for (std::size_t c = 0; c < chain.size(); ++c) {
    const XmlJoint& xj = *chain[c];
    const urdf::JointConstSharedPtr joint = urdf->getJoint(xj.name);
    const std::string field = "joint " + quoted(xj.name);
    const Pose joint_pose = link_pose * to_pose(joint->parent_to_joint_origin_transform);
    switch (joint->type) {
      case urdf::Joint::FIXED:
        break;
      case urdf::Joint::REVOLUTE:
      case urdf::Joint::CONTINUOUS: {
        const Eigen::Vector3d axis(joint->axis.x, joint->axis.y, joint->axis.z);
        if (!(axis.norm() > kTinyLength))
          fail(source, field, "axis " + format3(axis) + " is zero (expected a direction)");
        AxisLine line;
        line.joint = xj.name;
        line.point = joint_pose.translation();
        line.dir = (joint_pose.linear() * axis.normalized()).normalized();
        const UrdfJointOverride* over = nullptr;
        if (const auto it = options.joints.find(xj.name); it != options.joints.end()) over = &it->second;
        if (joint->type == urdf::Joint::REVOLUTE) {
          line.limits.q_min = joint->limits->lower;
          line.limits.q_max = joint->limits->upper;
        } else {
          // A continuous joint turns freely; the arm model needs a range, one turn unless told.
          line.limits.q_min = -std::numbers::pi;
          line.limits.q_max = std::numbers::pi;
        }
        line.limits.max_velocity = joint->limits ? joint->limits->velocity : 0.0;
        if (over && over->limits) std::tie(line.limits.q_min, line.limits.q_max) = *over->limits;
        if (over && over->max_velocity) line.limits.max_velocity = *over->max_velocity;
        if (!(line.limits.max_velocity > 0.0)) {
          fail(source, field,
               "velocity limit " + config::format(line.limits.max_velocity) +
                   " [rad/s] (expected > 0 in <limit velocity> or joints." + xj.name +
                   ".max_velocity of the side file)");
        }
        if (!(line.limits.q_min < line.limits.q_max)) {
          fail(source, field,
               "limits lower " + config::format(line.limits.q_min) + " >= upper " + config::format(line.limits.q_max) +
                   " [rad] (expected lower < upper)");
        }
        std::optional<double> radius;
        for (const auto& l : links_since_axis) {
          if (const auto r = radius_of(l)) radius = std::max(radius.value_or(0.0), *r);
        }
        if (!radius) {
          fail(source, "link " + quoted(links_since_axis.back()),
               "carries joint " + quoted(xj.name) +
                   " but has no collision cylinder, capsule or sphere and no link_radius in the side file "
                   "(expected one of them)");
        }
        line.link_radius = *radius;
        axes.push_back(line);
        links_since_axis.clear();
        last_axis_link = joint_pose;
        break;
      }
      case urdf::Joint::PRISMATIC:
        fail(source, field,
             "prismatic joint " + quoted(xj.name) +
                 ": trocar's arm model has revolute joints only (expected revolute, continuous or fixed)");
      default:
        fail(source, field, "type " + quoted(xj.type) + " is not supported (expected revolute, continuous or fixed)");
    }
    link_pose = joint_pose;
    links_since_axis.push_back(xj.child);
  }
  if (axes.empty())
    fail(source, "joints", "no revolute joint between " + quoted(base_link) + " and " + quoted(tip_link));
  if (static_cast<int>(axes.size()) > kMaxJoints) {
    fail(source, "joints",
         std::to_string(axes.size()) + " revolute joints between " + quoted(base_link) + " and " + quoted(tip_link) +
             " (expected at most " + std::to_string(kMaxJoints) + ")");
  }
  const Pose& tip = link_pose;

  // Modified (Craig) DH: frame i on axis i at the foot of the common normal to axis i+1, x_i along it.
  // Frame 0 is axis 1 at the foot of the base link origin; it becomes ArmModel::base.
  const std::size_t n = axes.size();
  ArmModel model;
  model.source = source;
  model.name = options.name.empty() ? (xml.name.empty() ? source : xml.name) : options.name;
  model.convention = DhConvention::kModified;
  model.joints.resize(n);

  const Eigen::Vector3d z0 = axes[0].dir;
  const Eigen::Vector3d o0 = axes[0].point - axes[0].point.dot(z0) * z0;
  Eigen::Vector3d x_prev =
      perpendicular(Eigen::Vector3d::UnitX(), z0)
          .value_or(perpendicular(Eigen::Vector3d::UnitY(), z0).value_or(Eigen::Vector3d::UnitX()));
  Pose frame0 = Pose::Identity();
  frame0.linear().col(0) = x_prev;
  frame0.linear().col(1) = z0.cross(x_prev);
  frame0.linear().col(2) = z0;
  frame0.translation() = o0;
  model.base = options.base * frame0;

  Eigen::Vector3d hit = o0;  // where the previous common normal meets axis i
  double a_prev = 0.0, alpha_prev = 0.0;
  Eigen::Vector3d origin = o0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& z = axes[i].dir;
    Eigen::Vector3d x;
    Eigen::Vector3d next_hit = Eigen::Vector3d::Zero();
    double a = 0.0, alpha = 0.0;
    if (i + 1 < n) {
      const Eigen::Vector3d& p1 = axes[i + 1].point;
      const Eigen::Vector3d& z1 = axes[i + 1].dir;
      const Eigen::Vector3d cross = z.cross(z1);
      if (cross.norm() > kParallelTolerance) {
        const Eigen::Vector3d w = axes[i].point - p1;
        const double b = z.dot(z1), dw = z.dot(w), ew = z1.dot(w), den = 1.0 - b * b;
        origin = axes[i].point + ((b * ew - dw) / den) * z;
        const Eigen::Vector3d foot1 = p1 + ((ew - b * dw) / den) * z1;
        x = cross.normalized();
        // Where the axes meet, x may point either way: keep it near the previous x (small offsets, as
        // published tables have); elsewhere keep a >= 0.
        if ((foot1 - origin).norm() < kTinyLength ? x.dot(x_prev) < 0.0 : (foot1 - origin).dot(x) < 0.0) x = -x;
        a = (foot1 - origin).dot(x);
      } else {
        // Parallel axes: any common normal will do; the one through `hit` keeps d_i = 0.
        origin = hit;
        const auto dir = perpendicular(p1 - origin, z);
        x = dir ? *dir : perpendicular(x_prev, z).value_or(x_prev);
        a = (p1 - origin).dot(x);
      }
      alpha = angle_about(z, z1, x);
      next_hit = origin + a * x;
    } else {
      // Last axis: the frame sits at the foot of its child link's origin (the flange of a vendor
      // URDF), x from the tip link so the tool frame keeps the tip's orientation about the axis.
      origin = hit + (last_axis_link.translation() - hit).dot(z) * z;
      x = perpendicular(tip.linear().col(0), z)
              .value_or(perpendicular(tip.linear().col(1), z).value_or(perpendicular(x_prev, z).value_or(x_prev)));
    }
    JointModel& joint = model.joints[i];
    joint = axes[i].limits;
    joint.link_radius = axes[i].link_radius;
    joint.a = a_prev;
    joint.alpha = alpha_prev;
    joint.d = (origin - hit).dot(z);
    joint.theta_offset = angle_about(x_prev, x, z);
    a_prev = a;
    alpha_prev = alpha;
    x_prev = x;
    hit = next_hit;
  }

  // The tool: the tip must lie on the last axis, ahead of its frame.
  const AxisLine& last = axes.back();
  const Eigen::Vector3d offset = tip.translation() - origin;
  const double along = offset.dot(last.dir);
  const Eigen::Vector3d off_axis = offset - along * last.dir;
  if (off_axis.norm() > kOnAxisTolerance) {
    fail(source, "tip_link " + quoted(tip_link),
         "is " + config::format(off_axis.norm()) + " m off the axis of joint " + quoted(last.joint) + " (offset " +
             format3(off_axis) + " m in " + quoted(base_link) + " at q = 0; expected the tool on the last joint axis)");
  }
  if (along < -kOnAxisTolerance) {
    fail(source, "tip_link " + quoted(tip_link),
         "lies " + config::format(-along) + " m behind joint " + quoted(last.joint) +
             " along its axis (expected the tool to point along the axis; flip the axis)");
  }
  model.tool_length = std::max(along, 0.0);
  if (options.tool_radius) {
    model.tool_radius = *options.tool_radius;
  } else if (const auto it = xml.geometry_radius.find(tip_link); it != xml.geometry_radius.end()) {
    model.tool_radius = it->second;
  } else {
    fail(source, "link " + quoted(tip_link),
         "(the tool) has no collision cylinder, capsule or sphere and the side file no tool.radius (expected one)");
  }
  model.tool_handle = options.tool_handle.value_or(model.tool_length);
  model.validate();
  return model;
}

UrdfArmOptions parse_urdf_side_file(const std::string& yaml_text, const std::string& source) {
  const YAML::Node root =
      config::parse_yaml_map(yaml_text, kComponent, source, "a map with base_link, tip_link, link_radius, tool");
  UrdfArmOptions out;
  try {
    config::reject_unknown_keys(
        root, {"name", "description", "base_link", "tip_link", "base", "link_radius", "joints", "tool"}, kComponent,
        source, "");
    if (root["name"]) out.name = root["name"].as<std::string>();
    if (root["base_link"]) out.base_link = root["base_link"].as<std::string>();
    if (root["tip_link"]) out.tip_link = root["tip_link"].as<std::string>();
    if (const YAML::Node base = root["base"]) {
      config::reject_unknown_keys(base, {"position", "rpy"}, kComponent, source, "base.");
      Eigen::Vector3d position = Eigen::Vector3d::Zero(), rpy = Eigen::Vector3d::Zero();
      if (base["position"]) {
        const auto v = config::yaml_numbers(base["position"], kComponent, source, "base.position", 3, 1.0);
        position = {v[0], v[1], v[2]};
      }
      if (base["rpy"]) {
        const auto v = config::yaml_numbers(base["rpy"], kComponent, source, "base.rpy", 3, 1.0);
        rpy = {v[0], v[1], v[2]};
      }
      out.base.linear() =
          (Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
           Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX()))
              .toRotationMatrix();
      out.base.translation() = position;
    }
    if (const YAML::Node radii = root["link_radius"]) {
      if (!radii.IsMap()) fail(source, "link_radius", "(not a map) (expected {link_name: radius [m]})");
      for (const auto& kv : radii) {
        const std::string link = kv.first.as<std::string>();
        out.link_radius[link] = config::yaml_number(kv.second, kComponent, source, "link_radius." + link);
      }
    }
    if (const YAML::Node joints = root["joints"]) {
      if (!joints.IsMap()) fail(source, "joints", "(not a map) (expected {joint_name: {limits, max_velocity}})");
      for (const auto& kv : joints) {
        const std::string name = kv.first.as<std::string>();
        const std::string field = "joints." + name;
        config::reject_unknown_keys(kv.second, {"limits", "max_velocity"}, kComponent, source, field + ".");
        UrdfJointOverride& j = out.joints[name];
        if (kv.second["limits"]) {
          const auto v = config::yaml_numbers(kv.second["limits"], kComponent, source, field + ".limits", 2, 1.0);
          j.limits = std::pair{v[0], v[1]};
        }
        if (kv.second["max_velocity"]) {
          j.max_velocity = config::yaml_number(kv.second["max_velocity"], kComponent, source, field + ".max_velocity");
        }
      }
    }
    if (const YAML::Node tool = root["tool"]) {
      config::reject_unknown_keys(tool, {"radius", "handle", "description"}, kComponent, source, "tool.");
      if (tool["radius"]) out.tool_radius = config::yaml_number(tool["radius"], kComponent, source, "tool.radius");
      if (tool["handle"]) out.tool_handle = config::yaml_number(tool["handle"], kComponent, source, "tool.handle");
    }
  } catch (const YAML::Exception& e) {
    throw ConfigError("arm_model: " + source + ": line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  return out;
}

std::string urdf_side_file_path(const std::string& urdf_path) {
  const std::string stem =
      urdf_path.size() > 5 && urdf_path.ends_with(".urdf") ? urdf_path.substr(0, urdf_path.size() - 5) : urdf_path;
  return stem + ".trocar.yaml";
}

ArmModel load_urdf_arm_model(const std::string& path) {
  auto read = [](const std::string& p) -> std::optional<std::string> {
    std::ifstream file(p);
    if (!file) return std::nullopt;
    return std::string(std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>());
  };
  const auto text = read(path);
  if (!text) throw ConfigError("arm_model: " + path + ": cannot open file (expected a readable URDF)");
  UrdfArmOptions options;
  const std::string side = urdf_side_file_path(path);
  if (const auto side_text = read(side)) options = parse_urdf_side_file(*side_text, side);
  return parse_urdf_arm_model(*text, options, path);
}

namespace {

//! The shortest text that reads back as exactly `v` (the round trip is to 1e-12, not to 1e-6).
std::string num(double v) {
  char buf[32];
  const auto end = std::to_chars(buf, buf + sizeof buf, v == 0.0 ? 0.0 : v).ptr;  // no "-0"
  return std::string(buf, end);
}

std::string origin_xml(const Pose& pose) {
  const Eigen::Vector3d t = pose.translation();
  // URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll).
  const Eigen::Vector3d ypr = pose.linear().eulerAngles(2, 1, 0);
  return "<origin xyz=\"" + num(t.x()) + " " + num(t.y()) + " " + num(t.z()) + "\" rpy=\"" + num(ypr[2]) + " " +
         num(ypr[1]) + " " + num(ypr[0]) + "\"/>";
}

Pose rot_x(double a) { return Pose(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX())); }
Pose rot_z(double a) { return Pose(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ())); }
Pose move_x(double v) { return Pose(Eigen::Translation3d(v, 0, 0)); }
Pose move_z(double v) { return Pose(Eigen::Translation3d(0, 0, v)); }

//! A collision cylinder of `radius` from the link origin to `end` (link coordinates), or a sphere
//! where the piece is empty (the radius must survive the round trip).
std::string collision_xml(const Eigen::Vector3d& start, const Eigen::Vector3d& end, double radius) {
  const Eigen::Vector3d d = end - start;
  std::string geometry;
  Pose pose = Pose::Identity();
  if (d.norm() < kTinyLength) {
    pose.translation() = start;
    geometry = "<sphere radius=\"" + num(radius) + "\"/>";
  } else {
    pose.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), d).toRotationMatrix();
    pose.translation() = 0.5 * (start + end);
    geometry = "<cylinder radius=\"" + num(radius) + "\" length=\"" + num(d.norm()) + "\"/>";
  }
  return "    <collision>" + origin_xml(pose) + "<geometry>" + geometry + "</geometry></collision>\n";
}

}  // namespace

UrdfExport export_urdf(const ArmModel& model) {
  model.validate();
  const int n = model.dof();
  const bool standard = model.convention == DhConvention::kStandard;
  const std::string prefix = model.name.empty() ? std::string("arm") : model.name;
  auto link_name = [&](int k) { return prefix + "_link" + std::to_string(k); };
  const bool has_world = model.base.matrix() != Eigen::Matrix4d::Identity();

  // joint k's origin in link k-1 and the pose of the flange in link n, from the DH rows.
  std::vector<Pose> origin(static_cast<std::size_t>(n) + 1);
  for (int k = 1; k <= n; ++k) {
    const JointModel& j = model.joints[static_cast<std::size_t>(k - 1)];
    if (standard) {
      // Link k is joint k's frame moved d_k along its axis (Rz(q) and Tz(d) commute); the row's
      // Tx(a) Rx(α) moves into joint k+1's origin.
      Pose before = Pose::Identity();
      if (k > 1) {
        const JointModel& p = model.joints[static_cast<std::size_t>(k - 2)];
        before = move_x(p.a) * rot_x(p.alpha);
      }
      origin[static_cast<std::size_t>(k - 1)] = before * rot_z(j.theta_offset) * move_z(j.d);
    } else {
      origin[static_cast<std::size_t>(k - 1)] = rot_x(j.alpha) * move_x(j.a) * rot_z(j.theta_offset) * move_z(j.d);
    }
  }
  const JointModel& last = model.joints.back();
  const Pose flange = standard ? move_x(last.a) * rot_x(last.alpha) : Pose::Identity();

  std::ostringstream out;
  out << "<?xml version=\"1.0\"?>\n<!-- Written by trocar model export-urdf from " << model.source
      << ": one link per DH frame, collision cylinders of the link radii, the tool as a fixed joint. -->\n";
  out << "<robot name=\"" << prefix << "\">\n";
  if (has_world) {
    out << "  <link name=\"world\"/>\n  <joint name=\"" << prefix << "_base\" type=\"fixed\">" << origin_xml(model.base)
        << "<parent link=\"world\"/><child link=\"" << link_name(0) << "\"/></joint>\n";
  }
  for (int k = 0; k <= n; ++k) {
    out << "  <link name=\"" << link_name(k) << "\">\n";
    // Link k carries joint k+1's axis: its cylinder has joint k+1's radius (docs/arm_models.md).
    if (k < n) {
      const Pose& next = origin[static_cast<std::size_t>(k)];
      out << collision_xml(Eigen::Vector3d::Zero(), next.translation(),
                           model.joints[static_cast<std::size_t>(k)].link_radius);
    }
    out << "  </link>\n";
    if (k < n) {
      const JointModel& j = model.joints[static_cast<std::size_t>(k)];
      out << "  <joint name=\"" << prefix << "_joint" << k + 1 << "\" type=\"revolute\">"
          << origin_xml(origin[static_cast<std::size_t>(k)]) << "<parent link=\"" << link_name(k)
          << "\"/><child link=\"" << link_name(k + 1) << "\"/><axis xyz=\"0 0 1\"/><limit lower=\"" << num(j.q_min)
          << "\" upper=\"" << num(j.q_max) << "\" velocity=\"" << num(j.max_velocity) << "\" effort=\"0\"/></joint>\n";
    }
  }
  out << "  <link name=\"" << prefix << "_flange\"/>\n  <joint name=\"" << prefix << "_flange\" type=\"fixed\">"
      << origin_xml(flange) << "<parent link=\"" << link_name(n) << "\"/><child link=\"" << prefix
      << "_flange\"/></joint>\n";
  out << "  <link name=\"" << prefix << "_tool_tip\">\n"
      << collision_xml(Eigen::Vector3d(0, 0, -model.tool_length), Eigen::Vector3d::Zero(), model.tool_radius)
      << "  </link>\n  <joint name=\"" << prefix << "_tool\" type=\"fixed\">" << origin_xml(move_z(model.tool_length))
      << "<parent link=\"" << prefix << "_flange\"/><child link=\"" << prefix << "_tool_tip\"/></joint>\n";
  out << "</robot>\n";

  std::ostringstream side;
  side << "# trocar's side file of the URDF beside it (docs/arm_models.md), written by trocar model export-urdf.\n"
       << "name: " << prefix << "\nbase_link: " << (has_world ? std::string("world") : link_name(0))
       << "\ntip_link: " << prefix << "_tool_tip\ntool: {radius: " << num(model.tool_radius)
       << ", handle: " << num(model.tool_handle) << "}\n";
  return {out.str(), side.str()};
}

}  // namespace trocar
