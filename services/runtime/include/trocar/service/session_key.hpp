#pragma once

// The per-run session key. Every run that `trocar up`, `trocar demo` or `trocar chaos` starts
// signs with a key of its own, derived from the system key and a random nonce drawn for that run:
// a recording of one run, replayed into another run on the same bus, then carries MACs that the
// other run's receivers refuse (bad_mac) instead of taking its writers for new ones. The nonce
// is not secret (it is written into the run folder and beside the recording); the system key is,
// and without it no session key can be derived.
//
// Pure: no LCM, no logging, no clock.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "trocar/service/bus_auth.hpp"

namespace trocar::service {

//! Size of a session nonce [bytes].
inline constexpr std::size_t kSessionNonceSize = 16;
//! The environment variable that names a process's session (32 lowercase hex digits).
inline constexpr const char* kSessionEnv = "TROCAR_BUS_SESSION";
//! Domain label hashed before the nonce (its NUL included): a session key is never another
//! BLAKE2b use of the system key.
inline constexpr std::string_view kSessionLabel{"trocar bus session v1\0", 22};

//! The random nonce of one run.
using SessionNonce = std::array<uint8_t, kSessionNonceSize>;

//! A new random nonce (libsodium's randombytes).
SessionNonce new_session_nonce();
//! The nonce as 32 lowercase hex digits.
std::string session_hex(const SessionNonce& nonce);
//! Parses 32 lowercase hex digits; `source` names where `text` came from ("--session",
//! "$TROCAR_BUS_SESSION", a file). @throw trocar::ConfigError naming the source, the value and
//! the expected form.
SessionNonce parse_session(std::string_view text, const std::string& source);
//! The session given by `flag` when not empty, else by $TROCAR_BUS_SESSION when set and not
//! empty, else none. @throw trocar::ConfigError as parse_session.
std::optional<SessionNonce> resolve_session(const std::string& flag);

//! keyed BLAKE2b-256 (key = `system`) over kSessionLabel and `nonce`: the key of that session.
BusKey session_key(const BusKey& system, const SessionNonce& nonce);

//! The key a process signs and checks with: the system key at resolve_key_path(key_flag), or,
//! with a session, that session's key. No session = the system key (a service started by hand on
//! a bus of its own keeps working).
//! @throw trocar::ConfigError when the key file is unusable.
BusKey load_bus_key(const std::string& key_flag, const std::optional<SessionNonce>& session);
//! The same with the session from resolve_session(session_flag) (flag, else $TROCAR_BUS_SESSION).
//! @throw trocar::ConfigError when the key file or the session is unusable.
BusKey load_bus_key(const std::string& key_flag, const std::string& session_flag);

//! "3f2a9c0d" for the system key, "3f2a9c0d, session 0123abcd" for a session key (the key's
//! fingerprint, then the first 8 hex digits of the nonce, to match against a run folder).
std::string key_fingerprint(const BusKey& key, const std::optional<SessionNonce>& session);

//! Where the session of the recording `recording` is written: "<recording>.session".
std::string session_file_for(const std::string& recording);
//! Writes `nonce` (one line of hex) to `path`. @throw trocar::ConfigError when it cannot.
void write_session_file(const std::string& path, const SessionNonce& nonce);
//! The session in `path`, none when there is no such file.
//! @throw trocar::ConfigError when it exists but does not hold one (naming the file and its text).
std::optional<SessionNonce> read_session_file(const std::string& path);

}  // namespace trocar::service
