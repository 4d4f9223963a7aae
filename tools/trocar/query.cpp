#include "query.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <iostream>
#include <string>

#include "trocar/clearance.hpp"
#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/pose_ik.hpp"
#include "trocar/segment_circle.hpp"

namespace trocar {
namespace {

using nlohmann::json;

//! A request that cannot be answered; its message becomes the "error" reply.
struct RequestError {
  std::string message;
};

std::string describe(const json& value) {
  // Invalid UTF-8 in a request is replaced, not thrown about, so that an error reply can always be made.
  std::string text = value.dump(-1, ' ', false, json::error_handler_t::replace);
  if (text.size() > 60) {
    std::size_t cut = 57;
    while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0) == 0x80) --cut;  // not inside a character
    text = text.substr(0, cut) + "...";
  }
  return text;
}

const json& field(const json& request, const char* name) {
  const auto it = request.find(name);
  if (it == request.end()) throw RequestError{std::string(name) + ": missing"};
  return *it;
}

double number(const json& value, const std::string& name) {
  if (!value.is_number()) throw RequestError{name + ": " + describe(value) + " is not a number"};
  const double x = value.get<double>();
  if (!std::isfinite(x)) throw RequestError{name + ": " + describe(value) + " is not finite"};
  return x;
}

template <int N>
Eigen::Matrix<double, N, 1> fixed_vector(const json& request, const char* name) {
  const json& value = field(request, name);
  if (!value.is_array() || value.size() != N) {
    throw RequestError{std::string(name) + ": " + describe(value) + " (expected an array of " + std::to_string(N) +
                       " numbers)"};
  }
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v[i] = number(value[static_cast<std::size_t>(i)], std::string(name) + "[" + std::to_string(i) + "]");
  return v;
}

JointVector joint_vector(const json& request, const char* name, const Kinematics& kin) {
  const json& value = field(request, name);
  const auto n = static_cast<std::size_t>(kin.dof());
  if (!value.is_array() || value.size() != n) {
    throw RequestError{std::string(name) + ": " + describe(value) + " (expected an array of " + std::to_string(n) +
                       " joint angles [rad] for arm " + kin.model().name + ")"};
  }
  JointVector q(kin.dof());
  for (std::size_t i = 0; i < n; ++i) {
    q[static_cast<Eigen::Index>(i)] = number(value[i], std::string(name) + "[" + std::to_string(i) + "]");
  }
  return q;
}

Eigen::Matrix3d rotation_matrix(const json& value, const std::string& name) {
  if (!value.is_array() || value.size() != 3) {
    throw RequestError{name + ": " + describe(value) + " (expected 3 rows of 3 numbers)"};
  }
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    const json& row = value[static_cast<std::size_t>(i)];
    if (!row.is_array() || row.size() != 3) {
      throw RequestError{name + "[" + std::to_string(i) + "]: " + describe(row) + " (expected a row of 3 numbers)"};
    }
    for (int j = 0; j < 3; ++j) {
      r(i, j) = number(row[static_cast<std::size_t>(j)], name + "[" + std::to_string(i) + "][" + std::to_string(j) + "]");
    }
  }
  constexpr double kOrthonormalTol = 1e-6;
  const double deviation = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (deviation > kOrthonormalTol || r.determinant() < 0) {
    throw RequestError{name + ": not a rotation (|RᵀR − I| = " + std::to_string(deviation) +
                       ", det = " + std::to_string(r.determinant()) + "; expected orthonormal with det +1)"};
  }
  return r;
}

json to_json(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

json to_json(const Pose& pose) {
  json rows = json::array();
  const Eigen::Matrix4d m = pose.matrix();
  for (int i = 0; i < 4; ++i) rows.push_back(json::array({m(i, 0), m(i, 1), m(i, 2), m(i, 3)}));
  return rows;
}

json to_json(const JointVector& q) {
  json out = json::array();
  for (Eigen::Index i = 0; i < q.size(); ++i) out.push_back(q[i]);
  return out;
}

Eigen::Vector3d unit_normal(const json& request, const char* name) {
  const Eigen::Vector3d n = fixed_vector<3>(request, name);
  if (n.norm() < 1e-12) throw RequestError{std::string(name) + ": zero vector (expected a nonzero direction)"};
  return n.normalized();
}

double positive(const json& request, const char* name, bool allow_zero) {
  const double x = number(field(request, name), name);
  if (x < 0 || (!allow_zero && x == 0)) {
    throw RequestError{std::string(name) + ": " + std::to_string(x) + (allow_zero ? " (expected >= 0)" : " (expected > 0)")};
  }
  return x;
}

}  // namespace

const Kinematics& QueryProcessor::arm(const std::string& path) {
  auto it = arms_.find(path);
  if (it == arms_.end()) {
    try {
      it = arms_.emplace(path, load_arm_model(path)).first;
    } catch (const Error& e) {
      throw RequestError{std::string("arm: ") + e.what()};
    }
  }
  return it->second;
}

std::string QueryProcessor::handle(const std::string& line) {
  json reply;
  try {
    json request;
    try {
      request = json::parse(line);
    } catch (const json::parse_error& e) {
      throw RequestError{std::string("not valid JSON: ") + e.what()};
    }
    if (!request.is_object()) throw RequestError{"expected a JSON object with an \"op\" field, got " + describe(request)};
    const json& op_value = field(request, "op");
    if (!op_value.is_string()) throw RequestError{"op: " + describe(op_value) + " is not a string"};
    const std::string op = op_value.get<std::string>();
    auto arm_for = [&]() -> const Kinematics& {
      const json& path = field(request, "arm");
      if (!path.is_string()) throw RequestError{"arm: " + describe(path) + " (expected a path to an arm YAML file)"};
      return arm(path.get<std::string>());
    };

    if (op == "fk" || op == "jacobian") {
      const Kinematics& kin = arm_for();
      const JointVector q = joint_vector(request, "q", kin);
      ArmFrames frames;
      kin.forward(q, frames);
      if (op == "fk") {
        reply["T"] = to_json(frames.tool());
        json all = json::array();
        for (int i = 0; i <= kin.dof() + 1; ++i) all.push_back(to_json(frames.frames[static_cast<std::size_t>(i)]));
        reply["frames"] = all;
      } else {
        Jacobian jac;
        kin.jacobian(frames, jac);
        json rows = json::array();
        for (int r = 0; r < 6; ++r) {
          json row = json::array();
          for (int c = 0; c < kin.dof(); ++c) row.push_back(jac(r, c));
          rows.push_back(row);
        }
        reply["J"] = rows;
      }
    } else if (op == "segment_circle") {
      const Eigen::Vector3d p0 = fixed_vector<3>(request, "p0");
      const Eigen::Vector3d p1 = fixed_vector<3>(request, "p1");
      Circle circle;
      circle.center = fixed_vector<3>(request, "center");
      circle.normal = unit_normal(request, "normal");
      circle.radius = positive(request, "radius", false);
      SegmentCircleResult result;
      if (segment_circle_distance(p0, p1, circle, result) != Status::kOk) {
        throw RequestError{"segment_circle: the inputs could not be used (non-finite values?)"};
      }
      reply["distance"] = result.distance;
      reply["segment_point"] = to_json(result.segment_point);
      reply["circle_point"] = to_json(result.circle_point);
    } else if (op == "clearance") {
      const Kinematics& kin = arm_for();
      const JointVector q = joint_vector(request, "q", kin);
      const json& ring_json = field(request, "ring");
      if (!ring_json.is_object()) throw RequestError{"ring: " + describe(ring_json) + " (expected an object)"};
      const Eigen::Vector3d center = fixed_vector<3>(ring_json, "center");
      const Eigen::Vector3d normal = unit_normal(ring_json, "normal");
      const double radius = positive(ring_json, "radius", false);
      const double tube = ring_json.contains("tube_radius") ? positive(ring_json, "tube_radius", true) : 0.0;
      // Any in-plane basis will do: the clearance does not depend on where the ring angle starts.
      Eigen::Matrix3d rotation;
      rotation.col(0) = normal.unitOrthogonal();
      rotation.col(1) = normal.cross(rotation.col(0));
      rotation.col(2) = normal;
      if (tube >= radius) throw RequestError{"ring.tube_radius: " + std::to_string(tube) + " (expected < radius)"};
      const Ring ring = make_ring(center, rotation, radius, tube);
      ArmFrames frames;
      kin.forward(q, frames);
      ArmCapsules capsules;
      kin.capsules(frames, capsules);
      ArmClearance clearance;
      if (arm_clearance(capsules, ring, clearance) != Status::kOk) {
        throw RequestError{"clearance: could not be computed for these inputs"};
      }
      reply["clearance"] = clearance.clearance;
      reply["link"] = clearance.link;
      reply["arm_point"] = to_json(clearance.arm_point);
      reply["ring_point"] = to_json(clearance.ring_point);
    } else if (op == "ik") {
      const Kinematics& kin = arm_for();
      Pose target = Pose::Identity();
      target.translation() = fixed_vector<3>(request, "position");
      target.linear() = rotation_matrix(field(request, "rotation"), "rotation");
      PoseIkOptions options;
      options.time_limit = 0.05;
      const PoseIk ik(kin, options);
      PoseIkResult result;
      if (request.contains("seed")) {
        ik.solve(target, joint_vector(request, "seed", kin), result);
      } else {
        ik.solve(target, result);
      }
      reply["ok"] = result.ok;
      reply["q"] = to_json(result.q);
      reply["position_error"] = result.position_error;
      reply["rotation_error"] = result.rotation_error;
    } else {
      throw RequestError{"op: '" + op + "' is not known (expected fk, jacobian, segment_circle, clearance or ik)"};
    }
  } catch (const RequestError& e) {
    reply = json{{"error", e.message}};
  } catch (const json::exception& e) {
    reply = json{{"error", std::string("malformed request: ") + e.what()}};
  }
  return reply.dump(-1, ' ', false, json::error_handler_t::replace);
}

int QueryProcessor::run(std::istream& in, std::ostream& out) {
  int errors = 0;
  std::string line;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string reply = handle(line);
    if (reply.rfind("{\"error\"", 0) == 0) ++errors;
    out << reply << '\n' << std::flush;
  }
  return errors;
}

}  // namespace trocar
