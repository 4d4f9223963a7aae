#include "trocar/service/bus_auth.hpp"

#include <fcntl.h>
#include <sodium.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "trocar/error.hpp"

namespace trocar::service {
namespace {

// libsodium must be initialised once before randombytes; sodium_init is thread-safe and idempotent.
void sodium_ready() {
  if (sodium_init() < 0) throw Error("bus key: libsodium failed to initialise (sodium_init < 0)");
}

void put_be64(uint8_t* p, int64_t value) {
  auto v = static_cast<uint64_t>(value);
  for (int i = 7; i >= 0; --i) {
    p[i] = static_cast<uint8_t>(v & 0xffU);
    v >>= 8;
  }
}

int64_t get_be64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | p[i];
  return static_cast<int64_t>(v);
}

// LCM encodings start with an 8-byte type fingerprint; a datagram shorter than that and a tail
// cannot be a signed trocar message.
constexpr std::size_t kMinSigned = 8 + kAuthTailSize;

std::string mode_text(mode_t mode) {
  char text[8];
  std::snprintf(text, sizeof text, "%04o", static_cast<unsigned>(mode & 07777));
  return text;
}

}  // namespace

BusKey BusKey::generate() {
  sodium_ready();
  BusKey key;
  randombytes_buf(key.bytes_.data(), key.bytes_.size());
  return key;
}

BusKey BusKey::from_bytes(const std::array<uint8_t, kKeySize>& bytes) {
  BusKey key;
  key.bytes_ = bytes;
  return key;
}

BusKey BusKey::load(const std::string& path) {
  sodium_ready();
  // Opened once, without following a symlink, and judged by the descriptor: what is checked is
  // what is read.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) {
    const int error = errno;
    if (error == ELOOP) throw ConfigError("bus key '" + path + "': is a symbolic link: expected the key file itself");
    throw ConfigError("bus key '" + path + "': " + std::strerror(error) +
                      ": expected the system key file (make one with `trocar keys init`, or name it with "
                      "--key-file or TROCAR_KEY_FILE)");
  }
  struct stat st {};
  std::array<char, 2 * kKeySize + 4> text{};
  ssize_t got = -1;
  std::string problem;
  if (::fstat(fd, &st) != 0) {
    problem = std::string("cannot stat: ") + std::strerror(errno);
  } else if (!S_ISREG(st.st_mode)) {
    problem = "not a regular file";
  } else if ((st.st_mode & 077) != 0) {
    problem = "mode " + mode_text(st.st_mode) + " lets group or others read it: expected 0600 or 0400 (chmod 600 '" +
              path + "')";
  } else if (st.st_uid != ::geteuid()) {
    problem = "owned by uid " + std::to_string(st.st_uid) + ", not by this process's uid " + std::to_string(::geteuid());
  } else {
    got = ::read(fd, text.data(), text.size());
    if (got < 0) problem = std::string("cannot be read: ") + std::strerror(errno);
  }
  ::close(fd);
  if (!problem.empty()) throw ConfigError("bus key '" + path + "': " + problem);
  std::string line(text.data(), static_cast<std::size_t>(got));
  if (const auto nl = line.find('\n'); nl != std::string::npos) line.resize(nl);
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  BusKey key;
  std::size_t written = 0;
  if (line.size() != 2 * kKeySize ||
      sodium_hex2bin(key.bytes_.data(), key.bytes_.size(), line.data(), line.size(), nullptr, &written,
                     nullptr) != 0 ||
      written != kKeySize) {
    sodium_memzero(text.data(), text.size());
    throw ConfigError("bus key '" + path + "': first line has " + std::to_string(line.size()) +
                      " characters: expected " + std::to_string(2 * kKeySize) + " hex digits");
  }
  sodium_memzero(text.data(), text.size());
  sodium_memzero(line.data(), line.size());
  return key;
}

void BusKey::save(const std::string& path, bool overwrite) const {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty() && !fs::exists(parent, ec)) {
    fs::create_directories(parent, ec);
    if (ec) throw ConfigError("bus key '" + path + "': cannot make its directory: " + ec.message());
    ::chmod(parent.c_str(), 0700);
  }
  std::array<char, 2 * kKeySize + 1> hex{};
  sodium_bin2hex(hex.data(), hex.size(), bytes_.data(), bytes_.size());
  hex.back() = '\n';
  // A new file of our own (O_EXCL, no symlink followed), filled and synced, then put in place:
  // link() refuses an existing key, rename() replaces one (--force). Never a half-written key.
  std::string tmp;
  int fd = -1;
  for (int attempt = 0; attempt < 16 && fd < 0; ++attempt) {
    uint32_t r = 0;
    randombytes_buf(&r, sizeof r);
    tmp = path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(r);
    fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0600);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) throw ConfigError("bus key '" + tmp + "': cannot create: " + std::strerror(errno));
  const bool written = ::fchmod(fd, 0600) == 0 && ::write(fd, hex.data(), hex.size()) == static_cast<ssize_t>(hex.size()) &&
                       ::fsync(fd) == 0;
  const int write_error = errno;
  ::close(fd);
  sodium_memzero(hex.data(), hex.size());
  if (!written) {
    ::unlink(tmp.c_str());
    throw ConfigError("bus key '" + path + "': cannot write: " + std::strerror(write_error));
  }
  if (!overwrite) {
    if (::link(tmp.c_str(), path.c_str()) != 0) {
      const int error = errno;
      ::unlink(tmp.c_str());
      if (error == EEXIST) {
        throw ConfigError("bus key '" + path + "': exists already (--force replaces it; every host and service "
                          "then needs the new key)");
      }
      throw ConfigError("bus key '" + path + "': cannot write: " + std::strerror(error));
    }
    ::unlink(tmp.c_str());
    return;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw ConfigError("bus key '" + path + "': cannot write: " + why);
  }
}

std::string BusKey::fingerprint() const {
  sodium_ready();
  std::array<uint8_t, 16> digest{};
  crypto_generichash(digest.data(), digest.size(), bytes_.data(), bytes_.size(), nullptr, 0);
  std::array<char, 2 * 4 + 1> hex{};
  sodium_bin2hex(hex.data(), hex.size(), digest.data(), 4);
  return hex.data();
}

std::string resolve_key_path(const std::string& flag) {
  if (!flag.empty()) return flag;
  if (const char* env = std::getenv("TROCAR_KEY_FILE"); env != nullptr && env[0] != '\0') return env;
  if (const char* xdg = std::getenv("XDG_CONFIG_HOME"); xdg != nullptr && xdg[0] != '\0') {
    return std::string(xdg) + "/trocar/bus.key";
  }
  const char* home = std::getenv("HOME");
  return std::string(home != nullptr && home[0] != '\0' ? home : ".") + "/.config/trocar/bus.key";
}

std::optional<AuthTail> read_auth_tail(const uint8_t* data, std::size_t size) {
  if (data == nullptr || size < kMinSigned) return std::nullopt;
  const uint8_t* tail = data + size - kAuthTailSize;
  return AuthTail{get_be64(tail), get_be64(tail + 8)};
}

void compute_mac(const BusKey& key, std::string_view channel, const uint8_t* data, std::size_t size, uint8_t* mac) {
  crypto_generichash_state state;
  crypto_generichash_init(&state, key.data(), kKeySize, kMacSize);
  // The channel is part of what is signed: a message recorded on one channel is refused on another.
  crypto_generichash_update(&state, reinterpret_cast<const unsigned char*>(channel.data()), channel.size());
  const unsigned char nul = 0;
  crypto_generichash_update(&state, &nul, 1);
  crypto_generichash_update(&state, data, size - kMacSize);
  crypto_generichash_final(&state, mac, kMacSize);
}

bool mac_valid(const BusKey& key, std::string_view channel, const uint8_t* data, std::size_t size) {
  if (data == nullptr || size < kMinSigned) return false;
  std::array<uint8_t, kMacSize> expected{};
  compute_mac(key, channel, data, size, expected.data());
  return crypto_verify_32(expected.data(), data + size - kMacSize) == 0;
}

std::string writer_name(int64_t writer) {
  char text[17];
  std::snprintf(text, sizeof text, "%016" PRIx64, static_cast<uint64_t>(writer));
  return text;
}

BusSigner::BusSigner(const BusKey& key, int64_t writer) : key_(key), writer_(writer) {
  sodium_ready();
  while (writer_ == 0) randombytes_buf(&writer_, sizeof writer_);
}

bool BusSigner::sign(std::string_view channel, uint8_t* data, std::size_t size) {
  if (data == nullptr || size < kMinSigned) return false;
  ChannelCounter* entry = nullptr;
  for (auto& c : counters_) {
    if (c.channel == channel) {
      entry = &c;
      break;
    }
  }
  if (entry == nullptr) entry = &counters_.emplace_back(ChannelCounter{std::string(channel), 0});
  uint8_t* tail = data + size - kAuthTailSize;
  put_be64(tail, writer_);
  put_be64(tail + 8, ++entry->counter);
  compute_mac(key_, channel, data, size, tail + 16);
  return true;
}

int64_t BusSigner::counter(std::string_view channel) const {
  for (const auto& c : counters_) {
    if (c.channel == channel) return c.counter;
  }
  return 0;
}

ChannelAuth::ChannelAuth(WriterPolicy policy, int64_t live_window) : policy_(policy), live_window_(live_window) {}

ChannelAuth::Slot* ChannelAuth::retired(int64_t writer) {
  for (Slot& r : retired_) {
    if (r.writer == writer) return &r;
  }
  return nullptr;
}

void ChannelAuth::retire(const Slot& slot) {
  retired_[retired_next_] = slot;
  retired_next_ = (retired_next_ + 1) % kRetired;
}

AuthOutcome ChannelAuth::check(const BusKey& key, std::string_view channel, const uint8_t* data, std::size_t size,
                               int64_t now) {
  AuthOutcome out;
  const std::optional<AuthTail> tail = read_auth_tail(data, size);
  if (!tail || tail->writer == 0) {
    out.verdict = Verdict::reject(Reject::kUnsigned,
                                  "%zu bytes without a writer id: expected a message signed by a trocar "
                                  "process holding the system key",
                                  size);
    return out;
  }
  // Nothing about the message is trusted, or remembered, before its MAC is checked.
  if (!mac_valid(key, channel, data, size)) {
    out.verdict = Verdict::reject(Reject::kBadMac,
                                  "MAC of writer %016" PRIx64 " counter %" PRId64
                                  " does not match: sent without the system key, with another key, or altered",
                                  static_cast<uint64_t>(tail->writer), tail->counter);
    return out;
  }
  out.tail = *tail;
  if (Slot* old = retired(tail->writer)) {
    if (tail->counter <= old->counter) {
      out.verdict = Verdict::reject(Reject::kReplayed,
                                    "writer %016" PRIx64 " was replaced on this channel: counter %" PRId64
                                    " is not above its last %" PRId64 " (a recorded message)",
                                    static_cast<uint64_t>(tail->writer), tail->counter, old->counter);
      return out;
    }
    old->counter = tail->counter;
    old->last_seen = now;
    if (policy_ == WriterPolicy::kMany) {
      // A writer pushed out of a full table is live again: back in, in its order.
      const Slot back = *old;
      old->writer = 0;
      Slot* oldest = &slots_[0];
      for (Slot& s : slots_) {
        if (s.writer == 0 || (oldest->writer != 0 && s.last_seen < oldest->last_seen)) oldest = &s;
      }
      if (oldest->writer != 0) retire(*oldest);
      *oldest = back;
      return out;
    }
    // A replaced writer that goes on with newer counters was quiet, not gone: two live writers.
    out.other_writer = policy_ == WriterPolicy::kSingle ? slots_[0].writer : 0;
    out.verdict = Verdict::reject(Reject::kSecondWriter,
                                  "writer %016" PRIx64 " was replaced by %016" PRIx64
                                  " and writes again: expected one writer on this channel",
                                  static_cast<uint64_t>(tail->writer), static_cast<uint64_t>(out.other_writer));
    return out;
  }
  if (policy_ == WriterPolicy::kSingle) {
    Slot& cur = slots_[0];
    if (cur.writer == 0) {
      cur = Slot{tail->writer, tail->counter, now};
      out.event = WriterEvent::kFirst;
      return out;
    }
    if (tail->writer != cur.writer) {
      if (now - cur.last_seen <= live_window_) {
        out.other_writer = cur.writer;
        out.verdict = Verdict::reject(Reject::kSecondWriter,
                                      "writer %016" PRIx64 " while the authorised writer %016" PRIx64
                                      " was heard %.3f s ago: expected one writer on this channel",
                                      static_cast<uint64_t>(tail->writer), static_cast<uint64_t>(cur.writer),
                                      static_cast<double>(now - cur.last_seen) * 1e-6);
        return out;
      }
      out.other_writer = cur.writer;
      retire(cur);
      cur = Slot{tail->writer, tail->counter, now};
      out.event = WriterEvent::kChanged;
      return out;
    }
    if (tail->counter <= cur.counter) {
      out.verdict = Verdict::reject(Reject::kReplayed,
                                    "counter %" PRId64 " of writer %016" PRIx64
                                    ": not above its last accepted %" PRId64 " (a replay or a reordered datagram)",
                                    tail->counter, static_cast<uint64_t>(tail->writer), cur.counter);
      return out;
    }
    cur.counter = tail->counter;
    cur.last_seen = now;
    return out;
  }
  // kMany: each writer in its own order; the least recently heard is forgotten when the table is full.
  Slot* oldest = &slots_[0];
  for (Slot& s : slots_) {
    if (s.writer == tail->writer) {
      if (tail->counter <= s.counter) {
        out.verdict = Verdict::reject(Reject::kReplayed,
                                      "counter %" PRId64 " of writer %016" PRIx64 ": not above its last accepted %" PRId64,
                                      tail->counter, static_cast<uint64_t>(tail->writer), s.counter);
        return out;
      }
      s.counter = tail->counter;
      s.last_seen = now;
      return out;
    }
    if (s.writer == 0 || (oldest->writer != 0 && s.last_seen < oldest->last_seen)) oldest = &s;
  }
  if (oldest->writer != 0) retire(*oldest);
  *oldest = Slot{tail->writer, tail->counter, now};
  out.event = WriterEvent::kFirst;
  return out;
}

void WriterRoster::heard(int64_t writer, int64_t now) {
  // Most messages come from the writer of the message before (a 500 Hz state stream).
  if (heard_[last_].writer == writer) {
    heard_[last_].last_seen = now;
    return;
  }
  std::size_t oldest = 0;
  for (std::size_t i = 0; i < kHeard; ++i) {
    Heard& h = heard_[i];
    if (h.writer == writer) {
      h.last_seen = now;
      last_ = i;
      return;
    }
    const Heard& o = heard_[oldest];
    if (h.writer == 0 || (o.writer != 0 && h.last_seen < o.last_seen)) oldest = i;
  }
  heard_[oldest] = Heard{writer, now};
  last_ = oldest;
}

std::size_t WriterRoster::accept_live(int64_t now) {
  accepted_count_ = 0;
  for (const Heard& h : heard_) {
    if (h.writer != 0 && now - h.last_seen <= live_window_ && accepted_count_ < kAccepted) {
      accepted_[accepted_count_++] = h.writer;
    }
  }
  return accepted_count_;
}

bool WriterRoster::accepted(int64_t writer) const {
  for (std::size_t i = 0; i < accepted_count_; ++i) {
    if (accepted_[i] == writer) return true;
  }
  return false;
}

bool WriterRoster::is_fault(const AuthOutcome& outcome) const {
  if (outcome.verdict.reason == Reject::kSecondWriter) return true;
  return outcome.event == WriterEvent::kChanged && !accepted(outcome.tail.writer);
}

}  // namespace trocar::service
