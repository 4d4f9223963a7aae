#pragma once

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "pseudo_terminal.hpp"

struct avr_t;
struct avr_irq_t;

namespace trocar::sim {

//! One AVR I/O pin, e.g. PD2 = port 'D', bit 2.
struct AvrPin {
  char port = 'D';  //!< port letter 'A'..'L'
  int bit = 0;      //!< bit 0..7

  //! Name as written on the command line, e.g. "PD2".
  std::string name() const;
};

//! Parses "PD2" (case-insensitive); nullopt if it is not P, a port letter and a bit 0..7.
std::optional<AvrPin> parse_pin(std::string_view text);

//! The pins of Arduino D2..D7 (the firmware's servo pins, pin_map.h) on `mmcu`; empty if unknown.
std::vector<AvrPin> default_servo_pins(std::string_view mmcu);

//! What to simulate and how to report it.
struct FirmwareSimOptions {
  std::filesystem::path elf;                //!< firmware ELF built by avr-gcc
  std::string mmcu = "atmega328p";          //!< simavr core name
  std::uint32_t frequency_hz = 16'000'000;  //!< CPU clock [Hz] (an Arduino ELF does not carry it)
  std::uint32_t baud = 115200;              //!< UART speed used to pace bytes into the firmware [baud]
  std::vector<AvrPin> pins;                 //!< servo pins to measure, in channel order
  double speed = 1.0;                       //!< simulated seconds per wall second; 0 = unpaced
  double report_period_s = 0.1;             //!< simulated time between two "pulses" lines [s]
  double duration_s = 0.0;                  //!< stop after this much simulated time; 0 = run until stopped [s]
};

//! Pulse statistics of one pin over one report period (times from avr->cycle at the pin edges).
struct PulseStats {
  std::uint64_t count = 0;  //!< complete pulses (rising then falling edge) in the period
  double last_us = 0.0;     //!< width of the last complete pulse [µs]
  double min_us = 0.0;      //!< narrowest pulse [µs]
  double max_us = 0.0;      //!< widest pulse [µs]
  double period_us = 0.0;   //!< time between the last two rising edges [µs]
};

//! The firmware ELF running in simavr, paced to wall time, with its UART on a pseudo-terminal and the
//! pulse width on every servo pin measured from the cycle counter at each edge.
class FirmwareSim {
 public:
  //! Loads the ELF into a new simavr core and allocates the pseudo-terminal.
  //! @throw trocar::Error if the ELF, the core or a pin cannot be used, or the pty cannot be opened.
  explicit FirmwareSim(FirmwareSimOptions options);
  ~FirmwareSim();
  FirmwareSim(const FirmwareSim&) = delete;
  FirmwareSim& operator=(const FirmwareSim&) = delete;

  //! Path other processes open to talk to the firmware's UART, e.g. "/dev/pts/4".
  const std::string& pty_path() const { return pty_.slave_path(); }

  //! Runs until `stop` becomes true, the duration elapses or the firmware crashes, writing JSON lines
  //! to `out` (see docs/hardware.md, "Simulated firmware"). Returns 0, or 1 if the core crashed.
  int run(const std::atomic<bool>& stop, std::FILE* out);

 private:
  struct PinMonitor {
    FirmwareSim* sim = nullptr;
    AvrPin pin;
    bool level = false;
    bool have_rise = false;
    std::uint64_t rise_cycle = 0;
    std::uint64_t last_rise_cycle = 0;
    PulseStats period;  // since the last report
    double last_period_us = 0.0;
  };

  static void on_uart_output(avr_irq_t* irq, std::uint32_t value, void* param);
  static void on_uart_xon(avr_irq_t* irq, std::uint32_t value, void* param);
  static void on_uart_xoff(avr_irq_t* irq, std::uint32_t value, void* param);
  static void on_pin(avr_irq_t* irq, std::uint32_t value, void* param);

  //! Moves the host's bytes from the pty into the UART queue; `halted`: they arrived while the
  //! simulated MCU did not run (the process was stopped or starved), see run().
  void service_pty(bool halted = false);
  void report(std::FILE* out, double wall_s);
  double cycles_to_us(std::uint64_t cycles) const;

  FirmwareSimOptions options_;
  avr_t* avr_ = nullptr;
  avr_irq_t* uart_input_ = nullptr;
  PseudoTerminal pty_;
  std::vector<std::unique_ptr<PinMonitor>> monitors_;
  std::deque<std::uint8_t> to_firmware_;
  std::vector<std::uint8_t> from_firmware_;
  bool uart_full_ = false;
  std::uint64_t bytes_in_ = 0;
  std::uint64_t bytes_out_ = 0;
  std::uint64_t bytes_dropped_ = 0;
  std::uint64_t lag_events_ = 0;
  std::uint64_t bytes_lost_halted_ = 0;  // host bytes that reached a halted MCU's UART: overrun
};

}  // namespace trocar::sim
