#pragma once

// trocar-bridge: joint commands on LCM -> calibrated servo pulses over the serial protocol
// (docs/bridge_protocol.md) -> joint state from the pulses the firmware reports applying. The class
// holds all the logic; main.cpp only parses flags. Tests drive it with memq://, a ManualClock and a
// fake Transport: publish into node(), call node().handle_pending(), service_link(), tick().

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "calibration.hpp"
#include "transport.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/bridge/protocol.hpp"
#include "trocar/bridge_status_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/options.hpp"
#include "trocar/service/validation.hpp"

namespace trocar::bridge {

//! Name trocar-bridge uses in logs and heartbeats.
inline constexpr const char* kBridgeService = "bridge";

//! Settings of the bridge, SI units unless the name says otherwise.
struct BridgeConfig {
  double rate = 50.0;                 //!< command (servo) rate, (0, 200] [Hz]
  double command_timeout = 0.1;       //!< commands older than this are not forwarded [s]
  double limit_tolerance = 1e-6;      //!< joint commands this far past an arm limit are still mapped [rad]
  bool require_safety = true;         //!< forward only while a fresh safety_t says not STOP
  double safety_timeout = 0.5;        //!< a safety_t older than this counts as missing [s]
  std::string safety_source = "distance_monitor";  //!< only safety_t from this source are obeyed
  bool auto_arm = false;              //!< arm at the first connection if the firmware is at power-up
  double arm_request_window = 2.0;    //!< a REQUEST_CLEAR arms if safety allows within this [s]
  std::vector<double> initial;        //!< first pose after arming a firmware with no pulses; empty = mid-range [rad]
  double connect_timeout = 3.0;       //!< ping this long for a pong before reopening [s]
  double link_timeout = 0.5;          //!< connected and no valid frame for this long -> link lost [s]
  double reconnect_min = 0.1;         //!< first reconnect delay, doubled per failure [s]
  double reconnect_max = 2.0;         //!< largest reconnect delay [s]
  double status_rate = 1.0;           //!< bridge_status_t rate (also sent on every link change) [Hz]
  std::uint32_t slew_us_per_s = wire::kDefaultSlewUsPerS;  //!< firmware slew limit [µs/s]
  std::uint16_t watchdog_ms = wire::kDefaultWatchdogMs;    //!< firmware watchdog [ms]
  std::string command_channel = "TROCAR_JOINT_COMMAND";       //!< joint_command_t input
  std::string safety_channel = "TROCAR_SAFETY";               //!< safety_t input
  std::string safety_command_channel = "TROCAR_SAFETY_COMMAND";  //!< safety_command_t input (re-arm)
  std::string state_channel = "TROCAR_JOINT_STATE";           //!< joint_state_t output
  std::string status_channel = "TROCAR_BRIDGE_STATUS";        //!< bridge_status_t output
  std::string heartbeat_channel = "TROCAR_HEARTBEAT";         //!< heartbeat_t output

  //! Checks every value (and `initial` against `arm` and the calibration).
  //! @throw trocar::ConfigError naming the field, the value and the expectation.
  void validate(const ArmModel& arm, const Calibration& calibration) const;
  //! Names every channel options.channel_prefix + its default.
  void apply_prefix(const service::ServiceOptions& options);
};

//! State of the serial link.
enum class LinkState {
  kDisconnected,  //!< port closed; reopened after the backoff delay
  kConnecting,    //!< port open, pinging until a pong, then configuring
  kConnected,     //!< frames flow both ways
};

//! Why the bridge is not forwarding commands right now.
enum class Forwarding {
  kForwarding,     //!< the latest command goes out every tick
  kNoLink,         //!< link not connected
  kNotArmed,       //!< this bridge has not armed the firmware (start-up, FAULT, reconnect, stop)
  kSafetyStop,     //!< safety_t STOP
  kSafetyMissing,  //!< no fresh safety_t (require_safety)
  kNoCommand,      //!< armed, no command yet or the last one is stale: hold
};

//! Short names: "disconnected", "connecting", "connected".
const char* to_string(LinkState state);
//! Short names: "forwarding", "no_link", "not_armed", "safety_stop", "safety_missing", "no_command".
const char* to_string(Forwarding forwarding);

//! The bridge. Never throws after construction; tick() and service_link() allocate nothing once the
//! messages have been sized (the heartbeat text aside, built only when due).
class Bridge {
 public:
  //! Opens LCM, subscribes the three inputs. The transport is opened by tick().
  //! @throw trocar::Error when the config does not validate or LCM cannot be opened.
  Bridge(ArmModel arm, Calibration calibration, BridgeConfig config, std::unique_ptr<Transport> transport,
         const service::ServiceOptions& options, const service::Clock& clock);
  ~Bridge();
  Bridge(const Bridge&) = delete;
  Bridge& operator=(const Bridge&) = delete;

  //! Reads every byte pending on the transport and handles the frames; detects a hang-up.
  void service_link();
  //! One servo period: link state machine, arming, one packet to the firmware, bridge status (when
  //! due or changed), heartbeat (when due).
  void tick();
  //! Runs at config.rate until service::stop_requested(), waking also on LCM and serial input;
  //! disarms the firmware on the way out (pulses held). Returns the exit code (0).
  int run();
  //! Heartbeat text: "running; link=.. firmware=.. forwarding=.. ... rejected=..".
  std::string describe() const;

  //! The LCM node (publish, handle, counters).
  service::LcmNode& node() { return node_; }
  //! Link state.
  LinkState link_state() const { return link_; }
  //! Why commands are (not) forwarded, as of the last tick.
  Forwarding forwarding() const { return forwarding_; }
  //! True while this bridge armed the firmware and the firmware reports ARMED.
  bool armed() const { return armed_; }
  //! Firmware state from the last status.
  wire::ArmState firmware_state() const { return fw_state_; }
  //! The last pulses sent in a command [µs].
  const Pulses& last_sent() const { return sent_pulses_; }
  //! The bridge status with the counters as of now (utime and seq of the last published one).
  bridge_status_t status() const;
  //! Commands forwarded to the firmware [count].
  int64_t commands_forwarded() const { return forwarded_; }
  //! Commands whose pulses fell outside [min_us, max_us] [count].
  int64_t commands_out_of_range() const { return out_of_range_; }
  //! Times an arm packet was sent [count].
  int64_t arm_attempts() const { return arm_attempts_; }
  //! The calibration in use.
  const Calibration& calibration() const { return calibration_; }

 private:
  service::Verdict on_command(const joint_command_t& msg);
  service::Verdict on_safety(const safety_t& msg);
  service::Verdict on_safety_command(const safety_command_t& msg);
  void on_packet(const wire::Packet& packet);
  void on_status(const wire::StatusBody& s, int64_t now);
  void send(const wire::Packet& packet);
  void lose_link(const char* why);
  void set_link(LinkState state);
  void tick_disconnected(int64_t now);
  void tick_connecting(int64_t now);
  void tick_connected(int64_t now);
  bool safety_allows(int64_t now) const;
  void publish_status();
  void fill_counters(bridge_status_t& msg) const;
  void publish_state(const wire::StatusBody& s);

  const service::Clock& clock_;
  ArmModel arm_;
  Calibration calibration_;
  BridgeConfig config_;
  std::unique_ptr<Transport> transport_;
  service::LcmNode node_;
  service::HeartbeatPublisher heartbeat_;
  wire::FrameAccumulator accumulator_;
  EncodedFrame frame_;
  std::array<std::uint8_t, 512> rx_{};

  // link
  LinkState link_ = LinkState::kDisconnected;
  int64_t next_attempt_ = 0;
  double backoff_s_ = 0.0;
  int64_t connect_started_ = 0;
  int64_t last_ping_ = 0;
  std::uint32_t ping_token_ = 0;
  bool configured_ = false;
  std::uint16_t config_seq_ = 0;
  int64_t last_rx_ = 0;
  bool ever_connected_ = false;
  bool first_connection_ = true;
  std::string last_error_;
  int64_t opens_ = 0;

  // firmware
  std::uint16_t seq_ = 0;
  wire::ArmState fw_state_ = wire::ArmState::kDisarmed;
  bool fw_outputs_active_ = false;
  bool have_fw_status_ = false;
  bool armed_ = false;
  bool arm_sent_ = false;
  std::uint16_t arm_seq_ = 0;
  int64_t arm_pending_until_ = -1;
  bool auto_arming_ = false;  // the pending arm is --auto-arm's (needs no safety verdict, only no STOP)
  bool disarm_on_stop_sent_ = false;
  int64_t arm_attempts_ = 0;
  wire::StatusBody last_fw_counters_{};
  bool have_fw_counters_ = false;

  // inputs
  Pulses target_pulses_{};
  bool have_command_ = false;
  int64_t command_rx_ = 0;
  int64_t command_seq_ = -1;
  int64_t applied_command_seq_ = -1;
  service::FreshnessGate command_gate_;
  service::FreshnessGate safety_gate_;
  service::FreshnessGate safety_command_gate_;
  bool have_safety_ = false;
  std::int8_t safety_state_ = safety_t::STATE_OK;
  int64_t safety_rx_ = 0;
  Pulses initial_pulses_{};

  // output
  Forwarding forwarding_ = Forwarding::kNoLink;
  Pulses sent_pulses_{};
  int64_t forwarded_ = 0;
  int64_t out_of_range_ = 0;
  int64_t ticks_ = 0;
  int status_every_ = 1;
  std::uint16_t rtt_seq_ = 0;
  int64_t rtt_sent_ = -1;
  int64_t last_status_pub_ = 0;
  bool status_dirty_ = true;
  bridge_status_t status_msg_{};
  joint_state_t state_msg_{};
  std::array<double, wire::kChannelCount> prev_q_{};
  std::uint32_t prev_uptime_ms_ = 0;
  bool have_prev_q_ = false;
  int64_t host_rx_framing_ = 0;
  int64_t host_rx_crc_ = 0;
  int64_t fw_crc_ = 0, fw_framing_ = 0, fw_dropped_ = 0, fw_late_ = 0, fw_trips_ = 0;
  int64_t unused_frames_ = 0;
  int64_t overruns_ = 0;
};

}  // namespace trocar::bridge
