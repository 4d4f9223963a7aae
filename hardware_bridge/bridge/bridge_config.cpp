// BridgeConfig checks and the names of the bridge's states (bridge_core.hpp).
#include <algorithm>
#include <array>
#include <cmath>

#include "bridge_core.hpp"
#include "trocar/config_value.hpp"
#include "trocar/error.hpp"

namespace trocar::bridge {
namespace {

constexpr const char* kComponent = "bridge";

[[noreturn]] void fail(const std::string& field, double value, const std::string& expected) {
  throw ConfigError(std::string(kComponent) + ": " + field + " = " + config::format(value) + ": expected " + expected);
}

}  // namespace

// Names in the order the enums declare their values (from 0).
constexpr std::array<const char*, 3> kLinkNames = {"disconnected", "connecting", "connected"};
constexpr std::array<const char*, 7> kForwardingNames = {"forwarding",     "no_link",    "not_armed", "safety_stop",
                                                         "safety_missing", "no_command", "start_pose"};

const char* to_string(LinkState state) {
  const auto i = static_cast<std::size_t>(state);
  return i < kLinkNames.size() ? kLinkNames[i] : "unknown";
}

const char* to_string(Forwarding forwarding) {
  const auto i = static_cast<std::size_t>(forwarding);
  return i < kForwardingNames.size() ? kForwardingNames[i] : "unknown";
}

std::array<double, wire::kChannelCount> joint_slew_us_per_s(const ArmModel& arm, const Calibration& calibration) {
  std::array<double, wire::kChannelCount> slew{};
  for (std::size_t i = 0; i < slew.size() && i < arm.joints.size(); ++i) {
    slew[i] = arm.joints[i].max_velocity * calibration.joints[i].us_per_rad;
  }
  return slew;
}

// --- configuration -------------------------------------------------------------------------------

void BridgeConfig::validate(const ArmModel& arm, const Calibration& calibration) const {
  if (arm.dof() != wire::kChannelCount) {
    throw ConfigError("bridge: arm " + arm.name + " has " + std::to_string(arm.dof()) +
                      " joints: expected 6 (one per firmware servo channel)");
  }
  if (!calibration.arm.empty() && calibration.arm != arm.name) {
    throw ConfigError("bridge: calibration " + calibration.source + " is for arm '" + calibration.arm +
                      "': expected '" + arm.name + "' (the --arm model)");
  }
  config::check_positive(kComponent, "rate", rate, 200.0, "Hz");
  config::check_positive(kComponent, "command_timeout", command_timeout, 10.0, "s");
  config::check_range(kComponent, "limit_tolerance", limit_tolerance, 0.0, 0.1, "rad");
  config::check_positive(kComponent, "safety_timeout", safety_timeout, 60.0, "s");
  config::check_positive(kComponent, "arm_request_window", arm_request_window, 60.0, "s");
  config::check_positive(kComponent, "connect_timeout", connect_timeout, 60.0, "s");
  config::check_positive(kComponent, "link_timeout", link_timeout, 60.0, "s");
  config::check_positive(kComponent, "reconnect_min", reconnect_min, 60.0, "s");
  config::check_positive(kComponent, "reconnect_max", reconnect_max, 600.0, "s");
  if (reconnect_max < reconnect_min)
    fail("reconnect_max", reconnect_max, ">= reconnect_min " + config::format(reconnect_min) + " s");
  config::check_positive(kComponent, "status_rate", status_rate, 100.0, "Hz");
  const auto slew = joint_slew_us_per_s(arm, calibration);
  for (std::size_t i = 0; i < slew.size(); ++i) {
    if (!std::isfinite(slew[i]) || slew[i] <= 0.0) {
      fail("joint " + std::to_string(i + 1) + " max_velocity x us_per_rad", slew[i],
           "> 0 us/s (the arm's max_velocity and the calibration's us_per_rad set the ramp)");
    }
  }
  const double fastest_joint = std::ceil(*std::max_element(slew.begin(), slew.end()));
  if (slew_us_per_s != 0) {
    config::check_range(kComponent, "slew_us_per_s", slew_us_per_s, wire::kSlewMinUsPerS,
                        std::min<double>(wire::kSlewMaxUsPerS, fastest_joint),
                        "us/s (firmware range, and at most the fastest joint's max_velocity x us_per_rad; 0 = that)");
  }
  config::check_range(kComponent, "watchdog_ms", watchdog_ms, wire::kWatchdogMinMs, wire::kWatchdogMaxMs, "ms");
  if (1000.0 / rate >= watchdog_ms) {
    fail("rate", rate,
         "a command period (" + config::format(1000.0 / rate) + " ms) shorter than the firmware watchdog " +
             std::to_string(watchdog_ms) + " ms");
  }
  if (!initial.empty()) {
    if (initial.size() != wire::kChannelCount) fail("initial count", static_cast<double>(initial.size()), "6 values");
    Pulses p{};
    int bad = -1;
    double pulse = 0.0;
    if (calibration.to_pulses(initial.data(), p, &bad, &pulse) != MapStatus::kOk) {
      fail("initial[" + std::to_string(bad) + "]", initial[static_cast<std::size_t>(bad)],
           "an angle whose pulse (" + config::format(pulse) + " us) is inside the calibration's [min_us, max_us]");
    }
  }
  for (const std::string* c : {&command_channel, &safety_channel, &safety_command_channel, &state_channel,
                               &status_channel, &heartbeat_channel}) {
    if (c->empty()) throw ConfigError("bridge: a channel name is empty: expected a name");
  }
}

}  // namespace trocar::bridge
