#pragma once

// Host-side view of the trocar wire protocol: the C++11 core (trocar_protocol.h, in the firmware
// sketch's src/ folder, compiled into the firmware and here) plus C++20 conveniences that the
// firmware cannot use (spans, string names, packet builders). Nothing here allocates; everything
// returns a wire::Status.

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "trocar_protocol.h"

namespace trocar::wire {

//! True if both packets serialise to the same payload (same type, sequence and body).
bool operator==(const Packet& a, const Packet& b);

}  // namespace trocar::wire

namespace trocar::bridge {

namespace wire = trocar::wire;

//! Six pulse widths, one per channel (joint 1..6) [µs].
using Pulses = std::array<std::uint16_t, wire::kChannelCount>;

//! One encoded frame in fixed storage: COBS(payload) followed by the 0x00 delimiter.
struct EncodedFrame {
  std::array<std::uint8_t, wire::kMaxFrameSize> bytes{};  //!< the first `size` bytes are the frame
  std::size_t size = 0;                                   //!< frame length including the delimiter [bytes]

  //! The frame bytes.
  std::span<const std::uint8_t> view() const { return {bytes.data(), size}; }
};

//! Encodes `packet` into `out`; kBadValue for a packet whose type is not a PacketType.
wire::Status encode(const wire::Packet& packet, EncodedFrame& out);

//! Decodes one frame (with or without its trailing 0x00) into `out`.
wire::Status decode(std::span<const std::uint8_t> frame, wire::Packet& out);

//! A command packet: six targets [µs] and kCommandFlag* bits.
wire::Packet make_command(std::uint16_t seq, const Pulses& pulse_us, std::uint8_t flags = 0);
//! A ping packet carrying `token`.
wire::Packet make_ping(std::uint16_t seq, std::uint32_t token);
//! An arm packet with the correct key (wire::kArmKey).
wire::Packet make_arm(std::uint16_t seq);
//! A disarm packet.
wire::Packet make_disarm(std::uint16_t seq);
//! A config packet carrying `config`.
wire::Packet make_config(std::uint16_t seq, const wire::ConfigBody& config);
//! A get_status packet.
wire::Packet make_get_status(std::uint16_t seq);
//! A get_config packet.
wire::Packet make_get_config(std::uint16_t seq);

//! Name of a status code, e.g. "crc_mismatch".
std::string_view to_string(wire::Status status);
//! Name of a packet type, e.g. "command"; "unknown" for other values.
std::string_view to_string(wire::PacketType type);
//! Name of an arm state: "disarmed", "armed" or "fault".
std::string_view to_string(wire::ArmState state);
//! Name of a fault reason: "none" or "watchdog".
std::string_view to_string(wire::FaultReason reason);
//! Name of a request result, e.g. "not_armed".
std::string_view to_string(wire::RequestResult result);

//! Feeds `bytes` through `accumulator`, calling `on_frame(status, packet)` for every delimiter that
//! ends a non-empty frame (status kOk: `packet` is valid; otherwise the reason it was dropped).
//! Returns the number of frames reported.
template <typename OnFrame>
std::size_t feed(wire::FrameAccumulator& accumulator, std::span<const std::uint8_t> bytes, OnFrame&& on_frame) {
  std::size_t frames = 0;
  wire::Packet packet{};
  for (const std::uint8_t b : bytes) {
    const wire::Status s = accumulator.push(b, &packet);
    if (s == wire::Status::kIncomplete) continue;
    ++frames;
    on_frame(s, static_cast<const wire::Packet&>(packet));
  }
  return frames;
}

}  // namespace trocar::bridge
