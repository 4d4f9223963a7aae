// trocar-firmware-sim: runs the trocar firmware ELF in simavr, paced to wall time, with its UART on a
// pseudo-terminal and the servo pulse widths reported as JSON lines on stdout (docs/hardware.md).
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "firmware_sim.hpp"
#include "trocar/error.hpp"

namespace {

std::atomic<bool> g_stop{false};

extern "C" void on_signal(int /*signal*/) { g_stop.store(true); }

// Writes `text` to `path` through a temporary file, so a reader never sees a partial path.
void write_atomically(const std::filesystem::path& path, const std::string& text) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  {
    std::ofstream f(tmp);
    f << text << '\n';
    if (!f) throw trocar::Error("trocar-firmware-sim: cannot write " + tmp.string());
  }
  std::filesystem::rename(tmp, path);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "trocar-firmware-sim: the trocar firmware in simavr, UART on a pseudo-terminal, servo pulse "
      "widths as JSON lines on stdout"};
  trocar::sim::FirmwareSimOptions options;
  std::vector<std::string> pins;
  std::string pty_file;
  std::string pty_link;
  app.option_defaults()->always_capture_default();  // --help shows every default
  app.add_option("elf", options.elf, "firmware ELF (build/hardware_bridge/firmware/uno/trocar_firmware.elf)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--mmcu", options.mmcu, "simavr core: atmega328p (Uno) or atmega2560 (Mega)");
  app.add_option("--frequency", options.frequency_hz, "CPU clock [Hz]");
  app.add_option("--baud", options.baud, "UART speed the bytes are paced at [baud]");
  app.add_option("--pins", pins, "servo pins in channel order, e.g. PD2,PD3 (default: Arduino D2..D7)")
      ->delimiter(',')
      ->default_str("");  // the empty list means the Arduino pins named in the text
  app.add_option("--speed", options.speed, "simulated seconds per wall second; 0 = as fast as possible");
  app.add_option("--report-period", options.report_period_s, "simulated time between two pulse reports [s]");
  app.add_option("--duration", options.duration_s, "stop after this simulated time [s]; 0 = until SIGINT/SIGTERM");
  app.add_option("--pty-file", pty_file, "also write the pseudo-terminal path to this file");
  app.add_option("--pty-link", pty_link, "also make this path a symlink to the pseudo-terminal");
  CLI11_PARSE(app, argc, argv);

  for (const std::string& p : pins) {
    const auto pin = trocar::sim::parse_pin(p);
    if (!pin) {
      std::cerr << "trocar-firmware-sim: --pins: '" << p << "' is not a pin like PD2\n";
      return 2;
    }
    options.pins.push_back(*pin);
  }
  if (options.speed < 0.0) {
    std::cerr << "trocar-firmware-sim: --speed must be >= 0, got " << options.speed << '\n';
    return 2;
  }

  // JSON goes to the original stdout; anything libsimavr prints on its own goes to stderr instead.
  std::FILE* json = fdopen(dup(STDOUT_FILENO), "w");
  if (json == nullptr || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
    std::perror("trocar-firmware-sim: stdout");
    return 2;
  }
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGPIPE, SIG_IGN);

  try {
    trocar::sim::FirmwareSim sim(options);
    if (!pty_file.empty()) write_atomically(pty_file, sim.pty_path());
    if (!pty_link.empty()) {
      std::error_code ec;
      std::filesystem::remove(pty_link, ec);
      std::filesystem::create_symlink(sim.pty_path(), pty_link);
    }
    const int rc = sim.run(g_stop, json);
    if (!pty_link.empty()) {
      std::error_code ec;
      std::filesystem::remove(pty_link, ec);
    }
    return rc;
  } catch (const std::exception& e) {
    std::cerr << e.what() << '\n';
    return 2;
  }
}
