#pragma once

// Streaming reader of LCM log files as lcm-logger writes them (LCM's "log file format"): a
// sequence of events, each a 28-byte big-endian header — sync word 0xEDA1DA01, int64 event
// number, int64 timestamp [us], int32 channel length, int32 data length — then the channel name
// (no NUL) and the message bytes. The reader holds one buffer (bounded by
// LogReaderOptions::max_data_length) and hands out one event at a time as a view into it.
//
// Damage (a bad sync word, an impossible length, a header or event cut by the end of the file)
// does not stop it: it records a LogDamage naming the event index and byte offset, scans for the
// next sync word that starts a plausible header, and goes on from there, so everything before and
// after the damaged region is still read.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

namespace trocar::log {

//! LCM log sync word, first 4 bytes of every event (big-endian).
inline constexpr uint32_t kSyncWord = 0xEDA1DA01u;
//! Size of an event header: sync, event number, timestamp, channel length, data length [bytes].
inline constexpr std::size_t kHeaderSize = 28;

//! One event, valid until the next call to LogReader::next().
struct LogEvent {
  int64_t index = 0;          //!< 0-based position among the events read from this file [-]
  int64_t event_number = 0;   //!< event number from the header (lcm-logger counts from 0) [-]
  int64_t utime = 0;          //!< receive time from the header [us since the epoch]
  uint64_t offset = 0;        //!< byte offset of the event's sync word in the file [bytes]
  std::string_view channel;   //!< channel name
  const uint8_t* data = nullptr;  //!< message bytes (LCM encoding, 8-byte fingerprint first)
  uint32_t size = 0;          //!< number of message bytes [bytes]
};

//! One damaged region of a log file.
struct LogDamage {
  int64_t event_index = 0;   //!< index the next good event gets (= events read before the damage) [-]
  uint64_t offset = 0;       //!< byte offset where the damage was found [bytes]
  uint64_t resume_offset = 0;  //!< offset of the next good event, or the file size when none followed [bytes]
  std::string what;          //!< what was wrong: quantity, value, expectation
  //! One line naming event index, byte offsets and the problem.
  std::string describe() const;
};

//! Limits that tell a plausible header from garbage.
struct LogReaderOptions {
  uint32_t max_channel_length = 255;        //!< longest channel name accepted [bytes]
  uint32_t max_data_length = 64u << 20;     //!< largest message accepted; bounds the buffer [bytes]
  std::size_t buffer_size = 1u << 20;       //!< initial read buffer [bytes]
  std::size_t max_damage_records = 1000;    //!< LogDamage entries kept; later ones are only counted
};

//! Reads one log file front to back; not copyable.
class LogReader {
 public:
  //! Opens `path` for reading.
  //! @throw trocar::Error naming the path when it cannot be opened or options are unusable.
  explicit LogReader(const std::string& path, LogReaderOptions options = {});
  ~LogReader();
  LogReader(const LogReader&) = delete;
  LogReader& operator=(const LogReader&) = delete;

  //! Reads the next intact event into `event`; false at the end of the file. Damage on the way is
  //! recorded (damage(), damage_count()) and skipped. Allocates nothing once the buffer has grown
  //! to the largest event. @throw trocar::Error on a read error of the file system.
  bool next(LogEvent& event);

  //! Damaged regions found so far, in file order (at most options.max_damage_records).
  const std::vector<LogDamage>& damage() const { return damage_; }
  //! Number of damaged regions found so far, including those not kept.
  int64_t damage_count() const { return damage_count_; }
  //! Bytes skipped in damaged regions so far [bytes].
  uint64_t damaged_bytes() const { return damaged_bytes_; }
  //! Events returned so far [-].
  int64_t events() const { return events_; }
  //! Offset of the next byte to be parsed [bytes].
  uint64_t offset() const { return file_offset_ + begin_; }
  //! Size of the file when opened [bytes].
  uint64_t file_size() const { return file_size_; }
  //! The path given to the constructor.
  const std::string& path() const { return path_; }

 private:
  bool ensure(std::size_t n);  // at least n bytes at begin_, false at EOF
  bool plausible_header(std::size_t at, std::string* why) const;  // header in buf_[at..at+28)
  void resync(uint64_t damage_offset, std::string what);
  void record(LogDamage d);

  std::string path_;
  LogReaderOptions options_;
  std::FILE* file_ = nullptr;
  uint64_t file_size_ = 0;
  std::vector<uint8_t> buf_;
  std::size_t begin_ = 0;  // first unparsed byte in buf_
  std::size_t end_ = 0;    // one past the last valid byte in buf_
  uint64_t file_offset_ = 0;  // file offset of buf_[0]
  bool eof_ = false;
  int64_t events_ = 0;
  std::vector<LogDamage> damage_;
  int64_t damage_count_ = 0;
  uint64_t damaged_bytes_ = 0;
};

//! Big-endian reads used by the reader and the decoders.
inline uint32_t read_be32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}
//! Big-endian 64-bit read.
inline uint64_t read_be64(const uint8_t* p) { return (uint64_t{read_be32(p)} << 32) | read_be32(p + 4); }

//! Appends one event in lcm-logger's format to `out` (for tests and synthetic logs).
void append_event(std::vector<uint8_t>& out, int64_t event_number, int64_t utime, std::string_view channel,
                  const void* data, uint32_t size);

}  // namespace trocar::log
