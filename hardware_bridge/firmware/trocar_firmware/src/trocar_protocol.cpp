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
};

// Little-endian reader over a buffer whose size the caller has checked.
struct Reader {
  const uint8_t* at;
  uint8_t u8() { return *at++; }
  uint16_t u16() {
    const uint16_t lo = u8();
    const uint16_t hi = u8();
    return static_cast<uint16_t>(lo | (hi << 8));
  }
  uint32_t u32() {
    const uint32_t lo = u16();
    const uint32_t hi = u16();
    return lo | (hi << 16);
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

void write_body(const Packet& p, Writer& w) {
  switch (p.type) {
    case PacketType::kCommand:
      for (uint8_t i = 0; i < kChannelCount; ++i) w.u16(p.command.pulse_us[i]);
      w.u8(p.command.flags);
      break;
    case PacketType::kStatus:
      w.u16(p.status.ack_seq);
      w.u8(p.status.ack_type);
      w.u8(static_cast<uint8_t>(p.status.ack_result));
      w.u8(static_cast<uint8_t>(p.status.state));
      w.u8(static_cast<uint8_t>(p.status.fault));
      w.u8(p.status.flags);
      w.u32(p.status.uptime_ms);
      for (uint8_t i = 0; i < kChannelCount; ++i) w.u16(p.status.applied_us[i]);
      w.u32(p.status.crc_errors);
      w.u32(p.status.framing_errors);
      w.u32(p.status.rejected);
      w.u32(p.status.dropped);
      w.u32(p.status.late);
      w.u32(p.status.watchdog_trips);
      break;
    case PacketType::kPing:
      w.u32(p.ping.token);
      break;
    case PacketType::kPong:
      w.u32(p.pong.token);
      w.u8(p.pong.protocol_version);
      w.u8(p.pong.firmware_major);
      w.u8(p.pong.firmware_minor);
      w.u8(p.pong.board);
      break;
    case PacketType::kArm:
      w.u16(p.arm.key);
      break;
    case PacketType::kConfig:
      for (uint8_t i = 0; i < kChannelCount; ++i) w.u16(p.config.pulse_min_us[i]);
      for (uint8_t i = 0; i < kChannelCount; ++i) w.u16(p.config.pulse_max_us[i]);
      w.u32(p.config.slew_us_per_s);
      w.u16(p.config.watchdog_ms);
      w.u16(p.config.late_ms);
      break;
    case PacketType::kDisarm:
    case PacketType::kGetStatus:
    case PacketType::kGetConfig:
      break;
  }
}

// Reads the body of an already length-checked payload; returns kBadValue on an out-of-range field.
Status read_body(PacketType type, Reader& r, Packet* p) {
  switch (type) {
    case PacketType::kCommand:
      for (uint8_t i = 0; i < kChannelCount; ++i) p->command.pulse_us[i] = r.u16();
      p->command.flags = r.u8();
      if ((p->command.flags & ~kCommandFlagsMask) != 0) return Status::kBadValue;
      break;
    case PacketType::kStatus: {
      p->status.ack_seq = r.u16();
      p->status.ack_type = r.u8();
      const uint8_t result = r.u8();
      const uint8_t state = r.u8();
      const uint8_t fault = r.u8();
      p->status.flags = r.u8();
      p->status.uptime_ms = r.u32();
      for (uint8_t i = 0; i < kChannelCount; ++i) p->status.applied_us[i] = r.u16();
      p->status.crc_errors = r.u32();
      p->status.framing_errors = r.u32();
      p->status.rejected = r.u32();
      p->status.dropped = r.u32();
      p->status.late = r.u32();
      p->status.watchdog_trips = r.u32();
      if (p->status.ack_type != 0 && body_size(p->status.ack_type) < 0) return Status::kBadValue;
      if (!is_request_result(result)) return Status::kBadValue;
      if (state > static_cast<uint8_t>(ArmState::kFault)) return Status::kBadValue;
      if (fault > static_cast<uint8_t>(FaultReason::kWatchdog)) return Status::kBadValue;
      if ((p->status.flags & ~kStatusFlagsMask) != 0) return Status::kBadValue;
      p->status.ack_result = static_cast<RequestResult>(result);
      p->status.state = static_cast<ArmState>(state);
      p->status.fault = static_cast<FaultReason>(fault);
      break;
    }
    case PacketType::kPing:
      p->ping.token = r.u32();
      break;
    case PacketType::kPong:
      p->pong.token = r.u32();
      p->pong.protocol_version = r.u8();
      p->pong.firmware_major = r.u8();
      p->pong.firmware_minor = r.u8();
      p->pong.board = r.u8();
      break;
    case PacketType::kArm:
      p->arm.key = r.u16();
      break;
    case PacketType::kConfig:
      for (uint8_t i = 0; i < kChannelCount; ++i) p->config.pulse_min_us[i] = r.u16();
      for (uint8_t i = 0; i < kChannelCount; ++i) p->config.pulse_max_us[i] = r.u16();
      p->config.slew_us_per_s = r.u32();
      p->config.watchdog_ms = r.u16();
      p->config.late_ms = r.u16();
      break;
    case PacketType::kDisarm:
    case PacketType::kGetStatus:
    case PacketType::kGetConfig:
      break;
  }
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
  w.u8(static_cast<uint8_t>(packet.type));
  w.u16(packet.seq);
  write_body(packet, w);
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
  parsed.type = static_cast<PacketType>(r.u8());
  parsed.seq = r.u16();
  const Status s = read_body(parsed.type, r, &parsed);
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
