// trocar wire protocol: CRC, COBS, packet layouts, frame accumulator. See trocar_protocol.h.
// Compiled into the firmware and the host library alike: C++11, no STL, no heap.
#include "trocar_protocol.h"

namespace trocar {
namespace wire {
namespace {

// Little-endian writer over a fixed buffer; the caller checks the total size beforehand.
struct Writer {
  uint8_t* at;
  void u8(uint8_t v) { *at++ = v; }
  void u16(uint16_t v) {
    u8(static_cast<uint8_t>(v & 0xFFu));
    u8(static_cast<uint8_t>(v >> 8));
  }
  void u32(uint32_t v) {
    u16(static_cast<uint16_t>(v & 0xFFFFu));
    u16(static_cast<uint16_t>(v >> 16));
  }
  //! An enum sent as one byte.
  template <typename E>
  void e8(E v) {
    u8(static_cast<uint8_t>(v));
  }
};

// Little-endian reader over a buffer whose size the caller has checked; each call fills its field.
struct Reader {
  const uint8_t* at;
  void u8(uint8_t& v) { v = *at++; }
  void u16(uint16_t& v) {
    const uint16_t lo = *at++;  // uint16_t, not uint8_t: hi << 8 must not overflow the AVR's 16-bit int
    const uint16_t hi = *at++;
    v = static_cast<uint16_t>(lo | (hi << 8));
  }
  void u32(uint32_t& v) {
    uint16_t lo = 0;
    uint16_t hi = 0;
    u16(lo);
    u16(hi);
    v = static_cast<uint32_t>(lo) | (static_cast<uint32_t>(hi) << 16);
  }
  //! An enum sent as one byte: any byte is stored (the enums are uint8_t based), check_values()
  //! rejects one that names no enumerator.
  template <typename E>
  void e8(E& v) {
    uint8_t raw = 0;
    u8(raw);
    v = static_cast<E>(raw);
  }
};

constexpr size_t kCommandBodySize = 2 * kChannelCount + 1;
constexpr size_t kStatusBodySize = 2 + 1 + 1 + 1 + 1 + 1 + 4 + 2 * kChannelCount + 6 * 4;
constexpr size_t kPingBodySize = 4;
constexpr size_t kPongBodySize = 8;
constexpr size_t kArmBodySize = 2;
constexpr size_t kConfigBodySize = 4 * kChannelCount + 4 + 2 + 2;

bool is_request_result(uint8_t v) {
  return v <= static_cast<uint8_t>(RequestResult::kInvalidConfig) ||
         v == static_cast<uint8_t>(RequestResult::kNoRequest);
}

// Every body's fields in wire order, written once for both directions: `io` is a Writer (with a
// const Packet) or a Reader.
template <typename Io, typename P>
void body_fields(Io& io, P& p) {
  switch (p.type) {
    case PacketType::kCommand:
      for (uint8_t i = 0; i < kChannelCount; ++i) io.u16(p.command.pulse_us[i]);
      io.u8(p.command.flags);
      break;
    case PacketType::kStatus:
      io.u16(p.status.ack_seq);
      io.u8(p.status.ack_type);
      io.e8(p.status.ack_result);
      io.e8(p.status.state);
      io.e8(p.status.fault);
      io.u8(p.status.flags);
      io.u32(p.status.uptime_ms);
      for (uint8_t i = 0; i < kChannelCount; ++i) io.u16(p.status.applied_us[i]);
      io.u32(p.status.crc_errors);
      io.u32(p.status.framing_errors);
      io.u32(p.status.rejected);
      io.u32(p.status.dropped);
      io.u32(p.status.late);
      io.u32(p.status.watchdog_trips);
      break;
    case PacketType::kPing:
      io.u32(p.ping.token);
      break;
    case PacketType::kPong:
      io.u32(p.pong.token);
      io.u8(p.pong.protocol_version);
      io.u8(p.pong.firmware_major);
      io.u8(p.pong.firmware_minor);
      io.u8(p.pong.board);
      break;
    case PacketType::kArm:
      io.u16(p.arm.key);
      break;
    case PacketType::kConfig:
      for (uint8_t i = 0; i < kChannelCount; ++i) io.u16(p.config.pulse_min_us[i]);
      for (uint8_t i = 0; i < kChannelCount; ++i) io.u16(p.config.pulse_max_us[i]);
      io.u32(p.config.slew_us_per_s);
      io.u16(p.config.watchdog_ms);
      io.u16(p.config.late_ms);
      break;
    case PacketType::kDisarm:
    case PacketType::kGetStatus:
    case PacketType::kGetConfig:
      break;
  }
}

// kBadValue for a field out of the range its type allows (reserved flags, an enum byte naming no
// enumerator), else kOk.
Status check_values(const Packet& p) {
  if (p.type == PacketType::kCommand && (p.command.flags & ~kCommandFlagsMask) != 0) return Status::kBadValue;
  if (p.type != PacketType::kStatus) return Status::kOk;
  const StatusBody& s = p.status;
  if (s.ack_type != 0 && body_size(s.ack_type) < 0) return Status::kBadValue;
  if (!is_request_result(static_cast<uint8_t>(s.ack_result))) return Status::kBadValue;
  if (static_cast<uint8_t>(s.state) > static_cast<uint8_t>(ArmState::kFault)) return Status::kBadValue;
  if (static_cast<uint8_t>(s.fault) > static_cast<uint8_t>(FaultReason::kWatchdog)) return Status::kBadValue;
  if ((s.flags & ~kStatusFlagsMask) != 0) return Status::kBadValue;
  return Status::kOk;
}

}  // namespace

int body_size(uint8_t type) {
  switch (static_cast<PacketType>(type)) {
    case PacketType::kCommand:
      return static_cast<int>(kCommandBodySize);
    case PacketType::kStatus:
      return static_cast<int>(kStatusBodySize);
    case PacketType::kPing:
      return static_cast<int>(kPingBodySize);
    case PacketType::kPong:
      return static_cast<int>(kPongBodySize);
    case PacketType::kArm:
      return static_cast<int>(kArmBodySize);
    case PacketType::kConfig:
      return static_cast<int>(kConfigBodySize);
    case PacketType::kDisarm:
    case PacketType::kGetStatus:
    case PacketType::kGetConfig:
      return 0;
  }
  return -1;
}

uint16_t crc16_ccitt_false(const uint8_t* data, size_t size, uint16_t crc) {
  for (size_t i = 0; i < size; ++i) {
    crc = static_cast<uint16_t>(crc ^ (static_cast<uint16_t>(data[i]) << 8));
    for (uint8_t bit = 0; bit < 8; ++bit) {
      crc = (crc & 0x8000u) ? static_cast<uint16_t>((crc << 1) ^ 0x1021u) : static_cast<uint16_t>(crc << 1);
    }
  }
  return crc;
}

Status cobs_encode(const uint8_t* data, size_t size, uint8_t* out, size_t capacity, size_t* written) {
  // One code byte per block of up to 254 non-zero bytes; payloads here are far below 254 bytes, so
  // the encoding is always size + 1 bytes and no 0xFF (full block) code is ever needed.
  if (size > 254 || capacity < size + 1) return Status::kBufferTooSmall;
  size_t code_at = 0;
  size_t o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < size; ++i) {
    if (data[i] == 0) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    } else {
      out[o++] = data[i];
      ++code;
    }
  }
  out[code_at] = code;
  *written = o;
  return Status::kOk;
}

Status cobs_decode(const uint8_t* data, size_t size, uint8_t* out, size_t capacity, size_t* written) {
  size_t o = 0;
  size_t i = 0;
  while (i < size) {
    const uint8_t code = data[i++];
    if (code == 0) return Status::kFramingError;
    for (uint8_t k = 1; k < code; ++k) {
      if (i >= size || data[i] == 0) return Status::kFramingError;
      if (o >= capacity) return Status::kBufferTooSmall;
      out[o++] = data[i++];
    }
    if (code != 0xFF && i < size) {
      if (o >= capacity) return Status::kBufferTooSmall;
      out[o++] = 0;
    }
  }
  *written = o;
  return Status::kOk;
}

Status serialize_payload(const Packet& packet, uint8_t* out, size_t capacity, size_t* written) {
  const int body = body_size(static_cast<uint8_t>(packet.type));
  if (body < 0) return Status::kBadValue;
  const size_t total = kHeaderSize + static_cast<size_t>(body) + kCrcSize;
  if (capacity < total) return Status::kBufferTooSmall;
  Writer w = {out};
  w.e8(packet.type);
  w.u16(packet.seq);
  body_fields(w, packet);
  w.u16(crc16_ccitt_false(out, total - kCrcSize, 0xFFFF));
  *written = total;
  return Status::kOk;
}

Status parse_payload(const uint8_t* payload, size_t size, Packet* packet) {
  if (size < kHeaderSize + kCrcSize) return Status::kFramingError;
  const uint16_t crc = static_cast<uint16_t>(payload[size - 2] | (payload[size - 1] << 8));
  if (crc16_ccitt_false(payload, size - kCrcSize, 0xFFFF) != crc) return Status::kCrcMismatch;
  const int body = body_size(payload[0]);
  if (body < 0) return Status::kUnknownType;
  if (size != kHeaderSize + static_cast<size_t>(body) + kCrcSize) return Status::kBadLength;
  Packet parsed = Packet();
  Reader r = {payload};
  r.e8(parsed.type);  // a PacketType: body_size() knew it
  r.u16(parsed.seq);
  body_fields(r, parsed);
  const Status s = check_values(parsed);
  if (s != Status::kOk) return s;
  *packet = parsed;
  return Status::kOk;
}

Status encode_frame(const Packet& packet, uint8_t* out, size_t capacity, size_t* written) {
  uint8_t payload[kMaxPayloadSize];
  size_t payload_size = 0;
  const Status s = serialize_payload(packet, payload, sizeof(payload), &payload_size);
  if (s != Status::kOk) return s;
  size_t encoded = 0;
  if (capacity < 1) return Status::kBufferTooSmall;
  const Status e = cobs_encode(payload, payload_size, out, capacity - 1, &encoded);
  if (e != Status::kOk) return e;
  out[encoded] = 0;
  *written = encoded + 1;
  return Status::kOk;
}

Status decode_frame(const uint8_t* frame, size_t size, Packet* packet) {
  if (size > 0 && frame[size - 1] == 0) --size;
  if (size > kMaxFrameSize - 1) return Status::kFramingError;
  uint8_t payload[kMaxPayloadSize];
  size_t payload_size = 0;
  const Status s = cobs_decode(frame, size, payload, sizeof(payload), &payload_size);
  if (s == Status::kBufferTooSmall) return Status::kFramingError;
  if (s != Status::kOk) return s;
  return parse_payload(payload, payload_size, packet);
}

bool validate_config(const ConfigBody& config) {
  for (uint8_t i = 0; i < kChannelCount; ++i) {
    if (config.pulse_min_us[i] < kPulseHardMinUs || config.pulse_max_us[i] > kPulseHardMaxUs) return false;
    if (config.pulse_min_us[i] >= config.pulse_max_us[i]) return false;
  }
  if (config.slew_us_per_s < kSlewMinUsPerS || config.slew_us_per_s > kSlewMaxUsPerS) return false;
  if (config.watchdog_ms < kWatchdogMinMs || config.watchdog_ms > kWatchdogMaxMs) return false;
  return config.late_ms >= 1 && config.late_ms <= config.watchdog_ms;
}

ConfigBody default_config() {
  ConfigBody c;
  for (uint8_t i = 0; i < kChannelCount; ++i) {
    c.pulse_min_us[i] = kDefaultPulseMinUs;
    c.pulse_max_us[i] = kDefaultPulseMaxUs;
  }
  c.slew_us_per_s = kDefaultSlewUsPerS;
  c.watchdog_ms = kDefaultWatchdogMs;
  c.late_ms = kDefaultLateMs;
  return c;
}

FrameAccumulator::FrameAccumulator() : buffer_(), size_(0), remaining_(0), code_(0), overflow_(false) {}

void FrameAccumulator::reset() {
  size_ = 0;
  remaining_ = 0;
  code_ = 0;
  overflow_ = false;
}

Status FrameAccumulator::push(uint8_t byte, Packet* packet) {
  if (byte == 0) {
    // Delimiter: the frame ends here whatever state it is in; the next byte starts afresh.
    const bool started = code_ != 0 || overflow_;
    const bool complete = remaining_ == 0 && !overflow_;
    const uint8_t size = size_;
    reset();
    if (!started) return Status::kIncomplete;  // empty frame: ignored
    if (!complete) return Status::kFramingError;
    return parse_payload(buffer_, size, packet);
  }
  if (overflow_) return Status::kIncomplete;
  if (remaining_ == 0) {
    // Code byte. The zero a finished short block stands for is only emitted now, once another
    // block follows: the last block of a frame has no trailing zero.
    if (code_ != 0 && code_ != 0xFF) {
      if (size_ >= kMaxPayloadSize) {
        overflow_ = true;
        return Status::kIncomplete;
      }
      buffer_[size_++] = 0;
    }
    code_ = byte;
    remaining_ = static_cast<uint8_t>(byte - 1);
    return Status::kIncomplete;
  }
  if (size_ >= kMaxPayloadSize) {
    overflow_ = true;
    return Status::kIncomplete;
  }
  buffer_[size_++] = byte;
  --remaining_;
  return Status::kIncomplete;
}

}  // namespace wire
}  // namespace trocar
