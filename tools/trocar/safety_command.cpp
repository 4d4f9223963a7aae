#include "safety_command.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <ostream>

#include "status.hpp"
#include "trocar/error.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/validation.hpp"

namespace trocar {
namespace {

constexpr std::size_t kMaxWho = 64;
constexpr std::size_t kMaxReason = 256;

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
  std::string out = safety_state_name(s.state) + (s.latched ? " (latched)" : "") + ", cause " +
                    safety_cause_name(s.cause);
  if (!s.reason.empty()) out += ": " + s.reason;
  return out;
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
  const SystemChannels channels = SystemChannels::with_prefix(options.channel_prefix);

  service::SystemClock clock;
  service::LcmNode node(options.lcm_url, clock);
  std::optional<safety_t> before;  // verdict in force when the request was sent
  std::optional<safety_t> latest;  // latest verdict received after the request
  bool sent = false;
  bool done = false;
  service::FreshnessGate gate(0);
  node.subscribe<safety_t>(channels.safety, [&](const safety_t& msg, const service::MessageInfo&) {
    service::Verdict v = service::check_safety(msg);
    if (v.ok()) v = gate.admit(msg.utime, msg.seq, clock.wall_utime());
    if (!v.ok()) return v;
    if (!sent) {
      before = msg;
      return v;
    }
    latest = msg;
    done = options.stop ? msg.latched : !msg.latched;
    return v;
  });

  // The monitor publishes its verdict at 10 Hz: learn the state before the request (so the
  // result can say what was cleared), but send anyway when none arrives quickly.
  const int64_t start = service::monotonic_ns();
  const int64_t listen_until = start + static_cast<int64_t>(std::min(0.5, options.timeout / 2.0) * 1e9);
  while (!before && service::monotonic_ns() < listen_until) {
    if (node.handle_timeout(50) < 0) throw Error("safety: LCM error on " + node.url());
  }
  safety_command_t command{};
  command.utime = clock.wall_utime();
  command.seq = 0;
  command.request = options.stop ? safety_command_t::REQUEST_STOP : safety_command_t::REQUEST_CLEAR;
  command.who = who;
  command.reason = options.reason;
  if (!node.publish(channels.safety_command, command)) {
    throw Error("safety: cannot publish on " + channels.safety_command + " via " + node.url());
  }
  sent = true;
  out << "sent " << (options.stop ? "stop" : "clear") << " as '" << who << "' on " << channels.safety_command << "\n";

  const int64_t deadline = start + static_cast<int64_t>(options.timeout * 1e9);
  while (!done && service::monotonic_ns() < deadline) {
    if (node.handle_timeout(50) < 0) throw Error("safety: LCM error on " + node.url());
  }
  if (!latest) {
    out << "safety: no TROCAR_SAFETY verdict on " << channels.safety << " within " << options.timeout
        << " s: is trocar-distance-monitor running on " << node.url() << "?\n";
    return 1;
  }
  if (done) {
    if (options.stop) {
      out << "safety: stop latched: " << describe(*latest) << "\n";
    } else if (before && before->latched) {
      out << "safety: cleared (was " << describe(*before) << "); now " << describe(*latest) << "\n";
    } else {
      out << "safety: not latched, nothing to clear: " << describe(*latest) << "\n";
    }
    return 0;
  }
  if (options.stop) {
    out << "safety: stop NOT latched after " << options.timeout << " s: " << describe(*latest) << "\n";
  } else {
    out << "safety: still latched (clear refused while the cause persists, see the monitor's log): "
        << describe(*latest) << "\n";
  }
  return 1;
}

}  // namespace trocar
