#pragma once

// trocar-distance-monitor on LCM: DistanceMonitorNode subscribes the inputs, hands each decoded
// message with its receive time to MonitorCore (monitor_core.hpp, where every decision lives),
// publishes what the core returns (clearance_t, safety_t), logs the core's events and publishes
// the heartbeat.

#include <cstdint>
#include <string>

#include "monitor_core.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/options.hpp"
#include "trocar/service/validation.hpp"

namespace trocar {

//! MonitorCore on LCM. Inputs are applied as they arrive (in the handlers); tick() runs the
//! timeouts and publishes safety_t and the heartbeat when due.
class DistanceMonitorNode {
 public:
  //! Opens LCM (options.lcm_url), subscribes the inputs and publishes the first verdict; time
  //! from `clock`.
  //! @throw trocar::Error when the config or arm is invalid or LCM cannot be opened.
  DistanceMonitorNode(ArmModel arm, DistanceMonitorConfig config, const service::ServiceOptions& options,
                      const service::Clock& clock);

  //! Checks timeouts, publishes safety_t when due or changed, and the heartbeat when due.
  void tick();
  //! Runs at config.loop_rate until service::stop_requested(); returns the exit code (0).
  int run();
  //! Heartbeat state: "running; safety=<ok|warn|stop> cause=<c> states=<n> clears_refused=<n>
  //! incisions_bounded=<n> rejected=<total> [<CHANNEL>.<reason>=<n> ...]".
  std::string status() const;

  //! The decisions.
  const MonitorCore& core() const { return core_; }
  //! The LCM node (publish, handle, counters).
  service::LcmNode& node() { return node_; }

 private:
  //! A MonitorCore input: message, monotonic receive time [us], wall clock [us].
  template <typename T>
  using Handler = MonitorOutput (MonitorCore::*)(const T&, int64_t, int64_t);

  //! Subscribes `channel` and hands every decoded message to `handler` with the receive time.
  template <typename T>
  void wire(const std::string& channel, Handler<T> handler);
  //! Publishes what `out` asks for, logs the core's events, returns the input's verdict.
  service::Verdict emit(const MonitorOutput& out);
  void log_events();

  const service::Clock& clock_;
  MonitorCore core_;
  service::LcmNode node_;
  service::HeartbeatPublisher heartbeat_;
  bool quiet_writer_fault_ = false;  // the writer fault being handled is not logged (one per second)
};

}  // namespace trocar
