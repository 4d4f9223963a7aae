// trocar wire protocol between the host bridge and the Arduino firmware (see docs/bridge_protocol.md).
//
// The one copy of the protocol core: this file and trocar_protocol.cpp are compiled into the firmware
// (avr-gcc, C++11, no STL, no heap) and into the host library trocar::bridge_protocol. They live in
// the sketch's src/ folder because the Arduino IDE compiles only what is inside the sketch folder
// (src/ recursively); the host build takes them from here.
//
// A packet on the wire is COBS(payload) followed by one 0x00 delimiter. The payload is
//   type (1 byte) | sequence (2 bytes) | body (fixed size per type) | CRC-16/CCITT-FALSE (2 bytes)
// with every multi-byte field little-endian, the CRC included; the CRC covers type, sequence and body.
#ifndef TROCAR_PROTOCOL_H_
#define TROCAR_PROTOCOL_H_

#include <stddef.h>
#include <stdint.h>

namespace trocar {
namespace wire {

//! Protocol version reported in the pong; bumped on any change of a packet layout.
constexpr uint8_t kProtocolVersion = 1;
//! Number of servo channels (one per arm joint).
constexpr uint8_t kChannelCount = 6;

//! Bytes before the body: type and sequence number.
constexpr size_t kHeaderSize = 3;
//! Bytes after the body: the CRC.
constexpr size_t kCrcSize = 2;
//! Largest decoded payload (header, body and CRC) of any packet [bytes].
constexpr size_t kMaxPayloadSize = 56;
//! Largest encoded frame: COBS adds one byte per 254 (one here), plus the 0x00 delimiter [bytes].
constexpr size_t kMaxFrameSize = kMaxPayloadSize + 2;

//! Hardware bounds of any pulse width, whatever the configuration says [µs].
constexpr uint16_t kPulseHardMinUs = 500;
//! Hardware bounds of any pulse width, whatever the configuration says [µs].
constexpr uint16_t kPulseHardMaxUs = 2500;
//! Default per-channel lower pulse limit [µs].
constexpr uint16_t kDefaultPulseMinUs = 1000;
//! Default per-channel upper pulse limit [µs].
constexpr uint16_t kDefaultPulseMaxUs = 2000;
//! Default slew-rate limit of every channel [µs/s].
constexpr uint32_t kDefaultSlewUsPerS = 2000;
//! Smallest and largest accepted slew-rate limit [µs/s].
constexpr uint32_t kSlewMinUsPerS = 10;
//! Smallest and largest accepted slew-rate limit [µs/s].
constexpr uint32_t kSlewMaxUsPerS = 100000;
//! Default watchdog timeout: no valid command for this long while armed -> FAULT [ms].
constexpr uint16_t kDefaultWatchdogMs = 250;
//! Smallest and largest accepted watchdog timeout [ms].
constexpr uint16_t kWatchdogMinMs = 20;
//! Smallest and largest accepted watchdog timeout [ms].
constexpr uint16_t kWatchdogMaxMs = 10000;
//! Default "late" threshold: a command arriving this long after the previous one is counted late [ms].
constexpr uint16_t kDefaultLateMs = 50;
//! Key an arm packet must carry; a second guard (after the CRC) against arming by a corrupted packet.
constexpr uint16_t kArmKey = 0xA55A;

//! Packet type, first payload byte. Host -> firmware: command, ping, arm, disarm, config (set),
//! get_status, get_config. Firmware -> host: status, pong, config (report).
enum class PacketType : uint8_t {
  kCommand = 0x01,    //!< six pulse widths and flags
  kStatus = 0x02,     //!< applied pulses, state, counters
  kPing = 0x03,       //!< liveness probe carrying a token
  kPong = 0x04,       //!< answer to a ping: the token and firmware identity
  kArm = 0x05,        //!< enter ARMED (from DISARMED or FAULT)
  kDisarm = 0x06,     //!< enter DISARMED, holding the pulses
  kConfig = 0x07,     //!< pulse limits, slew rate, watchdog; host sets it, firmware reports it
  kGetStatus = 0x08,  //!< ask for a status packet without commanding motion
  kGetConfig = 0x09,  //!< ask for a config packet
};

//! Outcome of encoding, decoding or accumulating a frame. Never thrown; every function returns one.
enum class Status : uint8_t {
  kOk = 0,              //!< done; the packet or frame is valid
  kIncomplete = 1,      //!< accumulator: no complete frame yet, push more bytes
  kBufferTooSmall = 2,  //!< output capacity too small for the frame
  kFramingError = 3,    //!< invalid COBS, frame longer than kMaxFrameSize, or payload too short
  kCrcMismatch = 4,     //!< CRC of the payload does not match
  kUnknownType = 5,     //!< CRC valid, but the type byte is not a PacketType
  kBadLength = 6,       //!< CRC valid, but the body length does not match the type
  kBadValue = 7,        //!< CRC valid, but a field holds a value outside its range (e.g. reserved flags)
};

//! Firmware state machine state (docs/hardware.md, "Safety behaviour").
enum class ArmState : uint8_t {
  kDisarmed = 0,  //!< commands refused; pulses held (none before the first command after power-up)
  kArmed = 1,     //!< commands applied through clamps and slew limit; watchdog running
  kFault = 2,     //!< watchdog tripped: pulses held, commands refused until an explicit arm
};

//! Why the firmware is in FAULT.
enum class FaultReason : uint8_t {
  kNone = 0,      //!< not in FAULT
  kWatchdog = 1,  //!< no valid command within the watchdog timeout while armed
};

//! How the firmware handled the host packet named in a status (ack_type, ack_seq).
enum class RequestResult : uint8_t {
  kOk = 0,             //!< processed
  kNotArmed = 1,       //!< command refused: state is DISARMED or FAULT
  kStaleSequence = 2,  //!< command refused: its sequence number is not newer than the last one
  kBadArmKey = 3,      //!< arm refused: wrong key
  kRefusedArmed = 4,   //!< config refused: only accepted while not ARMED
  kInvalidConfig = 5,  //!< config refused: a value is outside its range (see validate_config())
  kNoRequest = 0xFF,   //!< no host packet processed yet since power-up
};

//! Command flag: answer this command with a status packet.
constexpr uint8_t kCommandFlagRequestStatus = 0x01;
//! Command flag: keep the current targets (pulse fields ignored) but feed the watchdog.
constexpr uint8_t kCommandFlagHold = 0x02;
//! Every defined command flag; a command with any other bit set is rejected (kBadValue).
constexpr uint8_t kCommandFlagsMask = kCommandFlagRequestStatus | kCommandFlagHold;

//! Status flag: servo pulses are being generated (false until the first command after power-up).
constexpr uint8_t kStatusFlagOutputsActive = 0x01;
//! Status flag: at least one applied pulse is still slewing towards its target.
constexpr uint8_t kStatusFlagSlewing = 0x02;
//! Status flag: the last accepted command had at least one pulse clamped to the limits.
constexpr uint8_t kStatusFlagClamped = 0x04;
//! Status flag: sent by the firmware on its own (state change), not as an answer.
constexpr uint8_t kStatusFlagUnsolicited = 0x08;
//! Every defined status flag.
constexpr uint8_t kStatusFlagsMask = 0x0F;

//! Board identifier in the pong.
constexpr uint8_t kBoardUnknown = 0;
//! Board identifier in the pong: ATmega328P (Uno, Nano).
constexpr uint8_t kBoardAtmega328p = 1;
//! Board identifier in the pong: ATmega2560 (Mega).
constexpr uint8_t kBoardAtmega2560 = 2;

//! Body of a command packet (host -> firmware), 13 bytes.
struct CommandBody {
  uint16_t pulse_us[kChannelCount];  //!< target pulse width per channel [µs]; clamped by the firmware
  uint8_t flags;                     //!< kCommandFlag* bits
};

//! Body of a status packet (firmware -> host), 47 bytes.
struct StatusBody {
  uint16_t ack_seq;                    //!< sequence number of the last host packet processed
  uint8_t ack_type;                    //!< its PacketType, 0 before any host packet
  RequestResult ack_result;            //!< how it was handled
  ArmState state;                      //!< current state
  FaultReason fault;                   //!< reason when state is kFault
  uint8_t flags;                       //!< kStatusFlag* bits
  uint32_t uptime_ms;                  //!< firmware clock (millis()) when the status was built [ms]
  uint16_t applied_us[kChannelCount];  //!< pulse width being output per channel [µs]
  uint32_t crc_errors;                 //!< frames dropped for a CRC mismatch
  uint32_t framing_errors;             //!< frames dropped for invalid COBS, overlength or too short
  uint32_t rejected;                   //!< valid-CRC packets not acted upon (malformed or refused)
  uint32_t dropped;                    //!< host packets missing according to sequence-number gaps
  uint32_t late;                       //!< commands arriving more than late_ms after the previous
  uint32_t watchdog_trips;             //!< times the watchdog put the firmware in FAULT
};

//! Body of a ping packet (host -> firmware), 4 bytes.
struct PingBody {
  uint32_t token;  //!< arbitrary value echoed in the pong
};

//! Body of a pong packet (firmware -> host), 8 bytes.
struct PongBody {
  uint32_t token;            //!< token of the ping being answered
  uint8_t protocol_version;  //!< kProtocolVersion of the firmware
  uint8_t firmware_major;    //!< firmware version, major
  uint8_t firmware_minor;    //!< firmware version, minor
  uint8_t board;             //!< kBoard* identifier
};

//! Body of an arm packet (host -> firmware), 2 bytes.
struct ArmBody {
  uint16_t key;  //!< must equal kArmKey
};

//! Body of a config packet (both directions), 32 bytes.
struct ConfigBody {
  uint16_t pulse_min_us[kChannelCount];  //!< lower pulse limit per channel [µs]
  uint16_t pulse_max_us[kChannelCount];  //!< upper pulse limit per channel [µs]
  uint32_t slew_us_per_s;                //!< slew-rate limit of every channel [µs/s]
  uint16_t watchdog_ms;                  //!< watchdog timeout [ms]
  uint16_t late_ms;                      //!< late-command threshold [ms]
};

//! One decoded packet: header fields plus the body selected by `type`.
//! Types without a body (disarm, get_status, get_config) use none of the union members.
struct Packet {
  PacketType type;  //!< which body is valid
  uint16_t seq;     //!< sender's sequence number, incremented by one per packet sent (wraps)
  union {
    CommandBody command;  //!< valid when type == kCommand
    StatusBody status;    //!< valid when type == kStatus
    PingBody ping;        //!< valid when type == kPing
    PongBody pong;        //!< valid when type == kPong
    ArmBody arm;          //!< valid when type == kArm
    ConfigBody config;    //!< valid when type == kConfig
  };
};

//! Body size of a packet type on the wire [bytes]; -1 for a byte that is not a PacketType.
int body_size(uint8_t type);

//! CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor; check 0x29B1 for
//! "123456789") of `size` bytes, continuing from `crc` (pass 0xFFFF to start).
uint16_t crc16_ccitt_false(const uint8_t* data, size_t size, uint16_t crc);

//! COBS-encodes `size` bytes (size <= 254) into `out` without the delimiter; writes size + 1 bytes.
//! kBufferTooSmall if `capacity` is too small or `size` > 254.
Status cobs_encode(const uint8_t* data, size_t size, uint8_t* out, size_t capacity, size_t* written);

//! Decodes one COBS block sequence (no 0x00 inside, delimiter excluded) into `out`.
//! kFramingError on a 0x00 byte or a truncated block, kBufferTooSmall if `capacity` is too small.
Status cobs_decode(const uint8_t* data, size_t size, uint8_t* out, size_t capacity, size_t* written);

//! Writes the payload of `packet` (header, body, CRC) to `out`. kBadValue for an unknown type.
Status serialize_payload(const Packet& packet, uint8_t* out, size_t capacity, size_t* written);

//! Parses a decoded payload into `packet`, checking in order: length >= header + CRC
//! (kFramingError), CRC (kCrcMismatch), type (kUnknownType), body length (kBadLength), field ranges
//! (kBadValue). `packet` is only written on kOk.
Status parse_payload(const uint8_t* payload, size_t size, Packet* packet);

//! Encodes `packet` as a complete frame, COBS(payload) then 0x00, into `out`
//! (kMaxFrameSize always suffices).
Status encode_frame(const Packet& packet, uint8_t* out, size_t capacity, size_t* written);

//! Decodes one frame (with or without its trailing 0x00) into `packet`.
Status decode_frame(const uint8_t* frame, size_t size, Packet* packet);

//! Checks a configuration: for every channel kPulseHardMinUs <= min < max <= kPulseHardMaxUs,
//! slew within [kSlewMinUsPerS, kSlewMaxUsPerS], watchdog within [kWatchdogMinMs, kWatchdogMaxMs],
//! 1 <= late_ms <= watchdog_ms.
bool validate_config(const ConfigBody& config);

//! The configuration the firmware starts with (the k*Default* constants above).
ConfigBody default_config();

//! Incremental receiver: feed bytes one at a time, get a packet on every complete valid frame.
//! Decodes COBS on the fly into a fixed buffer (no heap). Resynchronises on 0x00: whatever happened
//! before a delimiter, the byte after it starts a new frame. Empty frames (0x00 0x00) are ignored.
class FrameAccumulator {
 public:
  //! Starts empty, waiting for the first byte of a frame.
  FrameAccumulator();

  //! Consumes one byte. Returns kIncomplete while a frame is being received or after an ignored
  //! empty frame; on a delimiter returns kOk (and fills `packet`) or the reason the frame was dropped
  //! (kFramingError, kCrcMismatch, kUnknownType, kBadLength, kBadValue).
  Status push(uint8_t byte, Packet* packet);

  //! Forgets any partial frame; the next byte starts a new frame.
  void reset();

 private:
  uint8_t buffer_[kMaxPayloadSize];
  uint8_t size_;       // decoded bytes in buffer_
  uint8_t remaining_;  // data bytes left in the current COBS block
  uint8_t code_;       // code byte of the current block (0: no block started)
  bool overflow_;      // frame too long or invalid: discard until the next delimiter
};

}  // namespace wire
}  // namespace trocar

#endif  // TROCAR_PROTOCOL_H_
