// Wire protocol between the host bridge and the firmware: CRC and COBS against published and
// independently computed vectors, the byte layout of docs/bridge_protocol.md, round trips of every
// packet type, the frame accumulator's resynchronisation, and seeded corruption (bit flips,
// truncation, insertion, substitution, noise) that must never yield an accepted packet.
//
// TROCAR_TEST_CASES=<n> sets the number of random cases per randomized test (default 20000).
// A corrupted frame passes every check with probability about 2^-16 (CRC-16) times the chance that the
// corruption leaves valid COBS of the right length, so "never" holds for any case count a test can run
// (measured: no acceptance in 10^7 corrupted frames, see docs/bridge_protocol.md).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <vector>

#include "trocar/bridge/protocol.hpp"

namespace {

using trocar::bridge::EncodedFrame;
using trocar::bridge::Pulses;
namespace wire = trocar::wire;
using wire::Packet;
using wire::PacketType;
using wire::Status;
using Bytes = std::vector<std::uint8_t>;

int test_cases() {
  const char* value = std::getenv("TROCAR_TEST_CASES");
  return value != nullptr && std::atoi(value) > 0 ? std::atoi(value) : 20000;
}

Bytes encode(const Packet& p) {
  EncodedFrame f;
  EXPECT_EQ(trocar::bridge::encode(p, f), Status::kOk);
  return Bytes(f.bytes.begin(), f.bytes.begin() + static_cast<std::ptrdiff_t>(f.size));
}

// Every packet the accumulator accepts from `bytes` (fed after a 0x00 so it starts in sync).
std::vector<Packet> accepted(const Bytes& bytes) {
  wire::FrameAccumulator acc;
  std::vector<Packet> out;
  Packet p{};
  EXPECT_EQ(acc.push(0, &p), Status::kIncomplete);
  for (const std::uint8_t b : bytes) {
    if (acc.push(b, &p) == Status::kOk) out.push_back(p);
  }
  if (acc.push(0, &p) == Status::kOk) out.push_back(p);
  return out;
}

// Every verdict but kIncomplete of a fresh accumulator fed `stream` byte by byte; `last` is the
// last packet it decoded.
std::vector<Status> verdicts_of(const Bytes& stream, Packet& last) {
  wire::FrameAccumulator acc;
  std::vector<Status> verdicts;
  for (const std::uint8_t b : stream) {
    const Status s = acc.push(b, &last);
    if (s != Status::kIncomplete) verdicts.push_back(s);
  }
  return verdicts;
}

constexpr PacketType kAllTypes[] = {PacketType::kCommand, PacketType::kStatus,    PacketType::kPing,
                                    PacketType::kPong,    PacketType::kArm,       PacketType::kDisarm,
                                    PacketType::kConfig,  PacketType::kGetStatus, PacketType::kGetConfig};

// A valid packet of `type` with random field values (enums within range).
Packet random_packet(PacketType type, std::mt19937& rng) {
  std::uniform_int_distribution<std::uint32_t> u32;
  auto u16 = [&] { return static_cast<std::uint16_t>(u32(rng)); };
  auto u8 = [&] { return static_cast<std::uint8_t>(u32(rng)); };
  Packet p{};
  p.type = type;
  p.seq = u16();
  switch (type) {
    case PacketType::kCommand:
      for (auto& v : p.command.pulse_us) v = static_cast<std::uint16_t>(500 + u32(rng) % 2001);
      p.command.flags = static_cast<std::uint8_t>(u8() & wire::kCommandFlagsMask);
      break;
    case PacketType::kStatus: {
      constexpr PacketType kAck[] = {PacketType::kCommand, PacketType::kPing, PacketType::kConfig};
      p.status.ack_seq = u16();
      p.status.ack_type = static_cast<std::uint8_t>(kAck[u32(rng) % 3]);
      p.status.ack_result = static_cast<wire::RequestResult>(u32(rng) % 6);
      p.status.state = static_cast<wire::ArmState>(u32(rng) % 3);
      p.status.fault = static_cast<wire::FaultReason>(u32(rng) % 2);
      p.status.flags = static_cast<std::uint8_t>(u8() & wire::kStatusFlagsMask);
      p.status.uptime_ms = u32(rng);
      for (auto& v : p.status.applied_us) v = u16();
      p.status.crc_errors = u32(rng);
      p.status.framing_errors = u32(rng);
      p.status.rejected = u32(rng);
      p.status.dropped = u32(rng);
      p.status.late = u32(rng);
      p.status.watchdog_trips = u32(rng);
      break;
    }
    case PacketType::kPing:
      p.ping.token = u32(rng);
      break;
    case PacketType::kPong:
      p.pong = {u32(rng), u8(), u8(), u8(), u8()};
      break;
    case PacketType::kArm:
      p.arm.key = u16();
      break;
    case PacketType::kConfig:
      for (auto& v : p.config.pulse_min_us) v = u16();
      for (auto& v : p.config.pulse_max_us) v = u16();
      p.config.slew_us_per_s = u32(rng);
      p.config.watchdog_ms = u16();
      p.config.late_ms = u16();
      break;
    case PacketType::kDisarm:
    case PacketType::kGetStatus:
    case PacketType::kGetConfig:
      break;
  }
  return p;
}

Packet random_packet(std::mt19937& rng) {
  return random_packet(kAllTypes[std::uniform_int_distribution<std::size_t>(0, std::size(kAllTypes) - 1)(rng)], rng);
}

// ---- CRC and COBS ---------------------------------------------------------------------------------

TEST(BridgeCrc, MatchesTheCcittFalseCheckValue) {
  const std::uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(wire::crc16_ccitt_false(check, sizeof(check), 0xFFFF), 0x29B1);
  EXPECT_EQ(wire::crc16_ccitt_false(check, 0, 0xFFFF), 0xFFFF);
}

TEST(BridgeCrc, ContinuesAcrossChunks) {
  const std::uint8_t data[] = {1, 2, 3, 4, 5, 6, 7};
  const std::uint16_t head = wire::crc16_ccitt_false(data, 3, 0xFFFF);
  EXPECT_EQ(wire::crc16_ccitt_false(data + 3, 4, head), wire::crc16_ccitt_false(data, 7, 0xFFFF));
}

TEST(BridgeCobs, EncodesThePublishedExamples) {
  struct Case {
    Bytes in;
    Bytes out;
  };
  const Case cases[] = {
      {{0x00}, {0x01, 0x01}},
      {{0x00, 0x00}, {0x01, 0x01, 0x01}},
      {{0x11, 0x22, 0x00, 0x33}, {0x03, 0x11, 0x22, 0x02, 0x33}},
      {{0x11, 0x22, 0x33, 0x44}, {0x05, 0x11, 0x22, 0x33, 0x44}},
      {{0x11, 0x00, 0x00, 0x00}, {0x02, 0x11, 0x01, 0x01, 0x01}},
      {{}, {0x01}},
  };
  for (const Case& c : cases) {
    std::uint8_t out[16];
    std::size_t n = 0;
    ASSERT_EQ(wire::cobs_encode(c.in.data(), c.in.size(), out, sizeof(out), &n), Status::kOk);
    EXPECT_EQ(Bytes(out, out + n), c.out);
    std::uint8_t back[16];
    std::size_t m = 0;
    ASSERT_EQ(wire::cobs_decode(c.out.data(), c.out.size(), back, sizeof(back), &m), Status::kOk);
    EXPECT_EQ(Bytes(back, back + m), c.in);
  }
}

TEST(BridgeCobs, RandomDataRoundTripsWithoutZeroBytes) {
  std::mt19937 rng(11);
  for (int i = 0; i < test_cases(); ++i) {
    Bytes in(std::uniform_int_distribution<std::size_t>(0, 254)(rng));
    // Many zeros and many non-zeros both matter: draw from a small alphabet half the time.
    const bool sparse = (i & 1) != 0;
    for (auto& b : in) b = static_cast<std::uint8_t>(sparse ? rng() % 3 : rng());
    Bytes enc(in.size() + 1);
    std::size_t n = 0;
    ASSERT_EQ(wire::cobs_encode(in.data(), in.size(), enc.data(), enc.size(), &n), Status::kOk);
    ASSERT_EQ(n, in.size() + 1);
    ASSERT_EQ(std::count(enc.begin(), enc.end(), 0), 0);
    Bytes dec(in.size() + 1);
    std::size_t m = 0;
    ASSERT_EQ(wire::cobs_decode(enc.data(), n, dec.data(), dec.size(), &m), Status::kOk);
    dec.resize(m);
    ASSERT_EQ(dec, in);
  }
}

TEST(BridgeCobs, RejectsZeroBytesTruncatedBlocksAndSmallBuffers) {
  std::uint8_t out[8];
  std::size_t n = 0;
  const Bytes with_zero = {0x03, 0x11, 0x00};
  EXPECT_EQ(wire::cobs_decode(with_zero.data(), with_zero.size(), out, sizeof(out), &n), Status::kFramingError);
  const Bytes truncated = {0x05, 0x11, 0x22};
  EXPECT_EQ(wire::cobs_decode(truncated.data(), truncated.size(), out, sizeof(out), &n), Status::kFramingError);
  const Bytes longer = {0x09, 1, 2, 3, 4, 5, 6, 7, 8};
  EXPECT_EQ(wire::cobs_decode(longer.data(), longer.size(), out, 4, &n), Status::kBufferTooSmall);
  EXPECT_EQ(wire::cobs_encode(longer.data(), 8, out, 8, &n), Status::kBufferTooSmall);
}

// ---- layout (docs/bridge_protocol.md) --------------------------------------------------------------

TEST(BridgeLayout, BodySizesMatchTheDocument) {
  EXPECT_EQ(wire::body_size(0x01), 13);
  EXPECT_EQ(wire::body_size(0x02), 47);
  EXPECT_EQ(wire::body_size(0x03), 4);
  EXPECT_EQ(wire::body_size(0x04), 8);
  EXPECT_EQ(wire::body_size(0x05), 2);
  EXPECT_EQ(wire::body_size(0x06), 0);
  EXPECT_EQ(wire::body_size(0x07), 32);
  EXPECT_EQ(wire::body_size(0x08), 0);
  EXPECT_EQ(wire::body_size(0x09), 0);
  EXPECT_EQ(wire::body_size(0x00), -1);
  EXPECT_EQ(wire::body_size(0x0A), -1);
  EXPECT_EQ(wire::body_size(0xFF), -1);
  for (int t = 0; t < 256; ++t) {
    const int body = wire::body_size(static_cast<std::uint8_t>(t));
    if (body >= 0) {
      EXPECT_LE(wire::kHeaderSize + static_cast<std::size_t>(body) + wire::kCrcSize, wire::kMaxPayloadSize);
    }
  }
}

// Golden frames computed independently (Python) and printed in docs/bridge_protocol.md.
TEST(BridgeLayout, PingFrameIsByteForByteTheDocumentedOne) {
  const Bytes expected = {0x0a, 0x03, 0x02, 0x01, 0x44, 0x33, 0x22, 0x11, 0x51, 0x52, 0x00};
  EXPECT_EQ(encode(trocar::bridge::make_ping(0x0102, 0x11223344)), expected);
}

TEST(BridgeLayout, ArmFrameIsByteForByteTheDocumentedOne) {
  const Bytes expected = {0x02, 0x05, 0x01, 0x05, 0x5a, 0xa5, 0x60, 0x36, 0x00};
  EXPECT_EQ(encode(trocar::bridge::make_arm(0)), expected);
}

TEST(BridgeLayout, GetStatusFrameIsByteForByteTheDocumentedOne) {
  const Bytes expected = {0x03, 0x08, 0x07, 0x03, 0xaa, 0xfc, 0x00};
  EXPECT_EQ(encode(trocar::bridge::make_get_status(7)), expected);
}

TEST(BridgeLayout, CommandFrameIsByteForByteTheDocumentedOne) {
  const Bytes expected = {0x03, 0x01, 0x2a, 0x10, 0xe8, 0x03, 0xb0, 0x04, 0x78, 0x05,
                          0xdc, 0x05, 0xa4, 0x06, 0xd0, 0x07, 0x01, 0xe4, 0xd0, 0x00};
  const Pulses pulses = {1000, 1200, 1400, 1500, 1700, 2000};
  EXPECT_EQ(encode(trocar::bridge::make_command(42, pulses, wire::kCommandFlagRequestStatus)), expected);
}

TEST(BridgeLayout, EveryFrameFitsTheMaximumFrameSize) {
  std::mt19937 rng(5);
  for (const PacketType t : kAllTypes) {
    const Bytes f = encode(random_packet(t, rng));
    EXPECT_LE(f.size(), wire::kMaxFrameSize) << trocar::bridge::to_string(t);
    EXPECT_EQ(f.back(), 0);
    EXPECT_EQ(std::count(f.begin(), f.end(), 0), 1);
  }
}

// ---- round trips -----------------------------------------------------------------------------------

TEST(BridgeRoundTrip, EveryPacketTypeDecodesToItself) {
  std::mt19937 rng(1);
  for (const PacketType t : kAllTypes) {
    for (int i = 0; i < 200; ++i) {
      const Packet p = random_packet(t, rng);
      Packet back{};
      const Bytes f = encode(p);
      ASSERT_EQ(trocar::bridge::decode(f, back), Status::kOk) << trocar::bridge::to_string(t);
      ASSERT_TRUE(back == p) << trocar::bridge::to_string(t);
      const auto via_accumulator = accepted(f);
      ASSERT_EQ(via_accumulator.size(), 1u);
      ASSERT_TRUE(via_accumulator[0] == p);
    }
  }
}

TEST(BridgeRoundTrip, FieldsSurviveExactly) {
  wire::ConfigBody config = wire::default_config();
  config.pulse_min_us[2] = 800;
  config.pulse_max_us[5] = 2200;
  config.slew_us_per_s = 54321;
  config.watchdog_ms = 300;
  config.late_ms = 40;
  Packet back{};
  ASSERT_EQ(trocar::bridge::decode(encode(trocar::bridge::make_config(9, config)), back), Status::kOk);
  EXPECT_EQ(back.type, PacketType::kConfig);
  EXPECT_EQ(back.seq, 9);
  EXPECT_EQ(back.config.pulse_min_us[2], 800);
  EXPECT_EQ(back.config.pulse_max_us[5], 2200);
  EXPECT_EQ(back.config.slew_us_per_s, 54321u);
  EXPECT_EQ(back.config.watchdog_ms, 300);
  EXPECT_EQ(back.config.late_ms, 40);

  Packet status{};
  status.type = PacketType::kStatus;
  status.seq = 0xFFFF;
  status.status.ack_seq = 0xBEEF;
  status.status.ack_type = static_cast<std::uint8_t>(PacketType::kCommand);
  status.status.ack_result = wire::RequestResult::kNoRequest;
  status.status.state = wire::ArmState::kFault;
  status.status.fault = wire::FaultReason::kWatchdog;
  status.status.flags = wire::kStatusFlagOutputsActive | wire::kStatusFlagUnsolicited;
  status.status.uptime_ms = 0xDEADBEEF;
  status.status.watchdog_trips = 3;
  ASSERT_EQ(trocar::bridge::decode(encode(status), back), Status::kOk);
  EXPECT_EQ(back.status.ack_seq, 0xBEEF);
  EXPECT_EQ(back.status.state, wire::ArmState::kFault);
  EXPECT_EQ(back.status.fault, wire::FaultReason::kWatchdog);
  EXPECT_EQ(back.status.ack_result, wire::RequestResult::kNoRequest);
  EXPECT_EQ(back.status.uptime_ms, 0xDEADBEEFu);
  EXPECT_EQ(back.status.watchdog_trips, 3u);
}

TEST(BridgeRoundTrip, DefaultConfigIsValidAndValidationCatchesEachBadField) {
  const wire::ConfigBody good = wire::default_config();
  EXPECT_TRUE(wire::validate_config(good));
  EXPECT_EQ(good.watchdog_ms, 250);
  auto bad = good;
  bad.pulse_min_us[1] = 499;
  EXPECT_FALSE(wire::validate_config(bad));
  bad = good;
  bad.pulse_max_us[4] = 2501;
  EXPECT_FALSE(wire::validate_config(bad));
  bad = good;
  bad.pulse_min_us[3] = bad.pulse_max_us[3];
  EXPECT_FALSE(wire::validate_config(bad));
  bad = good;
  bad.slew_us_per_s = 0;
  EXPECT_FALSE(wire::validate_config(bad));
  bad = good;
  bad.watchdog_ms = 19;
  EXPECT_FALSE(wire::validate_config(bad));
  bad = good;
  bad.late_ms = static_cast<std::uint16_t>(good.watchdog_ms + 1);
  EXPECT_FALSE(wire::validate_config(bad));
}

// ---- parser verdicts -------------------------------------------------------------------------------

// Re-CRCs a hand-edited payload and COBS-frames it.
Bytes frame_payload(Bytes payload) {
  const std::uint16_t crc = wire::crc16_ccitt_false(payload.data(), payload.size(), 0xFFFF);
  payload.push_back(static_cast<std::uint8_t>(crc & 0xFF));
  payload.push_back(static_cast<std::uint8_t>(crc >> 8));
  Bytes out(payload.size() + 2);
  std::size_t n = 0;
  EXPECT_EQ(wire::cobs_encode(payload.data(), payload.size(), out.data(), out.size(), &n), Status::kOk);
  out.resize(n);
  out.push_back(0);
  return out;
}

TEST(BridgeParser, NamesTheReasonForEachRejectedFrame) {
  Packet p{};
  EXPECT_EQ(wire::decode_frame(frame_payload({0x0A, 0, 0}).data(), 6, &p), Status::kUnknownType);
  const Bytes short_ping = frame_payload({0x03, 0, 0, 1, 2, 3});
  EXPECT_EQ(trocar::bridge::decode(short_ping, p), Status::kBadLength);
  Bytes cmd = {0x01, 0, 0};
  for (int i = 0; i < 12; ++i) cmd.push_back(0x05);
  cmd.push_back(0x80);  // reserved flag bit
  EXPECT_EQ(trocar::bridge::decode(frame_payload(cmd), p), Status::kBadValue);
  Bytes good_get = encode(trocar::bridge::make_get_status(1));
  good_get[1] ^= 0x40;  // the type byte: the CRC is checked first
  EXPECT_EQ(trocar::bridge::decode(good_get, p), Status::kCrcMismatch);
  const Bytes tiny = {0x02, 0x08, 0x00};
  EXPECT_EQ(trocar::bridge::decode(tiny, p), Status::kFramingError);
  const Bytes bad_cobs = {0x07, 0x08, 0x00};
  EXPECT_EQ(trocar::bridge::decode(bad_cobs, p), Status::kFramingError);
}

TEST(BridgeParser, RejectsStatusFieldsOutOfRange) {
  std::mt19937 rng(3);
  const Packet s = random_packet(PacketType::kStatus, rng);
  std::uint8_t payload[wire::kMaxPayloadSize];
  std::size_t n = 0;
  ASSERT_EQ(wire::serialize_payload(s, payload, sizeof(payload), &n), Status::kOk);
  // offsets in the payload: 3 ack_seq, 5 ack_type, 6 ack_result, 7 state, 8 fault, 9 flags
  const std::pair<std::size_t, std::uint8_t> bad[] = {{5, 0x0B}, {6, 0x06}, {7, 0x03}, {8, 0x02}, {9, 0x10}};
  for (const auto& [offset, value] : bad) {
    Bytes edited(payload, payload + n - 2);
    edited[offset] = value;
    Packet p{};
    EXPECT_EQ(trocar::bridge::decode(frame_payload(edited), p), Status::kBadValue) << "offset " << offset;
  }
}

TEST(BridgeParser, HostNamesCoverEveryEnumerator) {
  EXPECT_EQ(trocar::bridge::to_string(Status::kCrcMismatch), "crc_mismatch");
  EXPECT_EQ(trocar::bridge::to_string(PacketType::kGetConfig), "get_config");
  EXPECT_EQ(trocar::bridge::to_string(wire::ArmState::kFault), "fault");
  EXPECT_EQ(trocar::bridge::to_string(wire::FaultReason::kWatchdog), "watchdog");
  EXPECT_EQ(trocar::bridge::to_string(wire::RequestResult::kStaleSequence), "stale_sequence");
  EXPECT_EQ(trocar::bridge::to_string(static_cast<PacketType>(0x42)), "unknown");
}

// ---- accumulator -----------------------------------------------------------------------------------

TEST(BridgeAccumulator, SplitsBackToBackFramesAndIgnoresEmptyOnes) {
  std::mt19937 rng(2);
  std::vector<Packet> sent;
  Bytes stream = {0x00, 0x00};
  for (int i = 0; i < 50; ++i) {
    sent.push_back(random_packet(rng));
    const Bytes f = encode(sent.back());
    stream.insert(stream.end(), f.begin(), f.end());
    if (i % 7 == 0) stream.push_back(0x00);  // a sender may flush with an extra delimiter
  }
  const auto got = accepted(stream);
  ASSERT_EQ(got.size(), sent.size());
  for (std::size_t i = 0; i < sent.size(); ++i) EXPECT_TRUE(got[i] == sent[i]) << i;
}

TEST(BridgeAccumulator, ResynchronisesOnTheDelimiterAfterGarbage) {
  const Packet ping = trocar::bridge::make_ping(3, 77);
  const Bytes f = encode(ping);
  Bytes stream = {0x13, 0x37, 0xFF, 0x42, 0x00};  // line noise ended by a delimiter
  stream.insert(stream.end(), f.begin(), f.end());
  Packet p{};
  const std::vector<Status> verdicts = verdicts_of(stream, p);
  ASSERT_EQ(verdicts.size(), 2u);
  EXPECT_NE(verdicts[0], Status::kOk);
  EXPECT_EQ(verdicts[1], Status::kOk);
  EXPECT_TRUE(p == ping);
}

TEST(BridgeAccumulator, DropsAnOverlongFrameAndRecovers) {
  Bytes stream(300, 0x01);  // valid COBS (empty blocks) but far longer than any payload
  stream.push_back(0x00);
  const Bytes f = encode(trocar::bridge::make_get_config(5));
  stream.insert(stream.end(), f.begin(), f.end());
  Packet p{};
  EXPECT_EQ(verdicts_of(stream, p), (std::vector<Status>{Status::kFramingError, Status::kOk}));
  EXPECT_EQ(p.type, PacketType::kGetConfig);
}

TEST(BridgeAccumulator, HostFeedReportsEveryFrame) {
  Bytes stream = encode(trocar::bridge::make_disarm(1));
  const Bytes bad = {0x05, 0x11, 0x00};
  stream.insert(stream.end(), bad.begin(), bad.end());
  wire::FrameAccumulator acc;
  std::vector<Status> verdicts;
  const std::size_t frames = trocar::bridge::feed(acc, stream, [&](Status s, const Packet&) { verdicts.push_back(s); });
  EXPECT_EQ(frames, 2u);
  EXPECT_EQ(verdicts, (std::vector<Status>{Status::kOk, Status::kFramingError}));
}

// ---- corruption ------------------------------------------------------------------------------------

enum class Corruption { kBitFlips, kTruncation, kInsertion, kSubstitution };

Bytes corrupt(Bytes f, Corruption kind, std::mt19937& rng) {
  auto index = [&](std::size_t n) { return std::uniform_int_distribution<std::size_t>(0, n - 1)(rng); };
  switch (kind) {
    case Corruption::kBitFlips: {
      // 1 to 3 distinct bits anywhere in the frame, delimiter included.
      const int flips = 1 + static_cast<int>(rng() % 3);
      std::vector<std::size_t> bits;
      while (static_cast<int>(bits.size()) < flips) {
        const std::size_t b = index(f.size() * 8);
        if (std::find(bits.begin(), bits.end(), b) == bits.end()) bits.push_back(b);
      }
      for (const std::size_t b : bits) f[b / 8] = static_cast<std::uint8_t>(f[b / 8] ^ (1u << (b % 8)));
      break;
    }
    case Corruption::kTruncation:
      f.resize(index(f.size() - 1));  // keep 0 .. size-2 bytes; accepted() adds the delimiter
      break;
    case Corruption::kInsertion: {
      // 1 to 3 random bytes inside the frame: after its first byte, before its delimiter (a 0x00
      // inserted in front of or behind an intact frame leaves that frame intact, rightly accepted).
      const int n = 1 + static_cast<int>(rng() % 3);
      for (int i = 0; i < n; ++i) {
        const std::size_t at = 1 + index(f.size() - 2);
        f.insert(f.begin() + static_cast<std::ptrdiff_t>(at), static_cast<std::uint8_t>(rng()));
      }
      break;
    }
    case Corruption::kSubstitution: {
      const std::size_t at = index(f.size() - 1);
      std::uint8_t b = static_cast<std::uint8_t>(rng());
      while (b == f[at]) b = static_cast<std::uint8_t>(rng());
      f[at] = b;
      break;
    }
  }
  return f;
}

// No corrupted frame may be accepted. The one exception is not a corruption: an insertion that
// happens to be 0x00 followed by a copy of the frame's first byte leaves the original frame intact
// behind a new delimiter, and that intact original is rightly accepted.
void expect_never_accepted(Corruption kind, unsigned seed) {
  std::mt19937 rng(seed);
  int wrong = 0;
  for (int i = 0; i < test_cases(); ++i) {
    const Packet p = random_packet(rng);
    const Bytes bad = corrupt(encode(p), kind, rng);
    for (const Packet& got : accepted(bad)) {
      if (got == p && kind == Corruption::kInsertion) continue;
      ++wrong;
      ADD_FAILURE() << "case " << i << ": corrupted " << trocar::bridge::to_string(p.type) << " accepted";
    }
  }
  EXPECT_EQ(wrong, 0);
}

TEST(BridgeCorruption, BitFlipsAreNeverAccepted) { expect_never_accepted(Corruption::kBitFlips, 101); }

TEST(BridgeCorruption, TruncatedFramesAreNeverAccepted) { expect_never_accepted(Corruption::kTruncation, 102); }

TEST(BridgeCorruption, InsertedBytesAreNeverAccepted) { expect_never_accepted(Corruption::kInsertion, 103); }

TEST(BridgeCorruption, SubstitutedBytesAreNeverAccepted) { expect_never_accepted(Corruption::kSubstitution, 104); }

TEST(BridgeCorruption, RandomNoiseNeverYieldsAPacket) {
  std::mt19937 rng(105);
  Bytes noise(static_cast<std::size_t>(test_cases()) * 16);
  for (auto& b : noise) b = static_cast<std::uint8_t>(rng());
  EXPECT_TRUE(accepted(noise).empty());
}

TEST(BridgeCorruption, AFrameAfterCorruptionStillArrives) {
  // The frame after a damaged one must not be lost: corruption is contained by the next delimiter.
  std::mt19937 rng(106);
  for (int i = 0; i < test_cases() / 10; ++i) {
    const Packet good = random_packet(rng);
    Bytes stream = corrupt(encode(random_packet(rng)), static_cast<Corruption>(i % 4), rng);
    stream.push_back(0x00);
    const Bytes f = encode(good);
    stream.insert(stream.end(), f.begin(), f.end());
    const auto got = accepted(stream);
    ASSERT_FALSE(got.empty()) << "case " << i;
    EXPECT_TRUE(got.back() == good) << "case " << i;
  }
}

}  // namespace
