// Six-channel hobby-servo pulse generator on Timer1 (replaces the Servo library, which Debian does not
// ship). Timer1 counts at 16 MHz / 8 = 2 MHz (0.5 µs ticks); the six pulses are output one after the
// other inside a 20 ms frame, each edge placed by an output-compare interrupt. Pins 9 and 10 lose
// analogWrite() (Timer1 PWM) while the driver runs.
#ifndef TROCAR_SERVO_DRIVER_H_
#define TROCAR_SERVO_DRIVER_H_

#include <stdint.h>

#include "src/trocar_protocol.h"  // wire::kChannelCount: one output per channel

namespace trocar {
namespace firmware {

//! Servo frame period: every output gets one pulse per frame [µs].
constexpr uint16_t kServoFramePeriodUs = 20000;

//! Configures `pins` (wire::kChannelCount Arduino pin numbers) as low outputs and starts Timer1.
//! Outputs stay low until servo_enable(true).
void servo_begin(const uint8_t* pins);

//! Sets the pulse widths [µs] used from the next frame on (all six together, never a mix of frames).
//! Values must be within 500..2500 µs (the supervisor guarantees it).
void servo_write(const uint16_t* pulse_us);

//! Starts (true) or stops (false) driving the pins, from the next frame on.
void servo_enable(bool enabled);

//! Number of frames started since servo_begin(), wrapping at 2^16.
uint16_t servo_frame_count();

//! Number of edges the interrupt reached too late to place exactly (another interrupt ran too long).
uint16_t servo_late_edges();

}  // namespace firmware
}  // namespace trocar

#endif  // TROCAR_SERVO_DRIVER_H_
