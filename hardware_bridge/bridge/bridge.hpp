#pragma once

// trocar-bridge's node: BridgeCore (bridge_core.hpp, every decision) wired to LCM and a serial
// Transport. It subscribes joint commands, safety verdicts and safety commands, feeds the core with
// the clock's times, writes what the core sends, and publishes joint state, bridge status and
// heartbeats. Tests drive it with memq://, a ManualClock and a fake Transport: publish into node(),
// call node().handle_pending(), service_link(), tick().

#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "bridge_core.hpp"
#include "calibration.hpp"
#include "transport.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/arm_model_t.hpp"
#include "trocar/service/arm_announcement.hpp"
#include "trocar/bridge/protocol.hpp"
#include "trocar/bridge_status_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/options.hpp"

namespace trocar::bridge {

//! Name trocar-bridge uses in logs and heartbeats.
inline constexpr const char* kBridgeService = "bridge";

//! The bridge node. Never throws after construction; tick() and service_link() allocate nothing
//! once the messages have been sized (the heartbeat text aside, built only when due).
class Bridge {
 public:
  //! Opens LCM, subscribes the three inputs. The transport is opened by tick().
  //! @throw trocar::Error when the config does not validate or LCM cannot be opened.
  Bridge(ArmModel arm, Calibration calibration, BridgeConfig config, std::unique_ptr<Transport> transport,
         const service::ServiceOptions& options, const service::Clock& clock);
  ~Bridge();
  Bridge(const Bridge&) = delete;
  Bridge& operator=(const Bridge&) = delete;

  //! Reads every byte pending on the transport and hands the frames to the core; detects a hang-up.
  void service_link();
  //! One servo period: the core's tick, its packets, bridge status when due, heartbeat when due.
  void tick();
  //! Runs at config.rate until service::stop_requested(), waking also on LCM and serial input;
  //! disarms the firmware on the way out (pulses held). Returns the exit code (0).
  int run();
  //! Heartbeat text: "running; link=.. firmware=.. armed=.. stop=.. forwarding=.. ... rejected=..".
  std::string describe() const;

  //! The LCM node (publish, handle, counters).
  service::LcmNode& node() { return node_; }
  //! The decisions.
  const BridgeCore& core() const { return core_; }
  //! Link state.
  LinkState link_state() const { return core_.link_state(); }
  //! Why commands are (not) forwarded, as of the last tick.
  Forwarding forwarding() const { return core_.forwarding(); }
  //! True while this bridge armed the firmware and the firmware reports ARMED.
  bool armed() const { return core_.armed(); }
  //! Firmware state from the last status.
  wire::ArmState firmware_state() const { return core_.firmware_state(); }
  //! The bridge status with the counters as of now.
  bridge_status_t status() const { return core_.status(); }
  //! Commands forwarded to the firmware [count].
  int64_t commands_forwarded() const { return core_.commands_forwarded(); }
  //! Commands whose pulses fell outside [min_us, max_us] [count].
  int64_t commands_out_of_range() const { return core_.commands_out_of_range(); }
  //! Times an arm packet was sent [count].
  int64_t arm_attempts() const { return core_.arm_attempts(); }
  //! The calibration in use.
  const Calibration& calibration() const { return core_.calibration(); }

 private:
  //! Does what the core asked for (log, port, packets, publish) until it asks for nothing more.
  void drain();
  //! Writes `bytes`; false (and the core told) when the port hung up or failed.
  bool write(std::span<const std::uint8_t> bytes);

  const service::Clock& clock_;
  BridgeCore core_;
  std::unique_ptr<Transport> transport_;
  service::LcmNode node_;
  service::HeartbeatPublisher heartbeat_;
  wire::FrameAccumulator accumulator_;
  EncodedFrame frame_;
  std::array<std::uint8_t, 512> rx_{};
  joint_state_t state_msg_{};
  bridge_status_t status_msg_{};
  arm_model_t arm_model_msg_{};  // announced at start and every service::kArmModelPeriod
  int64_t next_arm_model_ = 0;   // monotonic time of the next announcement [us]
  int64_t overruns_ = 0;
};

}  // namespace trocar::bridge
