#include "trocar/service/decode_guard.hpp"

#include <cinttypes>

#include "trocar/service/bus_auth.hpp"

namespace trocar::service {
namespace {

// Walks an LCM encoding (big-endian, 8-byte fingerprint first). Running out of bytes is not a
// length-field error: decode() reports truncation itself, so the walker then accepts. Every type
// ends with auth_t, so a length field may claim only the bytes before those last kAuthTailSize
// (a count that would eat into the tail is a bad length, not a message that fails to decode
// later); fields are still read up to the datagram's end, so a length that lies inside the tail
// is checked too, never left to decode().
class Walker {
 public:
  Walker(const uint8_t* data, std::size_t size)
      : data_(data), size_(size), body_(size >= 8 + kAuthTailSize ? size - kAuthTailSize : size) {}

  //! True when the first 8 bytes are `hash`, i.e. decode() would go on to read length fields.
  bool fingerprint_is(int64_t hash) {
    if (size_ < 8) return false;
    uint64_t value = 0;
    for (int i = 0; i < 8; ++i) value = (value << 8) | data_[i];
    pos_ = 8;
    return static_cast<int64_t>(value) == hash;
  }
  bool skip(std::size_t n) {
    if (n > size_ - pos_) return false;
    pos_ += n;
    return true;
  }
  bool read_i32(int32_t& value) {
    if (4 > size_ - pos_) return false;
    const uint32_t u = (uint32_t{data_[pos_]} << 24) | (uint32_t{data_[pos_ + 1]} << 16) |
                       (uint32_t{data_[pos_ + 2]} << 8) | uint32_t{data_[pos_ + 3]};
    value = static_cast<int32_t>(u);
    pos_ += 4;
    return true;
  }
  //! Bytes left before the auth tail (0 once the walk is inside it).
  std::size_t body_left() const { return pos_ < body_ ? body_ - pos_ : 0; }

  //! kBadLength unless 0 <= count and count * bytes_each fits before the auth tail.
  Verdict count_fits(const char* field, int32_t count, std::size_t bytes_each) const {
    if (count < 0 || static_cast<std::size_t>(count) * bytes_each > body_left()) {
      return Verdict::reject(Reject::kBadLength,
                             "%s = %" PRId32
                             ": expected 0..%zu for the %zu bytes left before the auth tail in a "
                             "%zu-byte datagram",
                             field, count, body_left() / bytes_each, body_left(), size_);
    }
    return Verdict::accept();
  }
  //! Checks and skips one LCM string (int32 length including the NUL, then the bytes).
  Verdict skip_string(const char* field, bool& truncated) {
    int32_t length = 0;
    if (!read_i32(length)) {
      truncated = true;
      return Verdict::accept();
    }
    if (length < 1 || static_cast<std::size_t>(length) > body_left()) {
      return Verdict::reject(Reject::kBadLength,
                             "%s length = %" PRId32
                             ": expected 1..%zu before the auth tail in a %zu-byte datagram",
                             field, length, body_left(), size_);
    }
    skip(static_cast<std::size_t>(length));
    return Verdict::accept();
  }

 private:
  const uint8_t* data_;
  std::size_t size_;  // the whole datagram
  std::size_t body_;  // the bytes before the auth tail
  std::size_t pos_ = 0;
};

}  // namespace

Verdict DecodeGuard<joint_command_t>::check(const uint8_t* data, std::size_t size) {
  Walker w(data, size);
  int32_t n = 0;
  // utime, seq (8 + 8), mode (1), source_seq (8), then num_joints.
  if (!w.fingerprint_is(joint_command_t::getHash()) || !w.skip(25) || !w.read_i32(n)) {
    return Verdict::accept();
  }
  return w.count_fits("num_joints", n, 2 * sizeof(double));
}

Verdict DecodeGuard<joint_state_t>::check(const uint8_t* data, std::size_t size) {
  Walker w(data, size);
  int32_t n = 0;
  // utime, seq, command_seq, command_writer (4 x 8), then num_joints.
  if (!w.fingerprint_is(joint_state_t::getHash()) || !w.skip(32) || !w.read_i32(n)) {
    return Verdict::accept();
  }
  // Each joint takes at least a 4-byte string length, 1 byte of name (the NUL) and two doubles.
  Verdict v = w.count_fits("num_joints", n, 4 + 1 + 2 * sizeof(double));
  if (!v.ok()) return v;
  for (int32_t i = 0; i < n; ++i) {
    bool truncated = false;
    v = w.skip_string("names[]", truncated);
    if (!v.ok() || truncated) return v;
  }
  return Verdict::accept();
}

Verdict DecodeGuard<plan_t>::check(const uint8_t* data, std::size_t size) {
  Walker w(data, size);
  // utime, seq (2 x 8), then name.
  if (!w.fingerprint_is(plan_t::getHash()) || !w.skip(16)) return Verdict::accept();
  bool truncated = false;
  Verdict v = w.skip_string("name", truncated);
  if (!v.ok() || truncated) return v;
  int32_t num_points = 0;
  int32_t num_joints = 0;
  int32_t num_values = 0;
  // joint_state_seq (8), num_points, num_joints, time_from_start[num_points], num_values.
  if (!w.skip(8) || !w.read_i32(num_points) || !w.read_i32(num_joints)) return Verdict::accept();
  v = w.count_fits("num_points", num_points, sizeof(double));
  if (!v.ok()) return v;
  if (num_joints < 0) return w.count_fits("num_joints", num_joints, 1);
  if (!w.skip(static_cast<std::size_t>(num_points) * sizeof(double)) || !w.read_i32(num_values)) {
    return Verdict::accept();
  }
  return w.count_fits("num_values", num_values, 2 * sizeof(double));
}

Verdict DecodeGuard<clearance_t>::check(const uint8_t* data, std::size_t size) {
  Walker w(data, size);
  int32_t num_links = 0;
  int32_t num_joints = 0;
  // utime, seq, joint_state_seq, min_clearance (4 x 8), min_link (4), arm_point and ring_point
  // (2 x 24), then num_links.
  if (!w.fingerprint_is(clearance_t::getHash()) || !w.skip(84) || !w.read_i32(num_links)) {
    return Verdict::accept();
  }
  Verdict v = w.count_fits("num_links", num_links, sizeof(double));
  if (!v.ok()) return v;
  // link_clearances, joint_limit_metric (8), then num_joints.
  if (!w.skip(static_cast<std::size_t>(num_links) * sizeof(double) + 8) ||
      !w.read_i32(num_joints)) {
    return Verdict::accept();
  }
  return w.count_fits("num_joints", num_joints, sizeof(double));
}

}  // namespace trocar::service
