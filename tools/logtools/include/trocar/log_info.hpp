#pragma once

// `trocar log info`: one streaming pass over a log that counts, per channel, messages, bytes,
// rate and the largest gap between two messages; per writer (auth.writer: a channel may have
// several, the heartbeat channel has one per service) the gaps, duplicates and late arrivals in
// its auth.counter; with the system key, the messages without a valid MAC; checks that every
// message decodes as its type, and collects the damaged regions the reader skipped.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"
#include "trocar/service/session_key.hpp"

namespace trocar::service {
class BusKey;
}  // namespace trocar::service

namespace trocar::log {

//! Called now and then during a long pass: bytes parsed, file size, events so far.
using ProgressFn = std::function<void(uint64_t offset, uint64_t file_size, int64_t events)>;

//! What one writer wrote on one channel, in the order of its counter. A signed message's auth.counter
//! is +1 per message of its writer on its channel, so any jump is a message the recorder did not get;
//! messages without a writer id (writer 0: not from a trocar LcmNode) are ordered by their seq.
struct WriterInfo {
  std::string channel;        //!< channel name
  int64_t writer = 0;         //!< auth.writer; 0 = the channel's messages without a writer id
  std::string service;        //!< heartbeat_t.service of the same writer id (on any channel), "" if none
  int64_t count = 0;          //!< messages [count]
  int64_t first_counter = 0;  //!< lowest auth.counter (seq for writer 0) [-]
  int64_t last_counter = 0;   //!< highest auth.counter (seq for writer 0) [-]
  int64_t gaps = 0;           //!< times the counter jumped forward by more than 1 [count]
  int64_t missing = 0;        //!< counters from first to last that never arrived [count]
  int64_t duplicates = 0;     //!< counters that arrived again (duplicated or replayed datagrams) [count]
  int64_t late = 0;           //!< counters that arrived after a higher one, the first time (reordered) [count]
  int64_t first_utime = 0;    //!< log time of its first message [us]
  int64_t last_utime = 0;     //!< log time of its last message [us]
};

//! What one channel of a log holds.
struct ChannelInfo {
  std::string channel;                 //!< channel name
  TypeId type = kUnknownType;          //!< type of its first message, kUnknownType if not a trocar type
  int64_t count = 0;                   //!< messages [count]
  int64_t bytes = 0;                   //!< message bytes, headers excluded [bytes]
  int64_t first_utime = 0;             //!< log time of the first message [us]
  int64_t last_utime = 0;              //!< log time of the last message [us]
  double max_gap_s = 0.0;              //!< largest log-time gap between consecutive messages [s]
  double max_gap_end_s = 0.0;          //!< when that gap ended, since the log's first event [s]
  int64_t writers = 0;                 //!< distinct writer ids (unsigned messages not included) [count]
  int64_t seq_gaps = 0;                //!< WriterInfo::gaps summed over its writers [count]
  int64_t seq_missing = 0;             //!< WriterInfo::missing summed over its writers [count]
  int64_t duplicates = 0;              //!< WriterInfo::duplicates summed over its writers [count]
  int64_t late = 0;                    //!< WriterInfo::late summed over its writers [count]
  int64_t unsigned_messages = 0;       //!< messages without a writer id (too short, or writer 0) [count]
  int64_t bad_mac = 0;                 //!< signed messages whose MAC the key does not confirm [count]
  int64_t decode_errors = 0;           //!< messages that failed the length check or decode() [count]
  int64_t other_types = 0;             //!< messages whose fingerprint differs from the first one's [count]
  std::string first_decode_error;      //!< reason of the first decode error, with its event index
  std::string first_bad_mac;           //!< the first message with a bad MAC: event index, claimed writer
  //! Messages per second over the channel's own span, 0 with fewer than 2 messages [Hz].
  double rate_hz() const;
};

//! Most distinct channels `trocar log info` lists; events on further channels are only counted.
inline constexpr std::size_t kMaxInfoChannels = 4096;
//! Most (channel, writer) pairs followed; messages of further writers are only counted.
inline constexpr std::size_t kMaxInfoWriters = 4096;

//! Everything `trocar log info` reports.
struct LogInfo {
  std::string path;                    //!< the file
  uint64_t file_size = 0;              //!< [bytes]
  int64_t events = 0;                  //!< intact events read [count]
  int64_t first_utime = 0;             //!< log time of the first event [us]
  int64_t last_utime = 0;              //!< log time of the last event [us]
  std::vector<ChannelInfo> channels;   //!< sorted by channel name
  std::vector<WriterInfo> writers;     //!< sorted by channel name, then first message
  int64_t unknown_type_events = 0;     //!< events on no trocar type [count]
  int64_t overflow_events = 0;         //!< events on channels beyond the first kMaxInfoChannels [count]
  int64_t writer_overflow_events = 0;  //!< messages of writers beyond the first kMaxInfoWriters [count]
  int64_t decode_errors = 0;           //!< all channels [count]
  bool macs_checked = false;           //!< MACs were checked (a key was given)
  std::string key_note;                //!< the key used ("<path> (fingerprint ...)"), or why none was
  int64_t unsigned_messages = 0;       //!< all channels [count]
  int64_t bad_mac = 0;                 //!< all channels; 0 when !macs_checked [count]
  std::vector<LogDamage> damage;       //!< damaged regions (the first LogReaderOptions::max_damage_records)
  int64_t damage_count = 0;            //!< damaged regions in all [count]
  uint64_t damaged_bytes = 0;          //!< bytes skipped [bytes]
  //! Log time from first to last event [s].
  double duration_s() const { return events > 1 ? 1e-6 * static_cast<double>(last_utime - first_utime) : 0.0; }
  //! The channel named `name`, nullptr if absent.
  const ChannelInfo* find(const std::string& name) const;
  //! The writers of channel `name`.
  std::vector<const WriterInfo*> writers_of(const std::string& name) const;
};

//! The system key MACs are checked with, and what to say about it.
struct InfoKey {
  std::shared_ptr<const service::BusKey> key;  //!< null: MACs are not checked
  std::string note;                            //!< "<path> (fingerprint 1a2b3c4d)", or why there is no key
};

//! Where a recording's bus session comes from: `session_flag` (--session) when not empty, else
//! the `<recording>.session` file beside it (what `trocar up|demo|chaos` write), else
//! $TROCAR_BUS_SESSION, else none (the system key: recordings made before sessions, or by hand).
//! `source` names the one used ("" when none).
//! @throw trocar::ConfigError when the one used is not 32 lowercase hex digits.
std::optional<service::SessionNonce> recording_session(const std::string& recording, const std::string& session_flag,
                                                       std::string* source = nullptr);

//! The key at service::resolve_key_path(flag) (--key-file, $TROCAR_KEY_FILE, the default place),
//! as the session of `recording` (recording_session) makes it: no key, with the reason in `note`,
//! when none exists or it cannot be used (mode, owner, content, a bad session).
InfoKey find_info_key(const std::string& flag = "", const std::string& recording = "",
                      const std::string& session_flag = "");

//! The key the MACs of `recording` are checked with (`trocar log check`): the system key at
//! service::resolve_key_path(""), as recording_session() makes it; `note` says which
//! ("<key path> (fingerprint ..., session ...) from <source>").
//! @throw trocar::ConfigError when the key or the session is unusable.
service::BusKey recording_key(const std::string& recording, const std::string& session_flag,
                              std::string* note = nullptr);

//! Reads `path` once; checks every signed message's MAC when `key.key` is set (a message whose
//! MAC fails is counted as bad_mac and left out of its claimed writer's order).
//! @throw trocar::Error when it cannot be opened or read.
LogInfo analyze_log(const std::string& path, const ProgressFn& progress = {}, const InfoKey& key = {});

//! The human-readable report (what `trocar log info` prints).
void print_info(const LogInfo& info, std::ostream& out);

//! The same figures as JSON (`trocar log info --json`).
std::string info_json(const LogInfo& info);

//! A ProgressFn printing "<what>: NN% (x of y MB, n events)" on `err` at most twice a second,
//! only once the pass has taken longer than one second; `finish()` ends the line.
class ProgressPrinter {
 public:
  //! `what` names the pass in the line; `err` is usually std::cerr.
  ProgressPrinter(std::string what, std::ostream& err);
  //! The callback to hand to a pass.
  ProgressFn callback();
  //! Ends the progress line if one was printed.
  void finish();

 private:
  std::string what_;
  std::ostream& err_;
  int64_t start_ns_ = 0;
  int64_t last_ns_ = 0;
  bool printed_ = false;
};

}  // namespace trocar::log
