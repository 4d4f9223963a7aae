#pragma once

// `trocar teleop --device spacemouse`: the mapping core. Six axes and buttons as spacenavd reports
// them (libspnav's x y z rx ry rz counts, button numbers) in, v_u out: per-axis deadband, scale and
// sign, a clamp below the controller's limits, a hold and an RCM button, and a timeout (spacenavd
// sends motion only while the cap moves, never "still", so a lost last event must not keep the
// tool moving). No LCM, no libspnav: teleop.cpp feeds it what spnav_poll_event() returned.

#include <array>
#include <cstdint>
#include <string>

namespace trocar {

//! The rcm_controller rejects a tool_motion_t faster than this (ControllerConfig::max_insertion_speed) [m/s].
inline constexpr double kControllerMaxInsertionSpeed = 0.05;
//! ... or turning faster than this (ControllerConfig::max_angular_rate) [rad/s].
inline constexpr double kControllerMaxAngularRate = 1.0;

//! One v_u component driven by one device axis.
struct SpaceMouseAxis {
  int axis = 0;           //!< device axis 0..5 = x, y, z, rx, ry, rz (libspnav's order)
  double sign = 1.0;      //!< +1 or -1: which way of the cap is positive
  double deadband = 0.0;  //!< |counts| up to this give 0; above it the output rises from 0 [counts]
  double scale = 0.0;     //!< output at full deflection [m/s for insertion, rad/s for rotations]
};

//! The mapping, as config/teleop/spacemouse.yaml gives it.
struct SpaceMouseConfig {
  double full_scale = 350.0;  //!< |counts| at full deflection (spacenavd's default range) [counts]
  //! v_u[0] insertion along a_t, v_u[1..3] rotation about a_t, o_t, n_t.
  std::array<SpaceMouseAxis, 4> components{};
  double max_insertion_speed = 0.01;  //!< |v_u[0]| clamp, at most kControllerMaxInsertionSpeed [m/s]
  double max_angular_rate = 0.3;      //!< |v_u[1..3]| clamp, at most kControllerMaxAngularRate [rad/s]
  int hold_button = 0;                //!< pressing it requests HOLD and zeroes v_u
  int rcm_button = 1;                 //!< pressing it requests RCM
  int64_t timeout_us = 250'000;       //!< v_u held this long after the last motion event [us]
  int64_t decay_us = 100'000;         //!< ... then falls linearly to 0 over this [us] (0 = at once)
};

//! The names of the v_u components in config files and messages: insertion, about_a, about_o, about_n.
const std::array<const char*, 4>& spacemouse_component_names();

//! Parses and validates the YAML text `text` (from `source`, for messages).
//! @throw trocar::ConfigError naming the field, its value and what was expected.
SpaceMouseConfig parse_spacemouse_config(const std::string& text, const std::string& source);
//! As parse_spacemouse_config(), from the file `path`.
SpaceMouseConfig load_spacemouse_config(const std::string& path);
//! @throw trocar::ConfigError for the first field out of range (as the parser checks them).
void validate(const SpaceMouseConfig& config);

//! What an event asks for.
enum class SpaceMouseAction {
  kNone,         //!< motion (or an unmapped / released button)
  kRequestHold,  //!< the hold button went down
  kRequestRcm,   //!< the RCM button went down
};

//! The mapping state. After the hold button or a reconnect v_u stays 0 until the cap has been seen
//! at rest (every mapped axis inside its deadband): a cap held deflected does not move the tool.
class SpaceMouseMapper {
 public:
  //! @throw trocar::ConfigError as validate().
  explicit SpaceMouseMapper(const SpaceMouseConfig& config);

  //! A motion event: `counts` x y z rx ry rz, received at `now_us` (monotonic) [us].
  void on_motion(const std::array<int, 6>& counts, int64_t now_us);
  //! A button event: button `number` pressed (`press`) or released.
  SpaceMouseAction on_button(int number, bool press);
  //! The daemon went away (or came back): v_u to 0 until the cap is seen at rest again.
  void reset();

  //! v_u at `now_us` [us]: [insertion m/s, ω about a_t, o_t, n_t rad/s], decayed after the timeout.
  std::array<double, 4> v_u(int64_t now_us) const;
  //! True when some component of v_u(now_us) is not 0.
  bool active(int64_t now_us) const;
  //! False after hold / reset() until the cap was seen at rest.
  bool armed() const { return armed_; }

  //! The mapping of `counts` alone (deadband, scale, sign, clamp), no timeout or arming.
  std::array<double, 4> map(const std::array<int, 6>& counts) const;

 private:
  SpaceMouseConfig config_;
  std::array<double, 4> value_{};
  int64_t last_motion_us_ = 0;
  bool armed_ = false;  // the device's first event must be a rest too: teleop may start mid-push
};

}  // namespace trocar
