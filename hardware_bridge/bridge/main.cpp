// trocar-bridge: flags -> validate -> construct -> run. The logic lives in bridge.{hpp,cpp}.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <memory>
#include <numbers>
#include <string>

#include "bridge.hpp"
#include "serial_port_transport.hpp"
#include "trocar/error.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/logging.hpp"
#include "trocar/service/stop_signal.hpp"

int main(int argc, char** argv) {
  using namespace trocar::bridge;
  CLI::App app{
      "trocar-bridge: joint commands -> calibrated servo pulses on the trocar firmware over serial; joint state "
      "from the pulses the firmware applies, bridge status, heartbeat. See docs/hardware.md."};
  std::string arm_path = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  std::string calibration_path = std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml";
  std::string port = "auto";
  std::string transport = "auto";
  std::string usb_id;
  int baud = 115200;
  bool list = false;
  bool no_require_safety = false;
  std::vector<double> initial_deg, initial_rad;
  BridgeConfig config;
  trocar::service::ServiceOptions options;

  app.add_option("--arm", arm_path, "arm model YAML")->check(CLI::ExistingFile)->capture_default_str();
  app.add_option("--calibration", calibration_path, "servo calibration YAML (config/calibration/)")
      ->check(CLI::ExistingFile)
      ->capture_default_str();
  app.add_option("--port", port, "serial device, a pty (path or symlink), or 'auto' (USB VID/PID)")->capture_default_str();
  app.add_option("--transport", transport,
                 "termios (ttys and pseudo-terminals), serialport (libserialport, real devices) or auto "
                 "(serialport for 'auto' and /dev/tty{ACM,USB}*, termios otherwise)")
      ->check(CLI::IsMember({"auto", "termios", "serialport"}))
      ->capture_default_str();
  app.add_option("--usb-id", usb_id, "VID[:PID] in hex for --port auto (default: Arduino, CH340, FTDI vendors)");
  app.add_option("--baud", baud, "line speed [baud]")->capture_default_str();
  app.add_flag("--list-ports", list, "list serial ports (libserialport) with their USB ids and exit");
  app.add_option("--rate", config.rate, "command rate = servo rate, (0, 200] [Hz]")->capture_default_str();
  app.add_option("--command-timeout", config.command_timeout, "commands older than this are not forwarded [s]")
      ->capture_default_str();
  app.add_option("--safety-timeout", config.safety_timeout, "safety_t older than this counts as missing [s]")
      ->capture_default_str();
  app.add_option("--safety-source", config.safety_source, "only safety_t from this source are obeyed")
      ->capture_default_str();
  app.add_flag("--no-require-safety", no_require_safety,
               "forward commands without any safety_t (bench use only; a STOP is still obeyed)");
  app.add_flag("--auto-arm", config.auto_arm,
               "arm at the first connection if the firmware is at power-up (disarmed, no pulses); never after a "
               "reconnect, a FAULT or a STOP");
  app.add_option("--arm-request-window", config.arm_request_window,
                 "a REQUEST_CLEAR arms if the link is up and safety is not STOP within this [s]")
      ->capture_default_str();
  auto* ideg = app.add_option("--initial-deg", initial_deg, "first pose after arming a firmware with no pulses [deg]")
                   ->delimiter(',');
  auto* irad = app.add_option("--initial-rad", initial_rad, "same in [rad] (default: the arm's mid-range)")->delimiter(',');
  ideg->excludes(irad);
  app.add_option("--slew-us-per-s", config.slew_us_per_s, "firmware slew-rate limit [us/s]")->capture_default_str();
  app.add_option("--watchdog-ms", config.watchdog_ms, "firmware watchdog [ms]")->capture_default_str();
  app.add_option("--link-timeout", config.link_timeout, "connected and silent this long -> link lost [s]")
      ->capture_default_str();
  app.add_option("--connect-timeout", config.connect_timeout, "ping this long for a pong before reopening [s]")
      ->capture_default_str();
  app.add_option("--reconnect-max", config.reconnect_max, "largest reconnect backoff [s]")->capture_default_str();
  trocar::service::add_service_options(app, options);
  CLI11_PARSE(app, argc, argv);

  if (list) {
    const auto ports = list_ports();
    if (ports.empty()) std::cout << "no serial ports found (pseudo-terminals are not listed)\n";
    for (const PortInfo& p : ports) {
      std::printf("%-20s %-32s", p.name.c_str(), p.description.c_str());
      if (p.usb) std::printf(" usb %04x:%04x %s", p.vid, p.pid, p.serial.c_str());
      std::printf("\n");
    }
    return 0;
  }
  try {
    options.validate();
    trocar::service::init_logging(kBridgeService, options.log_level);
    if (!is_supported_baud(baud)) {
      throw trocar::InvalidArgument("--baud " + std::to_string(baud) + ": expected a standard rate 9600 .. 4000000");
    }
    std::vector<UsbId> ids = default_arduino_ids();
    if (!usb_id.empty()) {
      const auto id = parse_usb_id(usb_id);
      if (!id) throw trocar::InvalidArgument("--usb-id '" + usb_id + "': expected VID or VID:PID in hex, e.g. 2341:0043");
      ids = {*id};
    }
    trocar::ArmModel arm = trocar::load_arm_model(arm_path);
    Calibration calibration = load_calibration(calibration_path);
    config.require_safety = !no_require_safety;
    config.apply_prefix(options);
    for (double d : initial_deg) config.initial.push_back(d * std::numbers::pi / 180.0);
    if (!initial_rad.empty()) config.initial = initial_rad;
    config.validate(arm, calibration);

    const bool usb_name = port == "auto" || port.starts_with("/dev/ttyACM") || port.starts_with("/dev/ttyUSB");
    const bool use_serialport = transport == "serialport" || (transport == "auto" && usb_name);
    if (port == "auto" && !use_serialport) {
      throw trocar::InvalidArgument("--port auto needs --transport serialport (USB discovery)");
    }
    std::unique_ptr<Transport> link;
    if (use_serialport) {
      link = std::make_unique<SerialPortTransport>(port, baud, ids);
    } else {
      link = std::make_unique<TermiosTransport>(port, baud);
    }
    trocar::service::install_stop_handlers();
    trocar::service::SystemClock clock;
    Bridge bridge(std::move(arm), std::move(calibration), std::move(config), std::move(link), options, clock);
    return bridge.run();
  } catch (const trocar::Error& e) {
    std::cerr << "trocar-bridge: " << e.what() << '\n';
    return 2;
  }
}
