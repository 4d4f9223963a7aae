#include "safety_command.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <ostream>
#include <utility>
#include <vector>

#include "status.hpp"
#include "trocar/error.hpp"
#include "trocar/launch/launcher.hpp"
#include "trocar/launch/supervisor.hpp"
#include "trocar/launch/system.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/peer_watch.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/service/validation.hpp"

namespace trocar {
namespace {

constexpr std::size_t kMaxWho = 64;
constexpr std::size_t kMaxReason = 256;
constexpr int kWaitSliceMs = 20;  // one LCM wait [ms]

int64_t us(double seconds) { return static_cast<int64_t>(std::llround(seconds * 1e6)); }

void check_text(const char* flag, const std::string& value, std::size_t max) {
  if (value.size() > max) {
    throw InvalidArgument(std::string("safety: ") + flag + " of " + std::to_string(value.size()) +
                          " characters: expected at most " + std::to_string(max));
  }
  for (char c : value) {
    if (static_cast<unsigned char>(c) < 0x20) {
      throw InvalidArgument(std::string("safety: ") + flag + " '" + value + "' holds a control character");
    }
  }
}

std::string describe(const safety_t& s) {
  std::string out =
      safety_state_name(s.state) + (s.latched ? " (latched)" : "") + ", cause " + safety_cause_name(s.cause);
  if (!s.reason.empty()) out += ": " + s.reason;
  return out;
}

std::string seconds_text(double s) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f s", s);
  return text;
}

//! What a follower of the monitor's latch (controller, bridge) last said about its own latch.
struct Follower {
  Follower(const char* n, std::string c) : name(n), channel(std::move(c)) {}

  const char* name;      //!< heartbeat name
  std::string channel;   //!< its status channel
  bool seen = false;     //!< a status was received
  int64_t received = 0;  //!< monotonic receive time of the latest status [us]
  bool latched = false;  //!< its stop_latched
  int8_t cause = safety_t::CAUSE_NONE;
  std::string reason;

  void update(bool stop_latched, int8_t stop_cause, const std::string& stop_reason, int64_t now) {
    seen = true;
    received = now;
    latched = stop_latched;
    cause = stop_cause;
    reason = stop_reason;
  }
  //! A status received after `t` [us] says latched == `want`.
  bool shows(bool want, int64_t t) const { return seen && received > t && latched == want; }
  std::string latch_text() const {
    return latched ? "stop latched, cause " + safety_cause_name(cause) + (reason.empty() ? "" : ": " + reason)
                   : "not latched";
  }
};

//! Everything `trocar safety` hears: the monitor's verdicts, the followers' statuses, heartbeats.
class Participants {
 public:
  Participants(service::LcmNode& node, const SystemChannels& channels, const service::Clock& clock)
      : controller(launch::kControllerName, channels.rcm_status),
        bridge(launch::kBridgeName, channels.bridge_status),
        clock_(clock) {
    node.subscribe<safety_t>(channels.safety, [this](const safety_t& msg, const service::MessageInfo&) {
      service::Verdict v = service::check_safety(msg);
      if (v.ok()) v = safety_gate_.admit(msg.auth.writer, msg.seq);
      if (v.ok()) {
        monitor = msg;
        monitor_received = clock_.now();
      }
      return v;
    });
    node.subscribe<rcm_status_t>(channels.rcm_status, [this](const rcm_status_t& msg, const service::MessageInfo&) {
      service::Verdict v = service::check_rcm_status(msg);
      if (v.ok()) v = rcm_gate_.admit(msg.auth.writer, msg.seq);
      if (v.ok()) controller.update(msg.stop_latched, msg.stop_cause, msg.stop_reason, clock_.now());
      return v;
    });
    node.subscribe<bridge_status_t>(channels.bridge_status,
                                    [this](const bridge_status_t& msg, const service::MessageInfo&) {
                                      service::Verdict v = service::check_bridge_status(msg);
                                      if (v.ok()) v = bridge_gate_.admit(msg.auth.writer, msg.seq);
                                      if (v.ok())
                                        bridge.update(msg.stop_latched, msg.stop_cause, msg.stop_reason, clock_.now());
                                      return v;
                                    });
    node.subscribe<heartbeat_t>(channels.heartbeat, [this](const heartbeat_t& msg, const service::MessageInfo&) {
      const service::Verdict v = service::check_heartbeat(msg);
      if (v.ok()) peers_.observe(msg, clock_.now());
      return v;
    });
  }

  //! The follower runs: its heartbeat is alive, or its status is recent.
  bool present(const Follower& f) const {
    const int64_t now = clock_.now();
    return peers_.alive(f.name, now) != nullptr || (f.seen && now - f.received <= us(kParticipantStatusAge));
  }
  //! "rcm_controller (pid 123)", or the bare name when no heartbeat named its pid.
  std::string who(const char* name) const {
    for (auto it = peers_.peers().rbegin(); it != peers_.peers().rend(); ++it) {
      if (it->service == name) return std::string(name) + " (pid " + std::to_string(it->pid) + ")";
    }
    return name;
  }
  //! The followers present now.
  std::vector<const Follower*> present_followers() const {
    std::vector<const Follower*> out;
    for (const Follower* f : {&controller, &bridge}) {
      if (present(*f)) out.push_back(f);
    }
    return out;
  }

  std::optional<safety_t> monitor;  //!< latest monitor verdict
  int64_t monitor_received = 0;     //!< its monotonic receive time [us]
  Follower controller;              //!< rcm_controller's rcm_status_t
  Follower bridge;                  //!< bridge's bridge_status_t

 private:
  const service::Clock& clock_;
  service::PeerWatch peers_;
  service::FreshnessGate safety_gate_;
  service::FreshnessGate rcm_gate_;
  service::FreshnessGate bridge_gate_;
};

//! Sends commands and waits; one per invocation.
struct Session {
  const SafetyCommandOptions& options;
  std::ostream& out;
  service::SystemClock clock;
  service::LcmNode node;
  SystemChannels channels;
  Participants seen;
  std::string who;
  int64_t sent = 0;  // commands published [count]

  Session(const SafetyCommandOptions& o, std::ostream& os, const std::string& url, const service::BusKey& key,
          const SystemChannels& c, std::string requester)
      : options(o),
        out(os),
        node(url, clock, key),
        channels(c),
        seen(node, channels, clock),
        who(std::move(requester)) {}

  int64_t now() const { return clock.now(); }
  double elapsed(int64_t since) const { return static_cast<double>(now() - since) * 1e-6; }
  void pump(int timeout_ms) {
    if (node.handle_timeout(timeout_ms) < 0) throw Error("safety: LCM error on " + node.url());
  }
  void pump_for(double seconds) {
    const int64_t until = now() + us(seconds);
    while (now() < until) pump(kWaitSliceMs);
  }
  //! Publishes one request; returns its identity.
  service::ClearId send(int8_t request) {
    safety_command_t command{};
    command.utime = clock.wall_utime();
    command.seq = sent;
    command.request = request;
    command.who = who;
    command.reason = options.reason;
    if (request == safety_command_t::REQUEST_CLEAR && seen.monitor) {
      // The monitor accepts a clear only for the latch it names: a recorded clear replayed later
      // names an old one.
      command.target_writer = seen.monitor->auth.writer;
      command.target_latch = seen.monitor->latch_id;
    }
    if (!node.publish(channels.safety_command, command)) {
      throw Error("safety: cannot publish on " + channels.safety_command + " via " + node.url());
    }
    ++sent;
    return {node.writer(), command.seq};
  }
  std::string no_monitor() const {
    return "safety: no " + channels.safety + " verdict within " + seconds_text(options.timeout) +
           ": is trocar-distance-monitor running on " + node.url() + "?\n";
  }
};

int run_stop(Session& s) {
  const int64_t start = s.now();
  int64_t next_send = start;
  int64_t first_sent = 0;
  bool monitor_latched = false;
  std::vector<const Follower*> unlatched;
  for (;;) {
    // Repeated while someone heard so far has not shown the stop latched (or nobody answered).
    const bool everyone_latched = s.sent > 0 && monitor_latched && unlatched.empty();
    if (!everyone_latched && s.now() >= next_send) {
      s.send(safety_command_t::REQUEST_STOP);
      if (s.sent == 1) {
        first_sent = s.now();
        s.out << "sent stop as '" << s.who << "' on " << s.channels.safety_command << "\n" << std::flush;
      }
      next_send = s.now() + us(kStopRepeatPeriod);
    }
    s.pump(kWaitSliceMs);
    monitor_latched = s.seen.monitor && s.seen.monitor_received > first_sent && s.seen.monitor->latched;
    unlatched.clear();
    for (const Follower* f : s.seen.present_followers()) {
      if (!f->shows(true, first_sent)) unlatched.push_back(f);
    }
    // Success only once every participant had time to be heard (a controller is present).
    if (monitor_latched && unlatched.empty() && s.elapsed(start) >= kDiscoverParticipants) break;
    if (s.elapsed(start) >= s.options.timeout) {
      if (!s.seen.monitor) s.out << s.no_monitor();
      std::string missing = monitor_latched || !s.seen.monitor ? "" : s.seen.who(launch::kMonitorName);
      for (const Follower* f : unlatched) {
        missing += (missing.empty() ? "" : ", ") + s.seen.who(f->name) + " (its " + f->channel +
                   (f->seen && f->received > first_sent ? " says not latched)" : " was not heard since the stop)");
      }
      if (!missing.empty()) {
        s.out << "safety: stop NOT latched after " << seconds_text(s.options.timeout) << " and " << s.sent
              << " requests by: " << missing << "\n";
      }
      if (s.seen.monitor) s.out << "  monitor: " << describe(*s.seen.monitor) << "\n";
      return 1;
    }
  }
  s.out << "safety: stop latched: " << describe(*s.seen.monitor) << "\n";
  for (const Follower* f : s.seen.present_followers()) {
    s.out << "  " << s.seen.who(f->name) << ": " << f->latch_text() << "\n";
  }
  s.out << "  (" << s.sent << " request" << (s.sent == 1 ? "" : "s") << " sent)\n";
  return 0;
}

int run_clear(Session& s) {
  // Learn what is latched before the request (to say what was cleared, and who must release).
  s.pump_for(std::min(kDiscoverParticipants, s.options.timeout / 3.0));
  const std::optional<safety_t> before = s.seen.monitor;
  bool anything_latched = before && before->latched;
  for (const Follower* f : s.seen.present_followers()) anything_latched = anything_latched || f->latched;

  const int64_t start = s.now();
  const service::ClearId clear = s.send(safety_command_t::REQUEST_CLEAR);
  s.out << "sent clear as '" << s.who << "' on " << s.channels.safety_command << "\n" << std::flush;
  int64_t accepted_at = -1;  // monotonic receive time of the first verdict naming this clear [us]
  std::vector<const Follower*> latched;
  for (;;) {
    s.pump(kWaitSliceMs);
    const std::optional<safety_t>& m = s.seen.monitor;
    const bool fresh = m && s.seen.monitor_received > start;
    if (fresh && accepted_at < 0 && !m->latched && m->clear_writer == clear.writer && m->clear_seq == clear.seq) {
      accepted_at = s.seen.monitor_received;
    }
    latched.clear();
    for (const Follower* f : s.seen.present_followers()) {
      if (!f->shows(false, accepted_at >= 0 ? accepted_at : start)) latched.push_back(f);
    }
    const bool nothing_to_clear = !anything_latched && fresh && !m->latched && latched.empty();
    if ((accepted_at >= 0 || nothing_to_clear) && latched.empty()) break;
    if (s.elapsed(start) >= s.options.timeout) break;
  }

  const std::optional<safety_t>& m = s.seen.monitor;
  if (!m || s.seen.monitor_received <= start) {
    s.out << s.no_monitor();
    return 1;
  }
  if (!anything_latched && !m->latched && latched.empty()) {
    s.out << "safety: not latched, nothing to clear: " << describe(*m) << "\n";
    return 0;
  }
  if (m->latched) {
    s.out << "safety: clear refused by " << s.seen.who(launch::kMonitorName)
          << ", still latched (it refuses a clear while the cause persists, see its log): " << describe(*m) << "\n";
    return 1;
  }
  if (accepted_at < 0) {
    s.out << "safety: " << s.seen.who(launch::kMonitorName) << " is not latched but its " << s.channels.safety
          << " does not name this clear (names writer " << service::writer_name(m->clear_writer) << " seq "
          << m->clear_seq << ", sent " << service::writer_name(clear.writer) << " " << clear.seq
          << "): " << describe(*m) << "\n";
    return 1;
  }
  s.out << "safety: cleared" << (before ? " (was " + describe(*before) + ")" : std::string()) << "; now "
        << describe(*m) << "\n  " << s.seen.who(launch::kMonitorName) << " accepted the clear\n";
  for (const Follower* f : s.seen.present_followers()) {
    const bool released = f->shows(false, accepted_at);
    s.out << "  " << s.seen.who(f->name) << (released ? ": released its stop\n" : ": STILL LATCHED, ");
    if (!released) {
      s.out << (f->received > accepted_at ? f->latch_text() : "no " + f->channel + " since the clear was accepted")
            << "\n";
    }
  }
  if (!latched.empty()) {
    s.out << "safety: the monitor accepted the clear, but not every participant released within "
          << seconds_text(s.options.timeout) << "\n";
    return 1;
  }
  return 0;
}

}  // namespace

int run_safety_command(const SafetyCommandOptions& options, std::ostream& out) {
  if (!std::isfinite(options.timeout) || options.timeout <= 0.0 || options.timeout > 600.0) {
    throw InvalidArgument("safety: --timeout " + std::to_string(options.timeout) + " s: expected (0, 600] s");
  }
  std::string who = options.who;
  if (who.empty()) {
    const char* user = std::getenv("USER");
    who = std::string("trocar-cli:") + (user != nullptr && *user != '\0' ? user : "unknown");
  }
  check_text("--who", who, kMaxWho);
  check_text("--reason", options.reason, kMaxReason);
  // With --run-dir, the bus its system was started on, unless the flags name another.
  std::optional<launch::RunBus> bus;
  if (!options.run_dir.empty()) {
    bus = launch::Supervisor::read_run_bus(options.run_dir);
    if (!bus) throw Error("safety: --run-dir " + options.run_dir + " records no running system (no services.json)");
  }
  const std::string url = !options.lcm_url.empty() ? options.lcm_url : bus ? bus->lcm_url : std::string();
  const std::string prefix = !options.channel_prefix.empty() ? options.channel_prefix
                             : bus                           ? bus->channel_prefix
                                                             : std::string();
  // The run's session key when its bus is the one used: a clear signed with another key is refused.
  // Without --run-dir, `trocar up`'s default one: its session if it runs on this URL.
  const service::BusKey key =
      launch::run_bus_key(options.session, url, options.run_dir.empty() ? launch::kDefaultRunDir : options.run_dir);
  Session session(options, out, url, key, SystemChannels::with_prefix(prefix), who);
  return options.stop ? run_stop(session) : run_clear(session);
}

}  // namespace trocar
