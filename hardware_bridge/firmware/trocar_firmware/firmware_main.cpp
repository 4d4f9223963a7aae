#include "firmware_main.h"

#include <Arduino.h>

#include "pin_map.h"
#include "servo_driver.h"
#include "servo_supervisor.h"
#include "src/trocar_protocol.h"

namespace trocar {
namespace firmware {
namespace {

#if defined(__AVR_ATmega2560__)
constexpr uint8_t kBoard = wire::kBoardAtmega2560;
#elif defined(__AVR_ATmega328P__)
constexpr uint8_t kBoard = wire::kBoardAtmega328p;
#else
constexpr uint8_t kBoard = wire::kBoardUnknown;
#endif

wire::FrameAccumulator g_receiver;
ServoSupervisor g_supervisor(kBoard);
uint16_t g_frames_seen = 0;
bool g_outputs_started = false;

void send(const wire::Packet& packet) {
  uint8_t frame[wire::kMaxFrameSize];
  size_t size = 0;
  if (wire::encode_frame(packet, frame, sizeof(frame), &size) == wire::Status::kOk) Serial.write(frame, size);
}

void update_led(uint32_t now_ms) {
  bool on = false;
  switch (g_supervisor.state()) {
    case wire::ArmState::kDisarmed:
      on = false;
      break;
    case wire::ArmState::kArmed:
      on = true;
      break;
    case wire::ArmState::kFault:
      on = ((now_ms / 125) & 1u) != 0;
      break;
  }
  digitalWrite(kStatusLedPin, on ? HIGH : LOW);
}

}  // namespace

void setup() {
  pinMode(kStatusLedPin, OUTPUT);
  digitalWrite(kStatusLedPin, LOW);
  Serial.begin(kBaudRate);
  servo_begin(kServoPins);
  g_frames_seen = servo_frame_count();
}

void loop() {
  wire::Packet in;
  wire::Packet out;
  while (Serial.available() > 0) {
    const wire::Status s = g_receiver.push(static_cast<uint8_t>(Serial.read()), &in);
    if (s == wire::Status::kIncomplete) continue;
    if (s != wire::Status::kOk) {
      g_supervisor.count_frame_error(s);
      continue;
    }
    if (g_supervisor.handle(in, millis(), &out)) send(out);
  }
  const uint32_t now_ms = millis();
  if (g_supervisor.poll(now_ms, &out)) send(out);

  const uint16_t frames = static_cast<uint16_t>(servo_frame_count() - g_frames_seen);
  if (frames != 0 || (g_supervisor.outputs_active() && !g_outputs_started)) {
    g_frames_seen = static_cast<uint16_t>(g_frames_seen + frames);
    g_supervisor.step_frames(frames);
    if (g_supervisor.outputs_active()) {
      servo_write(g_supervisor.applied_us());
      if (!g_outputs_started) {
        servo_enable(true);
        g_outputs_started = true;
      }
    }
  }
  update_led(now_ms);
}

}  // namespace firmware
}  // namespace trocar
