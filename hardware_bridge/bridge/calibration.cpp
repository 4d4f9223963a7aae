#include "calibration.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"

namespace trocar::bridge {
namespace {

using config::format;

constexpr const char* kComponent = "calibration";

[[noreturn]] void fail(const std::string& source, const std::string& field, const std::string& what) {
  config::fail(kComponent, source, field, what);
}

double number(const YAML::Node& node, const std::string& source, const std::string& field) {
  return config::yaml_number(node, kComponent, source, field);
}

std::string joint_field(int index, const char* field) {
  return "joints[" + std::to_string(index) + "]." + field;
}

}  // namespace

MapStatus Calibration::to_pulses(const double* q, Pulses& out, int* bad_joint, double* bad_pulse) const {
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const JointCalibration& j = joints[i];
    if (!std::isfinite(q[i])) {
      if (bad_joint != nullptr) *bad_joint = static_cast<int>(i);
      return MapStatus::kNonFinite;
    }
    const double pulse = j.zero_us + j.direction * j.us_per_rad * q[i];
    const double rounded = std::nearbyint(pulse);
    if (rounded < j.min_us || rounded > j.max_us) {
      if (bad_joint != nullptr) *bad_joint = static_cast<int>(i);
      if (bad_pulse != nullptr) *bad_pulse = pulse;
      return MapStatus::kOutOfRange;
    }
    out[i] = static_cast<std::uint16_t>(rounded);
  }
  return MapStatus::kOk;
}

double Calibration::to_angle(int joint, double pulse_us) const {
  const JointCalibration& j = joints[static_cast<std::size_t>(joint)];
  return (pulse_us - j.zero_us) / (j.direction * j.us_per_rad);
}

wire::ConfigBody Calibration::firmware_config(const wire::ConfigBody& base) const {
  wire::ConfigBody c = base;
  for (std::size_t i = 0; i < joints.size(); ++i) {
    c.pulse_min_us[i] = joints[i].min_us;
    c.pulse_max_us[i] = joints[i].max_us;
  }
  return c;
}

void Calibration::validate() const {
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const JointCalibration& j = joints[i];
    const int k = static_cast<int>(i);
    if (j.direction != 1 && j.direction != -1) {
      fail(source, joint_field(k, "direction"), format(j.direction) + ": expected 1 or -1");
    }
    if (!std::isfinite(j.us_per_rad) || j.us_per_rad <= 0.0 || j.us_per_rad > 10000.0) {
      fail(source, joint_field(k, "us_per_rad"), format(j.us_per_rad) + ": expected a finite value in (0, 10000] us/rad");
    }
    if (!std::isfinite(j.zero_us) || j.zero_us < 0.0 || j.zero_us > 5000.0) {
      fail(source, joint_field(k, "zero_us"), format(j.zero_us) + ": expected a finite value in [0, 5000] us");
    }
    if (j.min_us < wire::kPulseHardMinUs) {
      fail(source, joint_field(k, "min_us"), format(j.min_us) + ": expected >= 500 us (firmware hard limit)");
    }
    if (j.max_us > wire::kPulseHardMaxUs) {
      fail(source, joint_field(k, "max_us"), format(j.max_us) + ": expected <= 2500 us (firmware hard limit)");
    }
    if (j.min_us >= j.max_us) {
      fail(source, joint_field(k, "min_us"), format(j.min_us) + ": expected < max_us " + format(j.max_us));
    }
  }
}

Calibration parse_calibration(const std::string& yaml_text, const std::string& source) {
  const YAML::Node root = config::parse_yaml_map(yaml_text, kComponent, source, "a map with arm and joints");
  config::reject_unknown_keys(root, {"arm", "description", "joints"}, kComponent, source);
  Calibration c;
  c.source = source;
  if (!root["arm"] || !root["arm"].IsScalar()) fail(source, "arm", "missing: expected the arm model name");
  c.arm = root["arm"].Scalar();
  const YAML::Node joints = root["joints"];
  if (!joints || !joints.IsSequence()) fail(source, "joints", "missing: expected a list of 6 joints");
  if (joints.size() != wire::kChannelCount) {
    fail(source, "joints", std::to_string(joints.size()) + " entries: expected 6 (one per servo channel)");
  }
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const YAML::Node j = joints[i];
    const int k = static_cast<int>(i);
    if (!j.IsMap()) fail(source, "joints[" + std::to_string(i) + "]", "expected a map");
    config::reject_unknown_keys(j, {"name", "zero_us", "direction", "us_per_rad", "us_per_deg", "min_us", "max_us"},
                                kComponent, source, joint_field(k, ""));
    for (const char* required : {"zero_us", "direction", "min_us", "max_us"}) {
      if (!j[required]) fail(source, joint_field(k, required), "missing");
    }
    if (j["us_per_rad"].IsDefined() == j["us_per_deg"].IsDefined()) {
      fail(source, joint_field(k, "us_per_rad"), "expected exactly one of us_per_rad [us/rad] and us_per_deg [us/deg]");
    }
    JointCalibration& out = c.joints[i];
    out.zero_us = number(j["zero_us"], source, joint_field(k, "zero_us"));
    const double direction = number(j["direction"], source, joint_field(k, "direction"));
    if (direction != 1.0 && direction != -1.0) fail(source, joint_field(k, "direction"), format(direction) + ": expected 1 or -1");
    out.direction = static_cast<int>(direction);
    out.us_per_rad = j["us_per_rad"] ? number(j["us_per_rad"], source, joint_field(k, "us_per_rad"))
                                     : number(j["us_per_deg"], source, joint_field(k, "us_per_deg")) * 180.0 /
                                           std::numbers::pi;
    for (const char* field : {"min_us", "max_us"}) {
      const double v = number(j[field], source, joint_field(k, field));
      if (v != std::floor(v) || v < 0.0 || v > 65535.0) {
        fail(source, joint_field(k, field), format(v) + ": expected a whole number of microseconds in [500, 2500]");
      }
      (std::string(field) == "min_us" ? out.min_us : out.max_us) = static_cast<std::uint16_t>(v);
    }
  }
  c.validate();
  return c;
}

Calibration load_calibration(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("calibration: " + path + ": cannot open the file");
  std::stringstream text;
  text << in.rdbuf();
  return parse_calibration(text.str(), path);
}

std::string format_calibration(const Calibration& calibration, const std::string& description) {
  std::ostringstream out;
  out.precision(10);
  out << "# Servo calibration written by `trocar calibrate` (format: docs/hardware.md, \"Calibration\").\n"
      << "# pulse [us] = zero_us + direction * us_per_rad * q [rad]; commands mapping outside\n"
      << "# [min_us, max_us] are rejected by trocar-bridge, and the firmware clamps to the same limits.\n"
      << "arm: " << calibration.arm << '\n';
  if (!description.empty()) out << "description: \"" << description << "\"\n";
  out << "joints:\n";
  for (std::size_t i = 0; i < calibration.joints.size(); ++i) {
    const JointCalibration& j = calibration.joints[i];
    out << "  - {name: joint" << i + 1 << ", zero_us: " << j.zero_us << ", direction: " << j.direction
        << ", us_per_rad: " << j.us_per_rad << ", min_us: " << j.min_us << ", max_us: " << j.max_us << "}\n";
  }
  return out.str();
}

}  // namespace trocar::bridge
