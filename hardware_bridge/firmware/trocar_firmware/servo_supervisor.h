// Safety logic of the firmware: arm state machine, watchdog, pulse clamps, slew-rate limit, counters.
// Pure C++11 with no Arduino dependency (time is passed in), so the same code could run on the host.
#ifndef TROCAR_SERVO_SUPERVISOR_H_
#define TROCAR_SERVO_SUPERVISOR_H_

#include <stdint.h>

#include "servo_driver.h"  // kServoFramePeriodUs (declarations only: no Arduino dependency)
#include "src/trocar_protocol.h"

namespace trocar {
namespace firmware {

//! Firmware version reported in the pong.
constexpr uint8_t kFirmwareMajor = 0;
//! Firmware version reported in the pong.
constexpr uint8_t kFirmwareMinor = 1;
//! Servo frames per second, as the driver outputs them.
constexpr uint32_t kFramesPerSecond = 1000000UL / kServoFramePeriodUs;

//! Turns valid host packets and the passage of time into the pulses to output and the packets to
//! answer with. Owns every safety rule of docs/hardware.md ("Safety behaviour").
class ServoSupervisor {
 public:
  //! DISARMED, default configuration, no pulses, every counter zero; `board` is a wire::kBoard* value.
  explicit ServoSupervisor(uint8_t board);

  //! Handles one valid host packet received at `now_ms` [ms]; returns true and fills `reply` when an
  //! answer is due (pong, status or config).
  bool handle(const wire::Packet& packet, uint32_t now_ms, wire::Packet* reply);

  //! Counts a frame the accumulator dropped (`status` is its reason).
  void count_frame_error(wire::Status status);

  //! Checks the watchdog at `now_ms` [ms]; returns true and fills `reply` with an unsolicited status
  //! when the state changed (watchdog trip).
  bool poll(uint32_t now_ms, wire::Packet* reply);

  //! Moves the applied pulses towards their targets by at most the slew budget of `frames` servo
  //! frames (20 ms each).
  void step_frames(uint16_t frames);

  //! True once pulses are output (after the first accepted command since power-up).
  bool outputs_active() const { return outputs_active_; }
  //! Pulse widths to output now, one per channel [µs].
  const uint16_t* applied_us() const { return applied_us_; }
  //! Current state.
  wire::ArmState state() const { return state_; }

 private:
  void fill_status(wire::Packet* reply, uint32_t now_ms, bool unsolicited);
  void hold();
  uint16_t clamp(uint8_t channel, uint16_t pulse_us, bool* clamped) const;

  wire::ConfigBody config_;
  wire::ArmState state_;
  wire::FaultReason fault_;
  uint8_t board_;
  bool outputs_active_;
  bool clamped_;
  bool have_seq_;       // last_seq_ is meaningful
  bool first_command_;  // the next command is the first since arming (not counted late)
  uint16_t last_seq_;   // newest host sequence number seen (reset by arm)
  uint16_t tx_seq_;     // sequence number of the next packet we send
  uint16_t ack_seq_;
  uint8_t ack_type_;
  wire::RequestResult ack_result_;
  uint32_t last_command_ms_;  // time of the last accepted command, or of arming
  uint32_t slew_budget_;      // accumulated slew budget [µs / kFramesPerSecond]
  uint16_t target_us_[wire::kChannelCount];
  uint16_t applied_us_[wire::kChannelCount];
  uint32_t crc_errors_;
  uint32_t framing_errors_;
  uint32_t rejected_;
  uint32_t dropped_;
  uint32_t late_;
  uint32_t watchdog_trips_;
};

}  // namespace firmware
}  // namespace trocar

#endif  // TROCAR_SERVO_SUPERVISOR_H_
