#include "keys_command.hpp"

#include <optional>
#include <ostream>

#include "trocar/service/bus_auth.hpp"
#include "trocar/service/session_key.hpp"

namespace trocar {

int run_keys_init(const KeysOptions& options, std::ostream& out) {
  const std::string path = service::resolve_key_path(options.key_file);
  const service::BusKey key = service::BusKey::generate();
  key.save(path, options.force);
  out << "keys: wrote a new bus key to " << path << " (mode 0600, fingerprint " << key.fingerprint()
      << ")\n      copy it to every host of this system (docs/security.md); restart running services\n";
  return 0;
}

int run_keys_show(const KeysOptions& options, std::ostream& out) {
  const std::string path = service::resolve_key_path(options.key_file);
  const service::BusKey key = service::BusKey::load(path);
  out << "keys: " << path << " is usable (fingerprint " << key.fingerprint() << ")\n";
  // The global --session (or $TROCAR_BUS_SESSION): the key a process of that run signs with.
  if (const std::optional<service::SessionNonce> session = service::resolve_session("")) {
    out << "keys: bus session " << service::session_hex(*session) << " gives the key with fingerprint "
        << service::key_fingerprint(service::session_key(key, *session), session) << "\n";
  }
  return 0;
}

}  // namespace trocar
