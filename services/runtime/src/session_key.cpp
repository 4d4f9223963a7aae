#include "trocar/service/session_key.hpp"

#include <sodium.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "trocar/error.hpp"

namespace trocar::service {
namespace {

void sodium_ready() {
  if (sodium_init() < 0) throw Error("bus session: libsodium failed to initialise (sodium_init < 0)");
}

}  // namespace

SessionNonce new_session_nonce() {
  sodium_ready();
  SessionNonce nonce{};
  randombytes_buf(nonce.data(), nonce.size());
  return nonce;
}

std::string session_hex(const SessionNonce& nonce) {
  std::array<char, 2 * kSessionNonceSize + 1> hex{};
  sodium_bin2hex(hex.data(), hex.size(), nonce.data(), nonce.size());
  return hex.data();
}

SessionNonce parse_session(std::string_view text, const std::string& source) {
  bool lower_hex = text.size() == 2 * kSessionNonceSize;
  for (char c : text) lower_hex = lower_hex && ((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'));
  if (!lower_hex) {
    throw ConfigError("bus session from " + source + ": '" + std::string(text) + "' (" + std::to_string(text.size()) +
                      " characters): expected " + std::to_string(2 * kSessionNonceSize) +
                      " lowercase hex digits (the run's nonce, e.g. from <run dir>/services.json)");
  }
  SessionNonce nonce{};
  for (std::size_t i = 0; i < nonce.size(); ++i) {
    auto digit = [&](char c) { return static_cast<uint8_t>(c <= '9' ? c - '0' : c - 'a' + 10); };
    nonce[i] = static_cast<uint8_t>(digit(text[2 * i]) << 4 | digit(text[2 * i + 1]));
  }
  return nonce;
}

std::optional<SessionNonce> resolve_session(const std::string& flag) {
  if (!flag.empty()) return parse_session(flag, "--session");
  const char* env = std::getenv(kSessionEnv);
  if (env != nullptr && env[0] != '\0') return parse_session(env, std::string("$") + kSessionEnv);
  return std::nullopt;
}

BusKey session_key(const BusKey& system, const SessionNonce& nonce) {
  sodium_ready();
  std::array<uint8_t, kKeySize> derived{};
  crypto_generichash_state state;
  crypto_generichash_init(&state, system.data(), kKeySize, derived.size());
  crypto_generichash_update(&state, reinterpret_cast<const unsigned char*>(kSessionLabel.data()),
                            kSessionLabel.size());
  crypto_generichash_update(&state, nonce.data(), nonce.size());
  crypto_generichash_final(&state, derived.data(), derived.size());
  const BusKey key = BusKey::from_bytes(derived);
  sodium_memzero(derived.data(), derived.size());
  sodium_memzero(&state, sizeof state);
  return key;
}

BusKey load_bus_key(const std::string& key_flag, const std::optional<SessionNonce>& session) {
  const BusKey system = BusKey::load(resolve_key_path(key_flag));
  return session ? session_key(system, *session) : system;
}

BusKey load_bus_key(const std::string& key_flag, const std::string& session_flag) {
  const std::optional<SessionNonce> session = resolve_session(session_flag);  // a bad one before the file
  return load_bus_key(key_flag, session);
}

std::string key_fingerprint(const BusKey& key, const std::optional<SessionNonce>& session) {
  if (!session) return key.fingerprint();
  return key.fingerprint() + ", session " + session_hex(*session).substr(0, 8);
}

std::string session_file_for(const std::string& recording) { return recording + ".session"; }

void write_session_file(const std::string& path, const SessionNonce& nonce) {
  std::ofstream out(path, std::ios::trunc);
  out << session_hex(nonce) << "\n";
  out.close();
  if (!out) throw ConfigError("bus session file '" + path + "': cannot write: " + std::strerror(errno));
}

std::optional<SessionNonce> read_session_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  std::string line;
  std::getline(in, line);
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  return parse_session(line, "file '" + path + "'");
}

}  // namespace trocar::service
