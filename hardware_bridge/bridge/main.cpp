// trocar-bridge: flags -> validate -> construct -> run. The decisions live in bridge_core.{hpp,cpp},
// the LCM and serial wiring in bridge.{hpp,cpp}.
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "bridge.hpp"
#include "serial_port_transport.hpp"
#include "trocar/error.hpp"
#include "trocar/service/service_main.hpp"

int main(int argc, char** argv) {
  using namespace trocar::bridge;
  CLI::App app{
      "trocar-bridge: joint commands -> calibrated, speed-limited servo pulses on the trocar firmware over serial; "
      "joint state from the pulses the firmware applies, bridge status, heartbeat. See docs/hardware.md."};
  std::string arm_path = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  std::string calibration_path = std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml";
  std::string port = "auto", transport = "auto", usb_id;
  int baud = 115200;
  bool list = false, no_require_safety = false;
  std::vector<double> initial_deg, initial_rad;
  BridgeConfig config;
  trocar::service::ServiceOptions options;
  trocar::service::ChannelFlags channels;
  channels.add("--command-channel", "joint_command_t input", &config.command_channel)
      .add("--safety-channel", "safety_t input", &config.safety_channel)
      .add("--safety-command-channel", "safety_command_t input", &config.safety_command_channel)
      .add("--state-channel", "joint_state_t output", &config.state_channel)
      .add("--status-channel", "bridge_status_t output", &config.status_channel)
      .add("--arm-model-channel", "arm_model_t output (the model, for trocar view)", &config.arm_model_channel)
      .add("--heartbeat-channel", "heartbeat_t output", &config.heartbeat_channel);

  app.add_option("--arm", arm_path, "arm model YAML")->check(CLI::ExistingFile)->capture_default_str();
  app.add_option("--calibration", calibration_path, "servo calibration YAML (config/calibration/)")
      ->check(CLI::ExistingFile)
      ->capture_default_str();
  app.add_option("--port", port, "serial device, a pty (path or symlink), or 'auto' (USB VID/PID)")
      ->capture_default_str();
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
  app.add_option("--safety-timeout", config.safety_timeout, "a monitor silent this long is lost: latched stop [s]")
      ->capture_default_str();
  app.add_option("--safety-source", config.safety_source, "only safety_t from this source are obeyed")
      ->capture_default_str();
  app.add_flag("--no-require-safety", no_require_safety,
               "forward commands without any safety_t (bench use only; a STOP is still obeyed)");
  app.add_flag("--auto-arm", config.auto_arm,
               "arm at the first connection if the firmware is at power-up (disarmed, no pulses); never after a "
               "reconnect, a FAULT or a stop. The simulated firmware's pseudo-terminal only: refused on a real "
               "serial device");
  app.add_option("--arm-request-window", config.arm_request_window,
                 "after a stop is released, arm if the link is up and safety allows within this [s]")
      ->capture_default_str();
  auto* ideg = app.add_option("--initial-deg", initial_deg, "first pose after arming a firmware with no pulses [deg]")
                   ->delimiter(',');
  auto* irad =
      app.add_option("--initial-rad", initial_rad, "same in [rad] (default: the arm's mid-range)")->delimiter(',');
  ideg->excludes(irad);
  app.add_option("--slew-us-per-s", config.slew_us_per_s,
                 "firmware slew limit, below the bridge's per-joint ramp; 0 = the fastest joint's max_velocity x "
                 "us_per_rad (the most allowed) [us/s]")
      ->capture_default_str();
  app.add_option("--watchdog-ms", config.watchdog_ms, "firmware watchdog [ms]")->capture_default_str();
  app.add_option("--link-timeout", config.link_timeout, "connected and silent this long -> link lost [s]")
      ->capture_default_str();
  app.add_option("--connect-timeout", config.connect_timeout, "ping this long for a pong before reopening [s]")
      ->capture_default_str();
  app.add_option("--reconnect-max", config.reconnect_max, "largest reconnect backoff [s]")->capture_default_str();
  trocar::service::add_service_options(app, options);
  channels.add_to(app);
  CLI11_PARSE(app, argc, argv);

  if (list) {
    print_ports(std::cout);
    return 0;
  }
  return trocar::service::run_service("trocar-bridge", kBridgeService, options, channels, [&](const trocar::service::Clock& clock) {
    trocar::ArmModel arm = trocar::load_arm_model(arm_path);
    Calibration calibration = load_calibration(calibration_path);
    config.require_safety = !no_require_safety;
    for (double d : initial_deg) config.initial.push_back(d * std::numbers::pi / 180.0);
    if (!initial_rad.empty()) config.initial = initial_rad;
    config.validate(arm, calibration);
    std::unique_ptr<Transport> link = make_transport(port, transport, baud, usb_ids_from_flag(usb_id));
    if (config.auto_arm) check_auto_arm_port(*link);
    Bridge bridge(std::move(arm), std::move(calibration), std::move(config), std::move(link), options, clock);
    return bridge.run();
  });
}
