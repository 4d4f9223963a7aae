#include "calibrate.hpp"

#include <poll.h>
#include <termios.h>
#include <unistd.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <thread>
#include <utility>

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

constexpr int kMaxStepUs = 100;                                 // largest jog step [µs]
constexpr auto kCommandPeriod = std::chrono::milliseconds(20);  // well inside the 250 ms watchdog
constexpr auto kHandshakeTimeout = std::chrono::seconds(5);
constexpr auto kSettleTimeout = std::chrono::seconds(3);  // last jog reaching the servo before disarm

//! The port with a sequence counter and a receiver.
class Line {
 public:
  explicit Line(std::unique_ptr<br::Transport> t) : t_(std::move(t)) {}
  void send(wire::Packet p) {
    p.seq = seq_++;
    br::EncodedFrame f;
    br::encode(p, f);
    if (t_->write(f.view()) != br::IoStatus::kOk)
      throw Error("calibrate: " + t_->port() + ": write failed (port gone?)");
  }
  //! Reads everything pending and hands each valid packet to `on_packet`.
  void poll(const std::function<void(const wire::Packet&)>& on_packet) {
    for (;;) {
      std::uint8_t buf[256];
      std::size_t n = 0;
      if (t_->read(buf, n) != br::IoStatus::kOk) throw Error("calibrate: " + t_->port() + ": port hang-up");
      if (n == 0) return;
      br::feed(acc_, std::span<const std::uint8_t>(buf, n), [&](wire::Status s, const wire::Packet& p) {
        if (s == wire::Status::kOk) on_packet(p);
      });
    }
  }
  std::uint16_t next_seq() const { return seq_; }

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

//! Commands one line at a time without blocking the command loop: on stdin (a pipe or file) it
//! polls the descriptor, so a slow writer (`(echo 1; sleep 1; echo +) | trocar calibrate`) does
//! not starve the firmware's watchdog; any other stream is read with getline().
class LineInput {
 public:
  explicit LineInput(std::istream& in) : in_(in), fd_(&in == &std::cin ? STDIN_FILENO : -1) {}
  //! The next complete line if one is available within `wait` [ms]; sets eof() at the end.
  std::optional<std::string> next(int wait_ms) {
    if (fd_ < 0) {
      std::string line;
      if (std::getline(in_, line)) return line;
      eof_ = true;
      return std::nullopt;
    }
    if (auto line = take_line()) return line;
    if (eof_) return std::nullopt;
    pollfd pfd{fd_, POLLIN, 0};
    if (::poll(&pfd, 1, wait_ms) <= 0) return std::nullopt;
    char buf[512];
    const ssize_t n = ::read(fd_, buf, sizeof buf);
    if (n < 0 && (errno == EINTR || errno == EAGAIN)) return std::nullopt;
    if (n <= 0) {
      eof_ = true;
      if (pending_.empty()) return std::nullopt;
      return std::exchange(pending_, std::string());  // a last line without '\n'
    }
    pending_.append(buf, static_cast<std::size_t>(n));
    return take_line();
  }
  bool eof() const { return eof_ && pending_.empty(); }

 private:
  std::optional<std::string> take_line() {
    const auto nl = pending_.find('\n');
    if (nl == std::string::npos) return std::nullopt;
    std::string line = pending_.substr(0, nl);
    pending_.erase(0, nl + 1);
    return line;
  }

  std::istream& in_;
  int fd_;
  std::string pending_;
  bool eof_ = false;
};

const char* kHelp =
    "keys: 1..6 joint, +/- jog, ]/[ step x10 / /10, z zero here, r reverse direction, n lower limit here,\n"
    "      x upper limit here, g <us> go to pulse (line mode), t <s> wait (line mode), p print, w write+quit, q quit\n";

//! Writes `text` to `path` through a temporary file beside it: a failed write leaves no file and
//! never a partial one.
void write_file(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp);
    f << text;
    f.flush();
    if (!f) {
      std::error_code ec;
      std::filesystem::remove(tmp, ec);
      throw Error("calibrate: cannot write " + path);
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw Error("calibrate: cannot write " + path + ": " + ec.message());
  }
}

}  // namespace

int run_calibrate(const CalibrateOptions& options, std::istream& in, std::ostream& out) {
  if (options.step_us < 1 || options.step_us > kMaxStepUs) {
    throw InvalidArgument("calibrate: --step " + std::to_string(options.step_us) + " us: expected 1.." +
                          std::to_string(kMaxStepUs) + " us");
  }
  if (options.out.empty()) throw InvalidArgument("calibrate: --out is empty: expected the calibration YAML to write");
  br::Calibration cal = br::load_calibration(options.from);
  // Exclusive and without hang-up on close, as trocar-bridge: refused while a bridge holds the port.
  std::unique_ptr<br::Transport> t = br::make_transport(options.port, options.transport, options.baud,
                                                        br::default_arduino_ids());
  std::string error;
  if (!t->open(error)) throw Error("calibrate: " + error);
  Line line(std::move(t));

  // Handshake: ping until pong (a real Uno resets when its port is first opened). Then disarm (config is refused while
  // armed, e.g. right after a bridge was stopped), wide limits for jogging, arm, and check that the
  // firmware acknowledged both: otherwise jogs would silently clamp to the old limits.
  bool pong = false;
  auto deadline = Clock::now() + kHandshakeTimeout;
  while (!pong) {
    if (Clock::now() > deadline) throw Error("calibrate: no pong from the firmware on " + options.port);
    line.send(br::make_ping(0, 1));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    line.poll([&](const wire::Packet& p) { pong = pong || p.type == wire::PacketType::kPong; });
  }
  wire::ConfigBody config = wire::default_config();
  for (std::size_t i = 0; i < wire::kChannelCount; ++i) {
    config.pulse_min_us[i] = wire::kPulseHardMinUs;
    config.pulse_max_us[i] = wire::kPulseHardMaxUs;
  }
  line.send(br::make_disarm(0));
  const std::uint16_t config_seq = line.next_seq();
  line.send(br::make_config(0, config));
  const std::uint16_t arm_seq = line.next_seq();
  line.send(br::make_arm(0));
  std::optional<wire::RequestResult> config_result;
  std::optional<wire::RequestResult> arm_result;
  deadline = Clock::now() + kHandshakeTimeout;
  while (!config_result || !arm_result) {
    if (Clock::now() > deadline)
      throw Error("calibrate: the firmware on " + options.port + " did not acknowledge config and arm");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    line.poll([&](const wire::Packet& p) {
      if (p.type != wire::PacketType::kStatus) return;
      if (p.status.ack_seq == config_seq && p.status.ack_type == static_cast<std::uint8_t>(wire::PacketType::kConfig))
        config_result = p.status.ack_result;
      if (p.status.ack_seq == arm_seq && p.status.ack_type == static_cast<std::uint8_t>(wire::PacketType::kArm))
        arm_result = p.status.ack_result;
    });
  }
  if (*config_result != wire::RequestResult::kOk || *arm_result != wire::RequestResult::kOk) {
    line.send(br::make_disarm(0));
    throw Error("calibrate: the firmware on " + options.port + " refused the jogging limits (" +
                std::string(br::to_string(*config_result)) + ") or the arm (" + std::string(br::to_string(*arm_result)) +
                ")");
  }
  br::Pulses pulses{};
  for (std::size_t i = 0; i < wire::kChannelCount; ++i) {
    pulses[i] = static_cast<std::uint16_t>(
        std::clamp(std::lround(cal.joints[i].zero_us), long{wire::kPulseHardMinUs}, long{wire::kPulseHardMaxUs}));
  }
  out << "calibrate: armed on " << options.port << "; all joints at their zero pulses\n" << kHelp << std::flush;

  const bool terminal = &in == &std::cin && ::isatty(STDIN_FILENO) != 0;
  std::unique_ptr<RawTerminal> raw;
  if (terminal) raw = std::make_unique<RawTerminal>(STDIN_FILENO);
  LineInput lines(in);
  int line_number = 0;
  int joint = 0;
  int step = options.step_us;
  auto next_send = Clock::now();
  auto wait_until = Clock::now();
  auto print = [&] {
    const auto& j = cal.joints[static_cast<std::size_t>(joint)];
    out << "joint " << joint + 1 << " pulse " << pulses[static_cast<std::size_t>(joint)] << " us, step " << step
        << " us | zero " << j.zero_us << " dir " << j.direction << " limits [" << j.min_us << ", " << j.max_us << "]\n"
        << std::flush;
  };
  // A mistake: on a terminal the operator sees it and goes on; a script (line mode) stops there, so a
  // typo never leads to a calibration file.
  auto reject = [&](const std::string& why) -> int {
    if (terminal) {
      out << why << '\n' << kHelp << std::flush;
      return -1;
    }
    out << "line " << line_number << ": " << why << "; stopped, nothing written to " << options.out << '\n';
    return 1;
  };
  // Returns 0/1 to end the session, -1 to go on.
  auto apply = [&](const std::string& cmd) -> int {
    std::istringstream words(cmd);
    std::string key;
    words >> key;
    if (key.empty() || key[0] == '#') return -1;
    if (key.size() != 1) return reject("unknown key '" + key + "'");
    auto& j = cal.joints[static_cast<std::size_t>(joint)];
    auto& p = pulses[static_cast<std::size_t>(joint)];
    const char c = key[0];
    std::string extra;
    const bool takes_argument = c == 'g' || c == 't';
    if (!takes_argument && words >> extra) return reject("unexpected '" + extra + "' after key '" + key + "'");
    if (c >= '1' && c <= '6') {
      joint = c - '1';
    } else if (c == '+' || c == '-') {
      const int next = p + (c == '+' ? step : -step);
      if (next < wire::kPulseHardMinUs || next > wire::kPulseHardMaxUs) {
        return reject("joint " + std::to_string(joint + 1) + ": pulse " + std::to_string(next) +
                      " us outside the firmware's hard range [500, 2500] us: not moved");
      }
      p = static_cast<std::uint16_t>(next);
      next_send = Clock::now();
    } else if (c == ']') {
      step = std::min(step * 10, kMaxStepUs);
    } else if (c == '[') {
      step = std::max(step / 10, 1);
    } else if (c == 'z') {
      j.zero_us = p;
    } else if (c == 'r') {
      j.direction = -j.direction;
    } else if (c == 'n' || c == 'x') {
      (c == 'n' ? j.min_us : j.max_us) = p;
      if (j.min_us >= j.max_us) {
        out << "note: joint " << joint + 1 << " lower limit " << j.min_us << " us is not below the upper limit "
            << j.max_us << " us yet; `w` refuses that\n";
      }
    } else if (c == 'g') {
      std::string value;
      int us = 0;
      std::size_t used = 0;
      if (!(words >> value) || words >> extra) {
        return reject("g: expected one pulse width in us, e.g. 'g 1500'");
      }
      try {
        us = std::stoi(value, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != value.size()) return reject("g: '" + value + "' is not a whole number of us");
      if (us < wire::kPulseHardMinUs || us > wire::kPulseHardMaxUs) {
        return reject("joint " + std::to_string(joint + 1) + ": pulse " + value +
                      " us outside the firmware's hard range [500, 2500] us: not moved");
      }
      p = static_cast<std::uint16_t>(us);
      next_send = Clock::now();
    } else if (c == 't') {
      double s = -1.0;
      if (!(words >> s) || words >> extra || !std::isfinite(s) || s < 0.0 || s > 600.0) {
        return reject("t: expected a wait in seconds in [0, 600], e.g. 't 0.5'");
      }
      wait_until = Clock::now() + std::chrono::milliseconds(static_cast<int>(s * 1000));
      return -1;
    } else if (c == 'w') {
      br::Calibration written = cal;
      written.source = options.out;  // messages name the file that was to be written
      try {
        written.validate();
      } catch (const ConfigError& e) {
        if (terminal) {
          out << "not written: " << e.what() << '\n' << std::flush;
          return -1;
        }
        out << "line " << line_number << ": not written: " << e.what() << '\n';
        return 1;
      }
      write_file(options.out, br::format_calibration(cal, "written by trocar calibrate on " + options.port));
      out << "wrote " << options.out << '\n';
      return 0;
    } else if (c == 'q') {
      out << "quit: nothing written\n";
      return 1;
    } else if (c != 'p') {
      return reject("unknown key '" + key + "'");
    }
    print();
    return -1;
  };

  wire::StatusBody status{};
  bool have_status = false;
  // Sends the periodic command, reads statuses; false once the firmware left ARMED.
  auto pump = [&]() -> bool {
    const auto now = Clock::now();
    if (now >= next_send) {
      line.send(br::make_command(0, pulses, wire::kCommandFlagRequestStatus));
      next_send = now + kCommandPeriod;
    }
    line.poll([&](const wire::Packet& p) {
      if (p.type != wire::PacketType::kStatus) return;
      status = p.status;
      have_status = true;
    });
    return !have_status || status.state == wire::ArmState::kArmed;
  };
  auto left_armed = [&] {
    out << "firmware " << (status.state == wire::ArmState::kFault ? "FAULT (watchdog)" : "disarmed by someone else")
        << " on " << options.port << ": stopped, nothing written\n";
    return 1;
  };

  int result = -1;
  while (result < 0) {
    if (!pump()) return left_armed();
    if (Clock::now() < wait_until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      continue;
    }
    if (terminal) {
      pollfd pfd{STDIN_FILENO, POLLIN, 0};
      if (::poll(&pfd, 1, 5) > 0) {
        char ch = 0;
        if (::read(STDIN_FILENO, &ch, 1) == 1) result = apply(std::string(1, ch));
      }
    } else if (auto cmd = lines.next(5)) {
      ++line_number;
      result = apply(*cmd);
    } else if (lines.eof()) {
      out << "end of input without 'w': nothing written\n";
      result = 1;
    }
  }
  // Let the last jog reach the servo before disarming (disarm holds the pulses being output, so a
  // slewing joint would otherwise stop short of what was just set).
  const auto settle_deadline = Clock::now() + kSettleTimeout;
  have_status = false;
  while (Clock::now() < settle_deadline) {
    if (!pump()) return result == 0 ? 0 : left_armed();
    if (have_status && std::equal(pulses.begin(), pulses.end(), std::begin(status.applied_us))) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  line.send(br::make_disarm(0));  // pulses held
  out << std::flush;
  return result;
}

CLI::App* add_calibrate_command(CLI::App& app, CalibrateOptions& options, const std::string& default_from) {
  options.from = default_from;
  auto* cmd = app.add_subcommand("calibrate",
                                 "Jog the servos over the bridge protocol on a port (trocar-bridge stopped), "
                                 "set zero, direction and limits, write a calibration YAML; keys from "
                                 "lines when stdin is not a terminal");
  cmd->add_option("--port", options.port, "serial device, pty or symlink, or auto (USB)")->required();
  cmd->add_option("--transport", options.transport, "termios, serialport or auto")
      ->check(CLI::IsMember({"auto", "termios", "serialport"}))
      ->capture_default_str();
  cmd->add_option("--baud", options.baud, "line speed [baud]")->capture_default_str();
  cmd->add_option("--from", options.from, "starting calibration")->check(CLI::ExistingFile)->capture_default_str();
  cmd->add_option("--out", options.out, "calibration YAML to write")->required();
  cmd->add_option("--step", options.step_us, "initial jog step [us]")
      ->check(CLI::Range(1, kMaxStepUs))
      ->capture_default_str();
  cmd->callback([&options] {
    int rc = 2;
    try {
      rc = run_calibrate(options, std::cin, std::cout);
    } catch (const Error& e) {
      std::cout << std::flush;
      std::cerr << "trocar calibrate: " << e.what() << '\n';
    }
    throw CLI::RuntimeError(rc);  // ends CLI11_PARSE with this exit code
  });
  return cmd;
}

}  // namespace trocar
