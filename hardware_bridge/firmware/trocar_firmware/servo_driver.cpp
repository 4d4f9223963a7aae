// Timer1 servo driver, see servo_driver.h.
//
// Edge timing: each compare-match interrupt is scheduled kLeadTicks before its edge and then waits on
// TCNT1 for the exact tick, so the latency of entering the interrupt (which varies when the UART or
// millis() interrupt is running) does not move the edge. The pin writes after the wait are the same
// instructions for every edge, so every edge carries the same fixed delay and pulse widths are exact
// to within one turn of the polling loop (6 cycles, 0.375 µs). The falling edge of channel i and the
// rising edge of channel i+1 are one write when both pins share a port (always on the Uno).
#include "servo_driver.h"

#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/io.h>

namespace trocar {
namespace firmware {
namespace {

constexpr uint16_t kTicksPerUs = 2;
constexpr uint16_t kFrameTicks = kServoFramePeriodUs * kTicksPerUs;
// Longest interrupt latency tolerated before an edge becomes late: 20 µs.
constexpr uint16_t kLeadTicks = 40;
// Slots 0..5 start channel i (ending channel i-1); slot 6 ends channel 5.
constexpr uint8_t kLastSlot = wire::kChannelCount;

struct Pin {
  volatile uint8_t* port;
  uint8_t mask;
};

Pin g_pins[wire::kChannelCount];
volatile uint16_t g_next_ticks[wire::kChannelCount];  // written by servo_write(), taken at a frame end
volatile bool g_next_enabled = false;
uint16_t g_ticks[wire::kChannelCount];  // widths of the frame being output [ticks]
bool g_enabled = false;
volatile uint16_t g_frame_count = 0;
volatile uint16_t g_late_edges = 0;
uint8_t g_slot = 0;
uint16_t g_edge = 0;         // tick of the next edge
uint16_t g_frame_start = 0;  // tick of the current frame's first edge
// The next edge, precomputed so the code after the wait is branch-free: the new value of
// *g_edge_port is (*g_edge_port & g_edge_keep) | g_edge_set, and of *g_edge_port2 (a second port,
// only when the two channels of an edge are on different ports, Mega) is *g_edge_port2 | g_edge_set2.
volatile uint8_t* g_edge_port;
uint8_t g_edge_keep;
uint8_t g_edge_set;
volatile uint8_t* g_edge_port2;
uint8_t g_edge_set2;
volatile uint8_t g_scratch;  // harmless target for the second write when it is not needed

// Prepares the write for the edge of `slot`: end channel slot-1 and start channel slot.
void prepare_edge(uint8_t slot) {
  const Pin* ending = (slot > 0 && g_enabled) ? &g_pins[slot - 1] : 0;
  const Pin* starting = (slot < kLastSlot && g_enabled) ? &g_pins[slot] : 0;
  g_edge_port2 = &g_scratch;
  g_edge_set2 = 0;
  if (ending != 0) {
    g_edge_port = ending->port;
    g_edge_keep = static_cast<uint8_t>(~ending->mask);
    g_edge_set = 0;
    if (starting != 0) {
      if (starting->port == ending->port) {
        g_edge_set = starting->mask;
      } else {
        g_edge_port2 = starting->port;
        g_edge_set2 = starting->mask;
      }
    }
  } else if (starting != 0) {
    g_edge_port = starting->port;
    g_edge_keep = 0xFF;
    g_edge_set = starting->mask;
  } else {
    g_edge_port = &g_scratch;
    g_edge_keep = 0xFF;
    g_edge_set = 0;
  }
}

// A 16-bit counter the ISR writes: the AVR loads it one byte at a time, so interrupts are held off
// for the read (restoring the caller's interrupt state).
uint16_t read_atomic(const volatile uint16_t& counter) {
  const uint8_t sreg = SREG;
  cli();
  const uint16_t n = counter;
  SREG = sreg;
  return n;
}

}  // namespace

void servo_begin(const uint8_t* pins) {
  for (uint8_t i = 0; i < wire::kChannelCount; ++i) {
    pinMode(pins[i], OUTPUT);
    digitalWrite(pins[i], LOW);
    g_pins[i].port = portOutputRegister(digitalPinToPort(pins[i]));
    g_pins[i].mask = digitalPinToBitMask(pins[i]);
    g_next_ticks[i] = 1500 * kTicksPerUs;
    g_ticks[i] = 1500 * kTicksPerUs;
  }
  const uint8_t sreg = SREG;
  cli();
  TCCR1A = 0;          // normal mode, compare outputs disconnected
  TCCR1B = _BV(CS11);  // clk/8: 0.5 µs per tick at 16 MHz
  TCCR1C = 0;
  g_slot = 0;
  g_enabled = false;
  g_edge = static_cast<uint16_t>(TCNT1 + 4 * kLeadTicks);
  g_frame_start = g_edge;
  prepare_edge(0);
  OCR1A = static_cast<uint16_t>(g_edge - kLeadTicks);
  TIFR1 = _BV(OCF1A);
  TIMSK1 |= _BV(OCIE1A);
  SREG = sreg;
}

void servo_write(const uint16_t* pulse_us) {
  uint16_t ticks[wire::kChannelCount];
  for (uint8_t i = 0; i < wire::kChannelCount; ++i) ticks[i] = static_cast<uint16_t>(pulse_us[i] * kTicksPerUs);
  const uint8_t sreg = SREG;
  cli();
  for (uint8_t i = 0; i < wire::kChannelCount; ++i) g_next_ticks[i] = ticks[i];
  SREG = sreg;
}

void servo_enable(bool enabled) { g_next_enabled = enabled; }

uint16_t servo_frame_count() { return read_atomic(g_frame_count); }

uint16_t servo_late_edges() { return read_atomic(g_late_edges); }

}  // namespace firmware
}  // namespace trocar

ISR(TIMER1_COMPA_vect) {
  using namespace trocar::firmware;
  const uint16_t edge = g_edge;
  volatile uint8_t* const port = g_edge_port;
  volatile uint8_t* const port2 = g_edge_port2;
  // No other code can touch the ports while this interrupt runs, so the new port values are computed
  // before the wait and the edge itself is one store (two, 2 cycles apart, for pins on two ports).
  const uint8_t value = static_cast<uint8_t>((*port & g_edge_keep) | g_edge_set);
  const uint8_t value2 = static_cast<uint8_t>(*port2 | g_edge_set2);
  if (static_cast<int16_t>(TCNT1 - edge) > 0) {
    ++g_late_edges;
  } else {
    // Within kLeadTicks of the edge only the low byte needs watching; reading one byte makes the loop
    // 6 cycles instead of 9, which bounds the edge jitter to 6 CPU cycles (0.375 µs).
    const uint8_t edge_lo = static_cast<uint8_t>(edge);
    while (static_cast<int8_t>(static_cast<uint8_t>(TCNT1L - edge_lo)) < 0) {
    }
  }
  *port = value;
  *port2 = value2;

  // Schedule the following edge.
  uint8_t slot = g_slot;
  uint16_t next;
  if (slot < kLastSlot) {
    if (slot == 0) g_frame_start = edge;
    next = static_cast<uint16_t>(edge + g_ticks[slot]);
    ++slot;
  } else {
    // Frame over: take the new widths and enable state for the next frame.
    for (uint8_t i = 0; i < trocar::wire::kChannelCount; ++i) g_ticks[i] = g_next_ticks[i];
    g_enabled = g_next_enabled;
    ++g_frame_count;
    next = static_cast<uint16_t>(g_frame_start + kFrameTicks);
    slot = 0;
  }
  g_slot = slot;
  g_edge = next;
  prepare_edge(slot);
  OCR1A = static_cast<uint16_t>(next - kLeadTicks);
}
