#include "bridge_core.hpp"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <utility>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"

namespace trocar::bridge {
namespace {

using config::to_us;
using service::LatchEvent;

constexpr int64_t kArmRetry = 200'000;         // arm packet not acknowledged: send again [us]
constexpr int64_t kRttAnswerLost = 1'000'000;  // a status request unanswered this long is lost [us]

double fastest(const std::array<double, wire::kChannelCount>& slew) {
  return *std::max_element(slew.begin(), slew.end());
}

const BridgeConfig& validated(const BridgeConfig& config, const ArmModel& arm, const Calibration& calibration) {
  calibration.validate();
  config.validate(arm, calibration);
  return config;
}

}  // namespace

BridgeCore::BridgeCore(ArmModel arm, Calibration calibration, BridgeConfig config, int64_t start)
    : arm_(std::move(arm)),
      calibration_(std::move(calibration)),
      config_(validated(config, arm_, calibration_)),
      latch_(service::MonitorWatchConfig{to_us(config_.safety_timeout), config_.require_safety}) {
  slew_ = joint_slew_us_per_s(arm_, calibration_);
  firmware_slew_ = config_.slew_us_per_s != 0
                       ? config_.slew_us_per_s
                       : static_cast<std::uint32_t>(std::clamp(std::ceil(fastest(slew_)), double{wire::kSlewMinUsPerS},
                                                               double{wire::kSlewMaxUsPerS}));
  period_us_ = to_us(1.0 / config_.rate);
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
  status_msg_.round_trip_time = -1.0;
  status_msg_.round_trip_time_max = -1.0;
  status_msg_.link_state = bridge_status_t::LINK_DISCONNECTED;
  if (!config_.auto_arm) {
    // Nothing arms but a release of the latch: an operator's clear that the monitor accepted.
    latch_.latch(safety_t::CAUSE_INTERNAL, "not armed since start-up: arm with `trocar safety clear`", start);
  }
}

// --- output --------------------------------------------------------------------------------------

BridgeOutput BridgeCore::take_output() {
  BridgeOutput out = out_;
  out_.event_count = 0;
  out_.close_port = out_.open_port = out_.flush = false;
  out_.packet_count = 0;
  out_.publish_state = out_.publish_status = false;
  return out;
}

void BridgeCore::event(EventLevel level, const char* format, ...) {
  if (out_.event_count >= BridgeOutput::kMaxEvents) return;
  BridgeEvent& e = out_.events[out_.event_count++];
  e.level = level;
  va_list args;
  va_start(args, format);
  std::vsnprintf(e.text.data(), e.text.size(), format, args);
  va_end(args);
}

void BridgeCore::send(const wire::Packet& packet) {
  if (link_ == LinkState::kDisconnected || out_.packet_count >= BridgeOutput::kMaxPackets) return;
  wire::Packet& p = out_.packets[out_.packet_count++];
  p = packet;
  p.seq = seq_++;
  ++status_msg_.frames_sent;
}

joint_state_t BridgeCore::make_state_message() const {
  joint_state_t msg{};
  msg.num_joints = wire::kChannelCount;
  msg.command_seq = -1;
  msg.command_writer = 0;
  for (int i = 0; i < wire::kChannelCount; ++i) msg.names.push_back("joint" + std::to_string(i + 1));
  msg.positions.assign(wire::kChannelCount, 0.0);
  msg.velocities.assign(wire::kChannelCount, 0.0);
  return msg;
}

void BridgeCore::fill_state(joint_state_t& msg, int64_t wall_utime) {
  for (std::size_t i = 0; i < wire::kChannelCount; ++i) {
    msg.positions[i] = q_[i];
    msg.velocities[i] = qd_[i];
  }
  msg.utime = wall_utime;
  msg.seq = state_seq_++;
  msg.command_seq = applied_command_seq_;
  msg.command_writer = applied_command_writer_;
}

bridge_status_t BridgeCore::status() const {
  bridge_status_t msg = status_msg_;
  switch (link_) {
    case LinkState::kDisconnected:
      msg.link_state = bridge_status_t::LINK_DISCONNECTED;
      break;
    case LinkState::kConnecting:
      msg.link_state = bridge_status_t::LINK_CONNECTING;
      break;
    case LinkState::kConnected:
      msg.link_state = bridge_status_t::LINK_CONNECTED;
      break;
  }
  msg.port = port_;
  msg.crc_errors = host_rx_crc_ + fw_crc_;
  msg.framing_errors = host_rx_framing_ + fw_framing_;
  msg.dropped_frames = fw_dropped_ + unused_frames_;
  msg.late_frames = fw_late_;
  msg.watchdog_trips = fw_trips_;
  msg.armed = armed_;
  msg.stop_latched = latch_.latched();
  msg.stop_cause = latch_.cause();
  msg.stop_reason = latch_.reason();
  return msg;
}

void BridgeCore::fill_status(bridge_status_t& msg, int64_t wall_utime) {
  msg = status();
  msg.utime = wall_utime;
  ++status_msg_.seq;
}

// --- LCM inputs ----------------------------------------------------------------------------------

service::Verdict BridgeCore::on_command(const joint_command_t& msg, int64_t now, int64_t /*now_wall*/) {
  service::Verdict v = service::check_joint_command(msg, arm_, config_.limit_tolerance);
  if (!v.ok()) return v;
  v = command_gate_.check(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  Pulses pulses{};
  int bad = -1;
  double pulse = 0.0;
  if (calibration_.to_pulses(msg.positions.data(), pulses, &bad, &pulse) != MapStatus::kOk) {
    ++out_of_range_;
    const auto k = static_cast<std::size_t>(std::max(bad, 0));
    const JointCalibration& j = calibration_.joints[k];
    return service::Verdict::reject(service::Reject::kOutOfRange,
                                    "joint %d position %.6g rad maps to %.1f us: expected [%u, %u] us (%s)", bad + 1,
                                    msg.positions[k], pulse, static_cast<unsigned>(j.min_us),
                                    static_cast<unsigned>(j.max_us), calibration_.source.c_str());
  }
  command_gate_.accept(msg.auth.writer, msg.seq);
  target_pulses_ = pulses;
  have_command_ = true;
  command_rx_ = now;
  command_seq_ = msg.seq;
  command_writer_ = msg.auth.writer;
  return v;
}

service::Verdict BridgeCore::on_safety(const safety_t& msg, int64_t now, int64_t /*now_wall*/) {
  service::Verdict v = service::check_safety(msg);
  if (!v.ok()) return v;
  if (msg.source != config_.safety_source) {
    return service::Verdict::reject(service::Reject::kOutOfRange, "source '%s': expected '%s'", msg.source.c_str(),
                                    config_.safety_source.c_str());
  }
  v = safety_gate_.admit(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  const LatchEvent e = latch_.follower_verdict(msg, msg.auth.writer, now);
  if (e == LatchEvent::kLatched) {
    on_latch_event(e, now);
  } else if (e == LatchEvent::kReleased) {
    event(EventLevel::kInfo, "stop released: the monitor accepted the clear (writer %016llx, seq %lld); arming",
          static_cast<unsigned long long>(msg.clear_writer), static_cast<long long>(msg.clear_seq));
    status_dirty_ = true;
    start_arming(now);
  }
  return v;
}

service::Verdict BridgeCore::on_safety_command(const safety_command_t& msg, int64_t now, int64_t /*now_wall*/) {
  const service::Verdict v = safety_command_gate_.admit(msg, msg.auth.writer, now);
  if (!v.ok()) return v;
  if (msg.request == safety_command_t::REQUEST_CLEAR && latch_.latched() && !config_.require_safety &&
      !latch_.has_monitor()) {
    // --no-require-safety (bench) and no monitor ever heard: nobody could accept the clear.
    latch_ = service::SafetyLatch(latch_.watch());
    event(EventLevel::kWarn, "stop released by %s's clear without a monitor (--no-require-safety); arming",
          msg.who.c_str());
    status_dirty_ = true;
    start_arming(now);
    return v;
  }
  const LatchEvent e = latch_.follower_command(msg, msg.auth.writer, now);
  if (e == LatchEvent::kLatched) {
    on_latch_event(e, now);
  } else if (e == LatchEvent::kIgnored) {
    event(EventLevel::kInfo, "clear request from '%s' noted: arming once the monitor names it as accepted",
          msg.who.c_str());
  }
  return v;
}

// --- latch ---------------------------------------------------------------------------------------

void BridgeCore::on_latch_event(LatchEvent e, int64_t now) {
  if (e != LatchEvent::kLatched) return;
  event(EventLevel::kWarn, "stop latched (%s): %s; %s", service::safety_cause_name(latch_.cause()), latch_.reason(),
        armed_ ? "disarming the firmware (pulses held)" : "the firmware is not armed");
  status_dirty_ = true;
  enforce_latch(now);
}

void BridgeCore::on_writer_fault(const char* what, int64_t now) {
  on_latch_event(latch_.latch(safety_t::CAUSE_WRITER, what, now), now);
  enforce_latch(now);
}

void BridgeCore::latch_own(const char* reason, int64_t now) {
  if (latch_.latch(safety_t::CAUSE_INTERNAL, reason, now) == LatchEvent::kLatched) {
    event(EventLevel::kWarn, "stop latched: %s; re-arm with `trocar safety clear`", reason);
    status_dirty_ = true;
  }
  enforce_latch(now);
}

void BridgeCore::enforce_latch(int64_t now) {
  if (!latch_.latched()) return;
  arm_pending_until_ = -1;
  arm_sent_ = false;
  ramp_valid_ = false;
  if (!armed_) return;
  armed_ = false;
  status_dirty_ = true;
  forwarding_ = Forwarding::kSafetyStop;
  send_disarm(now);  // pulses held; the firmware refuses commands too
}

void BridgeCore::send_disarm(int64_t now) {
  last_disarm_ = now;
  send(make_disarm(0));
}

void BridgeCore::start_arming(int64_t now) {
  arm_pending_until_ = now + to_us(config_.arm_request_window);
  arm_sent_ = false;
}

// --- the servo period ----------------------------------------------------------------------------

void BridgeCore::tick(int64_t now) {
  on_latch_event(latch_.follower_update(now), now);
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
  if (status_dirty_ || now - last_status_pub_ >= to_us(1.0 / config_.status_rate)) {
    out_.publish_status = true;
    last_status_pub_ = now;
    status_dirty_ = false;
  }
}

bool BridgeCore::shutdown() {
  if (link_ != LinkState::kConnected || !armed_) return false;
  send(make_disarm(0));  // a clean stop leaves the firmware DISARMED, pulses held, no watchdog FAULT
  armed_ = false;
  return true;
}

void BridgeCore::tick_connected(int64_t now) {
  if (now - last_rx_ > to_us(config_.link_timeout)) {
    lose_link("no frame from the firmware within the link timeout", now);
    return;
  }
  enforce_latch(now);
  if (tick_arming(now)) return;  // the status answering the arm arrives before the next tick
  const bool want_status = ticks_ % status_every_ == 0;
  if (want_status && rtt_sent_ >= 0 && now - rtt_sent_ > kRttAnswerLost) rtt_sent_ = -1;
  const bool measure = want_status && rtt_sent_ < 0;
  const std::uint16_t seq = seq_;
  send_motion(now, want_status ? wire::kCommandFlagRequestStatus : 0);
  if (measure && link_ == LinkState::kConnected) {
    rtt_seq_ = seq;
    rtt_sent_ = now;
  }
}

bool BridgeCore::tick_arming(int64_t now) {
  if (armed_ || arm_pending_until_ < 0) return false;
  if (now > arm_pending_until_) {
    char reason[service::SafetyLatch::kReasonSize];
    std::snprintf(reason, sizeof reason,
                  "arm request expired after %g s (the link was down or the firmware did not acknowledge)",
                  config_.arm_request_window);
    arm_pending_until_ = -1;
    latch_own(reason, now);
    return false;
  }
  // Arming moves nothing (the firmware holds its pulses; one without pulses gets the start pose,
  // which needs no verdict): what permits it is the latch being clear, i.e. --auto-arm's power-up
  // or a release by an accepted clear. Commands still need the monitor's verdict.
  if (latch_.latched() || (arm_sent_ && now - arm_sent_at_ <= kArmRetry)) return false;
  arm_seq_ = seq_;
  arm_sent_ = true;
  arm_sent_at_ = now;
  ++arm_attempts_;
  send(make_arm(0));
  return true;
}

void BridgeCore::send_motion(int64_t now, std::uint8_t status_flag) {
  if (!armed_) {
    forwarding_ = Forwarding::kNotArmed;
    ramp_valid_ = false;
    if (status_flag != 0) send(make_get_status(0));
    return;
  }
  if (!fw_outputs_active_) {
    // A firmware without pulses sets its first ones directly, without slew: the start pose, never a
    // controller target. After a firmware reset that is where the arm was (the pulses last seen
    // applied), else the configured rest pose. It needs no monitor verdict: the monitor needs joint
    // state to give one.
    forwarding_ = Forwarding::kStartPose;
    sent_pulses_ = have_applied_ ? applied_ : initial_pulses_;
    ramp_valid_ = false;
    send(make_command(0, sent_pulses_, status_flag));
    return;
  }
  const bool fresh = have_command_ && now - command_rx_ <= to_us(config_.command_timeout);
  if (latch_.allows_motion(now) && fresh) {
    forwarding_ = Forwarding::kForwarding;
    ramp_to(target_pulses_, now);
    applied_command_seq_ = command_seq_;
    applied_command_writer_ = command_writer_;
    ++forwarded_;
    send(make_command(0, sent_pulses_, status_flag));
    return;
  }
  if (!latch_.allows_motion(now)) {
    forwarding_ = latch_.latched() ? Forwarding::kSafetyStop : Forwarding::kSafetyMissing;
  } else {
    forwarding_ = Forwarding::kNoCommand;
  }
  ramp_valid_ = false;  // motion resumes from the pulses the firmware reports then
  send(make_command(0, sent_pulses_, wire::kCommandFlagHold | status_flag));
}

void BridgeCore::ramp_to(const Pulses& target, int64_t now) {
  if (!ramp_valid_) {
    // Motion starts or resumes: from where the arm is, never from a target that moved on meanwhile.
    for (std::size_t i = 0; i < wire::kChannelCount; ++i) ramp_[i] = applied_[i];
    last_ramp_ = now - period_us_;
    ramp_valid_ = true;
  }
  // A late tick does not earn a longer step: at most one period's worth per command.
  const double dt = static_cast<double>(std::clamp<int64_t>(now - last_ramp_, 0, period_us_)) * 1e-6;
  last_ramp_ = now;
  for (std::size_t i = 0; i < wire::kChannelCount; ++i) {
    const double step = slew_[i] * dt;
    ramp_[i] += std::clamp(static_cast<double>(target[i]) - ramp_[i], -step, step);
    sent_pulses_[i] = static_cast<std::uint16_t>(std::lround(ramp_[i]));
  }
}

}  // namespace trocar::bridge
