// BridgeCore, the serial link: port open and loss, reconnect backoff, ping/pong, configuration (again
// after a firmware reset or a refusal), firmware statuses (state, counters, applied pulses, a stray
// ARMED disarmed). See bridge_core.hpp.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>

#include "bridge_core.hpp"
#include "trocar/config_value.hpp"

namespace trocar::bridge {
namespace {

using config::to_us;

constexpr int64_t kPingPeriod = 100'000;   // ping while connecting [us]
constexpr int64_t kDisarmRetry = 100'000;  // the firmware still reports ARMED: disarm again [us]
// The firmware steps its applied pulses once per servo frame (servo_driver.h, kServoFramePeriodUs) [ms].
constexpr std::uint32_t kServoFrameMs = 20;

// Accumulates a firmware counter that counts from power-up and wraps at 2^32: adds the increase
// since `last` (a smaller value means a new power-up: the whole value is new).
void add_delta(int64_t& total, std::uint32_t now, std::uint32_t last, bool have_last) {
  if (!have_last) return;  // first status of a connection: baseline only
  total += now >= last ? static_cast<int64_t>(now - last) : static_cast<int64_t>(now);
}

}  // namespace

// --- serial link ---------------------------------------------------------------------------------

void BridgeCore::set_link(LinkState state) {
  if (state == link_) return;
  link_ = state;
  status_dirty_ = true;
  if (state == LinkState::kConnected) {
    event(EventLevel::kInfo, "link connected on %s (firmware %s)", port_.c_str(), to_string(fw_state_).data());
  }
}

void BridgeCore::on_port_opened(const std::string& port, bool pseudo_terminal, int64_t now) {
  last_error_.clear();
  if (++opens_ > 1) ++status_msg_.reconnects;
  port_ = port;
  configured_ = false;
  have_fw_status_ = false;
  connect_started_ = now;
  last_ping_ = now - kPingPeriod;
  set_link(LinkState::kConnecting);
  out_.flush = true;
  if (first_connection_ && config_.auto_arm && !pseudo_terminal) {
    // --auto-arm arms without an operator's clear: for the simulated firmware only, never an arm.
    event(EventLevel::kError, "--auto-arm refused: %s is not a pseudo-terminal (a real serial device)", port.c_str());
    latch_own("--auto-arm refused: the port is not a pseudo-terminal", now);
  }
}

void BridgeCore::on_port_failed(const std::string& error, int64_t now) {
  if (error != last_error_) {
    event(EventLevel::kWarn, "%s; retrying (backoff up to %g s)", error.c_str(), config_.reconnect_max);
    last_error_ = error;
  }
  backoff_s_ = std::clamp(backoff_s_ * 2.0, config_.reconnect_min, config_.reconnect_max);
  next_attempt_ = now + to_us(backoff_s_);
}

void BridgeCore::on_link_lost(const char* why, int64_t now) { lose_link(why, now); }

void BridgeCore::lose_link(const char* why, int64_t now) {
  const bool was_up = link_ != LinkState::kDisconnected;
  const bool was_connected = link_ == LinkState::kConnected;
  const bool was_armed = armed_;
  out_.close_port = true;
  out_.flush = false;
  out_.packet_count = 0;
  if (was_up) event(EventLevel::kWarn, "link lost on %s: %s; nothing is sent, reconnecting", port_.c_str(), why);
  if (was_armed) event(EventLevel::kWarn, "the firmware stays armed until its watchdog trips (pulses held)");
  armed_ = false;
  arm_sent_ = false;
  have_prev_q_ = false;
  have_fw_counters_ = false;
  rtt_sent_ = -1;
  ramp_valid_ = false;
  set_link(LinkState::kDisconnected);
  backoff_s_ = config_.reconnect_min;
  next_attempt_ = now + to_us(backoff_s_);
  // A first connection that never completed keeps --auto-arm's chance; a link that was up and is
  // gone needs the operator: the firmware may have faulted or reset meanwhile.
  if (was_connected || was_armed) latch_own("serial link lost", now);
}

void BridgeCore::on_frame(wire::Status status, const wire::Packet& packet, int64_t now) {
  if (link_ == LinkState::kDisconnected) return;  // bytes read before the link was dropped
  if (status == wire::Status::kCrcMismatch) {
    ++host_rx_crc_;
    return;
  }
  if (status != wire::Status::kOk) {
    ++host_rx_framing_;
    return;
  }
  last_rx_ = now;
  ++status_msg_.frames_received;
  if (packet.type == wire::PacketType::kPong) {
    on_pong(packet.pong);
  } else if (packet.type == wire::PacketType::kStatus) {
    on_status(packet.status, now);
  } else {
    ++unused_frames_;
  }
}

void BridgeCore::on_pong(const wire::PongBody& pong) {
  if (link_ != LinkState::kConnecting || pong.token != ping_token_ || configured_) {
    ++unused_frames_;
    return;
  }
  if (pong.protocol_version != wire::kProtocolVersion) {
    event(EventLevel::kError, "firmware protocol version %u: expected %u; not connecting",
          static_cast<unsigned>(pong.protocol_version), static_cast<unsigned>(wire::kProtocolVersion));
    return;
  }
  wire::ConfigBody base = wire::default_config();
  base.slew_us_per_s = firmware_slew_;
  base.watchdog_ms = config_.watchdog_ms;
  base.late_ms = static_cast<std::uint16_t>(
      std::clamp(static_cast<int>(std::ceil(2000.0 / config_.rate)), 1, static_cast<int>(config_.watchdog_ms)));
  config_seq_ = seq_;
  send(make_config(0, calibration_.firmware_config(base)));
  configured_ = true;
}

bool BridgeCore::firmware_reset(const wire::StatusBody& s) const {
  if (link_ != LinkState::kConnected || !have_fw_counters_) return false;
  // Only a power-up takes the pulses away; millis() only counts up (wrapping after 49.7 days).
  const bool pulses_gone = fw_outputs_active_ && (s.flags & wire::kStatusFlagOutputsActive) == 0;
  const bool clock_back = static_cast<std::int32_t>(s.uptime_ms - last_fw_counters_.uptime_ms) < 0;
  return pulses_gone || clock_back;
}

void BridgeCore::configure_again(int64_t now) {
  // A firmware after a reset runs its power-up defaults (slew 2000 us/s, pulses 500..2500 us):
  // back to connecting, so it is configured before anything can arm it.
  event(EventLevel::kWarn, "firmware on %s reset (its pulses are gone or its clock went back): configuring it again",
        port_.c_str());
  armed_ = false;  // a reset firmware is disarmed: nothing to send
  latch_own("firmware reset (power-up state, no pulses, default configuration)", now);
  arm_sent_ = false;
  have_prev_q_ = false;
  rtt_sent_ = -1;
  ramp_valid_ = false;
  configured_ = false;
  connect_started_ = now;
  last_ping_ = now - kPingPeriod;
  set_link(LinkState::kConnecting);
}

void BridgeCore::disarm_stray_arm(const wire::StatusBody& s, int64_t now) {
  // ARMED while a stop is latched or without this bridge having armed it: a stop crossed the arm
  // packet on the line, a disarm was lost, or an earlier session left it armed. Disarm it (pulses
  // held) until a status shows it is not.
  const bool ours = armed_ || arm_sent_;
  if (s.state != wire::ArmState::kArmed || (ours && !latch_.latched())) {
    disarming_ = false;
    return;
  }
  if (now - last_disarm_ < kDisarmRetry) return;
  if (!disarming_) {
    event(EventLevel::kWarn, "firmware on %s reports ARMED while %s: disarming it (pulses held)", port_.c_str(),
          latch_.latched() ? "a stop is latched" : "this bridge has not armed it");
  }
  disarming_ = true;
  send_disarm(now);
}

void BridgeCore::on_status(const wire::StatusBody& s, int64_t now) {
  const bool reset = firmware_reset(s);
  track_firmware_state(s);
  if (rtt_sent_ >= 0 && s.ack_seq == rtt_seq_) {
    status_msg_.round_trip_time = static_cast<double>(now - rtt_sent_) * 1e-6;
    status_msg_.round_trip_time_max = std::max(status_msg_.round_trip_time_max, status_msg_.round_trip_time);
    rtt_sent_ = -1;
  }
  if (reset) configure_again(now);
  const auto ack_type = static_cast<wire::PacketType>(s.ack_type);
  if (link_ == LinkState::kConnecting && configured_ && ack_type == wire::PacketType::kConfig &&
      s.ack_seq == config_seq_) {
    on_config_ack(s, now);
    if (link_ == LinkState::kDisconnected) return;
  }
  if (arm_sent_ && ack_type == wire::PacketType::kArm && s.ack_seq == arm_seq_) {
    arm_sent_ = false;
    if (s.ack_result == wire::RequestResult::kOk && s.state == wire::ArmState::kArmed) {
      armed_ = true;
      arm_pending_until_ = -1;
      ramp_valid_ = false;
      status_dirty_ = true;
      event(EventLevel::kInfo, "firmware armed");
    }
  } else if (armed_ && s.state != wire::ArmState::kArmed) {
    armed_ = false;  // the firmware refuses commands now; it holds its pulses
    status_dirty_ = true;
    if (s.state == wire::ArmState::kFault) {
      latch_own("firmware FAULT (watchdog): pulses held", now);
    } else if ((s.flags & wire::kStatusFlagOutputsActive) == 0) {
      latch_own("firmware reset (power-up state, no pulses)", now);
    } else {
      latch_own("firmware disarmed by another host: pulses held", now);
    }
  }
  disarm_stray_arm(s, now);
  record_state(s);
}

void BridgeCore::track_firmware_state(const wire::StatusBody& s) {
  if (s.state == wire::ArmState::kFault && fw_state_ != wire::ArmState::kFault) status_dirty_ = true;
  fw_state_ = s.state;
  fw_outputs_active_ = (s.flags & wire::kStatusFlagOutputsActive) != 0;
  have_fw_status_ = true;
  add_delta(fw_crc_, s.crc_errors, last_fw_counters_.crc_errors, have_fw_counters_);
  add_delta(fw_framing_, s.framing_errors, last_fw_counters_.framing_errors, have_fw_counters_);
  add_delta(fw_dropped_, s.dropped, last_fw_counters_.dropped, have_fw_counters_);
  add_delta(fw_late_, s.late, last_fw_counters_.late, have_fw_counters_);
  const int64_t trips_before = fw_trips_;
  add_delta(fw_trips_, s.watchdog_trips, last_fw_counters_.watchdog_trips, have_fw_counters_);
  if (fw_trips_ != trips_before) status_dirty_ = true;
  last_fw_counters_ = s;
  have_fw_counters_ = true;
}

void BridgeCore::on_config_ack(const wire::StatusBody& s, int64_t now) {
  if (s.ack_result == wire::RequestResult::kInvalidConfig) {
    event(EventLevel::kError, "firmware refused the configuration from %s (invalid_config)",
          calibration_.source.c_str());
    lose_link("configuration refused", now);
    return;
  }
  if (s.ack_result != wire::RequestResult::kOk) {
    // Refused because an earlier session left it ARMED: on_status() disarms it, the next pong
    // sends the configuration again. Nothing arms a firmware that runs another configuration.
    if (s.ack_result == wire::RequestResult::kRefusedArmed && !found_armed_) {
      event(EventLevel::kWarn,
            "firmware on %s is ARMED by an earlier host session: configuration refused; "
            "disarming it (pulses held), then configuring again",
            port_.c_str());
    } else if (s.ack_result != wire::RequestResult::kRefusedArmed) {
      event(EventLevel::kWarn, "firmware on %s answered the configuration with result %u: sending it again",
            port_.c_str(), static_cast<unsigned>(s.ack_result));
    }
    found_armed_ = found_armed_ || s.ack_result == wire::RequestResult::kRefusedArmed;
    configured_ = false;
    return;
  }
  armed_ = false;
  backoff_s_ = config_.reconnect_min;
  set_link(LinkState::kConnected);
  if (first_connection_ && config_.auto_arm && !latch_.latched()) {
    if (s.state == wire::ArmState::kDisarmed && !fw_outputs_active_ && !found_armed_) {
      event(EventLevel::kInfo, "--auto-arm: firmware at power-up (disarmed, no pulses): arming, start pose first");
      start_arming(now);
    } else {
      char reason[service::SafetyLatch::kReasonSize];
      std::snprintf(reason, sizeof reason, "--auto-arm refused: the firmware is %s with %s (not at power-up)",
                    found_armed_ ? "found ARMED by an earlier session" : to_string(s.state).data(),
                    fw_outputs_active_ ? "pulses held" : "no pulses");
      latch_own(reason, now);
    }
  }
  first_connection_ = false;
}

void BridgeCore::record_state(const wire::StatusBody& s) {
  if (!fw_outputs_active_) return;
  std::copy(std::begin(s.applied_us), std::end(s.applied_us), applied_.begin());
  have_applied_ = true;
  // The firmware moves its pulses only at servo frames (one slew step every 20 ms) and reports them
  // every 10 ms (and with every acknowledgement): a difference over one status interval is 0 or a
  // whole frame's step in 10 ms, or in 2 ms (twice, five times the speed). So the velocity is the
  // change since the reference status over the frames it spans: the reference moves on at a change
  // (a frame passed) or after a frame with none (the pulses stand); in between the estimate holds.
  // Statuses between the reference and this one showed no change, so a change here is one frame
  // step unless statuses were lost: round(dt / frame) frames, at least one.
  const std::uint32_t dt_ms = s.uptime_ms - prev_uptime_ms_;
  bool changed = false;
  for (std::size_t i = 0; i < wire::kChannelCount; ++i) {
    changed = changed || calibration_.to_angle(static_cast<int>(i), s.applied_us[i]) != prev_q_[i];
  }
  const bool in_range = have_prev_q_ && dt_ms < 1000;
  const bool advance = !have_prev_q_ || !in_range || changed || dt_ms >= kServoFrameMs;
  const std::uint32_t frames = std::max<std::uint32_t>(1, (dt_ms + kServoFrameMs / 2) / kServoFrameMs);
  for (std::size_t i = 0; i < wire::kChannelCount; ++i) {
    const double q = calibration_.to_angle(static_cast<int>(i), s.applied_us[i]);
    if (!have_prev_q_ || !in_range) {
      qd_[i] = 0.0;  // no reference (a new connection) or one too old to difference against
    } else if (advance) {
      qd_[i] = (q - prev_q_[i]) / (static_cast<double>(frames * kServoFrameMs) * 1e-3);
    }
    q_[i] = q;
    if (advance) prev_q_[i] = q;
  }
  if (advance) prev_uptime_ms_ = s.uptime_ms;
  have_prev_q_ = true;
  out_.publish_state = true;
}

void BridgeCore::tick_disconnected(int64_t now) {
  if (now < next_attempt_) return;
  out_.open_port = true;  // answered by on_port_opened() or on_port_failed() before the next tick
}

void BridgeCore::tick_connecting(int64_t now) {
  if (now - connect_started_ > to_us(config_.connect_timeout)) {
    lose_link("no answer from the firmware to ping/config", now);
    backoff_s_ = std::clamp(backoff_s_ * 2.0, config_.reconnect_min, config_.reconnect_max);
    return;
  }
  if (now - last_ping_ >= kPingPeriod) {
    last_ping_ = now;
    configured_ = false;
    send(make_ping(0, ++ping_token_));
  }
}

}  // namespace trocar::bridge
