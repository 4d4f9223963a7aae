#include "calibrate.hpp"

#include <CLI/CLI.hpp>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>

#include "calibration.hpp"
#include "serial_port_transport.hpp"
#include "transport.hpp"
#include "trocar/bridge/protocol.hpp"
#include "trocar/error.hpp"

namespace trocar {
namespace {

namespace br = trocar::bridge;
namespace wire = trocar::wire;
using Clock = std::chrono::steady_clock;

//! The port with a sequence counter and a receiver.
class Line {
 public:
  explicit Line(std::unique_ptr<br::Transport> t) : t_(std::move(t)) {}
  void send(wire::Packet p) {
    p.seq = seq_++;
    br::EncodedFrame f;
    br::encode(p, f);
    if (t_->write(f.view()) != br::IoStatus::kOk) throw Error("calibrate: " + t_->port() + ": write failed (port gone?)");
  }
  //! Reads pending frames; returns the last status received, if any.
  bool poll(wire::StatusBody& status, bool& pong) {
    bool got = false;
    std::uint8_t buf[256];
    std::size_t n = 0;
    if (t_->read(buf, n) != br::IoStatus::kOk) throw Error("calibrate: " + t_->port() + ": port hang-up");
    br::feed(acc_, std::span<const std::uint8_t>(buf, n), [&](wire::Status s, const wire::Packet& p) {
      if (s != wire::Status::kOk) return;
      if (p.type == wire::PacketType::kPong) pong = true;
      if (p.type == wire::PacketType::kStatus) {
        status = p.status;
        got = true;
      }
    });
    return got;
  }
  br::Transport& transport() { return *t_; }

 private:
  std::unique_ptr<br::Transport> t_;
  wire::FrameAccumulator acc_;
  std::uint16_t seq_ = 0;
};

//! Raw single-key input on a terminal, restored on destruction.
class RawTerminal {
 public:
  explicit RawTerminal(int fd) : fd_(fd) {
    if (::tcgetattr(fd_, &saved_) != 0) return;
    termios raw = saved_;
    raw.c_lflag &= ~static_cast<tcflag_t>(ICANON | ECHO);
    raw.c_cc[VMIN] = 0;
    raw.c_cc[VTIME] = 0;
    active_ = ::tcsetattr(fd_, TCSANOW, &raw) == 0;
  }
  ~RawTerminal() {
    if (active_) ::tcsetattr(fd_, TCSANOW, &saved_);
  }
  RawTerminal(const RawTerminal&) = delete;
  RawTerminal& operator=(const RawTerminal&) = delete;

 private:
  int fd_;
  termios saved_{};
  bool active_ = false;
};

const char* kHelp =
    "keys: 1..6 joint, +/- jog, ]/[ step x10 / /10, z zero here, r reverse direction, n lower limit here,\n"
    "      x upper limit here, g <us> go to pulse (line mode), t <s> wait (line mode), p print, w write+quit, q quit\n";

}  // namespace

int run_calibrate(const CalibrateOptions& options, std::istream& in, std::ostream& out) {
  br::Calibration cal = br::load_calibration(options.from);
  const bool serialport = options.transport == "serialport" ||
                          (options.transport == "auto" && (options.port == "auto" || options.port.starts_with("/dev/ttyACM") ||
                                                           options.port.starts_with("/dev/ttyUSB")));
  std::unique_ptr<br::Transport> t;
  if (serialport) {
    t = std::make_unique<br::SerialPortTransport>(options.port, options.baud, br::default_arduino_ids());
  } else {
    t = std::make_unique<br::TermiosTransport>(options.port, options.baud);
  }
  std::string error;
  if (!t->open(error)) throw Error("calibrate: " + error);
  Line line(std::move(t));

  // Handshake: ping until pong (a real Uno resets on open), then wide limits for jogging, then arm.
  wire::StatusBody status{};
  bool pong = false;
  const auto t0 = Clock::now();
  while (!pong) {
    if (Clock::now() - t0 > std::chrono::seconds(5)) throw Error("calibrate: no pong from the firmware on " + options.port);
    line.send(br::make_ping(0, 1));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    line.poll(status, pong);
  }
  wire::ConfigBody config = wire::default_config();
  for (int i = 0; i < 6; ++i) {
    config.pulse_min_us[i] = wire::kPulseHardMinUs;
    config.pulse_max_us[i] = wire::kPulseHardMaxUs;
  }
  line.send(br::make_config(0, config));
  line.send(br::make_arm(0));
  br::Pulses pulses{};
  for (std::size_t i = 0; i < 6; ++i) pulses[i] = static_cast<std::uint16_t>(std::lround(cal.joints[i].zero_us));
  out << "calibrate: armed on " << options.port << "; all joints at their zero pulses\n" << kHelp;

  const bool terminal = &in == &std::cin && ::isatty(STDIN_FILENO) != 0;
  std::unique_ptr<RawTerminal> raw;
  if (terminal) raw = std::make_unique<RawTerminal>(STDIN_FILENO);
  int joint = 0;
  int step = options.step_us;
  auto next_send = Clock::now();
  auto wait_until = Clock::now();
  auto print = [&] {
    out << "joint " << joint + 1 << " pulse " << pulses[static_cast<std::size_t>(joint)] << " us, step " << step
        << " us | zero " << cal.joints[static_cast<std::size_t>(joint)].zero_us << " dir "
        << cal.joints[static_cast<std::size_t>(joint)].direction << " limits ["
        << cal.joints[static_cast<std::size_t>(joint)].min_us << ", " << cal.joints[static_cast<std::size_t>(joint)].max_us
        << "]\n";
  };
  // Returns 0/1 to end the session, -1 to go on.
  auto apply = [&](const std::string& cmd) -> int {
    std::istringstream words(cmd);
    std::string key;
    words >> key;
    if (key.empty()) return -1;
    auto& j = cal.joints[static_cast<std::size_t>(joint)];
    auto& p = pulses[static_cast<std::size_t>(joint)];
    const char c = key[0];
    if (c >= '1' && c <= '6') {
      joint = c - '1';
    } else if (c == '+' || c == '-') {
      const int next = p + (c == '+' ? step : -step);
      p = static_cast<std::uint16_t>(std::clamp(next, int{wire::kPulseHardMinUs}, int{wire::kPulseHardMaxUs}));
    } else if (c == ']') {
      step = std::min(step * 10, 100);
    } else if (c == '[') {
      step = std::max(step / 10, 1);
    } else if (c == 'z') {
      j.zero_us = p;
    } else if (c == 'r') {
      j.direction = -j.direction;
    } else if (c == 'n') {
      j.min_us = p;
    } else if (c == 'x') {
      j.max_us = p;
    } else if (c == 'g') {
      int us = 0;
      if (words >> us) p = static_cast<std::uint16_t>(std::clamp(us, int{wire::kPulseHardMinUs}, int{wire::kPulseHardMaxUs}));
    } else if (c == 't') {
      double s = 0.0;
      if (words >> s) wait_until = Clock::now() + std::chrono::milliseconds(static_cast<int>(s * 1000));
    } else if (c == 'w') {
      try {
        cal.validate();
      } catch (const ConfigError& e) {
        out << "not written: " << e.what() << '\n';
        return -1;
      }
      std::ofstream f(options.out);
      f << br::format_calibration(cal, "written by trocar calibrate on " + options.port);
      if (!f) throw Error("calibrate: cannot write " + options.out);
      out << "wrote " << options.out << '\n';
      return 0;
    } else if (c == 'q') {
      return 1;
    } else if (c != 'p') {
      out << "unknown key '" << key << "'\n" << kHelp;
      return -1;
    }
    print();
    return -1;
  };

  std::string pending;
  bool eof = false;
  int result = -1;
  while (result < 0) {
    const auto now = Clock::now();
    if (now >= next_send) {
      line.send(br::make_command(0, pulses, wire::kCommandFlagRequestStatus));
      next_send = now + std::chrono::milliseconds(20);
    }
    bool got_pong = false;
    if (line.poll(status, got_pong) && status.state == wire::ArmState::kFault) {
      out << "firmware FAULT (watchdog): stopped\n";
      return 1;
    }
    if (now < wait_until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      continue;
    }
    if (terminal) {
      pollfd pfd{STDIN_FILENO, POLLIN, 0};
      if (::poll(&pfd, 1, 5) > 0) {
        char ch = 0;
        if (::read(STDIN_FILENO, &ch, 1) == 1) result = apply(std::string(1, ch));
      }
    } else if (!eof) {
      std::string cmd;
      if (std::getline(in, cmd)) {
        result = apply(cmd);
      } else {
        eof = true;
      }
    } else {
      out << "end of input without 'w': nothing written\n";
      result = 1;
    }
  }
  line.send(br::make_disarm(0));  // pulses held
  return result;
}

CLI::App* add_calibrate_command(CLI::App& app, CalibrateOptions& options, const std::string& default_from) {
  options.from = default_from;
  auto* cmd = app.add_subcommand("calibrate", "Jog the servos over the bridge protocol on a port (trocar-bridge stopped), "
                                              "set zero, direction and limits, write a calibration YAML; keys from "
                                              "lines when stdin is not a terminal");
  cmd->add_option("--port", options.port, "serial device, pty or symlink, or auto (USB)")->required();
  cmd->add_option("--transport", options.transport, "termios, serialport or auto")
      ->check(CLI::IsMember({"auto", "termios", "serialport"}))
      ->capture_default_str();
  cmd->add_option("--baud", options.baud, "line speed [baud]")->capture_default_str();
  cmd->add_option("--from", options.from, "starting calibration")->check(CLI::ExistingFile)->capture_default_str();
  cmd->add_option("--out", options.out, "calibration YAML to write")->required();
  cmd->add_option("--step", options.step_us, "initial jog step [us]")->capture_default_str();
  cmd->callback([&options] {
    int rc = 2;
    try {
      rc = run_calibrate(options, std::cin, std::cout);
    } catch (const Error& e) {
      std::cerr << "trocar calibrate: " << e.what() << '\n';
    }
    throw CLI::RuntimeError(rc);  // ends CLI11_PARSE with this exit code
  });
  return cmd;
}

}  // namespace trocar
