#include "trocar/service/options.hpp"

#include <CLI/CLI.hpp>
#include <cctype>
#include <cmath>
#include <cstdlib>

#include "trocar/error.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/logging.hpp"
#include "trocar/service/session_key.hpp"

namespace trocar::service {

std::string ServiceOptions::channel(std::string_view base) const {
  std::string out = channel_prefix;
  out += base;
  return out;
}

void ServiceOptions::validate() const {
  for (char c : channel_prefix) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) {
      throw InvalidArgument("--channel-prefix '" + channel_prefix + "': character '" +
                            std::string(1, c) + "' not allowed, expected letters, digits or '_'");
    }
  }
  if (!std::isfinite(heartbeat_rate) || heartbeat_rate <= 0.0 || heartbeat_rate > 1000.0) {
    throw InvalidArgument("--heartbeat-rate " + std::to_string(heartbeat_rate) +
                          " Hz: expected a finite value in (0, 1000] Hz");
  }
  static constexpr const char* kLevels[] = {"trace", "debug",    "info", "warn",
                                            "error", "critical", "off"};
  bool known = false;
  for (const char* level : kLevels) known = known || log_level == level;
  if (!known) {
    throw InvalidArgument("--log-level '" + log_level + "': expected one of " + kLogLevels);
  }
  // The node is made from options.key_file alone: the session reaches it through the environment,
  // the one place $TROCAR_BUS_SESSION (from `trocar up`) is read as well.
  if (!session.empty()) {
    (void)parse_session(session, "--session");
    ::setenv(kSessionEnv, session.c_str(), 1);
  }
}

void add_service_options(CLI::App& app, ServiceOptions& options) {
  app.add_option("--lcm-url", options.lcm_url,
                 std::string("LCM URL; default: $LCM_DEFAULT_URL if set, else ") + kDefaultLcmUrl);
  app.add_option("--key-file", options.key_file,
                 "system bus key (`trocar keys init`); default: $TROCAR_KEY_FILE if set, else "
                 "~/.config/trocar/bus.key");
  app.add_option("--session", options.session,
                 "the run's bus session (32 hex digits; `trocar up` passes it): sign and check with that "
                 "session's key; default: $TROCAR_BUS_SESSION if set, else the system key itself");
  app.add_option("--channel-prefix", options.channel_prefix,
                 "prefix for every default channel name, e.g. ARM2_ (several arms on one network)");
  app.add_option("--log-level", options.log_level, std::string("stderr log level: ") + kLogLevels)
      ->capture_default_str();
  app.add_option("--heartbeat-rate", options.heartbeat_rate, "TROCAR_HEARTBEAT publish rate [Hz]")
      ->capture_default_str();
}

ChannelFlags& ChannelFlags::add(const char* flag, const char* what, std::string* field) {
  entries_.push_back(Entry{flag, what, field, *field, {}});
  return *this;
}

void ChannelFlags::add_to(CLI::App& app) {
  for (Entry& e : entries_) {
    app.add_option(e.flag, e.value, std::string(e.what) + " (default <prefix>" + e.default_name + ")");
  }
}

void ChannelFlags::apply(const ServiceOptions& options) {
  for (Entry& e : entries_) *e.field = e.value.empty() ? options.channel(e.default_name) : e.value;
}

}  // namespace trocar::service
