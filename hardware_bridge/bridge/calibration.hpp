#pragma once

// Joint angle <-> servo pulse width, per joint, for the host bridge (config/calibration/*.yaml,
// docs/hardware.md "Calibration"). Pure functions of the loaded numbers: no I/O after loading, no
// allocation, no exceptions in map/unmap.

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "trocar/bridge/protocol.hpp"

namespace trocar::bridge {

//! Calibration of one servo channel: pulse = zero_us + direction * us_per_rad * q.
struct JointCalibration {
  double zero_us = 1500.0;     //!< pulse width at joint angle 0 [µs]
  int direction = 1;           //!< +1: pulse grows with the angle, -1: shrinks [-]
  double us_per_rad = 1000.0 / 3.14159265358979323846;  //!< pulse change per radian [µs/rad]
  std::uint16_t min_us = 1000;  //!< smallest pulse this joint may receive [µs]
  std::uint16_t max_us = 2000;  //!< largest pulse this joint may receive [µs]
};

//! Result of mapping one joint vector to pulses.
enum class MapStatus {
  kOk,          //!< every pulse within [min_us, max_us]
  kNonFinite,   //!< an angle is NaN or infinite
  kOutOfRange,  //!< a pulse falls outside [min_us, max_us] (rejected, never clamped)
};

//! The calibration of the six channels of one arm.
struct Calibration {
  std::string arm;     //!< arm model name the file was made for, e.g. "lab_arm"
  std::string source;  //!< file it was loaded from, for messages
  std::array<JointCalibration, wire::kChannelCount> joints{};  //!< joints 1..6

  //! Maps joint angles [rad] to pulse widths [µs], rounded to the nearest µs. On kOutOfRange
  //! `bad_joint` (0-based) and `bad_pulse` [µs, unrounded] name the first offending joint.
  MapStatus to_pulses(const double* q, Pulses& out, int* bad_joint = nullptr,
                      double* bad_pulse = nullptr) const;
  //! Inverse mapping of one channel: the angle whose pulse is `pulse_us` [rad].
  double to_angle(int joint, double pulse_us) const;
  //! The firmware configuration for these limits: pulse_min/max from min_us/max_us, the other
  //! fields from `base` (slew, watchdog, late).
  wire::ConfigBody firmware_config(const wire::ConfigBody& base) const;

  //! Checks every joint: direction ±1, us_per_rad finite > 0, 500 <= min_us < max_us <= 2500,
  //! zero_us finite.
  //! @throw trocar::ConfigError naming the source, the joint, the field, the value and the expectation.
  void validate() const;
};

//! Loads a calibration YAML file (format in docs/hardware.md): `arm`, `units: {angle: rad|deg}`,
//! optional `description`, and `joints`: six maps with zero_us, direction, one of us_per_rad /
//! us_per_deg, min_us, max_us (and an optional `name`). Unknown keys are rejected.
//! @throw trocar::ConfigError naming the file, the field, the value and the expectation.
Calibration load_calibration(const std::string& path);

//! Parses calibration YAML text; `source` names it in messages.
//! @throw trocar::ConfigError naming the source, the field, the value and the expectation.
Calibration parse_calibration(const std::string& yaml_text, const std::string& source);

//! The YAML text of `calibration` (what `trocar calibrate` writes); parse_calibration() reads it back.
std::string format_calibration(const Calibration& calibration, const std::string& description);

}  // namespace trocar::bridge
