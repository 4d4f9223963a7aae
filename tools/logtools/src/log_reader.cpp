#include "trocar/log_reader.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <sstream>

#include "trocar/error.hpp"

namespace trocar::log {
namespace {

constexpr uint8_t kSyncBytes[4] = {0xED, 0xA1, 0xDA, 0x01};

std::string hex32(uint32_t v) {
  char text[16];
  std::snprintf(text, sizeof text, "0x%08X", v);
  return text;
}

// First occurrence of the sync word in [p, end), or end.
const uint8_t* find_sync(const uint8_t* p, const uint8_t* end) {
  while (end - p >= 4) {
    p = static_cast<const uint8_t*>(std::memchr(p, kSyncBytes[0], static_cast<std::size_t>(end - p - 3)));
    if (p == nullptr) return end;
    if (p[1] == kSyncBytes[1] && p[2] == kSyncBytes[2] && p[3] == kSyncBytes[3]) return p;
    ++p;
  }
  return end;
}

void put_be32(std::vector<uint8_t>& out, uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<uint8_t>(v >> shift));
}
void put_be64(std::vector<uint8_t>& out, uint64_t v) {
  put_be32(out, static_cast<uint32_t>(v >> 32));
  put_be32(out, static_cast<uint32_t>(v));
}

}  // namespace

std::string LogDamage::describe() const {
  std::ostringstream s;
  s << "damage at byte offset " << offset << " (before event index " << event_index << "): " << what << "; ";
  if (resume_offset > offset) {
    s << "skipped " << (resume_offset - offset) << " bytes, ";
  }
  s << "resumed at byte offset " << resume_offset;
  return s.str();
}

LogReader::LogReader(const std::string& path, LogReaderOptions options) : path_(path), options_(options) {
  if (options_.max_channel_length < 1 || options_.buffer_size < 64) {
    throw InvalidArgument("log reader: max_channel_length " + std::to_string(options_.max_channel_length) +
                          " / buffer_size " + std::to_string(options_.buffer_size) + ": expected >= 1 / >= 64");
  }
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error("log: cannot open " + path + ": " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error("log: " + path + " is not a regular file");
  }
  file_size_ = static_cast<uint64_t>(st.st_size);
  ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
  file_ = ::fdopen(fd, "rb");
  if (file_ == nullptr) {
    ::close(fd);
    throw Error("log: cannot open " + path + ": " + std::strerror(errno));
  }
  buf_.resize(options_.buffer_size);
}

LogReader::~LogReader() {
  if (file_ != nullptr) std::fclose(file_);
}

bool LogReader::ensure(std::size_t n) {
  if (end_ - begin_ >= n) return true;
  if (eof_) return false;
  if (begin_ > 0) {
    std::memmove(buf_.data(), buf_.data() + begin_, end_ - begin_);
    file_offset_ += begin_;
    end_ -= begin_;
    begin_ = 0;
  }
  if (buf_.size() < n) buf_.resize(std::max(n, 2 * buf_.size()));
  const int fd = ::fileno(file_);
  while (end_ < n && !eof_) {
    const ssize_t got = ::read(fd, buf_.data() + end_, buf_.size() - end_);
    if (got < 0) {
      if (errno == EINTR) continue;
      throw Error("log: read error in " + path_ + " at byte offset " + std::to_string(file_offset_ + end_) + ": " +
                  std::strerror(errno));
    }
    if (got == 0) eof_ = true;
    end_ += static_cast<std::size_t>(got);
  }
  return end_ - begin_ >= n;
}

bool LogReader::plausible_header(std::size_t at, std::string* why) const {
  const uint8_t* h = buf_.data() + at;
  const uint32_t sync = read_be32(h);
  if (sync != kSyncWord) {
    if (why) *why = "sync word " + hex32(sync) + ", expected " + hex32(kSyncWord);
    return false;
  }
  const auto channel_length = static_cast<int32_t>(read_be32(h + 20));
  const auto data_length = static_cast<int32_t>(read_be32(h + 24));
  if (channel_length < 1 || static_cast<uint32_t>(channel_length) > options_.max_channel_length) {
    if (why) {
      *why = "channel length " + std::to_string(channel_length) + ", expected 1.." +
             std::to_string(options_.max_channel_length);
    }
    return false;
  }
  if (data_length < 0 || static_cast<uint32_t>(data_length) > options_.max_data_length) {
    if (why) {
      *why = "data length " + std::to_string(data_length) + ", expected 0.." + std::to_string(options_.max_data_length);
    }
    return false;
  }
  return true;
}

void LogReader::record(LogDamage d) {
  ++damage_count_;
  damaged_bytes_ += d.resume_offset - d.offset;
  if (damage_.size() < options_.max_damage_records) damage_.push_back(std::move(d));
}

void LogReader::resync(uint64_t damage_offset, std::string what) {
  // Scan from one byte past the damage for a sync word that starts a plausible header.
  begin_ = static_cast<std::size_t>(damage_offset - file_offset_) + 1;
  while (true) {
    if (!ensure(4)) {
      begin_ = end_;
      break;
    }
    const uint8_t* base = buf_.data();
    const uint8_t* hit = find_sync(base + begin_, base + end_);
    if (hit == base + end_) {
      begin_ = std::max(begin_, end_ - 3);  // a sync word may straddle the refill
      if (!ensure(4)) {
        begin_ = end_;
        break;
      }
      continue;
    }
    begin_ = static_cast<std::size_t>(hit - base);
    if (!ensure(kHeaderSize)) {
      begin_ = end_;  // a header cut by the end of the file: part of the damaged tail
      break;
    }
    if (plausible_header(begin_, nullptr)) break;
    ++begin_;
  }
  const uint64_t resume = begin_ >= end_ && eof_ ? file_size_ : file_offset_ + begin_;
  record({events_, damage_offset, std::max(resume, damage_offset), std::move(what)});
}

bool LogReader::next(LogEvent& event) {
  while (true) {
    if (!ensure(kHeaderSize)) {
      if (end_ > begin_) {
        const uint64_t at = offset();
        const std::size_t left = end_ - begin_;
        begin_ = end_;
        record({events_, at, file_offset_ + end_,
                "truncated tail: " + std::to_string(left) + " bytes left, less than a " + std::to_string(kHeaderSize) +
                    "-byte event header"});
      }
      return false;
    }
    std::string why;
    if (!plausible_header(begin_, &why)) {
      resync(offset(), std::move(why));
      continue;
    }
    const uint8_t* h = buf_.data() + begin_;
    const uint32_t channel_length = read_be32(h + 20);
    const uint32_t data_length = read_be32(h + 24);
    const std::size_t total = kHeaderSize + channel_length + data_length;
    if (!ensure(total)) {
      const uint64_t at = offset();
      resync(at, "event cut by the end of the file: channel length " + std::to_string(channel_length) +
                     " + data length " + std::to_string(data_length) + " need " + std::to_string(total) +
                     " bytes, " + std::to_string(file_size_ - at) + " left");
      continue;
    }
    h = buf_.data() + begin_;
    bool printable = true;
    for (uint32_t i = 0; i < channel_length; ++i) printable = printable && h[kHeaderSize + i] >= 0x20 && h[kHeaderSize + i] < 0x7F;
    if (!printable) {
      resync(offset(), "channel name of " + std::to_string(channel_length) + " bytes has a non-printable byte");
      continue;
    }
    // The next event must start right after this one. If it does not and a plausible header lies
    // inside this event's data, the data length is garbage: resume at that header instead.
    if (ensure(total + 4) && read_be32(buf_.data() + begin_ + total) != kSyncWord) {
      const uint8_t* base = buf_.data();
      const uint8_t* from = base + begin_ + kHeaderSize + channel_length;
      const uint8_t* to = base + begin_ + total;
      bool overrun = false;
      for (const uint8_t* hit = find_sync(from, to); hit != to && !overrun; hit = find_sync(hit + 1, to)) {
        const auto at = static_cast<std::size_t>(hit - base);
        if (at + kHeaderSize <= end_ && plausible_header(at, nullptr)) {
          const uint64_t event_offset = offset();
          begin_ = at;
          record({events_, event_offset, file_offset_ + at,
                  "data length " + std::to_string(data_length) + " runs past the next event header at byte offset " +
                      std::to_string(file_offset_ + at)});
          overrun = true;
        }
      }
      if (overrun) continue;
    }
    h = buf_.data() + begin_;
    event.index = events_;
    event.event_number = static_cast<int64_t>(read_be64(h + 4));
    event.utime = static_cast<int64_t>(read_be64(h + 12));
    event.offset = offset();
    event.channel = std::string_view(reinterpret_cast<const char*>(h + kHeaderSize), channel_length);
    event.data = h + kHeaderSize + channel_length;
    event.size = data_length;
    begin_ += total;
    ++events_;
    return true;
  }
}

void append_event(std::vector<uint8_t>& out, int64_t event_number, int64_t utime, std::string_view channel,
                  const void* data, uint32_t size) {
  put_be32(out, kSyncWord);
  put_be64(out, static_cast<uint64_t>(event_number));
  put_be64(out, static_cast<uint64_t>(utime));
  put_be32(out, static_cast<uint32_t>(channel.size()));
  put_be32(out, size);
  out.insert(out.end(), channel.begin(), channel.end());
  const auto* bytes = static_cast<const uint8_t*>(data);
  out.insert(out.end(), bytes, bytes + size);
}

}  // namespace trocar::log
