#include "bridge.hpp"

#include <poll.h>
#include <spdlog/spdlog.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include "trocar/service/stop_signal.hpp"

namespace trocar::bridge {
namespace {

void log(const BridgeEvent& e) {
  static constexpr spdlog::level::level_enum kLevels[] = {spdlog::level::debug, spdlog::level::info,
                                                          spdlog::level::warn, spdlog::level::err};
  spdlog::log(kLevels[static_cast<std::size_t>(e.level)], "{}", e.text.data());
}

}  // namespace

Bridge::Bridge(ArmModel arm, Calibration calibration, BridgeConfig config, std::unique_ptr<Transport> transport,
               const service::ServiceOptions& options, const service::Clock& clock)
    : clock_(clock),
      core_(std::move(arm), std::move(calibration), std::move(config), clock.now()),
      transport_(std::move(transport)),
      node_(options.lcm_url, clock, options.key_file),
      heartbeat_(node_, core_.config().heartbeat_channel, kBridgeService, options.heartbeat_rate, clock),
      state_msg_(core_.make_state_message()),
      arm_model_msg_(service::arm_model_message(core_.arm())) {
  const BridgeConfig& c = core_.config();
  // Every input goes to the core with the receive time; what it asks for is done at once.
  auto into_core = [this](auto on_message) {
    return [this, on_message](const auto& msg, const service::MessageInfo&) {
      const service::Verdict v = (core_.*on_message)(msg, clock_.now(), clock_.wall_utime());
      drain();
      return v;
    };
  };
  node_.on_writer_fault([this](const service::WriterFault& f) {
    // A restarted monitor is the latch's own business (CAUSE_MONITOR_LOST); two live ones are not.
    if (!f.second_live && f.channel == core_.config().safety_channel) return;
    core_.on_writer_fault(f.describe().c_str(), clock_.now());
    drain();
  });
  // One operator's clear accepts a restarted process on all its channels.
  node_.watch_heartbeats(c.heartbeat_channel);
  node_.watch_latch(core_.latch());
  node_.subscribe<joint_command_t>(c.command_channel, into_core(&BridgeCore::on_command));
  node_.subscribe<safety_t>(c.safety_channel, into_core(&BridgeCore::on_safety));
  node_.subscribe<safety_command_t>(c.safety_command_channel, into_core(&BridgeCore::on_safety_command));
  spdlog::info(
      "bridge for {} on {}: {} -> port {} at {} Hz -> {}, {}; calibration {}; safety {} from '{}'{}; "
      "ramp {:.0f}..{:.0f} us/s per joint, firmware slew {} us/s; {}",
      core_.arm().name, node_.url(), c.command_channel, transport_->port(), c.rate, c.state_channel, c.status_channel,
      core_.calibration().source, c.safety_channel, c.safety_source, c.require_safety ? " (required)" : " (optional)",
      *std::min_element(core_.joint_slew().begin(), core_.joint_slew().end()),
      *std::max_element(core_.joint_slew().begin(), core_.joint_slew().end()), core_.firmware_slew(),
      c.auto_arm ? "auto-arm at first connection" : "arms only on a clear the monitor accepted");
}

Bridge::~Bridge() = default;

bool Bridge::write(std::span<const std::uint8_t> bytes) {
  const IoStatus s = transport_->write(bytes);
  if (s == IoStatus::kOk) return true;
  core_.on_link_lost(s == IoStatus::kHangup ? "write: port hang-up" : "write failed", clock_.now());
  return false;
}

void Bridge::drain() {
  // Each round does what one batch of core calls asked; answering it (opening the port, a failed
  // write) may ask for more, so loop until the core is satisfied.
  for (int round = 0; round < 8; ++round) {
    const BridgeOutput out = core_.take_output();
    if (out.empty()) return;
    for (std::size_t i = 0; i < out.event_count; ++i) log(out.events[i]);
    if (out.close_port) transport_->close();
    if (out.open_port) {
      std::string error;
      if (transport_->open(error)) {
        accumulator_.reset();
        core_.on_port_opened(transport_->port(), transport_->pseudo_terminal(), clock_.now());
      } else {
        core_.on_port_failed(error, clock_.now());
      }
    }
    static constexpr std::uint8_t kFlush[1] = {0x00};  // ends any half-received frame at the firmware
    bool ok = !out.flush || write(kFlush);
    for (std::size_t i = 0; ok && i < out.packet_count; ++i) {
      ok = encode(out.packets[i], frame_) == wire::Status::kOk && write(frame_.view());
    }
    if (out.publish_state) {
      core_.fill_state(state_msg_, clock_.wall_utime());
      node_.publish(core_.config().state_channel, state_msg_);
    }
    if (out.publish_status) {
      core_.fill_status(status_msg_, clock_.wall_utime());
      node_.publish(core_.config().status_channel, status_msg_);
    }
  }
}

void Bridge::service_link() {
  for (int round = 0; round < 16 && transport_->is_open(); ++round) {
    std::size_t n = 0;
    const IoStatus s = transport_->read(rx_, n);
    if (n > 0) {
      feed(accumulator_, std::span<const std::uint8_t>(rx_.data(), n), [this](wire::Status st, const wire::Packet& p) {
        core_.on_frame(st, p, clock_.now());
        drain();
      });
    }
    if (s != IoStatus::kOk) {
      core_.on_link_lost(s == IoStatus::kHangup ? "port hang-up (EOF, POLLHUP or EIO)" : "read failed", clock_.now());
      drain();
      return;
    }
    if (n < rx_.size()) return;
  }
}

void Bridge::tick() {
  core_.tick(clock_.now());
  drain();
  if (clock_.now() >= next_arm_model_) {
    arm_model_msg_.utime = clock_.wall_utime();
    ++arm_model_msg_.seq;
    node_.publish(core_.config().arm_model_channel, arm_model_msg_);
    next_arm_model_ = clock_.now() + static_cast<int64_t>(service::kArmModelPeriod * 1e6);
  }
  heartbeat_.tick([this] { return describe(); });
}

std::string Bridge::describe() const {
  const bridge_status_t s = core_.status();
  const service::SafetyLatch& latch = core_.latch();
  std::ostringstream out;
  out << "running; link=" << to_string(core_.link_state())
      << " firmware=" << (core_.has_firmware_status() ? to_string(core_.firmware_state()) : "unknown")
      << " armed=" << (core_.armed() ? "yes" : "no")
      << " stop=" << (latch.latched() ? service::safety_cause_name(latch.cause()) : "none")
      << " forwarding=" << to_string(core_.forwarding()) << " forwarded=" << core_.commands_forwarded()
      << " command_seq=" << core_.command_seq() << " out_of_range=" << core_.commands_out_of_range()
      << " frames_sent=" << s.frames_sent << " frames_received=" << s.frames_received
      << " rtt_ms=" << (s.round_trip_time < 0 ? -1.0 : s.round_trip_time * 1e3) << " reconnects=" << s.reconnects
      << " watchdog_trips=" << s.watchdog_trips << " fw_crc=" << core_.firmware_crc_errors()
      << " fw_framing=" << core_.firmware_framing_errors() << " rx_crc=" << core_.host_crc_errors()
      << " rx_framing=" << core_.host_framing_errors() << " overruns=" << overruns_ << ' ' << node_.rejection_summary();
  return out.str();
}

int Bridge::run() {
  heartbeat_.publish("starting");
  const auto period_ns = static_cast<int64_t>(std::llround(1e9 / core_.config().rate));
  int64_t deadline = service::monotonic_ns() + period_ns;
  const int lcm_fd = node_.lcm().getFileno();
  while (!service::stop_requested()) {
    const int64_t now_ns = service::monotonic_ns();
    if (now_ns >= deadline) {
      tick();
      deadline += period_ns;
      if (deadline < service::monotonic_ns()) {
        ++overruns_;
        deadline = service::monotonic_ns() + period_ns;
      }
      continue;
    }
    pollfd fds[2] = {{lcm_fd, POLLIN, 0}, {transport_->poll_fd(), POLLIN, 0}};
    const nfds_t nfds = fds[1].fd >= 0 ? 2 : 1;
    const int64_t wait_ns = deadline - now_ns;
    timespec ts{static_cast<time_t>(wait_ns / 1'000'000'000), static_cast<long>(wait_ns % 1'000'000'000)};
    const int ready = ::ppoll(fds, nfds, &ts, nullptr);
    if (ready <= 0) continue;
    if ((fds[0].revents & POLLIN) != 0) node_.handle_pending(64);
    if (nfds == 2 && fds[1].revents != 0) service_link();
  }
  if (core_.shutdown()) {
    drain();
    spdlog::info("disarmed the firmware (pulses held)");
  }
  spdlog::info("stopping (signal {}): forwarded {}, {}", service::stop_signal(), core_.commands_forwarded(),
               node_.rejection_summary());
  heartbeat_.publish("stopping; " + node_.rejection_summary());
  return 0;
}

}  // namespace trocar::bridge
