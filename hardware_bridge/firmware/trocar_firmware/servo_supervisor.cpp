#include "servo_supervisor.h"

namespace trocar {
namespace firmware {

using wire::ArmState;
using wire::Packet;
using wire::PacketType;
using wire::RequestResult;

ServoSupervisor::ServoSupervisor(uint8_t board)
    : config_(wire::default_config()),
      state_(ArmState::kDisarmed),
      fault_(wire::FaultReason::kNone),
      board_(board),
      outputs_active_(false),
      clamped_(false),
      have_seq_(false),
      first_command_(true),
      last_seq_(0),
      tx_seq_(0),
      ack_seq_(0),
      ack_type_(0),
      ack_result_(RequestResult::kNoRequest),
      last_command_ms_(0),
      slew_budget_(0),
      target_us_(),
      applied_us_(),
      crc_errors_(0),
      framing_errors_(0),
      rejected_(0),
      dropped_(0),
      late_(0),
      watchdog_trips_(0) {}

void ServoSupervisor::count_frame_error(wire::Status status) {
  switch (status) {
    case wire::Status::kCrcMismatch:
      ++crc_errors_;
      break;
    case wire::Status::kFramingError:
    case wire::Status::kBufferTooSmall:
      ++framing_errors_;
      break;
    case wire::Status::kUnknownType:
    case wire::Status::kBadLength:
    case wire::Status::kBadValue:
      ++rejected_;
      break;
    case wire::Status::kOk:
    case wire::Status::kIncomplete:
      break;
  }
}

uint16_t ServoSupervisor::clamp(uint8_t channel, uint16_t pulse_us, bool* clamped) const {
  if (pulse_us < config_.pulse_min_us[channel]) {
    *clamped = true;
    return config_.pulse_min_us[channel];
  }
  if (pulse_us > config_.pulse_max_us[channel]) {
    *clamped = true;
    return config_.pulse_max_us[channel];
  }
  return pulse_us;
}

void ServoSupervisor::hold() {
  // Stop where we are: the targets become the pulses being output now.
  for (uint8_t i = 0; i < wire::kChannelCount; ++i) target_us_[i] = applied_us_[i];
  slew_budget_ = 0;
}

bool ServoSupervisor::handle(const Packet& packet, uint32_t now_ms, Packet* reply) {
  // A packet is "newer" if its sequence number is 1..32767 ahead of the newest seen (mod 2^16).
  const uint16_t ahead = static_cast<uint16_t>(packet.seq - last_seq_);
  const bool newer = !have_seq_ || (ahead >= 1 && ahead < 0x8000u);
  RequestResult result = RequestResult::kOk;
  bool answer = true;

  if (packet.type == PacketType::kArm) {
    if (packet.arm.key != wire::kArmKey) {
      result = RequestResult::kBadArmKey;
      ++rejected_;
    } else {
      // Arming resynchronises the sequence numbers: a restarted host starts again from here.
      state_ = ArmState::kArmed;
      fault_ = wire::FaultReason::kNone;
      have_seq_ = true;
      last_seq_ = packet.seq;
      first_command_ = true;
      last_command_ms_ = now_ms;
      hold();
    }
  } else {
    if (newer) {
      if (have_seq_) dropped_ += static_cast<uint16_t>(ahead - 1);
      have_seq_ = true;
      last_seq_ = packet.seq;
    }
    switch (packet.type) {
      case PacketType::kCommand:
        answer = (packet.command.flags & wire::kCommandFlagRequestStatus) != 0;
        if (!newer) {
          result = RequestResult::kStaleSequence;
          ++rejected_;
        } else if (state_ != ArmState::kArmed) {
          result = RequestResult::kNotArmed;
          ++rejected_;
        } else {
          if (!first_command_ && static_cast<uint32_t>(now_ms - last_command_ms_) > config_.late_ms) ++late_;
          first_command_ = false;
          last_command_ms_ = now_ms;
          if ((packet.command.flags & wire::kCommandFlagHold) == 0) {
            bool clamped = false;
            for (uint8_t i = 0; i < wire::kChannelCount; ++i) {
              target_us_[i] = clamp(i, packet.command.pulse_us[i], &clamped);
            }
            clamped_ = clamped;
            if (!outputs_active_) {
              // First pulses since power-up: the servo position is unknown, so there is nothing to
              // slew from; the servo moves to the first target at its own speed.
              for (uint8_t i = 0; i < wire::kChannelCount; ++i) applied_us_[i] = target_us_[i];
              outputs_active_ = true;
            }
          }
        }
        break;
      case PacketType::kDisarm:
        state_ = ArmState::kDisarmed;
        fault_ = wire::FaultReason::kNone;
        hold();
        break;
      case PacketType::kConfig:
        if (state_ == ArmState::kArmed) {
          result = RequestResult::kRefusedArmed;
          ++rejected_;
        } else if (!wire::validate_config(packet.config)) {
          result = RequestResult::kInvalidConfig;
          ++rejected_;
        } else {
          config_ = packet.config;
        }
        break;
      case PacketType::kPing:
      case PacketType::kGetStatus:
      case PacketType::kGetConfig:
        break;
      case PacketType::kStatus:
      case PacketType::kPong:
      case PacketType::kArm:
        // Firmware-to-host types arriving here are not requests.
        ++rejected_;
        return false;
    }
  }

  ack_seq_ = packet.seq;
  ack_type_ = static_cast<uint8_t>(packet.type);
  ack_result_ = result;
  if (!answer) return false;

  if (packet.type == PacketType::kPing) {
    *reply = Packet();
    reply->type = PacketType::kPong;
    reply->seq = tx_seq_++;
    reply->pong.token = packet.ping.token;
    reply->pong.protocol_version = wire::kProtocolVersion;
    reply->pong.firmware_major = kFirmwareMajor;
    reply->pong.firmware_minor = kFirmwareMinor;
    reply->pong.board = board_;
  } else if (packet.type == PacketType::kGetConfig) {
    *reply = Packet();
    reply->type = PacketType::kConfig;
    reply->seq = tx_seq_++;
    reply->config = config_;
  } else {
    fill_status(reply, now_ms, false);
  }
  return true;
}

bool ServoSupervisor::poll(uint32_t now_ms, Packet* reply) {
  if (state_ != ArmState::kArmed) return false;
  if (static_cast<uint32_t>(now_ms - last_command_ms_) <= config_.watchdog_ms) return false;
  state_ = ArmState::kFault;
  fault_ = wire::FaultReason::kWatchdog;
  ++watchdog_trips_;
  hold();
  fill_status(reply, now_ms, true);
  return true;
}

void ServoSupervisor::step_frames(uint16_t frames) {
  if (!outputs_active_ || frames == 0) return;
  if (frames > kFramesPerSecond) frames = kFramesPerSecond;
  bool moving = false;
  for (uint8_t i = 0; i < wire::kChannelCount; ++i) moving = moving || applied_us_[i] != target_us_[i];
  if (!moving) {
    slew_budget_ = 0;
    return;
  }
  // The budget is kept in units of 1/kFramesPerSecond µs so that slew rates that are not a multiple
  // of 50 µs/s still average out exactly.
  slew_budget_ += config_.slew_us_per_s * frames;
  const uint32_t step = slew_budget_ / kFramesPerSecond;
  slew_budget_ -= step * kFramesPerSecond;
  for (uint8_t i = 0; i < wire::kChannelCount; ++i) {
    const uint16_t a = applied_us_[i];
    const uint16_t t = target_us_[i];
    if (a < t) {
      applied_us_[i] = (static_cast<uint32_t>(t - a) > step) ? static_cast<uint16_t>(a + step) : t;
    } else if (a > t) {
      applied_us_[i] = (static_cast<uint32_t>(a - t) > step) ? static_cast<uint16_t>(a - step) : t;
    }
  }
}

void ServoSupervisor::fill_status(Packet* reply, uint32_t now_ms, bool unsolicited) {
  *reply = Packet();
  reply->type = PacketType::kStatus;
  reply->seq = tx_seq_++;
  wire::StatusBody& s = reply->status;
  s.ack_seq = ack_seq_;
  s.ack_type = ack_type_;
  s.ack_result = ack_result_;
  s.state = state_;
  s.fault = fault_;
  uint8_t flags = 0;
  bool slewing = false;
  for (uint8_t i = 0; i < wire::kChannelCount; ++i) {
    s.applied_us[i] = outputs_active_ ? applied_us_[i] : 0;
    slewing = slewing || applied_us_[i] != target_us_[i];
  }
  if (outputs_active_) flags |= wire::kStatusFlagOutputsActive;
  if (slewing) flags |= wire::kStatusFlagSlewing;
  if (clamped_) flags |= wire::kStatusFlagClamped;
  if (unsolicited) flags |= wire::kStatusFlagUnsolicited;
  s.flags = flags;
  s.uptime_ms = now_ms;
  s.crc_errors = crc_errors_;
  s.framing_errors = framing_errors_;
  s.rejected = rejected_;
  s.dropped = dropped_;
  s.late = late_;
  s.watchdog_trips = watchdog_trips_;
}

}  // namespace firmware
}  // namespace trocar
