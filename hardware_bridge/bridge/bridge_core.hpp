#pragma once

// BridgeCore: every decision of trocar-bridge, with no I/O. Decoded inputs go in with the
// receiver's monotonic receive time (joint commands, safety verdicts, operator safety commands,
// firmware frames, the outcome of opening the port); what to do comes out in a BridgeOutput
// (packets for the firmware, open/close the port, publish joint state or bridge status, log lines).
// No LCM, no logging, no clock: the node (Bridge, bridge.hpp) owns those.
//
// Arming follows the one stop latch (service::SafetyLatch, follower role): a monitor STOP, an
// operator's REQUEST_STOP, a silent or restarted monitor, a firmware FAULT or reset and a lost link
// latch and disarm the firmware (pulses held); only a monitor verdict naming a clear this bridge
// received after latching releases it, and then the bridge arms. A firmware that reports ARMED
// while the latch is set or this bridge did not arm it is disarmed again until it reports otherwise.
// The firmware is armed only after it acknowledged this bridge's configuration since its power-up:
// a reset seen on an open port (pulses gone, clock gone back) or a refused configuration sends the
// link back to connecting. Motion only ramps: every command moves each pulse by at most the joint's
// max_velocity x us_per_rad, from the pulses the firmware reports applying whenever motion starts
// or resumes.

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "calibration.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/bridge/protocol.hpp"
#include "trocar/bridge_status_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/service/validation.hpp"

namespace trocar::bridge {

//! Settings of the bridge, SI units unless the name says otherwise.
struct BridgeConfig {
  double rate = 50.0;                              //!< command (servo) rate, (0, 200] [Hz]
  double command_timeout = 0.1;                    //!< commands older than this are not forwarded [s]
  double limit_tolerance = 1e-6;                   //!< joint commands this far past an arm limit are still mapped [rad]
  bool require_safety = true;                      //!< forward only while a fresh safety_t from the monitor allows it
  double safety_timeout = 0.5;                     //!< a monitor silent this long is lost (a latched stop) [s]
  std::string safety_source = "distance_monitor";  //!< only safety_t from this source are obeyed
  bool auto_arm = false;  //!< arm at the first connection if the firmware is at power-up (pseudo-terminals only)
  double arm_request_window = 2.0;  //!< after a release, arm if the link and safety allow within this [s]
  std::vector<double> initial;      //!< first pose after arming a firmware with no pulses; empty = mid-range [rad]
  double connect_timeout = 3.0;     //!< ping this long for a pong before reopening [s]
  double link_timeout = 0.5;        //!< connected and no valid frame for this long -> link lost [s]
  double reconnect_min = 0.1;       //!< first reconnect delay, doubled per failure [s]
  double reconnect_max = 2.0;       //!< largest reconnect delay [s]
  double status_rate = 1.0;         //!< bridge_status_t rate (also sent on every change) [Hz]
  //! Firmware slew limit, the backstop below the bridge's per-joint ramp; 0 = the fastest joint's
  //! max_velocity x us_per_rad, and never more than that [µs/s].
  std::uint32_t slew_us_per_s = 0;
  std::uint16_t watchdog_ms = wire::kDefaultWatchdogMs;          //!< firmware watchdog [ms]
  std::string command_channel = channel::kJointCommand;          //!< joint_command_t input
  std::string safety_channel = channel::kSafety;                 //!< safety_t input
  std::string safety_command_channel = channel::kSafetyCommand;  //!< safety_command_t input
  std::string state_channel = channel::kJointState;              //!< joint_state_t output
  std::string status_channel = channel::kBridgeStatus;           //!< bridge_status_t output
  std::string arm_model_channel = channel::kArmModel;             //!< arm_model_t output, at start and 1 Hz
  std::string heartbeat_channel = channel::kHeartbeat;           //!< heartbeat_t output

  //! Checks every value (and `initial` against `arm` and the calibration).
  //! @throw trocar::ConfigError naming the field, the value and the expectation.
  void validate(const ArmModel& arm, const Calibration& calibration) const;
};

//! Speed limit of every servo channel in pulse terms: max_velocity x us_per_rad [µs/s].
std::array<double, wire::kChannelCount> joint_slew_us_per_s(const ArmModel& arm, const Calibration& calibration);

//! State of the serial link.
enum class LinkState {
  kDisconnected,  //!< port closed; reopened after the backoff delay
  kConnecting,    //!< port open, pinging until a pong, then configuring
  kConnected,     //!< frames flow both ways
};

//! Why the bridge is not forwarding commands right now.
enum class Forwarding {
  kForwarding,     //!< the latest command goes out every tick, ramped
  kNoLink,         //!< link not connected
  kNotArmed,       //!< this bridge has not armed the firmware (latched stop, FAULT, reconnect)
  kSafetyStop,     //!< a stop is latched (the firmware is being disarmed)
  kSafetyMissing,  //!< the monitor does not allow motion yet (no verdict, stale input)
  kNoCommand,      //!< armed, no command yet or the last one is stale: hold
  kStartPose,      //!< armed, the firmware had no pulses: the start pose goes out (set directly)
};

//! Short names: "disconnected", "connecting", "connected".
const char* to_string(LinkState state);
//! Short names: "forwarding", "no_link", "not_armed", "safety_stop", "safety_missing",
//! "no_command", "start_pose".
const char* to_string(Forwarding forwarding);

//! Severity of a BridgeEvent.
enum class EventLevel : std::int8_t { kDebug, kInfo, kWarn, kError };

//! A line for the node's log.
struct BridgeEvent {
  static constexpr std::size_t kTextSize = 240;  //!< longest text kept, NUL included [bytes]
  EventLevel level = EventLevel::kInfo;          //!< severity
  std::array<char, kTextSize> text{};            //!< NUL-terminated message
};

//! What the node must do after a call into the core (BridgeCore::take_output()), in this order:
//! log, close or open the port, write the flush byte and the packets, publish.
struct BridgeOutput {
  static constexpr std::size_t kMaxPackets = 4;  //!< packets one call can queue [-]
  static constexpr std::size_t kMaxEvents = 6;   //!< log lines one call can queue [-]

  std::array<BridgeEvent, kMaxEvents> events{};  //!< log lines, oldest first
  std::size_t event_count = 0;                   //!< valid entries of events
  bool close_port = false;                       //!< the link was lost: close the transport (nothing is sent)
  bool open_port = false;  //!< open the transport now, then call on_port_opened()/on_port_failed()
  bool flush = false;      //!< write one 0x00 before the packets (ends a half frame at the firmware)
  std::array<wire::Packet, kMaxPackets> packets{};  //!< packets to write, in order, seq set
  std::size_t packet_count = 0;                     //!< valid entries of packets
  bool publish_state = false;                       //!< fill_state() and publish joint_state_t
  bool publish_status = false;                      //!< fill_status() and publish bridge_status_t

  //! True when there is nothing to do.
  bool empty() const {
    return event_count == 0 && !close_port && !open_port && !flush && packet_count == 0 && !publish_state &&
           !publish_status;
  }
};

//! The bridge's decisions. Never throws after construction; nothing allocates after construction
//! except fill_status() when the port name grows.
class BridgeCore {
 public:
  //! Validates the calibration and the config against the arm; starts at monotonic `start` [us]
  //! with the stop latched unless config.auto_arm (nothing else arms before a release).
  //! @throw trocar::ConfigError when they do not validate.
  BridgeCore(ArmModel arm, Calibration calibration, BridgeConfig config, int64_t start);

  // --- LCM inputs: validated here; `now` monotonic receive time, `now_wall` the receiver's wall
  // clock for the sender's utime [us] ---------------------------------------------------------

  //! A joint command: checked against the arm, fresh and in order, mapped to pulses (never clamped).
  service::Verdict on_command(const joint_command_t& msg, int64_t now, int64_t now_wall);
  //! A monitor verdict (only from config.safety_source): feeds the latch; a STOP disarms at once.
  service::Verdict on_safety(const safety_t& msg, int64_t now, int64_t now_wall);
  //! An operator's safety command, at most service::kSafetyCommandMaxAge old: REQUEST_STOP latches
  //! and disarms at once; REQUEST_CLEAR is remembered until the monitor names it.
  service::Verdict on_safety_command(const safety_command_t& msg, int64_t now, int64_t now_wall);
  //! A second live writer, or a new one, on the command or safety channel (`what` names channel and
  //! writers): a latched stop (CAUSE_WRITER), the firmware disarmed, until an accepted clear.
  void on_writer_fault(const char* what, int64_t now);

  // --- serial link ----------------------------------------------------------------------------

  //! The port `port` was opened (after output.open_port) at `now` [us]; `pseudo_terminal` when it is
  //! one (the simulated firmware's: the only kind --auto-arm may arm).
  void on_port_opened(const std::string& port, bool pseudo_terminal, int64_t now);
  //! Opening failed with `error` (names the port) at `now` [us]; retried after the backoff.
  void on_port_failed(const std::string& error, int64_t now);
  //! One frame from the firmware at `now` [us]: kOk with its packet, or why it was dropped.
  void on_frame(wire::Status status, const wire::Packet& packet, int64_t now);
  //! The port hung up or a write failed (`why`) at `now` [us].
  void on_link_lost(const char* why, int64_t now);

  //! One servo period at `now` [us]: link state machine, latch watch, arming, one packet.
  void tick(int64_t now);
  //! Leaving: disarms the firmware if this bridge armed it (pulses held, no watchdog FAULT).
  //! Returns true when a disarm was queued.
  bool shutdown();

  //! What to do since the last call; the core starts a new, empty output.
  BridgeOutput take_output();

  //! A joint_state_t sized for the six channels, names "joint1".."joint6" (allocates: set-up).
  joint_state_t make_state_message() const;
  //! Fills `msg` (from make_state_message()) with the last applied pulses as angles, stamps
  //! `wall_utime` [us] and the next seq.
  void fill_state(joint_state_t& msg, int64_t wall_utime);
  //! Fills `msg` with link state, counters and the latch; stamps `wall_utime` [us] and the next seq.
  void fill_status(bridge_status_t& msg, int64_t wall_utime);

  //! Link state.
  LinkState link_state() const { return link_; }
  //! Why commands are (not) forwarded, as of the last tick.
  Forwarding forwarding() const { return forwarding_; }
  //! True while this bridge armed the firmware and the firmware reports ARMED.
  bool armed() const { return armed_; }
  //! Firmware state from the last status.
  wire::ArmState firmware_state() const { return fw_state_; }
  //! A firmware status was received on this connection.
  bool has_firmware_status() const { return have_fw_status_; }
  //! The stop latch.
  const service::SafetyLatch& latch() const { return latch_; }
  //! The bridge status as of now (counters, latch; utime and seq of the last fill_status()).
  bridge_status_t status() const;
  //! Speed limit of every channel [µs/s].
  const std::array<double, wire::kChannelCount>& joint_slew() const { return slew_; }
  //! Firmware slew limit sent in the config [µs/s].
  std::uint32_t firmware_slew() const { return firmware_slew_; }
  //! Commands forwarded to the firmware [count].
  int64_t commands_forwarded() const { return forwarded_; }
  //! Commands whose pulses fell outside [min_us, max_us] [count].
  int64_t commands_out_of_range() const { return out_of_range_; }
  //! Times an arm packet was sent [count].
  int64_t arm_attempts() const { return arm_attempts_; }
  //! seq of the last command accepted, -1 before the first.
  int64_t command_seq() const { return command_seq_; }
  //! Frames the firmware dropped for a bad CRC, added up over connections [count].
  int64_t firmware_crc_errors() const { return fw_crc_; }
  //! Frames the firmware dropped for broken framing, added up over connections [count].
  int64_t firmware_framing_errors() const { return fw_framing_; }
  //! Frames from the firmware this bridge dropped for a bad CRC [count].
  int64_t host_crc_errors() const { return host_rx_crc_; }
  //! Frames from the firmware this bridge dropped for broken framing [count].
  int64_t host_framing_errors() const { return host_rx_framing_; }
  //! The arm model.
  const ArmModel& arm() const { return arm_; }
  //! The calibration in use.
  const Calibration& calibration() const { return calibration_; }
  //! The configuration in use.
  const BridgeConfig& config() const { return config_; }

 private:
  void event(EventLevel level, const char* format, ...) __attribute__((format(printf, 3, 4)));
  void send(const wire::Packet& packet);
  void set_link(LinkState state);
  void lose_link(const char* why, int64_t now);
  void on_latch_event(service::LatchEvent e, int64_t now);
  void latch_own(const char* reason, int64_t now);
  void enforce_latch(int64_t now);
  void send_disarm(int64_t now);
  void disarm_stray_arm(const wire::StatusBody& s, int64_t now);
  bool firmware_reset(const wire::StatusBody& s) const;
  void configure_again(int64_t now);
  void start_arming(int64_t now);
  void on_pong(const wire::PongBody& pong);
  void on_status(const wire::StatusBody& s, int64_t now);
  void on_config_ack(const wire::StatusBody& s, int64_t now);
  void track_firmware_state(const wire::StatusBody& s);
  void record_state(const wire::StatusBody& s);
  void tick_disconnected(int64_t now);
  void tick_connecting(int64_t now);
  void tick_connected(int64_t now);
  bool tick_arming(int64_t now);
  void send_motion(int64_t now, std::uint8_t status_flag);
  void ramp_to(const Pulses& target, int64_t now);

  ArmModel arm_;
  Calibration calibration_;
  BridgeConfig config_;
  service::SafetyLatch latch_;
  BridgeOutput out_{};
  std::array<double, wire::kChannelCount> slew_{};
  std::uint32_t firmware_slew_ = 0;
  int64_t period_us_ = 20'000;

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
  bool first_connection_ = true;
  bool found_armed_ = false;  // a configuration was refused: another session had armed the firmware
  int64_t opens_ = 0;
  std::string port_;        // port opened last
  std::string last_error_;  // last open failure, logged once

  // firmware
  std::uint16_t seq_ = 0;
  wire::ArmState fw_state_ = wire::ArmState::kDisarmed;
  bool fw_outputs_active_ = false;
  bool have_fw_status_ = false;
  bool armed_ = false;
  bool arm_sent_ = false;
  std::uint16_t arm_seq_ = 0;
  int64_t arm_sent_at_ = 0;
  int64_t arm_pending_until_ = -1;
  int64_t arm_attempts_ = 0;
  int64_t last_disarm_ = -(int64_t{1} << 50);  // when a disarm was last sent [us]
  bool disarming_ = false;                     // disarming a firmware that reports ARMED unasked
  wire::StatusBody last_fw_counters_{};
  bool have_fw_counters_ = false;
  Pulses applied_{};
  bool have_applied_ = false;

  // inputs
  Pulses target_pulses_{};
  bool have_command_ = false;
  int64_t command_rx_ = 0;
  int64_t command_seq_ = -1;
  int64_t applied_command_seq_ = -1;
  int64_t command_writer_ = 0;          // auth.writer of the last accepted command
  int64_t applied_command_writer_ = 0;  // ... of the command last sent to the firmware
  service::FreshnessGate command_gate_;
  service::FreshnessGate safety_gate_;
  service::SafetyCommandGate safety_command_gate_;
  Pulses initial_pulses_{};

  // motion
  Forwarding forwarding_ = Forwarding::kNoLink;
  std::array<double, wire::kChannelCount> ramp_{};  // pulses being commanded, unrounded [µs]
  bool ramp_valid_ = false;                         // false: the next motion starts at applied_
  int64_t last_ramp_ = 0;
  Pulses sent_pulses_{};
  int64_t forwarded_ = 0;
  int64_t out_of_range_ = 0;
  int64_t ticks_ = 0;
  int status_every_ = 1;

  // output messages
  std::uint16_t rtt_seq_ = 0;
  int64_t rtt_sent_ = -1;
  int64_t last_status_pub_ = 0;
  bool status_dirty_ = true;
  bridge_status_t status_msg_{};
  int64_t state_seq_ = 0;
  std::array<double, wire::kChannelCount> q_{};
  std::array<double, wire::kChannelCount> qd_{};
  std::array<double, wire::kChannelCount> prev_q_{};
  std::uint32_t prev_uptime_ms_ = 0;
  bool have_prev_q_ = false;
  int64_t host_rx_framing_ = 0;
  int64_t host_rx_crc_ = 0;
  int64_t fw_crc_ = 0, fw_framing_ = 0, fw_dropped_ = 0, fw_late_ = 0, fw_trips_ = 0;
  int64_t unused_frames_ = 0;
};

}  // namespace trocar::bridge
