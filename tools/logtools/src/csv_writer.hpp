#pragma once

// Private to the log tools: the output side of `trocar log export`. A CsvWriter owns one CSV file
// and a fixed buffer that cells are formatted into in place; the buffer goes to the file with one
// write(2) when it is full, so a row costs neither a call nor a copy beyond the formatting.
// Numbers are written exactly as std::to_chars writes them (shortest round trip, fixed or
// scientific, whichever is shorter, fixed on a tie); the cheap cases skip its general algorithm.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

namespace trocar::log::csv {

//! Longest cell a number can need, separator included [bytes] ("-2.2250738585072014e-308" is 24).
inline constexpr std::size_t kMaxNumberCell = 32;

//! Writes `x` as std::to_chars(first, last, x) does; returns one past the last char. Needs 25 bytes.
char* put_double(char* p, double x);
//! Writes (t_us / 1e6) as put_double(p, static_cast<double>(t_us) / 1e6) does, without dividing.
char* put_micros_as_seconds(char* p, int64_t t_us);
//! Writes `x` in decimal; returns one past the last char. Needs 20 bytes.
char* put_int(char* p, int64_t x);

//! One CSV file being written; movable, not copyable. Cell functions append a separator-less cell.
class CsvWriter {
 public:
  //! Buffer per file [bytes]: large writes, bounded memory (one buffer per exported channel).
  static constexpr std::size_t kCapacity = 256 * 1024;

  CsvWriter() = default;
  ~CsvWriter();
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;
  CsvWriter(CsvWriter&& other) noexcept;
  CsvWriter& operator=(CsvWriter&& other) noexcept;

  //! Creates (truncates) `path`. @throw trocar::Error naming the path when it cannot.
  void open(const std::string& path);
  //! True between open() and close().
  bool is_open() const { return fd_ >= 0; }
  //! Writes what is buffered and closes the file. @throw trocar::Error on a write error.
  void close();

  //! At least `n` (<= kCapacity) free bytes at the returned pointer; commit() what was used.
  char* room(std::size_t n) {
    if (kCapacity - used_ < n) flush();
    return buf_.get() + used_;
  }
  //! Marks the bytes up to `end` (from the last room()) as written.
  void commit(const char* end) { used_ = static_cast<std::size_t>(end - buf_.get()); }

  //! Appends one char.
  void put_char(char c) {
    char* p = room(1);
    *p = c;
    commit(p + 1);
  }
  //! Appends `n` bytes as they are.
  void put_raw(const char* s, std::size_t n);
  //! Appends `s` double-quoted with every `"` doubled.
  void put_quoted(const std::string& s);

 private:
  void flush();  // @throw trocar::Error on a write error

  std::string path_;
  int fd_ = -1;
  std::unique_ptr<char[]> buf_;
  std::size_t used_ = 0;
};

}  // namespace trocar::log::csv
