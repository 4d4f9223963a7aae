#include "firmware_sim.hpp"

#include <simavr/avr_extint.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cstdarg>
#include <cstring>
#include <limits>
#include <thread>

#include <nlohmann/json.hpp>

#include "trocar/error.hpp"

namespace trocar::sim {

namespace {

using Clock = std::chrono::steady_clock;

// Only errors from simavr's own logging reach stderr; its chatter (UART configuration, timers) is
// noise next to the JSON lines on stdout.
void quiet_logger(avr_t* /*avr*/, const int level, const char* format, va_list args) {
  if (level > LOG_ERROR) return;
  std::vfprintf(stderr, format, args);
}

// How much simulated time the core runs between two looks at the UART: one byte time, so bytes reach
// the firmware at the line rate.
std::uint64_t cycles_per_byte(std::uint32_t frequency_hz, std::uint32_t baud) {
  return std::max<std::uint64_t>(1, std::uint64_t{frequency_hz} * 10 / baud);
}

constexpr std::size_t kMaxQueued = 1 << 16;  // bytes buffered either way before dropping
// Bytes the ATmega's UART keeps while its CPU does not read them: the two-level receive FIFO; the
// next ones overrun (DOR) and are lost.
constexpr std::size_t kUartFifoBytes = 2;
// Wall time without simulated time beyond this: the simulator did not run (SIGSTOP, a starved
// host) and pacing restarts from there instead of running unpaced to catch up [s].
constexpr double kHaltedLag = 0.2;

// UCSR0B and its RXEN0 bit, at the same data address on the ATmega328P and the ATmega2560.
constexpr std::uint16_t kUcsr0bAddress = 0xC1;
constexpr std::uint8_t kRxen0Mask = 1 << 4;

}  // namespace

std::string AvrPin::name() const { return std::string("P") + port + std::to_string(bit); }

std::optional<AvrPin> parse_pin(std::string_view text) {
  if (text.size() != 3 || std::toupper(static_cast<unsigned char>(text[0])) != 'P') return std::nullopt;
  const char port = static_cast<char>(std::toupper(static_cast<unsigned char>(text[1])));
  if (port < 'A' || port > 'L' || text[2] < '0' || text[2] > '7') return std::nullopt;
  return AvrPin{port, text[2] - '0'};
}

std::vector<AvrPin> default_servo_pins(std::string_view mmcu) {
  if (mmcu == "atmega328p" || mmcu == "atmega328") {
    return {{'D', 2}, {'D', 3}, {'D', 4}, {'D', 5}, {'D', 6}, {'D', 7}};
  }
  if (mmcu == "atmega2560") return {{'E', 4}, {'E', 5}, {'G', 5}, {'E', 3}, {'H', 3}, {'H', 4}};
  return {};
}

FirmwareSim::FirmwareSim(FirmwareSimOptions options) : options_(std::move(options)) {
  avr_global_logger_set(quiet_logger);
  if (options_.pins.empty()) options_.pins = default_servo_pins(options_.mmcu);
  if (options_.pins.empty()) {
    throw Error("trocar-firmware-sim: no default servo pins for mmcu " + options_.mmcu + ", pass --pins");
  }
  if (options_.frequency_hz == 0 || options_.baud == 0 || options_.report_period_s <= 0.0) {
    throw Error("trocar-firmware-sim: frequency, baud and report period must be > 0");
  }

  auto firmware = std::make_unique<elf_firmware_t>();
  std::memset(firmware.get(), 0, sizeof(elf_firmware_t));
  if (elf_read_firmware(options_.elf.c_str(), firmware.get()) != 0) {
    throw Error("trocar-firmware-sim: cannot read firmware ELF " + options_.elf.string());
  }
  avr_ = avr_make_mcu_by_name(options_.mmcu.c_str());
  if (avr_ == nullptr) throw Error("trocar-firmware-sim: simavr has no core named " + options_.mmcu);
  avr_init(avr_);
  avr_->log = LOG_ERROR;
  firmware->frequency = options_.frequency_hz;
  avr_load_firmware(avr_, firmware.get());
  avr_->frequency = options_.frequency_hz;
  // simavr polls a low INTn pin every cycle to model level-triggered interrupts, enabled or not; the
  // servo pins include INT0/INT1 (PD2/PD3, Uno) and INT4/INT5 (PE4/PE5, Mega), low 93 % of the time,
  // which halves the simulation speed. The firmware uses no external interrupt: edge semantics do.
  for (std::uint8_t i = 0; i < 8; ++i) avr_extint_set_strict_lvl_trig(avr_, i, 0);

  // UART0: take its bytes ourselves (no console printing, no polling usleep) and watch its FIFO.
  std::uint32_t flags = 0;
  avr_ioctl(avr_, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~static_cast<std::uint32_t>(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
  avr_ioctl(avr_, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  uart_input_ = avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_t* output = avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT);
  avr_irq_t* xon = avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON);
  avr_irq_t* xoff = avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF);
  if (uart_input_ == nullptr || output == nullptr || xon == nullptr || xoff == nullptr) {
    throw Error("trocar-firmware-sim: core " + options_.mmcu + " has no UART0");
  }
  avr_irq_register_notify(output, &FirmwareSim::on_uart_output, this);
  avr_irq_register_notify(xon, &FirmwareSim::on_uart_xon, this);
  avr_irq_register_notify(xoff, &FirmwareSim::on_uart_xoff, this);

  for (const AvrPin& pin : options_.pins) {
    avr_irq_t* irq = avr_io_getirq(avr_, AVR_IOCTL_IOPORT_GETIRQ(pin.port), pin.bit);
    if (irq == nullptr) throw Error("trocar-firmware-sim: pin " + pin.name() + " does not exist on " + options_.mmcu);
    auto monitor = std::make_unique<PinMonitor>();
    monitor->sim = this;
    monitor->pin = pin;
    avr_irq_register_notify(irq, &FirmwareSim::on_pin, monitor.get());
    monitors_.push_back(std::move(monitor));
  }
}

FirmwareSim::~FirmwareSim() {
  if (avr_ != nullptr) avr_terminate(avr_);
}

double FirmwareSim::cycles_to_us(std::uint64_t cycles) const {
  return static_cast<double>(cycles) * 1e6 / static_cast<double>(options_.frequency_hz);
}

void FirmwareSim::on_uart_output(avr_irq_t* /*irq*/, std::uint32_t value, void* param) {
  auto* self = static_cast<FirmwareSim*>(param);
  ++self->bytes_out_;
  if (self->from_firmware_.size() >= kMaxQueued) {
    ++self->bytes_dropped_;
    return;
  }
  self->from_firmware_.push_back(static_cast<std::uint8_t>(value));
}

void FirmwareSim::on_uart_xon(avr_irq_t* /*irq*/, std::uint32_t /*value*/, void* param) {
  static_cast<FirmwareSim*>(param)->uart_full_ = false;
}

void FirmwareSim::on_uart_xoff(avr_irq_t* /*irq*/, std::uint32_t value, void* param) {
  static_cast<FirmwareSim*>(param)->uart_full_ = value != 0;
}

void FirmwareSim::on_pin(avr_irq_t* /*irq*/, std::uint32_t value, void* param) {
  auto* m = static_cast<PinMonitor*>(param);
  const bool level = value != 0;
  if (level == m->level) return;
  m->level = level;
  const std::uint64_t now = m->sim->avr_->cycle;
  if (level) {
    if (m->have_rise) m->last_period_us = m->sim->cycles_to_us(now - m->rise_cycle);
    m->rise_cycle = now;
    m->have_rise = true;
    return;
  }
  if (!m->have_rise) return;
  const double width = m->sim->cycles_to_us(now - m->rise_cycle);
  PulseStats& s = m->period;
  s.min_us = s.count == 0 ? width : std::min(s.min_us, width);
  s.max_us = s.count == 0 ? width : std::max(s.max_us, width);
  s.last_us = width;
  s.period_us = m->last_period_us;
  ++s.count;
}

void FirmwareSim::service_pty(bool halted) {
  std::array<std::uint8_t, 512> buf{};
  // A real line delivers the host's bytes at the baud rate whatever the MCU does: what arrived while
  // the simulated MCU was halted reached a UART nobody read. The pty kept them instead; replaying
  // them would run the host's stale commands (all sent before it noticed the silence and disarmed)
  // at line speed after the halt. The UART's FIFO keeps its first bytes; the rest overran.
  std::size_t kept = 0;
  while (to_firmware_.size() < kMaxQueued) {
    const std::size_t n = pty_.read(buf);
    if (n == 0) break;
    std::size_t take = n;
    if (halted) {
      take = std::min(n, kUartFifoBytes - std::min(kept, kUartFifoBytes));
      kept += take;
      bytes_lost_halted_ += n - take;
    }
    to_firmware_.insert(to_firmware_.end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(take));
  }
  if (!from_firmware_.empty()) {
    const std::size_t n = pty_.write(from_firmware_);
    from_firmware_.erase(from_firmware_.begin(), from_firmware_.begin() + static_cast<std::ptrdiff_t>(n));
  }
}

void FirmwareSim::report(std::FILE* out, double wall_s) {
  nlohmann::json pulse = nlohmann::json::array();
  nlohmann::json lo = nlohmann::json::array();
  nlohmann::json hi = nlohmann::json::array();
  nlohmann::json period = nlohmann::json::array();
  nlohmann::json count = nlohmann::json::array();
  for (auto& m : monitors_) {
    const PulseStats& s = m->period;
    const bool any = s.count > 0;
    pulse.push_back(any ? nlohmann::json(s.last_us) : nlohmann::json(nullptr));
    lo.push_back(any ? nlohmann::json(s.min_us) : nlohmann::json(nullptr));
    hi.push_back(any ? nlohmann::json(s.max_us) : nlohmann::json(nullptr));
    period.push_back(any ? nlohmann::json(s.period_us) : nlohmann::json(nullptr));
    count.push_back(s.count);
    m->period = PulseStats{};
  }
  const nlohmann::json line = {
      {"event", "pulses"},
      {"sim_time_s", static_cast<double>(avr_->cycle) / options_.frequency_hz},
      {"wall_time_s", wall_s},
      {"pulse_us", pulse},
      {"min_us", lo},
      {"max_us", hi},
      {"period_us", period},
      {"count", count},
      {"uart_bytes_in", bytes_in_},
      {"uart_bytes_out", bytes_out_},
      {"lag_events", lag_events_},
      {"uart_bytes_lost_halted", bytes_lost_halted_},
  };
  std::fputs((line.dump() + "\n").c_str(), out);
  std::fflush(out);
}

int FirmwareSim::run(const std::atomic<bool>& stop, std::FILE* out) {
  const std::uint64_t f = options_.frequency_hz;
  const std::uint64_t slice = cycles_per_byte(options_.frequency_hz, options_.baud);
  const std::uint64_t io_period = f / 1000;  // look at the pty and the clock every simulated ms
  const auto report_cycles = static_cast<std::uint64_t>(options_.report_period_s * static_cast<double>(f));
  const std::uint64_t end_cycle =
      options_.duration_s > 0.0 ? avr_->cycle + static_cast<std::uint64_t>(options_.duration_s * static_cast<double>(f))
                                : std::numeric_limits<std::uint64_t>::max();

  nlohmann::json pins = nlohmann::json::array();
  for (const AvrPin& p : options_.pins) pins.push_back(p.name());
  const nlohmann::json ready = {{"event", "ready"},
                                {"pty", pty_path()},
                                {"elf", options_.elf.string()},
                                {"mmcu", options_.mmcu},
                                {"frequency_hz", options_.frequency_hz},
                                {"pins", pins},
                                {"report_period_s", options_.report_period_s}};
  std::fputs((ready.dump() + "\n").c_str(), out);
  std::fflush(out);

  const Clock::time_point start = Clock::now();
  Clock::time_point wall0 = start;  // pacing origin, moved forward after a lag
  std::uint64_t cycle0 = avr_->cycle;
  std::uint64_t next_io = avr_->cycle;
  std::uint64_t next_report = avr_->cycle + report_cycles;
  std::string reason = "stopped";
  int rc = 0;
  bool running = true;

  while (running && !stop.load(std::memory_order_relaxed)) {
    const std::uint64_t slice_end = avr_->cycle + slice;
    while (avr_->cycle < slice_end) {
      const int state = avr_run(avr_);
      if (state == cpu_Done || state == cpu_Crashed) {
        reason = state == cpu_Done ? "firmware_done" : "firmware_crashed";
        rc = state == cpu_Crashed ? 1 : 0;
        running = false;
        break;
      }
    }
    // One byte per byte time into the UART, as a real line would deliver them, once the firmware has
    // enabled its receiver: simavr drops bytes before that, and a host writing right after opening
    // the pty (before setup() ran Serial.begin()) would lose its first packet.
    const bool receiving = (avr_->data[kUcsr0bAddress] & kRxen0Mask) != 0;
    if (!to_firmware_.empty() && !uart_full_ && receiving) {
      avr_raise_irq(uart_input_, to_firmware_.front());
      to_firmware_.pop_front();
      ++bytes_in_;
    }
    if (avr_->cycle >= next_io) {
      next_io += io_period;
      bool halted = false;
      if (options_.speed > 0.0) {
        double wall_s = std::chrono::duration<double>(Clock::now() - wall0).count();
        const double sim_s = static_cast<double>(avr_->cycle - cycle0) / static_cast<double>(f) / options_.speed;
        if (sim_s > wall_s + 0.0005) {
          std::this_thread::sleep_for(std::chrono::duration<double>(sim_s - wall_s));
          // A SIGSTOP mostly lands in this sleep: the halt shows once it returns.
          wall_s = std::chrono::duration<double>(Clock::now() - wall0).count();
        }
        if (wall_s - sim_s > kHaltedLag) {
          // The simulator did not run (SIGSTOP, a loaded machine): restart pacing from here rather
          // than run unpaced to catch up, and count the event so tests can tell. The MCU was halted
          // meanwhile: the bytes the host wrote in that time overran its UART.
          ++lag_events_;
          wall0 = Clock::now();
          cycle0 = avr_->cycle;
          halted = true;
        }
      }
      service_pty(halted);
    }
    if (avr_->cycle >= next_report) {
      next_report += report_cycles;
      report(out, std::chrono::duration<double>(Clock::now() - start).count());
    }
    if (avr_->cycle >= end_cycle) {
      reason = "duration";
      running = false;
    }
  }
  service_pty();
  const nlohmann::json bye = {{"event", "exit"},
                              {"reason", reason},
                              {"sim_time_s", static_cast<double>(avr_->cycle) / static_cast<double>(f)},
                              {"uart_bytes_in", bytes_in_},
                              {"uart_bytes_out", bytes_out_},
                              {"uart_bytes_dropped", bytes_dropped_},
                              {"lag_events", lag_events_},
                              {"uart_bytes_lost_halted", bytes_lost_halted_}};
  std::fputs((bye.dump() + "\n").c_str(), out);
  std::fflush(out);
  return rc;
}

}  // namespace trocar::sim
