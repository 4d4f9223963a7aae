#pragma once

// Authenticated writers on the bus. Every trocar message ends with an auth_t (writer id, counter,
// MAC): the sender's LcmNode fills those 48 bytes after encoding, the receiver's checks them on the
// raw datagram before decoding. A process without the system key can still send datagrams, but
// none is applied; a key holder's messages are ordered by (writer, counter), never by its clock.
//
// Pure: no LCM, no logging, no clock (times are the receiver's monotonic receive times); no
// allocation after the first message on a channel.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "trocar/service/validation.hpp"

namespace trocar::service {

//! Size of auth_t's MAC [bytes].
inline constexpr std::size_t kMacSize = 32;
//! Size of the auth_t that ends every encoding: writer, counter, MAC [bytes].
inline constexpr std::size_t kAuthTailSize = 8 + 8 + kMacSize;
//! Size of the system key [bytes].
inline constexpr std::size_t kKeySize = 32;

//! The system key shared by every trocar process of one installation.
class BusKey {
 public:
  //! A new random key (libsodium's randombytes).
  static BusKey generate();
  //! Reads `path`: one line of 64 hex digits, a regular file that only its owner may read.
  //! @throw trocar::ConfigError naming the path and what is wrong (missing, mode, content).
  static BusKey load(const std::string& path);
  //! A key from raw bytes (tests).
  static BusKey from_bytes(const std::array<uint8_t, kKeySize>& bytes);
  //! Writes the key to `path` (mode 0600, atomically through a temporary file; parent directories
  //! are made with mode 0700). @throw trocar::ConfigError when `path` exists and !overwrite, or
  //! when it cannot be written.
  void save(const std::string& path, bool overwrite) const;
  //! The key bytes.
  const uint8_t* data() const { return bytes_.data(); }
  //! First 8 hex digits of BLAKE2b(key): names a key in messages without revealing it.
  std::string fingerprint() const;

 private:
  std::array<uint8_t, kKeySize> bytes_{};
};

//! Where the key file is: `flag` when not empty, else $TROCAR_KEY_FILE, else
//! $XDG_CONFIG_HOME/trocar/bus.key, else $HOME/.config/trocar/bus.key.
std::string resolve_key_path(const std::string& flag);

//! The writer id and counter read from the last kAuthTailSize bytes of an encoding.
struct AuthTail {
  int64_t writer = 0;   //!< auth_t.writer [-]
  int64_t counter = 0;  //!< auth_t.counter [-]
};

//! The tail of `data[0..size)`, or nothing when the datagram is shorter than a fingerprint and a
//! tail.
std::optional<AuthTail> read_auth_tail(const uint8_t* data, std::size_t size);

//! Keyed BLAKE2b-256 over `channel`, a NUL and `data[0..size - kMacSize)` into `mac`.
void compute_mac(const BusKey& key, std::string_view channel, const uint8_t* data, std::size_t size,
                 uint8_t* mac);

//! True when the last kMacSize bytes of `data[0..size)` are the MAC of the rest (constant time).
bool mac_valid(const BusKey& key, std::string_view channel, const uint8_t* data, std::size_t size);

//! "3f2a9c0d1e2b4a5f": a writer id as 16 hex digits.
std::string writer_name(int64_t writer);

//! Signs what one process publishes: one random writer id, a counter per channel.
class BusSigner {
 public:
  //! A signer with a random nonzero writer id, or `writer` when nonzero (tests).
  explicit BusSigner(const BusKey& key, int64_t writer = 0);
  //! This process's writer id.
  int64_t writer() const { return writer_; }
  //! Writes writer, the channel's next counter and the MAC into the last kAuthTailSize bytes of
  //! the encoding `data[0..size)`; false when size is too small to hold a tail.
  bool sign(std::string_view channel, uint8_t* data, std::size_t size);
  //! Messages signed on `channel` so far [count].
  int64_t counter(std::string_view channel) const;

 private:
  struct ChannelCounter {
    std::string channel;
    int64_t counter = 0;
  };
  BusKey key_;
  int64_t writer_;
  std::vector<ChannelCounter> counters_;
};

//! How many writers a channel may have at a time.
enum class WriterPolicy : int8_t {
  kSingle,  //!< one authorised writer (commands, states, verdicts): a second live one is a fault
  kMany,    //!< any number, each in its own order (heartbeats, operator commands)
};

//! What a message says about its channel's writers (kSingle channels).
enum class WriterEvent : int8_t {
  kSame,     //!< from the authorised writer (or any writer on a kMany channel)
  kFirst,    //!< the channel's first writer: it became the authorised one
  kChanged,  //!< a new writer after the authorised one went silent (a restart): it is authorised now
};

//! Outcome of checking one datagram's auth tail.
struct AuthOutcome {
  Verdict verdict;                         //!< accepted, or why not (unsigned, bad_mac, replayed, second_writer)
  AuthTail tail;                           //!< the message's writer and counter (zero when unsigned)
  WriterEvent event = WriterEvent::kSame;  //!< see WriterEvent
  int64_t other_writer = 0;                //!< kChanged: the previous writer; second_writer: the live one
};

//! The receive side of one channel: MAC, per-writer order, and (kSingle) the authorised writer.
class ChannelAuth {
 public:
  //! Writers remembered per channel (kMany: least recently heard is forgotten first) [-].
  static constexpr std::size_t kWriters = 32;
  //! Writers that were replaced, with their last counter: older messages of theirs are recorded
  //! ones (refused, replayed), newer ones mean the writer was only quiet (a second live writer) [-].
  static constexpr std::size_t kRetired = 64;
  //! Default time after which a silent writer no longer counts as live [us].
  static constexpr int64_t kDefaultLiveWindow = 1'000'000;

  //! A channel with `policy`; a kSingle writer silent for `live_window` [us] may be replaced.
  explicit ChannelAuth(WriterPolicy policy = WriterPolicy::kSingle,
                       int64_t live_window = kDefaultLiveWindow);

  //! Checks the datagram `data[0..size)` received on `channel` at monotonic `now` [us] and, when
  //! it passes, records its writer and counter. Never throws, never allocates.
  AuthOutcome check(const BusKey& key, std::string_view channel, const uint8_t* data,
                    std::size_t size, int64_t now);
  //! The authorised writer of a kSingle channel, 0 before the first message.
  int64_t authorised() const { return policy_ == WriterPolicy::kSingle ? slots_[0].writer : 0; }
  //! The policy.
  WriterPolicy policy() const { return policy_; }

 private:
  struct Slot {
    int64_t writer = 0;
    int64_t counter = 0;
    int64_t last_seen = 0;
  };
  Slot* retired(int64_t writer);
  void retire(const Slot& slot);

  WriterPolicy policy_;
  int64_t live_window_;
  std::array<Slot, kWriters> slots_{};  // kSingle: slots_[0] is the authorised writer
  std::array<Slot, kRetired> retired_{};  // writer, its last counter, when heard
  std::size_t retired_next_ = 0;
};

//! The writers one process heard on every channel (heartbeats included) and those an operator's
//! clear accepted. A restarted process is a new writer on each channel it writes; one clear
//! accepts it on all of them: the writers live when a latch is released (accept_live()) may
//! later replace a silent writer (WriterEvent::kChanged) without a fault. A second live writer is
//! always a fault. A process that restarts again is a new id, so it needs a new clear.
//! Fixed size, no allocation.
class WriterRoster {
 public:
  //! Writers heard, the least recently heard forgotten first [-].
  static constexpr std::size_t kHeard = 64;
  //! Writers accepted by the last clear at most [-].
  static constexpr std::size_t kAccepted = 64;

  //! A roster in which a writer heard within `live_window` [us] is live.
  explicit WriterRoster(int64_t live_window = ChannelAuth::kDefaultLiveWindow) : live_window_(live_window) {}
  //! An authenticated message of `writer` (any channel) arrived at monotonic `now` [us].
  void heard(int64_t writer, int64_t now);
  //! An operator's clear was accepted at `now` [us]: the accepted writers become those live now
  //! (replacing the ones the previous clear accepted). Returns how many [count].
  std::size_t accept_live(int64_t now);
  //! True when the last clear accepted `writer`.
  bool accepted(int64_t writer) const;
  //! Writers the last clear accepted [count].
  std::size_t accepted_count() const { return accepted_count_; }
  //! True when `outcome` is a writer fault: a second live writer, or a changed writer that no
  //! clear accepted.
  bool is_fault(const AuthOutcome& outcome) const;

 private:
  struct Heard {
    int64_t writer = 0;
    int64_t last_seen = 0;
  };
  int64_t live_window_;
  std::array<Heard, kHeard> heard_{};
  std::size_t last_ = 0;  // slot of the writer heard last
  std::array<int64_t, kAccepted> accepted_{};
  std::size_t accepted_count_ = 0;
};

}  // namespace trocar::service
