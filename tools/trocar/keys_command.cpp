#include "keys_command.hpp"

#include <ostream>

#include "trocar/service/bus_auth.hpp"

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
  return 0;
}

}  // namespace trocar
