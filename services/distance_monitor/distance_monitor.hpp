#pragma once

// trocar-distance-monitor: on every joint state, the clearance of every link (capsule) to the
// incision ring (torus) and the joint-limit metric, published as clearance_t; and the safety
// verdict (OK / WARN / latched STOP with its cause and reason), published as safety_t at a fixed
// rate and at once on every change. A STOP is released only by a safety_command_t REQUEST_CLEAR
// received while no stop condition holds.

#include <cstdint>
#include <optional>
#include <string>

#include "trocar/arm_model.hpp"
#include "trocar/clearance.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/options.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Name distance_monitor uses in logs, heartbeats and safety_t.source.
inline constexpr const char* kDistanceMonitorService = "distance_monitor";

//! Thresholds, timeouts and channels of the monitor, in SI units.
struct DistanceMonitorConfig {
  double clearance_stop = 0.002;       //!< clearance below this latches a STOP [m]
  double clearance_warn = 0.005;       //!< clearance below this is a WARN [m]
  double joint_limit_tolerance = 0.0;  //!< a joint beyond a limit by more than this is a STOP [rad]
  double stale_timeout = 0.2;          //!< joint state older than this latches a STOP [s]
  //! Once joint commands were seen, silence this long latches a STOP (controller lost) [s].
  double command_stale_timeout = 0.2;
  //! Service whose heartbeat is watched; missing for 3 of its periods = controller lost.
  std::string controller_service = "rcm_controller";
  double safety_rate = 20.0;  //!< safety_t publish rate (also on every change) [Hz]
  double loop_rate = 100.0;   //!< rate of the timeout checks [Hz]
  //! Replay of a recording (lcm-logplayer): message utimes are the recording's, so their age is not
  //! checked (order still is); stale inputs are judged by arrival time as always. Analysis only.
  bool replay = false;
  //! Incision ring until an incision_t arrives; empty = none (no clearance until a message).
  std::optional<IncisionSpec> incision;
  std::string state_channel = "TROCAR_JOINT_STATE";              //!< joint_state_t input
  std::string command_channel = "TROCAR_JOINT_COMMAND";          //!< joint_command_t input
  std::string incision_channel = "TROCAR_INCISION";              //!< incision_t input
  std::string safety_command_channel = "TROCAR_SAFETY_COMMAND";  //!< safety_command_t input
  std::string heartbeat_channel = "TROCAR_HEARTBEAT";            //!< heartbeat_t in and out
  std::string clearance_channel = "TROCAR_CLEARANCE";            //!< clearance_t output
  std::string safety_channel = "TROCAR_SAFETY";                  //!< safety_t output

  //! Checks every value (finite, warn >= stop, timeouts and rates > 0, ring valid, channels set).
  //! @throw trocar::ConfigError naming the field, the value and what was expected.
  void validate() const;
  //! Names every empty channel options.channel_prefix + its default name.
  void apply_prefix(const service::ServiceOptions& options);
};

//! The monitor on LCM. Joint states are evaluated as they arrive (in the handler); tick() checks
//! the timeouts and publishes safety_t and the heartbeat when due.
class DistanceMonitor {
 public:
  //! Opens LCM (options.lcm_url) and subscribes the inputs; time from `clock`.
  //! @throw trocar::Error when the config or arm is invalid or LCM cannot be opened.
  DistanceMonitor(ArmModel arm, DistanceMonitorConfig config, const service::ServiceOptions& options,
                  const service::Clock& clock);

  //! Checks timeouts, publishes safety_t when due or changed, and the heartbeat when due.
  void tick();
  //! Runs at config.loop_rate until service::stop_requested(); returns the exit code (0).
  int run();
  //! Heartbeat state: "running; safety=<ok|warn|stop> cause=<c> states=<n> clears_refused=<n>
  //! rejected=<total> [<CHANNEL>.<reason>=<n> ...]".
  std::string status() const;

  //! The safety verdict as last published (or about to be).
  const safety_t& safety() const { return safety_; }
  //! The last clearance message published.
  const clearance_t& clearance() const { return clearance_msg_; }
  //! Joint states evaluated [count].
  int64_t states_evaluated() const { return states_; }
  //! REQUEST_CLEAR commands refused because a stop condition still held [count].
  int64_t clears_refused() const { return clears_refused_; }
  //! The ring in use, if any.
  const std::optional<Ring>& ring() const { return ring_; }
  //! The LCM node (publish, handle, counters).
  service::LcmNode& node() { return node_; }

 private:
  //! What holds right now, before latching.
  struct Condition {
    int8_t state = safety_t::STATE_OK;
    int8_t cause = safety_t::CAUSE_NONE;
    std::string reason;
  };

  service::Verdict on_state(const joint_state_t& msg);
  service::Verdict on_heartbeat(const heartbeat_t& msg);
  service::Verdict on_incision(const incision_t& msg);
  service::Verdict on_safety_command(const safety_command_t& msg);
  void evaluate(const joint_state_t& msg);
  Condition current_condition() const;
  void update(bool force_publish);
  void latch(int8_t cause, const std::string& reason);
  void publish_safety();

  const service::Clock& clock_;
  ArmModel arm_;
  DistanceMonitorConfig config_;
  Kinematics kin_;
  service::LcmNode node_;
  service::HeartbeatPublisher heartbeat_;
  std::optional<Ring> ring_;

  service::FreshnessGate state_gate_;
  service::FreshnessGate command_gate_;
  service::FreshnessGate incision_gate_;
  service::FreshnessGate safety_command_gate_;
  service::FreshnessGate controller_hb_gate_;

  // Latest evaluation of the joint state (conditions that depend on it).
  Condition state_condition_;
  int64_t start_time_ = 0;
  int64_t last_state_time_ = -1;     // monotonic receive time of the last accepted state [us]
  int64_t last_command_time_ = -1;   // monotonic receive time of the last accepted command [us]
  int64_t last_controller_hb_ = -1;  // monotonic receive time of the controller heartbeat [us]
  double controller_hb_period_ = 0.0;
  int64_t states_ = 0;
  int64_t clears_refused_ = 0;

  bool latched_ = false;
  int8_t latched_cause_ = safety_t::CAUSE_NONE;
  std::string latched_reason_;
  int64_t latched_utime_ = 0;

  safety_t safety_{};
  int64_t safety_seq_ = 0;
  int64_t last_safety_publish_ = 0;
  bool safety_published_ = false;
  int64_t safety_period_us_;
  clearance_t clearance_msg_{};
  int64_t clearance_seq_ = 0;
  JointVector q_;
  JointVector terms_;
  ArmFrames frames_{};
  ArmCapsules capsules_{};
  ArmClearance arm_clearance_{};
};

}  // namespace trocar
