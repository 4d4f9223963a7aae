#pragma once

// The pure core of `trocar view` and `trocar log view` (docs/view.md): decoded, validated messages
// with their receive time in, the page's JSON out. No LCM, no sockets, no clock: the live node
// (view_server.hpp) feeds it from the bus and the replay writer (replay.hpp) from a recording, so
// the page draws the same thing from both.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "trocar/arm_model_t.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/hands_on_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/tissue_t.hpp"

namespace trocar::view {

//! What the page is sent, and how often.
struct ViewConfig {
  double update_rate = 50.0;  //!< most updates per second sent to the page; the latest state wins [Hz]
};

//! The latest of everything the page draws, and its JSON. Not thread-safe: the node holds a mutex.
class ViewState {
 public:
  //! @throw ConfigError when update_rate is not in (0, 1000] Hz.
  explicit ViewState(ViewConfig config = {});

  //! The arm's announced model (TROCAR_ARM_MODEL); a different model bumps model_version().
  service::Verdict on_arm_model(const arm_model_t& msg, int64_t now);
  //! Joint state: 1..MAX_JOINTS finite positions; their number must match the model once known.
  service::Verdict on_joint_state(const joint_state_t& msg, int64_t now);
  //! Ring pose and size (TROCAR_INCISION).
  service::Verdict on_incision(const incision_t& msg, int64_t now);
  //! Controller mode, x_c, tip, incision point, stop latch (TROCAR_RCM_STATUS).
  service::Verdict on_rcm_status(const rcm_status_t& msg, int64_t now);
  //! Closest points arm–ring and the clearance (TROCAR_CLEARANCE).
  service::Verdict on_clearance(const clearance_t& msg, int64_t now);
  //! The monitor's verdict (TROCAR_SAFETY).
  service::Verdict on_safety(const safety_t& msg, int64_t now);
  //! The scenario step (TROCAR_SCENARIO_STATUS).
  service::Verdict on_scenario_status(const scenario_status_t& msg, int64_t now);
  //! The incision wall's lateral force on the tool (TROCAR_TISSUE).
  service::Verdict on_tissue(const tissue_t& msg, int64_t now);
  //! Hands-on state: F_u (TROCAR_HANDS_ON).
  service::Verdict on_hands_on(const hands_on_t& msg, int64_t now);

  //! +1 whenever the announced model changes; 0 before the first one.
  int64_t model_version() const { return model_version_; }
  //! +1 on every accepted message.
  int64_t version() const { return version_; }
  //! {"type":"model", "version", "arm": {...}} of the announced model; "arm": null before one.
  std::string model_json() const;
  //! {"type":"update", "t", "js", "ring", "rcm", "clearance", "safety", "step", "wall", "hands_on"}:
  //! the latest of each (null when none yet); t = seconds since the first message at time `now`.
  std::string update_json(int64_t now) const;
  //! The update to send at `now` [us], or nothing when nothing changed since the last one taken
  //! or the last one is less than 1/update_rate old.
  std::optional<std::string> take_update(int64_t now);
  //! Updates taken so far, and those skipped for the rate limit [count].
  int64_t updates_taken() const { return taken_; }

  //! The step the scenario was in, -1 before any (for replay step marks).
  int step_index() const { return has_step_ ? step_.step_index : -1; }

 private:
  void touch(int64_t now);
  //! Stores `msg` in `slot` when `verdict` accepts it.
  template <typename T>
  service::Verdict keep(const T& msg, service::Verdict verdict, T& slot, bool& has, int64_t now);

  ViewConfig config_;
  int64_t period_ = 0;  // [us]
  int64_t first_ = -1;  // receive time of the first message [us]
  int64_t version_ = 0;
  int64_t model_version_ = 0;
  int64_t taken_version_ = 0;
  int64_t last_taken_ = 0;
  int64_t taken_ = 0;
  bool has_model_ = false, has_js_ = false, has_ring_ = false, has_rcm_ = false, has_clearance_ = false;
  bool has_safety_ = false, has_step_ = false, has_tissue_ = false, has_hands_on_ = false;
  arm_model_t model_{};
  joint_state_t js_{};
  int64_t js_time_ = 0;  // receive time of js_ [us]
  incision_t ring_{};
  rcm_status_t rcm_{};
  clearance_t clearance_{};
  safety_t safety_{};
  scenario_status_t step_{};
  tissue_t tissue_{};
  hands_on_t hands_on_{};
};

//! "HOLD", "TRACK", "RCM", "HANDS_ON" or the number.
std::string mode_text(int mode);
//! "OK", "WARN", "STOP" or the number.
std::string safety_text(int state);

}  // namespace trocar::view
