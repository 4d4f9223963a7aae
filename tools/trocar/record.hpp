#pragma once

// `trocar record`: records an already running system with lcm-logger into
// DIR/trocar-YYYYmmdd-HHMMSS.lcm until Ctrl-C (or SIGTERM) or a duration, then reads the file back
// and prints what it holds.

#include <cstdint>
#include <ctime>
#include <iosfwd>
#include <map>
#include <string>

namespace trocar {

//! What `trocar record` records, where, and for how long.
struct RecordOptions {
  std::string lcm_url;                    //!< empty = $LCM_DEFAULT_URL or the default (this host only)
  std::string out_dir = "build/recordings";  //!< the recording goes here (created when missing)
  double duration = 0.0;                  //!< stop after this long, 0 = until Ctrl-C/SIGTERM [s]
  std::string logger = "lcm-logger";      //!< lcm-logger executable (path, or a name on $PATH)
};

//! `dir`/trocar-YYYYmmdd-HHMMSS.lcm for the local time `now`; when that file exists, the first of
//! trocar-YYYYmmdd-HHMMSS-2.lcm, -3, ... that does not.
std::string recording_path(const std::string& dir, std::time_t now);

//! What a recording holds.
struct LogSummary {
  int64_t events = 0;                        //!< events read before the end (or the damage)
  std::map<std::string, int64_t> channels;  //!< events per channel
  int64_t bytes = 0;                         //!< file size [bytes]
  double seconds = 0.0;                      //!< first to last event timestamp [s]
};

//! Reads every event of the log at `path` (lcm::LogFile); stops quietly at a damaged tail.
//! @throw trocar::Error when the file cannot be opened.
LogSummary summarize_log(const std::string& path);

//! Runs `trocar record`: starts lcm-logger (its own process group, so the terminal's Ctrl-C
//! reaches only `trocar`, which then stops the logger with SIGINT so it flushes), waits, prints
//! the file, event count, channels and size. Returns 0 when events were recorded, 1 when none
//! were (nothing running on the URL?) or the logger failed.
//! @throw trocar::Error when lcm-logger is missing, the directory cannot be created or written,
//! or the duration is not finite and >= 0.
int run_record(const RecordOptions& options, std::ostream& out);

}  // namespace trocar
