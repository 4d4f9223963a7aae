#include "spacemouse.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

constexpr const char* kComponent = "spacemouse";
constexpr std::array<const char*, 6> kAxisNames = {"x", "y", "z", "rx", "ry", "rz"};
constexpr int kMaxButton = 31;         // spacenavd's MAX_BUTTONS is 32 (per device)
constexpr double kMaxFullScale = 1e5;  // [counts]; spacenavd reports about ±350 (±512 raw on some devices)
constexpr double kMaxScale = 100.0;    // [m/s, rad/s]: a sanity bound only, the clamps limit v_u
constexpr double kMaxTimeout = 5.0;    // [s]
constexpr const char* kExpectedDocument = "a map with full_scale, insertion, about_a, about_o, about_n, ...";

std::string join_axis_names() {
  std::string out;
  for (const char* name : kAxisNames) out += std::string(out.empty() ? "" : ", ") + name;
  return out;
}

//! A whole number in [lo, hi] from `node` (the field `field` of `source`).
int yaml_int(const YAML::Node& node, const std::string& source, const std::string& field, int lo, int hi) {
  const double value = config::yaml_number(node, kComponent, source, field);
  if (value != std::floor(value) || value < lo || value > hi) {
    config::fail(kComponent, source, field,
                 config::format(value) + ": expected a whole number in [" + std::to_string(lo) + ", " +
                     std::to_string(hi) + "]");
  }
  return static_cast<int>(value);
}

//! A device axis by name (x, y, z, rx, ry, rz) or number 0..5.
int yaml_axis(const YAML::Node& node, const std::string& source, const std::string& field) {
  if (node.IsDefined() && node.IsScalar()) {
    for (std::size_t i = 0; i < kAxisNames.size(); ++i) {
      if (node.Scalar() == kAxisNames[i]) return static_cast<int>(i);
    }
    const std::string& text = node.Scalar();
    if (text.empty() || text.find_first_not_of("0123456789") != std::string::npos) {
      config::fail(kComponent, source, field, "'" + text + "': expected one of " + join_axis_names() + " (or 0..5)");
    }
  }
  return yaml_int(node, source, field, 0, 5);
}

//! Names a field of the checked config in messages: "<source>: <field>" (source may be empty).
std::string where(const std::string& source, const std::string& field) {
  return source.empty() ? field : source + ": " + field;
}

void validate_at(const SpaceMouseConfig& c, const std::string& source) {
  const auto& names = spacemouse_component_names();
  config::check_positive(kComponent, where(source, "full_scale"), c.full_scale, kMaxFullScale, "counts");
  for (std::size_t i = 0; i < c.components.size(); ++i) {
    const SpaceMouseAxis& a = c.components[i];
    const std::string field = names[i];
    config::check_range(kComponent, where(source, field + ".axis"), a.axis, 0, 5, "(x, y, z, rx, ry, rz)");
    if (a.sign != 1.0 && a.sign != -1.0) {
      throw ConfigError(std::string(kComponent) + ": " + where(source, field + ".sign") + " = " +
                        config::format(a.sign) + ": expected 1 or -1");
    }
    config::check_range(kComponent, where(source, field + ".deadband"), a.deadband, 0.0, c.full_scale - 1.0,
                        "counts (below full_scale)");
    config::check_positive(kComponent, where(source, field + ".scale"), a.scale, kMaxScale,
                           i == 0 ? "m/s at full scale" : "rad/s at full scale");
    for (std::size_t j = 0; j < i; ++j) {
      if (c.components[j].axis == a.axis) {
        throw ConfigError(std::string(kComponent) + ": " + where(source, field + ".axis") + " = " +
                          kAxisNames[static_cast<std::size_t>(a.axis)] +
                          ": expected an axis no other component uses (" + names[j] + " uses it)");
      }
    }
  }
  config::check_positive(kComponent, where(source, "max_insertion_speed"), c.max_insertion_speed,
                         kControllerMaxInsertionSpeed, "m/s (the rcm_controller rejects faster v_u)");
  config::check_positive(kComponent, where(source, "max_angular_rate"), c.max_angular_rate, kControllerMaxAngularRate,
                         "rad/s (the rcm_controller rejects faster v_u)");
  config::check_range(kComponent, where(source, "hold_button"), c.hold_button, 0, kMaxButton, "");
  config::check_range(kComponent, where(source, "rcm_button"), c.rcm_button, 0, kMaxButton, "");
  if (c.rcm_button == c.hold_button) {
    throw ConfigError(std::string(kComponent) + ": " + where(source, "rcm_button") + " = " +
                      std::to_string(c.rcm_button) + ": expected a button other than hold_button");
  }
  config::check_positive(kComponent, where(source, "timeout"), static_cast<double>(c.timeout_us) * 1e-6, kMaxTimeout,
                         "s");
  config::check_range(kComponent, where(source, "decay"), static_cast<double>(c.decay_us) * 1e-6, 0.0, kMaxTimeout,
                      "s");
}

SpaceMouseConfig from_root(const YAML::Node& root, const std::string& source) {
  const auto& names = spacemouse_component_names();
  std::vector<std::string> keys = {
      "full_scale", "max_insertion_speed", "max_angular_rate", "hold_button", "rcm_button", "timeout", "decay"};
  keys.insert(keys.end(), names.begin(), names.end());
  config::reject_unknown_keys(root, keys, kComponent, source);

  SpaceMouseConfig c;
  c.full_scale = config::yaml_number(root["full_scale"], kComponent, source, "full_scale");
  for (std::size_t i = 0; i < names.size(); ++i) {
    const std::string field = names[i];
    const YAML::Node node = root[field];
    if (!node.IsMap()) config::fail(kComponent, source, field, "expected a map with axis, sign, deadband, scale");
    config::reject_unknown_keys(node, {"axis", "sign", "deadband", "scale"}, kComponent, source, field + ".");
    SpaceMouseAxis& a = c.components[i];
    a.axis = yaml_axis(node["axis"], source, field + ".axis");
    a.sign = config::yaml_number(node["sign"], kComponent, source, field + ".sign");
    a.deadband = config::yaml_number(node["deadband"], kComponent, source, field + ".deadband");
    a.scale = config::yaml_number(node["scale"], kComponent, source, field + ".scale");
  }
  c.max_insertion_speed = config::yaml_number(root["max_insertion_speed"], kComponent, source, "max_insertion_speed");
  c.max_angular_rate = config::yaml_number(root["max_angular_rate"], kComponent, source, "max_angular_rate");
  c.hold_button = yaml_int(root["hold_button"], source, "hold_button", 0, kMaxButton);
  c.rcm_button = yaml_int(root["rcm_button"], source, "rcm_button", 0, kMaxButton);
  c.timeout_us = config::to_us(config::yaml_number(root["timeout"], kComponent, source, "timeout"));
  c.decay_us = config::to_us(config::yaml_number(root["decay"], kComponent, source, "decay"));
  validate_at(c, source);
  return c;
}

}  // namespace

const std::array<const char*, 4>& spacemouse_component_names() {
  static const std::array<const char*, 4> names = {"insertion", "about_a", "about_o", "about_n"};
  return names;
}

SpaceMouseConfig parse_spacemouse_config(const std::string& text, const std::string& source) {
  return from_root(config::parse_yaml_map(text, kComponent, source, kExpectedDocument), source);
}

SpaceMouseConfig load_spacemouse_config(const std::string& path) {
  return from_root(config::load_yaml_map(path, kComponent, kExpectedDocument), path);
}

void validate(const SpaceMouseConfig& config) { validate_at(config, ""); }

SpaceMouseMapper::SpaceMouseMapper(const SpaceMouseConfig& config) : config_(config) { validate(config_); }

std::array<double, 4> SpaceMouseMapper::map(const std::array<int, 6>& counts) const {
  std::array<double, 4> out{};
  for (std::size_t i = 0; i < out.size(); ++i) {
    const SpaceMouseAxis& a = config_.components[i];
    const double c = counts[static_cast<std::size_t>(a.axis)];
    const double beyond = std::abs(c) - a.deadband;
    if (beyond <= 0.0) continue;
    // From 0 at the deadband's edge to 1 at full scale: no step where the deadband ends.
    const double fraction = std::min(1.0, beyond / (config_.full_scale - a.deadband));
    const double limit = i == 0 ? config_.max_insertion_speed : config_.max_angular_rate;
    out[i] = std::clamp(a.sign * std::copysign(fraction * a.scale, c), -limit, limit);
  }
  return out;
}

void SpaceMouseMapper::on_motion(const std::array<int, 6>& counts, int64_t now_us) {
  last_motion_us_ = now_us;
  value_ = map(counts);
  if (!armed_) {
    armed_ = value_ == std::array<double, 4>{};  // the cap at rest: from now on it moves the tool
    value_.fill(0.0);
  }
}

SpaceMouseAction SpaceMouseMapper::on_button(int number, bool press) {
  if (!press) return SpaceMouseAction::kNone;
  if (number == config_.hold_button) {
    reset();
    return SpaceMouseAction::kRequestHold;
  }
  if (number == config_.rcm_button) return SpaceMouseAction::kRequestRcm;
  return SpaceMouseAction::kNone;
}

void SpaceMouseMapper::reset() {
  value_.fill(0.0);
  armed_ = false;
}

std::array<double, 4> SpaceMouseMapper::v_u(int64_t now_us) const {
  const int64_t age = now_us - last_motion_us_;
  if (age <= config_.timeout_us) return value_;
  const int64_t past = age - config_.timeout_us;
  if (past >= config_.decay_us) return {};
  const double factor = 1.0 - static_cast<double>(past) / static_cast<double>(config_.decay_us);
  std::array<double, 4> out = value_;
  for (double& v : out) v *= factor;
  return out;
}

bool SpaceMouseMapper::active(int64_t now_us) const { return v_u(now_us) != std::array<double, 4>{}; }

}  // namespace trocar
