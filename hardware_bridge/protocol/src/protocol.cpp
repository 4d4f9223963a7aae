#include "trocar/bridge/protocol.hpp"

#include <algorithm>
#include <iterator>

#include "trocar/name_in.hpp"

namespace trocar::wire {

bool operator==(const Packet& a, const Packet& b) {
  std::array<std::uint8_t, kMaxPayloadSize> pa{};
  std::array<std::uint8_t, kMaxPayloadSize> pb{};
  std::size_t na = 0;
  std::size_t nb = 0;
  if (serialize_payload(a, pa.data(), pa.size(), &na) != Status::kOk) return false;
  if (serialize_payload(b, pb.data(), pb.size(), &nb) != Status::kOk) return false;
  return na == nb && std::equal(pa.begin(), pa.begin() + static_cast<std::ptrdiff_t>(na), pb.begin());
}

}  // namespace trocar::wire

namespace trocar::bridge {

namespace {

wire::Packet make(wire::PacketType type, std::uint16_t seq) {
  wire::Packet p{};
  p.type = type;
  p.seq = seq;
  return p;
}

}  // namespace

wire::Status encode(const wire::Packet& packet, EncodedFrame& out) {
  out.size = 0;
  return wire::encode_frame(packet, out.bytes.data(), out.bytes.size(), &out.size);
}

wire::Status decode(std::span<const std::uint8_t> frame, wire::Packet& out) {
  return wire::decode_frame(frame.data(), frame.size(), &out);
}

wire::Packet make_command(std::uint16_t seq, const Pulses& pulse_us, std::uint8_t flags) {
  wire::Packet p = make(wire::PacketType::kCommand, seq);
  std::copy(pulse_us.begin(), pulse_us.end(), p.command.pulse_us);
  p.command.flags = flags;
  return p;
}

wire::Packet make_ping(std::uint16_t seq, std::uint32_t token) {
  wire::Packet p = make(wire::PacketType::kPing, seq);
  p.ping.token = token;
  return p;
}

wire::Packet make_arm(std::uint16_t seq) {
  wire::Packet p = make(wire::PacketType::kArm, seq);
  p.arm.key = wire::kArmKey;
  return p;
}

wire::Packet make_disarm(std::uint16_t seq) { return make(wire::PacketType::kDisarm, seq); }

wire::Packet make_config(std::uint16_t seq, const wire::ConfigBody& config) {
  wire::Packet p = make(wire::PacketType::kConfig, seq);
  p.config = config;
  return p;
}

wire::Packet make_get_status(std::uint16_t seq) { return make(wire::PacketType::kGetStatus, seq); }

wire::Packet make_get_config(std::uint16_t seq) { return make(wire::PacketType::kGetConfig, seq); }

// Tables in enum order, checked against each enum's last value.

std::string_view to_string(wire::Status status) {
  static constexpr const char* kNames[] = {"ok",           "incomplete",   "buffer_too_small", "framing_error",
                                           "crc_mismatch", "unknown_type", "bad_length",       "bad_value"};
  static_assert(std::size(kNames) == static_cast<std::size_t>(wire::Status::kBadValue) + 1);
  return name_in(kNames, status);
}

std::string_view to_string(wire::PacketType type) {
  // Packet types start at 1: 0 is no type.
  static constexpr const char* kNames[] = {"unknown", "command", "status", "ping",       "pong",
                                           "arm",     "disarm",  "config", "get_status", "get_config"};
  static_assert(std::size(kNames) == static_cast<std::size_t>(wire::PacketType::kGetConfig) + 1);
  return name_in(kNames, type);
}

std::string_view to_string(wire::ArmState state) {
  static constexpr const char* kNames[] = {"disarmed", "armed", "fault"};
  static_assert(std::size(kNames) == static_cast<std::size_t>(wire::ArmState::kFault) + 1);
  return name_in(kNames, state);
}

std::string_view to_string(wire::FaultReason reason) {
  static constexpr const char* kNames[] = {"none", "watchdog"};
  static_assert(std::size(kNames) == static_cast<std::size_t>(wire::FaultReason::kWatchdog) + 1);
  return name_in(kNames, reason);
}

std::string_view to_string(wire::RequestResult result) {
  if (result == wire::RequestResult::kNoRequest) return "no_request";  // 0xFF, apart from the others
  static constexpr const char* kNames[] = {"ok",          "not_armed",     "stale_sequence",
                                           "bad_arm_key", "refused_armed", "invalid_config"};
  static_assert(std::size(kNames) == static_cast<std::size_t>(wire::RequestResult::kInvalidConfig) + 1);
  return name_in(kNames, result);
}

}  // namespace trocar::bridge
