#pragma once

// `trocar keys init|show`: the system bus key that every trocar process signs its messages with
// (services/runtime bus_auth.hpp). docs/security.md says how to share it between hosts.

#include <iosfwd>
#include <string>

namespace trocar {

//! Flags of `trocar keys`.
struct KeysOptions {
  std::string key_file;  //!< empty = service::resolve_key_path("")
  bool force = false;    //!< init: replace an existing key
};

//! Writes a new random key (mode 0600) and prints its path and fingerprint; 0 on success.
//! @throw trocar::ConfigError when the key exists (without force) or cannot be written.
int run_keys_init(const KeysOptions& options, std::ostream& out);

//! Checks the key (mode, owner, content) and prints its path and fingerprint; 0 when usable.
//! @throw trocar::ConfigError naming what is wrong.
int run_keys_show(const KeysOptions& options, std::ostream& out);

}  // namespace trocar
