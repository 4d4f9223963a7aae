#pragma once

// `trocar log export`: one CSV file per channel, streamed (memory stays flat however large the
// log). Columns: `time_s` (log time since the file's first event [s]), `log_utime` (lcm-logger's
// receive time [us]), then every field of the message in .lcm order, fixed arrays as
// name_0..name_{n-1}. A variable-length array gets as many columns as the longest one seen on
// that channel: the first pass sizes them from each channel's first message; a channel that later
// carries a longer array is written again in a second pass over the file (only those channels),
// so the common case (constant sizes) reads the file once. Shorter arrays leave empty cells.
// Strings are always double-quoted ("" inside), numbers are written in the shortest form that
// reads back to the same double (std::to_chars).

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "trocar/log_info.hpp"
#include "trocar/log_reader.hpp"

namespace trocar::log {

//! What export_csv() writes where.
struct ExportOptions {
  std::string out_dir;          //!< created if missing; <channel>.csv files go here
  ProgressFn progress;          //!< optional progress callback
};

//! One CSV file written.
struct ExportedChannel {
  std::string channel;   //!< channel name
  std::string file;      //!< path of the CSV
  TypeId type = kUnknownType;  //!< message type
  int64_t rows = 0;      //!< data rows [count]
  int columns = 0;       //!< columns, time_s and log_utime included [count]
  int64_t decode_errors = 0;  //!< messages skipped because they did not decode [count]
};

//! What export_csv() did.
//! Most channels exported (one open CSV file and one 256 KiB buffer each); events on further
//! channels are counted in overflow_events and not exported.
inline constexpr std::size_t kMaxExportChannels = 256;

struct ExportResult {
  std::vector<ExportedChannel> channels;  //!< sorted by channel name
  int64_t events = 0;                     //!< intact events read in the first pass [count]
  uint64_t bytes = 0;                     //!< file size [bytes]
  int passes = 1;                         //!< 2 when some channel's arrays grew after its first message
  int64_t unknown_type_events = 0;        //!< events of no trocar type, not exported [count]
  int64_t overflow_events = 0;            //!< events on channels beyond the first kMaxExportChannels [count]
  std::vector<std::string> unknown_channels;  //!< channels of those events
  std::vector<LogDamage> damage;          //!< damaged regions skipped (first pass)
  int64_t damage_count = 0;               //!< damaged regions in all [count]
};

//! Exports `path` into options.out_dir. Never stops at damage or undecodable messages (they are
//! reported in the result). @throw trocar::Error when the log cannot be read or a CSV not written.
ExportResult export_csv(const std::string& path, const ExportOptions& options);

//! File name used for `channel`: the name with every byte outside [A-Za-z0-9_.-] replaced by '_',
//! plus ".csv".
std::string csv_file_name(const std::string& channel);

}  // namespace trocar::log
