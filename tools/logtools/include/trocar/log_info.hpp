#pragma once

// `trocar log info`: one streaming pass over a log that counts, per channel, messages, bytes,
// rate, the largest gap between two messages and the gaps in their `seq`, checks that every
// message decodes as its type, and collects the damaged regions the reader skipped.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"

namespace trocar::log {

//! Called now and then during a long pass: bytes parsed, file size, events so far.
using ProgressFn = std::function<void(uint64_t offset, uint64_t file_size, int64_t events)>;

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
  int64_t seq_gaps = 0;                //!< times seq jumped forward by more than 1 [count]
  int64_t seq_missing = 0;             //!< seq values skipped by those jumps [count]
  int64_t seq_backwards = 0;           //!< times seq did not increase (writer restart, reorder) [count]
  int64_t decode_errors = 0;           //!< messages that failed the length check or decode() [count]
  int64_t other_types = 0;             //!< messages whose fingerprint differs from the first one's [count]
  std::string first_decode_error;      //!< reason of the first decode error, with its event index
  //! Messages per second over the channel's own span, 0 with fewer than 2 messages [Hz].
  double rate_hz() const;
};

//! Everything `trocar log info` reports.
//! Most distinct channels `trocar log info` lists; events on further channels are only counted.
inline constexpr std::size_t kMaxInfoChannels = 4096;

struct LogInfo {
  std::string path;                    //!< the file
  uint64_t file_size = 0;              //!< [bytes]
  int64_t events = 0;                  //!< intact events read [count]
  int64_t first_utime = 0;             //!< log time of the first event [us]
  int64_t last_utime = 0;              //!< log time of the last event [us]
  std::vector<ChannelInfo> channels;   //!< sorted by channel name
  int64_t unknown_type_events = 0;     //!< events on no trocar type [count]
  int64_t overflow_events = 0;         //!< events on channels beyond the first kMaxInfoChannels [count]
  int64_t decode_errors = 0;           //!< all channels [count]
  std::vector<LogDamage> damage;       //!< damaged regions (the first LogReaderOptions::max_damage_records)
  int64_t damage_count = 0;            //!< damaged regions in all [count]
  uint64_t damaged_bytes = 0;          //!< bytes skipped [bytes]
  //! Log time from first to last event [s].
  double duration_s() const { return events > 1 ? 1e-6 * static_cast<double>(last_utime - first_utime) : 0.0; }
  //! The channel named `name`, nullptr if absent.
  const ChannelInfo* find(const std::string& name) const;
};

//! Reads `path` once. @throw trocar::Error when it cannot be opened or read.
LogInfo analyze_log(const std::string& path, const ProgressFn& progress = {});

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
