#include "teleop.hpp"

#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>
#ifdef TROCAR_HAVE_SPNAV
// Without Xlib: only the AF_UNIX calls are used, and Xlib's macros (Success, None, Status, ...)
// break Eigen and others. spnav.h includes spnav_config.h again, behind its include guard.
#include <spnav_config.h>
#undef SPNAV_USE_X11
#include <spnav.h>
#endif

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <ostream>

#include "spacemouse.hpp"
#include "status.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/error.hpp"
#include "trocar/launch/launcher.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/stop_signal.hpp"
#include "trocar/tool_motion_t.hpp"

namespace trocar {
namespace {

constexpr int kZeroMessages = 3;        // zeros sent after a release, so the controller sees the stop
constexpr double kRequestCheck = 1.5;   // a mode request not in effect after this is reported [s]

void check_positive(const char* flag, double value, const char* unit) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw InvalidArgument(std::string("teleop: ") + flag + " " + std::to_string(value) + " " + unit +
                          ": expected a finite value > 0");
  }
}

//! Raw terminal for its lifetime: no line buffering, no echo; signals (Ctrl-C) still work.
class RawTerminal {
 public:
  explicit RawTerminal(int fd) : fd_(fd) {
    if (tcgetattr(fd_, &saved_) != 0) throw Error(std::string("teleop: tcgetattr on stdin: ") + std::strerror(errno));
    termios raw = saved_;
    raw.c_lflag &= ~static_cast<tcflag_t>(ICANON | ECHO);
    raw.c_cc[VMIN] = 0;
    raw.c_cc[VTIME] = 0;
    if (tcsetattr(fd_, TCSANOW, &raw) != 0) {
      throw Error(std::string("teleop: tcsetattr on stdin: ") + std::strerror(errno));
    }
  }
  ~RawTerminal() { tcsetattr(fd_, TCSANOW, &saved_); }
  RawTerminal(const RawTerminal&) = delete;
  RawTerminal& operator=(const RawTerminal&) = delete;

 private:
  int fd_;
  termios saved_{};
};

//! The one connection to spacenavd libspnav keeps (process-wide state: one instance at a time).
//! libspnav finds the daemon at $SPNAV_SOCKET, else at the `socket = ` of /etc/spnavrc, else at
//! /var/run/spnav.sock; it asks for protocol 1 (an int32 0x7faa5501, answered by the version) and
//! falls back to protocol 0 after 300 ms; events are 8 x int32 packets either way.
class SpnavConnection {
 public:
  SpnavConnection() {
#ifndef TROCAR_HAVE_SPNAV
    throw Error("teleop: --device spacemouse: this trocar was built without libspnav (install libspnav-dev "
                "and re-run cmake)");
#endif
  }
  ~SpnavConnection() { close(); }
  SpnavConnection(const SpnavConnection&) = delete;
  SpnavConnection& operator=(const SpnavConnection&) = delete;

  //! Where libspnav looks, for messages.
  static std::string where() {
    const char* env = std::getenv("SPNAV_SOCKET");
    if (env != nullptr) return std::string("$SPNAV_SOCKET ") + env;
    return "/var/run/spnav.sock (or the socket = of /etc/spnavrc; $SPNAV_SOCKET unset)";
  }

  //! Connects; false (and `why`) when there is no daemon.
  bool open(std::string& why) {
#ifdef TROCAR_HAVE_SPNAV
    // libspnav falls back from a $SPNAV_SOCKET it cannot connect to to the system's daemon: a
    // socket named on purpose that is not there must not reach someone else's device.
    const char* env = std::getenv("SPNAV_SOCKET");
    struct stat st {};
    if (env != nullptr && (::stat(env, &st) != 0 || !S_ISSOCK(st.st_mode))) {
      why = std::string("no socket at $SPNAV_SOCKET ") + env;
      return false;
    }
    if (spnav_open() != 0) {
      why = "cannot connect to spacenavd at " + where();
      return false;
    }
    open_ = true;
    protocol_ = spnav_protocol();
    return true;
#else
    why = "built without libspnav";
    return false;
#endif
  }

  void close() {
#ifdef TROCAR_HAVE_SPNAV
    if (open_) spnav_close();
#endif
    open_ = false;
  }

  bool connected() const { return open_; }
  int protocol() const { return protocol_; }
  int fd() const {
#ifdef TROCAR_HAVE_SPNAV
    if (open_) return spnav_fd();
#endif
    return -1;
  }

  //! Feeds every pending event to `mapper` (motion at `now_us`), `on_button` for each action.
  //! Returns false when the daemon closed the connection (libspnav's poll cannot tell an end of
  //! stream from "nothing pending": a peek at the socket does).
  template <typename OnAction>
  bool read(SpaceMouseMapper& mapper, int64_t now_us, OnAction on_action) {
#ifdef TROCAR_HAVE_SPNAV
    char byte = 0;
    const ssize_t n = ::recv(spnav_fd(), &byte, 1, MSG_PEEK | MSG_DONTWAIT);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) return false;
    spnav_event event{};
    while (spnav_poll_event(&event) != 0) {
      if (event.type == SPNAV_EVENT_MOTION) {
        mapper.on_motion({event.motion.x, event.motion.y, event.motion.z, event.motion.rx, event.motion.ry,
                          event.motion.rz},
                         now_us);
      } else if (event.type == SPNAV_EVENT_BUTTON) {
        on_action(event.button.bnum, mapper.on_button(event.button.bnum, event.button.press != 0));
      }
    }
#else
    (void)mapper, (void)now_us, (void)on_action;
#endif
    return true;
  }

 private:
  bool open_ = false;
  int protocol_ = -1;
};

extern "C" void on_other_stop_signal(int) { service::request_stop(); }

//! SIGINT/SIGTERM (stop flag) and SIGHUP/SIGQUIT (same) so the loop, and with it the terminal
//! restore, always runs to its end.
void install_teleop_signals() {
  service::install_stop_handlers();
  struct sigaction action {};
  action.sa_handler = &on_other_stop_signal;
  sigemptyset(&action.sa_mask);
  for (int s : {SIGHUP, SIGQUIT}) sigaction(s, &action, nullptr);
}

std::string fixed(double value, int decimals) {
  if (std::isnan(value)) return "?";  // the controller's "not known yet"
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

std::string status_line(const SystemMonitor& monitor, const std::array<double, 4>& v_u) {
  std::string line;
  const auto& rcm = monitor.rcm_status();
  if (rcm) {
    line += "mode " + mode_name(rcm->mode) + "  depth " + fixed(rcm->insertion_depth * 1e3, 1) + " mm  |x_c| " +
            fixed(rcm->x_c_norm * 1e3, 2) + " mm";
  } else {
    line += "mode ?  depth ?  |x_c| ?";
  }
  const auto& clearance = monitor.clearance();
  line += "  clearance " + (clearance ? fixed(clearance->min_clearance * 1e3, 1) + " mm" : std::string("?"));
  const auto& safety = monitor.safety();
  line += "  safety " + (safety ? safety_state_name(safety->state) + (safety->latched ? "(latched)" : "")
                                : std::string("?"));
  line += "  v_u [" + fixed(v_u[0] * 1e3, 1) + " mm/s " + fixed(v_u[1], 2) + " " + fixed(v_u[2], 2) + " " +
          fixed(v_u[3], 2) + " rad/s]";
  return line;
}

}  // namespace

TeleopKeys::TeleopKeys(double speed, double rate, double release_s)
    : speed_(speed), rate_(rate), release_s_(release_s) {
  check_positive("--speed", speed, "m/s");
  check_positive("--rate", rate, "rad/s");
  check_positive("--release", release_s, "s");
}

TeleopAction TeleopKeys::on_key(char key, double now_s) {
  int axis = -1;
  double sign = 1.0;
  switch (std::tolower(static_cast<unsigned char>(key))) {
    case 'w': axis = 0; break;
    case 's': axis = 0; sign = -1.0; break;
    case 'i': axis = 1; break;
    case 'k': axis = 1; sign = -1.0; break;
    case 'j': axis = 2; break;
    case 'l': axis = 2; sign = -1.0; break;
    case 'u': axis = 3; break;
    case 'o': axis = 3; sign = -1.0; break;
    case ' ':
      value_.fill(0.0);
      return TeleopAction::kStop;
    case 'r': return TeleopAction::kRequestRcm;
    case 'h': return TeleopAction::kRequestHold;
    case 'q':
      value_.fill(0.0);
      return TeleopAction::kQuit;
    case '?': return TeleopAction::kHelp;
    default: return TeleopAction::kNone;
  }
  value_[static_cast<std::size_t>(axis)] = sign * (axis == 0 ? speed_ : rate_);
  last_key_[static_cast<std::size_t>(axis)] = now_s;
  return TeleopAction::kMotion;
}

std::array<double, 4> TeleopKeys::v_u(double now_s) const {
  std::array<double, 4> out{};
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i] = now_s - last_key_[i] <= release_s_ ? value_[i] : 0.0;
  }
  return out;
}

bool TeleopKeys::active(double now_s) const {
  for (double v : v_u(now_s)) {
    if (v != 0.0) return true;
  }
  return false;
}

std::string TeleopKeys::help() {
  return "keys: w/s insert/retract   i/k rotate about a_t +/-   j/l about o_t +/-   u/o about n_t (roll) +/-\n"
         "      space stop   r request RCM mode   h request HOLD   ? this help   q quit\n"
         "      (a motion lasts while its key repeats; it stops by itself shortly after the key is released)\n";
}

int run_teleop(const TeleopOptions& options, std::ostream& out) {
  TeleopKeys keys(options.speed, options.rate, options.release);
  check_positive("--publish-rate", options.publish_rate, "Hz");
  if (options.publish_rate > 200.0) {
    throw InvalidArgument("teleop: --publish-rate " + fixed(options.publish_rate, 1) + " Hz: expected at most 200 Hz");
  }
  if (options.device != "keyboard" && options.device != "spacemouse") {
    throw InvalidArgument("teleop: --device '" + options.device + "': expected keyboard or spacemouse");
  }
  const bool spacemouse = options.device == "spacemouse";
  std::optional<SpaceMouseMapper> mapper;
  std::optional<SpnavConnection> device;
  if (spacemouse) {
    check_positive("--reconnect", options.reconnect, "s");
    mapper.emplace(load_spacemouse_config(options.spacemouse_config));
    device.emplace();
    std::string why;
    // No daemon at the start is a setup error (wrong socket, spacenavd not installed): say so and
    // stop. Once connected, a daemon that goes away is held and waited for (a restart, a replug).
    if (!device->open(why)) throw Error("teleop: " + why + ": is spacenavd running (package spacenavd)?");
  }
  const SystemChannels channels = SystemChannels::with_prefix(options.channel_prefix);
  service::SystemClock clock;
  // The session of `trocar up`'s run on this URL (or --session, $TROCAR_BUS_SESSION): its motions
  // would be bad MACs under any other key.
  if (!options.key_file.empty()) ::setenv("TROCAR_KEY_FILE", options.key_file.c_str(), 1);
  service::LcmNode node(options.lcm_url, clock, launch::run_bus_key(options.session, options.lcm_url, options.run_dir));
  SystemMonitor monitor(node, channels, clock);

  const bool tty = isatty(STDIN_FILENO) == 1;
  install_teleop_signals();
  std::optional<RawTerminal> raw;
  if (tty) raw.emplace(STDIN_FILENO);
  const char* eol = tty ? "\r\n" : "\n";

  out << "trocar teleop on " << node.url() << ": publishing " << channels.tool_motion << " at "
      << fixed(options.publish_rate, 0) << " Hz while ";
  if (spacemouse) {
    out << "the SpaceMouse moves (" << options.spacemouse_config << "); spacenavd at " << SpnavConnection::where()
        << ", protocol " << device->protocol() << "\n"
        << "SpaceMouse: the cap moves the tool once it was seen at rest; buttons hold / RCM as configured\n"
        << "keys: space stop   r request RCM   h request HOLD   q quit\n"
        << std::flush;
  } else {
    out << "a key is active (speed " << fixed(options.speed * 1e3, 1) << " mm/s, rate " << fixed(options.rate, 2)
        << " rad/s)\n"
        << TeleopKeys::help() << std::flush;
  }

  tool_motion_t motion{};
  controller_request_t request{};
  int zeros_left = 0;
  std::optional<int8_t> pending_mode;
  double pending_since = 0.0;
  const int64_t period_ns = static_cast<int64_t>(1e9 / options.publish_rate);
  int64_t next_tick = service::monotonic_ns();
  int64_t next_reconnect = 0;
  double last_status = -1.0;
  bool quit = false;
  bool input_open = true;
  auto now_s = [] { return static_cast<double>(service::monotonic_ns()) * 1e-9; };
  auto message = [&](const std::string& text) {
    if (tty) out << "\r\x1b[K";
    out << text << eol << std::flush;
  };
  auto send_request = [&](int8_t mode) {
    request.utime = clock.wall_utime();
    request.mode = mode;
    request.plan_seq = -1;
    request.time_scale = 1.0;
    request.rcm_gain = 0.0;
    request.who = "trocar-cli:teleop";
    node.publish(channels.controller_request, request);
    ++request.seq;
    pending_mode = mode;
    pending_since = now_s();
    message("requested " + mode_name(mode) + " on " + channels.controller_request);
  };
  auto on_button = [&](int number, SpaceMouseAction action) {
    if (action == SpaceMouseAction::kRequestHold) {
      message("SpaceMouse button " + std::to_string(number) + ": hold");
      zeros_left = kZeroMessages;
      send_request(controller_request_t::MODE_HOLD);
    } else if (action == SpaceMouseAction::kRequestRcm) {
      message("SpaceMouse button " + std::to_string(number) + ": RCM");
      send_request(controller_request_t::MODE_RCM);
    }
  };

  while (!quit && !service::stop_requested()) {
    const bool device_open = device && device->connected();
    pollfd fds[3] = {{node.lcm().getFileno(), POLLIN, 0},
                     {input_open ? STDIN_FILENO : -1, POLLIN, 0},
                     {device_open ? device->fd() : -1, POLLIN, 0}};  // poll() skips fd -1
    const int64_t wait_ns = std::max<int64_t>(0, next_tick - service::monotonic_ns());
    const int ready = ::poll(fds, 3, static_cast<int>(wait_ns / 1'000'000));
    if (ready < 0 && errno != EINTR) throw Error(std::string("teleop: poll: ") + std::strerror(errno));
    if (ready > 0 && (fds[0].revents & POLLIN) != 0) node.handle_pending();
    if (ready > 0 && input_open && (fds[1].revents & (POLLIN | POLLHUP)) != 0) {
      char buffer[64];
      const ssize_t n = ::read(STDIN_FILENO, buffer, sizeof buffer);
      if (n == 0 && !tty) {
        input_open = false;  // end of piped input: the keyboard leaves, the SpaceMouse goes on
        quit = !spacemouse;
      }
      for (ssize_t i = 0; i < n; ++i) {
        if (buffer[i] == '\n' || buffer[i] == '\r') continue;
        const TeleopAction action = keys.on_key(buffer[i], now_s());
        if (spacemouse && (action == TeleopAction::kStop || action == TeleopAction::kQuit)) mapper->reset();
        switch (action) {
          case TeleopAction::kStop: message("stop"); break;
          case TeleopAction::kRequestRcm: send_request(controller_request_t::MODE_RCM); break;
          case TeleopAction::kRequestHold: send_request(controller_request_t::MODE_HOLD); break;
          case TeleopAction::kQuit: quit = true; break;
          case TeleopAction::kHelp: message(TeleopKeys::help()); break;
          case TeleopAction::kMotion:
          case TeleopAction::kNone: break;
        }
      }
    }
    if (device_open && ready > 0 && (fds[2].revents & (POLLIN | POLLHUP | POLLERR)) != 0 &&
        !device->read(*mapper, service::monotonic_ns() / 1000, on_button)) {
      // The daemon is gone: nothing tells us where the cap is, so stop the tool and hold.
      device->close();
      mapper->reset();
      zeros_left = kZeroMessages;
      next_reconnect = service::monotonic_ns() + static_cast<int64_t>(options.reconnect * 1e9);
      message("spacenavd closed the connection: v_u 0, HOLD requested; reconnecting every " +
              fixed(options.reconnect, 1) + " s (q or Ctrl-C to leave)");
      send_request(controller_request_t::MODE_HOLD);
    }
    if (device && !device->connected() && service::monotonic_ns() >= next_reconnect) {
      std::string why;
      if (device->open(why)) {
        message("spacenavd connected again (protocol " + std::to_string(device->protocol()) +
                "): the cap moves the tool once it was seen at rest");
      }
      next_reconnect = service::monotonic_ns() + static_cast<int64_t>(options.reconnect * 1e9);
    }
    if (service::monotonic_ns() < next_tick && !quit) continue;
    next_tick += period_ns;
    if (next_tick < service::monotonic_ns()) next_tick = service::monotonic_ns() + period_ns;  // no catch-up burst

    const double t = now_s();
    const int64_t t_us = service::monotonic_ns() / 1000;
    std::array<double, 4> v_u{};
    if (!quit) v_u = spacemouse ? mapper->v_u(t_us) : keys.v_u(t);
    const bool active = v_u != std::array<double, 4>{};
    if (active) zeros_left = kZeroMessages;
    if (active || zeros_left > 0 || quit) {
      motion.utime = clock.wall_utime();
      motion.insertion_speed = v_u[0];
      for (int i = 0; i < 3; ++i) motion.angular_velocity[i] = v_u[static_cast<std::size_t>(i) + 1];
      node.publish(channels.tool_motion, motion);
      ++motion.seq;
      if (!active && zeros_left > 0) --zeros_left;
    }
    if (pending_mode && t - pending_since > kRequestCheck) {
      const auto& rcm = monitor.rcm_status();
      if (!rcm) {
        message("no TROCAR_RCM_STATUS heard: is trocar-rcm-controller running?");
      } else if (rcm->mode != *pending_mode) {
        message("controller stayed in " + mode_name(rcm->mode) + " (request for " + mode_name(*pending_mode) +
                " refused; RCM needs |x_c| < 1 mm, i.e. the tool at the incision, and no safety stop)");
      } else {
        message("controller in " + mode_name(rcm->mode));
      }
      pending_mode.reset();
    }
    const std::string suffix = device && !device->connected() ? "  spacenavd lost" : "";
    if (tty) {
      out << "\r\x1b[K" << status_line(monitor, v_u) << suffix << std::flush;
    } else if (t - last_status >= 1.0) {
      out << status_line(monitor, v_u) << suffix << "\n" << std::flush;
      last_status = t;
    }
  }
  motion.utime = clock.wall_utime();  // leave with v_u = 0, whatever ended the loop
  motion.insertion_speed = 0.0;
  for (double& w : motion.angular_velocity) w = 0.0;
  node.publish(channels.tool_motion, motion);
  ++motion.seq;
  if (tty) out << "\r\n";
  out << "teleop: sent " << motion.seq << " tool_motion_t, " << request.seq << " controller_request_t\n";
  return 0;
}

}  // namespace trocar
