#include "bridge.hpp"

#include <poll.h>
#include <spdlog/spdlog.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <sstream>
#include <utility>

#include "trocar/error.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar::bridge {
namespace {

int64_t us(double seconds) { return static_cast<int64_t>(std::llround(seconds * 1e6)); }

std::string num(double value) {
  std::ostringstream out;
  out.precision(10);
  out << value;
  return out.str();
}

[[noreturn]] void config_fail(const std::string& field, double value, const std::string& expected) {
  throw ConfigError("bridge: " + field + " = " + num(value) + ": expected " + expected);
}

void check_range(const char* field, double value, double lo, double hi, const char* unit) {
  if (!std::isfinite(value) || value <= lo || value > hi) {
    config_fail(field, value, "a finite value in (" + num(lo) + ", " + num(hi) + "] " + unit);
  }
}

// Accumulates a firmware counter that counts from power-up and wraps at 2^32: adds the increase
// since `last` (a smaller value means a new power-up: the whole value is new).
void add_delta(int64_t& total, std::uint32_t now, std::uint32_t last, bool have_last) {
  if (!have_last) return;  // first status of a connection: baseline only
  total += now >= last ? static_cast<int64_t>(now - last) : static_cast<int64_t>(now);
}

}  // namespace

const char* to_string(LinkState state) {
  switch (state) {
    case LinkState::kDisconnected: return "disconnected";
    case LinkState::kConnecting: return "connecting";
    case LinkState::kConnected: return "connected";
  }
  return "unknown";
}

const char* to_string(Forwarding forwarding) {
  switch (forwarding) {
    case Forwarding::kForwarding: return "forwarding";
    case Forwarding::kNoLink: return "no_link";
    case Forwarding::kNotArmed: return "not_armed";
    case Forwarding::kSafetyStop: return "safety_stop";
    case Forwarding::kSafetyMissing: return "safety_missing";
    case Forwarding::kNoCommand: return "no_command";
  }
  return "unknown";
}

// --- configuration -------------------------------------------------------------------------------

void BridgeConfig::validate(const ArmModel& arm, const Calibration& calibration) const {
  if (arm.dof() != wire::kChannelCount) {
    throw ConfigError("bridge: arm " + arm.name + " has " + std::to_string(arm.dof()) +
                      " joints: expected 6 (one per firmware servo channel)");
  }
  if (!calibration.arm.empty() && calibration.arm != arm.name) {
    throw ConfigError("bridge: calibration " + calibration.source + " is for arm '" + calibration.arm +
                      "': expected '" + arm.name + "' (the --arm model)");
  }
  check_range("rate", rate, 0.0, 200.0, "Hz");
  check_range("command_timeout", command_timeout, 0.0, 10.0, "s");
  if (!std::isfinite(limit_tolerance) || limit_tolerance < 0.0 || limit_tolerance > 0.1) {
    config_fail("limit_tolerance", limit_tolerance, "a finite value in [0, 0.1] rad");
  }
  check_range("safety_timeout", safety_timeout, 0.0, 60.0, "s");
  check_range("arm_request_window", arm_request_window, 0.0, 60.0, "s");
  check_range("connect_timeout", connect_timeout, 0.0, 60.0, "s");
  check_range("link_timeout", link_timeout, 0.0, 60.0, "s");
  check_range("reconnect_min", reconnect_min, 0.0, 60.0, "s");
  check_range("reconnect_max", reconnect_max, 0.0, 600.0, "s");
  if (reconnect_max < reconnect_min) config_fail("reconnect_max", reconnect_max, ">= reconnect_min " + num(reconnect_min) + " s");
  check_range("status_rate", status_rate, 0.0, 100.0, "Hz");
  if (slew_us_per_s < wire::kSlewMinUsPerS || slew_us_per_s > wire::kSlewMaxUsPerS) {
    config_fail("slew_us_per_s", slew_us_per_s, "10 .. 100000 us/s (firmware range)");
  }
  if (watchdog_ms < wire::kWatchdogMinMs || watchdog_ms > wire::kWatchdogMaxMs) {
    config_fail("watchdog_ms", watchdog_ms, "20 .. 10000 ms (firmware range)");
  }
  if (1000.0 / rate >= watchdog_ms) {
    config_fail("rate", rate, "a command period (" + num(1000.0 / rate) + " ms) shorter than the firmware watchdog " +
                                  std::to_string(watchdog_ms) + " ms");
  }
  if (!initial.empty()) {
    if (initial.size() != wire::kChannelCount) config_fail("initial count", static_cast<double>(initial.size()), "6 values");
    Pulses p{};
    int bad = -1;
    double pulse = 0.0;
    if (calibration.to_pulses(initial.data(), p, &bad, &pulse) != MapStatus::kOk) {
      config_fail("initial[" + std::to_string(bad) + "]", initial[static_cast<std::size_t>(bad)],
                  "an angle whose pulse (" + num(pulse) + " us) is inside the calibration's [min_us, max_us]");
    }
  }
  for (const std::string* c : {&command_channel, &safety_channel, &safety_command_channel, &state_channel,
                               &status_channel, &heartbeat_channel}) {
    if (c->empty()) throw ConfigError("bridge: a channel name is empty: expected a name");
  }
}

void BridgeConfig::apply_prefix(const service::ServiceOptions& options) {
  command_channel = options.channel("TROCAR_JOINT_COMMAND");
  safety_channel = options.channel("TROCAR_SAFETY");
  safety_command_channel = options.channel("TROCAR_SAFETY_COMMAND");
  state_channel = options.channel("TROCAR_JOINT_STATE");
  status_channel = options.channel("TROCAR_BRIDGE_STATUS");
  heartbeat_channel = options.channel("TROCAR_HEARTBEAT");
}

// --- Bridge --------------------------------------------------------------------------------------

namespace {

const BridgeConfig& validated(const BridgeConfig& config, const ArmModel& arm, const Calibration& calibration) {
  calibration.validate();
  config.validate(arm, calibration);
  return config;
}

}  // namespace

Bridge::Bridge(ArmModel arm, Calibration calibration, BridgeConfig config, std::unique_ptr<Transport> transport,
               const service::ServiceOptions& options, const service::Clock& clock)
    : clock_(clock),
      arm_(std::move(arm)),
      calibration_(std::move(calibration)),
      config_(validated(config, arm_, calibration_)),
      transport_(std::move(transport)),
      node_(options.lcm_url, clock),
      heartbeat_(node_, config_.heartbeat_channel, kBridgeService, options.heartbeat_rate, clock),
      command_gate_(us(config_.command_timeout)),
      safety_gate_(us(std::max(1.0, config_.safety_timeout))),
      safety_command_gate_(us(2.0)) {
  std::vector<double> initial = config_.initial;
  if (initial.empty()) {
    const JointVector mid = arm_.mid_range();
    for (int i = 0; i < mid.size(); ++i) initial.push_back(mid[i]);
  }
  if (calibration_.to_pulses(initial.data(), initial_pulses_) != MapStatus::kOk) {
    throw ConfigError("bridge: the arm's mid-range pose maps outside the calibration's [min_us, max_us] (" +
                      calibration_.source + "): give --initial-deg");
  }
  status_every_ = std::max(1, static_cast<int>(std::ceil(config_.rate / 50.0)));
  state_msg_.num_joints = wire::kChannelCount;
  state_msg_.command_seq = -1;
  for (int i = 0; i < wire::kChannelCount; ++i) state_msg_.names.push_back("joint" + std::to_string(i + 1));
  state_msg_.positions.assign(wire::kChannelCount, 0.0);
  state_msg_.velocities.assign(wire::kChannelCount, 0.0);
  status_msg_.port = transport_->port();
  status_msg_.round_trip_time = -1.0;
  status_msg_.round_trip_time_max = -1.0;
  status_msg_.link_state = bridge_status_t::LINK_DISCONNECTED;

  node_.subscribe<joint_command_t>(config_.command_channel, [this](const joint_command_t& m, const service::MessageInfo&) {
    return on_command(m);
  });
  node_.subscribe<safety_t>(config_.safety_channel,
                            [this](const safety_t& m, const service::MessageInfo&) { return on_safety(m); });
  node_.subscribe<safety_command_t>(config_.safety_command_channel,
                                    [this](const safety_command_t& m, const service::MessageInfo&) {
                                      return on_safety_command(m);
                                    });
  spdlog::info("bridge for {} on {}: {} -> port {} at {} Hz -> {}, {}; calibration {}; safety {} from '{}'{}; {}",
               arm_.name, node_.url(), config_.command_channel, transport_->port(), config_.rate,
               config_.state_channel, config_.status_channel, calibration_.source, config_.safety_channel,
               config_.safety_source, config_.require_safety ? " (required)" : " (optional)",
               config_.auto_arm ? "auto-arm at first connection" : "arms only on REQUEST_CLEAR");
}

Bridge::~Bridge() = default;

service::Verdict Bridge::on_command(const joint_command_t& msg) {
  service::Verdict v = service::check_joint_command(msg, arm_, config_.limit_tolerance);
  if (!v.ok()) return v;
  v = command_gate_.check(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  Pulses pulses{};
  int bad = -1;
  double pulse = 0.0;
  const MapStatus m = calibration_.to_pulses(msg.positions.data(), pulses, &bad, &pulse);
  if (m != MapStatus::kOk) {
    ++out_of_range_;
    const JointCalibration& j = calibration_.joints[static_cast<std::size_t>(std::max(bad, 0))];
    return service::Verdict::reject(service::Reject::kOutOfRange,
                                    "joint %d position %.6g rad maps to %.1f us: expected [%u, %u] us (%s)", bad + 1,
                                    msg.positions[static_cast<std::size_t>(std::max(bad, 0))], pulse,
                                    static_cast<unsigned>(j.min_us), static_cast<unsigned>(j.max_us),
                                    calibration_.source.c_str());
  }
  command_gate_.accept(msg.utime, msg.seq);
  target_pulses_ = pulses;
  have_command_ = true;
  command_rx_ = clock_.now();
  command_seq_ = msg.seq;
  return v;
}

service::Verdict Bridge::on_safety(const safety_t& msg) {
  service::Verdict v = service::check_safety(msg);
  if (!v.ok()) return v;
  if (msg.source != config_.safety_source) {
    return service::Verdict::reject(service::Reject::kOutOfRange, "source '%s': expected '%s'", msg.source.c_str(),
                                    config_.safety_source.c_str());
  }
  v = safety_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  if (msg.state == safety_t::STATE_STOP && safety_state_ != safety_t::STATE_STOP) {
    spdlog::warn("safety STOP from {}: {}; not forwarding commands{}", msg.source, msg.reason,
                 armed_ ? ", disarming the firmware (pulses held)" : "");
  }
  have_safety_ = true;
  safety_state_ = msg.state;
  safety_rx_ = clock_.now();
  return v;
}

service::Verdict Bridge::on_safety_command(const safety_command_t& msg) {
  service::Verdict v = service::check_safety_command(msg);
  if (!v.ok()) return v;
  v = safety_command_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  if (msg.request == safety_command_t::REQUEST_CLEAR) {
    arm_pending_until_ = clock_.now() + us(config_.arm_request_window);
    auto_arming_ = false;
    arm_sent_ = false;
    spdlog::info("arm requested by {} (REQUEST_CLEAR): arming once the link is up and safety is not STOP (within {} s)",
                 msg.who, config_.arm_request_window);
  }
  return v;
}

bool Bridge::safety_allows(int64_t now) const {
  if (have_safety_ && safety_state_ == safety_t::STATE_STOP) return false;
  if (!config_.require_safety) return true;
  return have_safety_ && now - safety_rx_ <= us(config_.safety_timeout);
}

void Bridge::send(const wire::Packet& packet) {
  if (!transport_->is_open()) return;
  wire::Packet p = packet;
  p.seq = seq_++;
  if (encode(p, frame_) != wire::Status::kOk) return;
  const IoStatus s = transport_->write(frame_.view());
  if (s != IoStatus::kOk) {
    lose_link(s == IoStatus::kHangup ? "write: port hang-up" : "write failed");
    return;
  }
  ++status_msg_.frames_sent;
}

void Bridge::set_link(LinkState state) {
  if (state == link_) return;
  link_ = state;
  status_dirty_ = true;
  if (state == LinkState::kConnected) {
    spdlog::info("link connected on {} (firmware {})", transport_->port(), to_string(fw_state_));
  }
}

void Bridge::lose_link(const char* why) {
  const bool was_up = link_ != LinkState::kDisconnected;
  transport_->close();
  if (was_up) spdlog::warn("link lost on {}: {}; holding (nothing sent), reconnecting", transport_->port(), why);
  if (armed_) spdlog::warn("the firmware stays armed until its watchdog trips; re-arm needed after reconnect");
  armed_ = false;
  arm_sent_ = false;
  have_prev_q_ = false;
  have_fw_counters_ = false;
  rtt_sent_ = -1;
  set_link(LinkState::kDisconnected);
  backoff_s_ = config_.reconnect_min;
  next_attempt_ = clock_.now() + us(backoff_s_);
}

void Bridge::service_link() {
  for (int round = 0; round < 16 && transport_->is_open(); ++round) {
    std::size_t n = 0;
    const IoStatus s = transport_->read(rx_, n);
    if (n > 0) {
      feed(accumulator_, std::span<const std::uint8_t>(rx_.data(), n), [this](wire::Status st, const wire::Packet& p) {
        if (st == wire::Status::kOk) {
          on_packet(p);
        } else if (st == wire::Status::kCrcMismatch) {
          ++host_rx_crc_;
        } else {
          ++host_rx_framing_;
        }
      });
    }
    if (s != IoStatus::kOk) {
      lose_link(s == IoStatus::kHangup ? "port hang-up (EOF, POLLHUP or EIO)" : "read failed");
      return;
    }
    if (n < rx_.size()) return;
  }
}

void Bridge::on_packet(const wire::Packet& packet) {
  const int64_t now = clock_.now();
  last_rx_ = now;
  ++status_msg_.frames_received;
  switch (packet.type) {
    case wire::PacketType::kPong:
      if (link_ == LinkState::kConnecting && packet.pong.token == ping_token_ && !configured_) {
        if (packet.pong.protocol_version != wire::kProtocolVersion) {
          spdlog::error("firmware protocol version {}: expected {}; not connecting", packet.pong.protocol_version,
                        wire::kProtocolVersion);
          return;
        }
        config_seq_ = seq_;
        const wire::ConfigBody base = [this] {
          wire::ConfigBody b = wire::default_config();
          b.slew_us_per_s = config_.slew_us_per_s;
          b.watchdog_ms = config_.watchdog_ms;
          b.late_ms = static_cast<std::uint16_t>(
              std::clamp(static_cast<int>(std::ceil(2000.0 / config_.rate)), 1, static_cast<int>(config_.watchdog_ms)));
          return b;
        }();
        send(make_config(0, calibration_.firmware_config(base)));
        configured_ = true;
      } else {
        ++unused_frames_;
      }
      return;
    case wire::PacketType::kStatus:
      on_status(packet.status, now);
      return;
    default:
      ++unused_frames_;
      return;
  }
}

void Bridge::on_status(const wire::StatusBody& s, int64_t now) {
  const bool was_fault = fw_state_ == wire::ArmState::kFault;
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

  if (rtt_sent_ >= 0 && s.ack_seq == rtt_seq_) {
    status_msg_.round_trip_time = static_cast<double>(now - rtt_sent_) * 1e-6;
    status_msg_.round_trip_time_max = std::max(status_msg_.round_trip_time_max, status_msg_.round_trip_time);
    rtt_sent_ = -1;
  }
  const auto ack_type = static_cast<wire::PacketType>(s.ack_type);
  if (link_ == LinkState::kConnecting && configured_ && ack_type == wire::PacketType::kConfig &&
      s.ack_seq == config_seq_) {
    if (s.ack_result == wire::RequestResult::kInvalidConfig) {
      spdlog::error("firmware refused the configuration from {} (invalid_config)", calibration_.source);
      lose_link("configuration refused");
      return;
    }
    if (s.ack_result == wire::RequestResult::kRefusedArmed) {
      spdlog::warn("firmware is ARMED by an earlier host session: configuration not applied; it will not move "
                   "until its watchdog trips and this bridge is asked to arm");
    }
    armed_ = false;
    backoff_s_ = config_.reconnect_min;
    set_link(LinkState::kConnected);
    if (first_connection_ && config_.auto_arm) {
      if (s.state == wire::ArmState::kDisarmed && !fw_outputs_active_) {
        arm_pending_until_ = now + us(config_.arm_request_window);
        auto_arming_ = true;
        spdlog::info("--auto-arm: firmware at power-up (disarmed, no pulses): arming, rest pose first");
      } else {
        spdlog::warn("--auto-arm ignored: firmware is {} with {} (not at power-up); arm with REQUEST_CLEAR",
                     to_string(s.state), fw_outputs_active_ ? "pulses held" : "no pulses");
      }
    }
    first_connection_ = false;
  }
  if (arm_sent_ && ack_type == wire::PacketType::kArm && s.ack_seq == arm_seq_) {
    arm_sent_ = false;
    if (s.ack_result == wire::RequestResult::kOk && s.state == wire::ArmState::kArmed) {
      armed_ = true;
      arm_pending_until_ = -1;
      auto_arming_ = false;
      status_dirty_ = true;
      spdlog::info("firmware armed");
    }
  } else if (armed_ && s.state != wire::ArmState::kArmed) {
    armed_ = false;
    status_dirty_ = true;
    if (s.state == wire::ArmState::kFault) {
      spdlog::warn("firmware FAULT ({}): pulses held; re-arm with a REQUEST_CLEAR (trocar safety clear)",
                   to_string(s.fault));
    } else {
      spdlog::warn("firmware disarmed: pulses held");
    }
  }
  if (!was_fault && s.state == wire::ArmState::kFault) status_dirty_ = true;
  if (fw_outputs_active_) publish_state(s);
}

void Bridge::publish_state(const wire::StatusBody& s) {
  const std::uint32_t dt_ms = s.uptime_ms - prev_uptime_ms_;
  const bool update_velocity = have_prev_q_ && dt_ms > 0 && dt_ms < 1000;
  for (int i = 0; i < wire::kChannelCount; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const double q = calibration_.to_angle(i, s.applied_us[k]);
    if (update_velocity) {
      state_msg_.velocities[k] = (q - prev_q_[k]) / (static_cast<double>(dt_ms) * 1e-3);
    } else if (!have_prev_q_) {
      state_msg_.velocities[k] = 0.0;
    }
    state_msg_.positions[k] = q;
    if (update_velocity || !have_prev_q_) prev_q_[k] = q;
  }
  if (update_velocity || !have_prev_q_) prev_uptime_ms_ = s.uptime_ms;
  have_prev_q_ = true;
  state_msg_.utime = clock_.wall_utime();
  state_msg_.command_seq = applied_command_seq_;
  node_.publish(config_.state_channel, state_msg_);
  ++state_msg_.seq;
}

void Bridge::tick_disconnected(int64_t now) {
  if (now < next_attempt_) return;
  std::string error;
  if (!transport_->open(error)) {
    if (error != last_error_) spdlog::warn("{}; retrying (backoff up to {} s)", error, config_.reconnect_max);
    last_error_ = error;
    backoff_s_ = std::clamp(backoff_s_ * 2.0, config_.reconnect_min, config_.reconnect_max);
    next_attempt_ = now + us(backoff_s_);
    return;
  }
  last_error_.clear();
  if (++opens_ > 1) ++status_msg_.reconnects;
  status_msg_.port = transport_->port();
  accumulator_.reset();
  configured_ = false;
  have_fw_status_ = false;
  connect_started_ = now;
  last_ping_ = now - us(1.0);
  set_link(LinkState::kConnecting);
  static constexpr std::uint8_t kFlush[1] = {0x00};  // ends any half-received frame at the firmware
  if (transport_->write(kFlush) != IoStatus::kOk) lose_link("write: port hang-up");
}

void Bridge::tick_connecting(int64_t now) {
  if (now - connect_started_ > us(config_.connect_timeout)) {
    lose_link("no answer from the firmware to ping/config");
    backoff_s_ = std::clamp(backoff_s_ * 2.0, config_.reconnect_min, config_.reconnect_max);
    return;
  }
  if (now - last_ping_ >= us(0.1)) {
    last_ping_ = now;
    configured_ = false;
    send(make_ping(0, ++ping_token_));
  }
}

void Bridge::tick_connected(int64_t now) {
  if (now - last_rx_ > us(config_.link_timeout)) {
    lose_link("no frame from the firmware within the link timeout");
    return;
  }
  const bool stop = have_safety_ && safety_state_ == safety_t::STATE_STOP;
  if (armed_ && stop) {
    send(make_disarm(0));  // pulses held; only a REQUEST_CLEAR re-arms
    armed_ = false;
    status_dirty_ = true;
    if (link_ != LinkState::kConnected) return;
  }
  if (!armed_ && arm_pending_until_ >= 0) {
    if (now > arm_pending_until_) {
      spdlog::warn("arm request expired after {} s: {}", config_.arm_request_window,
                   stop ? "safety is STOP" : "no fresh safety_t (is the distance monitor running?)");
      arm_pending_until_ = -1;
    } else if ((safety_allows(now) || (auto_arming_ && !stop)) && (!arm_sent_ || now - last_ping_ > us(0.2))) {
      arm_seq_ = seq_;
      arm_sent_ = true;
      last_ping_ = now;  // reused as the arm retry timer
      ++arm_attempts_;
      send(make_arm(0));
      return;  // the status answering the arm arrives before the next tick
    }
  }
  const bool want_status = ticks_ % status_every_ == 0;
  const std::uint8_t status_flag = want_status ? wire::kCommandFlagRequestStatus : 0;
  if (want_status && rtt_sent_ >= 0 && now - rtt_sent_ > us(1.0)) rtt_sent_ = -1;  // answer lost
  const bool measure = want_status && rtt_sent_ < 0;
  const std::uint16_t seq = seq_;
  if (!armed_) {
    forwarding_ = Forwarding::kNotArmed;
    if (want_status) send(make_get_status(0));
  } else if (!fw_outputs_active_ && !stop && !(have_command_ && safety_allows(now) &&
                                                now - command_rx_ <= us(config_.command_timeout))) {
    // Power-up firmware has no pulses yet: its first command sets them directly (no slew), so it is
    // the configured rest pose, never a stale controller target. Needs no safety verdict (the
    // monitor needs joint state to give one); controller commands still do.
    forwarding_ = Forwarding::kNoCommand;
    sent_pulses_ = initial_pulses_;
    send(make_command(0, sent_pulses_, status_flag));
  } else if (stop) {
    forwarding_ = Forwarding::kSafetyStop;
    send(make_command(0, sent_pulses_, wire::kCommandFlagHold | status_flag));
  } else if (!safety_allows(now)) {
    forwarding_ = Forwarding::kSafetyMissing;
    send(make_command(0, sent_pulses_, wire::kCommandFlagHold | status_flag));
  } else if (have_command_ && now - command_rx_ <= us(config_.command_timeout)) {
    forwarding_ = Forwarding::kForwarding;
    sent_pulses_ = target_pulses_;
    applied_command_seq_ = command_seq_;
    ++forwarded_;
    send(make_command(0, sent_pulses_, status_flag));
  } else {
    forwarding_ = Forwarding::kNoCommand;
    send(make_command(0, sent_pulses_, wire::kCommandFlagHold | status_flag));
  }
  if (measure && link_ == LinkState::kConnected) {
    rtt_seq_ = seq;
    rtt_sent_ = now;
  }
}

void Bridge::fill_counters(bridge_status_t& msg) const {
  msg.crc_errors = host_rx_crc_ + fw_crc_;
  msg.framing_errors = host_rx_framing_ + fw_framing_;
  msg.dropped_frames = fw_dropped_ + unused_frames_;
  msg.late_frames = fw_late_;
  msg.watchdog_trips = fw_trips_;
}

bridge_status_t Bridge::status() const {
  bridge_status_t copy = status_msg_;
  fill_counters(copy);
  return copy;
}

void Bridge::publish_status() {
  status_msg_.utime = clock_.wall_utime();
  switch (link_) {
    case LinkState::kDisconnected: status_msg_.link_state = bridge_status_t::LINK_DISCONNECTED; break;
    case LinkState::kConnecting: status_msg_.link_state = bridge_status_t::LINK_CONNECTING; break;
    case LinkState::kConnected: status_msg_.link_state = bridge_status_t::LINK_CONNECTED; break;
  }
  fill_counters(status_msg_);
  node_.publish(config_.status_channel, status_msg_);
  ++status_msg_.seq;
  last_status_pub_ = clock_.now();
  status_dirty_ = false;
}

void Bridge::tick() {
  const int64_t now = clock_.now();
  switch (link_) {
    case LinkState::kDisconnected:
      forwarding_ = Forwarding::kNoLink;
      tick_disconnected(now);
      break;
    case LinkState::kConnecting:
      forwarding_ = Forwarding::kNoLink;
      tick_connecting(now);
      break;
    case LinkState::kConnected:
      tick_connected(now);
      break;
  }
  ++ticks_;
  if (status_dirty_ || now - last_status_pub_ >= us(1.0 / config_.status_rate)) publish_status();
  heartbeat_.tick([this] { return describe(); });
}

std::string Bridge::describe() const {
  std::ostringstream out;
  out << "running; link=" << to_string(link_) << " firmware=" << (have_fw_status_ ? to_string(fw_state_) : "unknown")
      << " armed=" << (armed_ ? "yes" : "no") << " forwarding=" << to_string(forwarding_)
      << " forwarded=" << forwarded_ << " command_seq=" << command_seq_ << " out_of_range=" << out_of_range_
      << " frames_sent=" << status_msg_.frames_sent << " frames_received=" << status_msg_.frames_received
      << " rtt_ms=" << (status_msg_.round_trip_time < 0 ? -1.0 : status_msg_.round_trip_time * 1e3)
      << " reconnects=" << status_msg_.reconnects << " watchdog_trips=" << fw_trips_ << " fw_crc=" << fw_crc_
      << " fw_framing=" << fw_framing_ << " rx_crc=" << host_rx_crc_ << " rx_framing=" << host_rx_framing_
      << " overruns=" << overruns_ << ' ' << node_.rejection_summary();
  return out.str();
}

int Bridge::run() {
  heartbeat_.publish("starting");
  const auto period_ns = static_cast<int64_t>(std::llround(1e9 / config_.rate));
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
  if (link_ == LinkState::kConnected && armed_) {
    send(make_disarm(0));  // a clean stop leaves the firmware DISARMED, pulses held, no watchdog FAULT
    spdlog::info("disarmed the firmware (pulses held)");
  }
  spdlog::info("stopping (signal {}): forwarded {}, {}", service::stop_signal(), forwarded_, node_.rejection_summary());
  heartbeat_.publish("stopping; " + node_.rejection_summary());
  return 0;
}

}  // namespace trocar::bridge
