#include "csv_writer.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <utility>

#include "trocar/error.hpp"

namespace trocar::log::csv {
namespace {

// Below this magnitude an integral double's shortest form is its integer digits: the doubles next
// to it are at most 1/8 away, so no decimal with fewer significant digits rounds to it.
constexpr double kExactIntegral = 1125899906842624.0;  // 2^50
// Below this many microseconds (4e9 s) t/1e6 has a spacing to its neighbours under 1e-6, so the
// decimal with at most 6 fractional digits is its unique shortest form.
constexpr int64_t kExactMicros = 4'000'000'000'000'000;

// Writes the decimal d1.d2..dn x 10^exp10 (digits without trailing zeros, n >= 1) in the layout
// std::to_chars picks without a format: scientific when strictly shorter than fixed.
char* lay_out(char* p, bool negative, const char* digits, int n, int exp10) {
  if (negative) *p++ = '-';
  const int fixed_length = exp10 >= n - 1 ? exp10 + 1 : (exp10 >= 0 ? n + 1 : n + 1 - exp10);
  const int abs_exp = exp10 < 0 ? -exp10 : exp10;
  const int scientific_length = n + (n > 1 ? 1 : 0) + 2 + (abs_exp >= 100 ? 3 : 2);
  const auto count = [](int k) { return static_cast<std::size_t>(k); };
  if (scientific_length < fixed_length) {
    *p++ = digits[0];
    if (n > 1) {
      *p++ = '.';
      std::memcpy(p, digits + 1, count(n - 1));
      p += n - 1;
    }
    *p++ = 'e';
    *p++ = exp10 < 0 ? '-' : '+';
    if (abs_exp >= 100) *p++ = static_cast<char>('0' + abs_exp / 100);
    *p++ = static_cast<char>('0' + abs_exp / 10 % 10);
    *p++ = static_cast<char>('0' + abs_exp % 10);
    return p;
  }
  if (exp10 >= n - 1) {  // integer: digits then zeros
    std::memcpy(p, digits, count(n));
    p += n;
    std::memset(p, '0', count(exp10 + 1 - n));
    return p + (exp10 + 1 - n);
  }
  if (exp10 >= 0) {  // point inside the digits
    std::memcpy(p, digits, count(exp10 + 1));
    p += exp10 + 1;
    *p++ = '.';
    std::memcpy(p, digits + exp10 + 1, count(n - exp10 - 1));
    return p + (n - exp10 - 1);
  }
  *p++ = '0';  // 0.000ddd
  *p++ = '.';
  std::memset(p, '0', count(-exp10 - 1));
  p += -exp10 - 1;
  std::memcpy(p, digits, count(n));
  return p + n;
}

// Lays out the unsigned integer u x 10^shift (u > 0) with its trailing zeros folded into the exponent.
char* lay_out_integer(char* p, bool negative, uint64_t u, int shift) {
  char digits[24];
  const int length = static_cast<int>(std::to_chars(digits, digits + sizeof digits, u).ptr - digits);
  int n = length;
  while (digits[n - 1] == '0') --n;
  return lay_out(p, negative, digits, n, length - 1 + shift);
}

}  // namespace

char* put_double(char* p, double x) {
  if (x > -kExactIntegral && x < kExactIntegral) {  // false for NaN
    const auto i = static_cast<int64_t>(x);
    if (static_cast<double>(i) == x) {
      if (i == 0) {
        if (std::signbit(x)) *p++ = '-';
        *p++ = '0';
        return p;
      }
      return lay_out_integer(p, i < 0, i < 0 ? 0 - static_cast<uint64_t>(i) : static_cast<uint64_t>(i), 0);
    }
  }
  return std::to_chars(p, p + kMaxNumberCell, x).ptr;
}

char* put_micros_as_seconds(char* p, int64_t t_us) {
  if (t_us == 0) {
    *p = '0';
    return p + 1;
  }
  if (t_us > 0 && t_us < kExactMicros) return lay_out_integer(p, false, static_cast<uint64_t>(t_us), -6);
  return std::to_chars(p, p + kMaxNumberCell, static_cast<double>(t_us) / 1e6).ptr;
}

char* put_int(char* p, int64_t x) { return std::to_chars(p, p + kMaxNumberCell, x).ptr; }

CsvWriter::~CsvWriter() {
  if (fd_ >= 0) ::close(fd_);
}

CsvWriter::CsvWriter(CsvWriter&& other) noexcept
    : path_(std::move(other.path_)),
      fd_(std::exchange(other.fd_, -1)),
      buf_(std::move(other.buf_)),
      used_(std::exchange(other.used_, 0)) {}

CsvWriter& CsvWriter::operator=(CsvWriter&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    path_ = std::move(other.path_);
    fd_ = std::exchange(other.fd_, -1);
    buf_ = std::move(other.buf_);
    used_ = std::exchange(other.used_, 0);
  }
  return *this;
}

void CsvWriter::open(const std::string& path) {
  path_ = path;
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd_ < 0) throw Error("log export: cannot create " + path + ": " + std::strerror(errno));
  if (!buf_) buf_ = std::make_unique<char[]>(kCapacity);
  used_ = 0;
}

void CsvWriter::flush() {
  const char* p = buf_.get();
  std::size_t left = used_;
  while (left > 0) {
    const ssize_t put = ::write(fd_, p, left);
    if (put < 0) {
      if (errno == EINTR) continue;
      throw Error("log export: cannot write " + path_ + ": " + std::strerror(errno));
    }
    p += put;
    left -= static_cast<std::size_t>(put);
  }
  used_ = 0;
}

void CsvWriter::close() {
  if (fd_ < 0) return;
  flush();
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) throw Error("log export: cannot write " + path_ + ": " + std::strerror(errno));
}

void CsvWriter::put_raw(const char* s, std::size_t n) {
  while (n > 0) {
    if (used_ == kCapacity) flush();
    const std::size_t step = std::min(n, kCapacity - used_);
    std::memcpy(buf_.get() + used_, s, step);
    used_ += step;
    s += step;
    n -= step;
  }
}

void CsvWriter::put_quoted(const std::string& s) {
  put_char('"');
  const char* from = s.data();
  const char* const end = from + s.size();
  while (from < end) {
    const auto* quote = static_cast<const char*>(std::memchr(from, '"', static_cast<std::size_t>(end - from)));
    if (quote == nullptr) {
      put_raw(from, static_cast<std::size_t>(end - from));
      break;
    }
    put_raw(from, static_cast<std::size_t>(quote + 1 - from));
    put_char('"');
    from = quote + 1;
  }
  put_char('"');
}

}  // namespace trocar::log::csv
