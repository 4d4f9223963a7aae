#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "trocar/service/heartbeat.hpp"

namespace CLI {
class App;
}  // namespace CLI

namespace trocar::service {

//! Flags every service takes (add_service_options), validated by validate().
struct ServiceOptions {
  std::string lcm_url;             //!< --lcm-url; empty = $LCM_DEFAULT_URL or default
  std::string key_file;            //!< --key-file; empty = resolve_key_path("")
  //! --session: the run's nonce (32 hex digits); empty = $TROCAR_BUS_SESSION, else none (the
  //! system key). validate() checks it and sets $TROCAR_BUS_SESSION, which LcmNode reads.
  std::string session;
  std::string channel_prefix;      //!< --channel-prefix, prepended to default channels
  std::string log_level = "info";  //!< --log-level, one of kLogLevels
  double heartbeat_rate = kDefaultHeartbeatRate;  //!< --heartbeat-rate [Hz]

  //! Default channel name for `base` (e.g. "TROCAR_JOINT_STATE"): channel_prefix + base.
  std::string channel(std::string_view base) const;
  //! Checks the values (prefix characters, log level, heartbeat rate in (0, 1000] Hz, session)
  //! and, with --session, sets $TROCAR_BUS_SESSION for this process (the key LcmNode loads).
  //! @throw trocar::InvalidArgument naming the flag, the value and what was expected, or
  //! trocar::ConfigError for a session that is not 32 lowercase hex digits.
  void validate() const;
};

//! Adds --lcm-url, --key-file, --session, --channel-prefix, --log-level and --heartbeat-rate to
//! `app`, bound to `options`.
void add_service_options(CLI::App& app, ServiceOptions& options);

//! The channel flags of one service, the same scheme everywhere: each channel has a flag
//! (--state-channel, ...); an explicit flag wins, else --channel-prefix + the default name.
class ChannelFlags {
 public:
  //! Declares the channel stored in `field` (which holds its default name, e.g. from
  //! trocar/service/channels.hpp) under `flag`; `what` says what flows there ("joint_state_t input").
  ChannelFlags& add(const char* flag, const char* what, std::string* field);
  //! Adds every declared flag to `app` (call before parsing).
  void add_to(CLI::App& app);
  //! Sets every field: the flag's value if given, else options.channel_prefix + the default.
  void apply(const ServiceOptions& options);

 private:
  struct Entry {
    const char* flag;
    const char* what;
    std::string* field;
    std::string default_name;
    std::string value;
  };
  std::vector<Entry> entries_;
};

}  // namespace trocar::service
