#include "trocar/mcap_writer.hpp"

#include <unistd.h>
#include <zstd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <limits>
#include <utility>

#include "trocar/error.hpp"

namespace trocar::mcap {
namespace {

// Slice-by-8 tables: T[0] is the byte-wise table, T[k][i] the CRC of byte i followed by k zeros.
// Eight bytes per step make the CRCs cost less than the zstd compression they sit beside.
using CrcTables = std::array<std::array<uint32_t, 256>, 8>;
constexpr CrcTables make_crc_tables() {
  CrcTables t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[0][i] = c;
  }
  for (std::size_t k = 1; k < 8; ++k) {
    for (std::size_t i = 0; i < 256; ++i) t[k][i] = (t[k - 1][i] >> 8) ^ t[0][t[k - 1][i] & 0xFFu];
  }
  return t;
}
constexpr CrcTables kCrc = make_crc_tables();

uint32_t load_le32(const uint8_t* p) {
  return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16) | (uint32_t{p[3]} << 24);
}

// Little-endian primitives of the record bodies (spec "Serialization").
void le(std::vector<uint8_t>& out, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out.push_back(static_cast<uint8_t>(v >> (8 * i)));
}
void u8(std::vector<uint8_t>& out, uint8_t v) { out.push_back(v); }
void u16(std::vector<uint8_t>& out, uint16_t v) { le(out, v, 2); }
void u32(std::vector<uint8_t>& out, uint32_t v) { le(out, v, 4); }
void u64(std::vector<uint8_t>& out, uint64_t v) { le(out, v, 8); }
void raw(std::vector<uint8_t>& out, const void* p, std::size_t n) {
  const auto* b = static_cast<const uint8_t*>(p);
  out.insert(out.end(), b, b + n);
}
// String: uint32 length, then the bytes.
void str(std::vector<uint8_t>& out, std::string_view s) {
  u32(out, static_cast<uint32_t>(s.size()));
  raw(out, s.data(), s.size());
}
// A record inside the chunk buffer: opcode, uint64 length, body.
void record_into(std::vector<uint8_t>& out, Op op, const std::vector<uint8_t>& body) {
  u8(out, static_cast<uint8_t>(op));
  u64(out, body.size());
  raw(out, body.data(), body.size());
}

void schema_body(std::vector<uint8_t>& b, uint16_t id, std::string_view name, std::string_view encoding,
                 std::string_view data) {
  b.clear();
  u16(b, id);
  str(b, name);
  str(b, encoding);
  str(b, data);  // bytes with a uint32 length prefix
}
void channel_body(std::vector<uint8_t>& b, uint16_t id, uint16_t schema_id, std::string_view topic,
                  std::string_view encoding) {
  b.clear();
  u16(b, id);
  u16(b, schema_id);
  str(b, topic);
  str(b, encoding);
  u32(b, 0);  // metadata: an empty map (byte length 0)
}

std::string errno_text() { return std::strerror(errno); }

}  // namespace

uint32_t crc32(const void* data, std::size_t size, uint32_t crc) {
  const auto* p = static_cast<const uint8_t*>(data);
  uint32_t c = ~crc;
  for (; size >= 8; p += 8, size -= 8) {
    const uint32_t a = load_le32(p) ^ c;
    const uint32_t b = load_le32(p + 4);
    c = kCrc[7][a & 0xFFu] ^ kCrc[6][(a >> 8) & 0xFFu] ^ kCrc[5][(a >> 16) & 0xFFu] ^ kCrc[4][a >> 24] ^
        kCrc[3][b & 0xFFu] ^ kCrc[2][(b >> 8) & 0xFFu] ^ kCrc[1][(b >> 16) & 0xFFu] ^ kCrc[0][b >> 24];
  }
  for (; size > 0; ++p, --size) c = kCrc[0][(c ^ *p) & 0xFFu] ^ (c >> 8);
  return ~c;
}

Writer::Writer(std::string path, WriterOptions options)
    : path_(std::move(path)), temp_(path_ + ".tmp-" + std::to_string(::getpid())), options_(std::move(options)) {
  if (path_.empty()) throw Error("mcap: no output file given");
  if (options_.chunk_size == 0) throw Error("mcap: chunk_size 0 for " + path_ + ", expected > 0 bytes");
  file_ = std::fopen(temp_.c_str(), "wb");
  if (!file_) throw Error("mcap: cannot create " + temp_ + " (for " + path_ + "): " + errno_text());
  if (options_.compress) {
    zstd_ = ZSTD_createCCtx();
    if (!zstd_) fail("cannot create a zstd context");
  }
  chunk_.reserve(options_.chunk_size + 4096);
  put(kMagic, sizeof kMagic);
  record_.clear();
  str(record_, options_.profile);
  str(record_, options_.library);
  put_record(Op::kHeader, record_);
}

Writer::~Writer() {
  if (zstd_) ZSTD_freeCCtx(static_cast<ZSTD_CCtx*>(zstd_));
  if (file_) std::fclose(file_);
  if (!finished_) std::remove(temp_.c_str());
}

void Writer::fail(const std::string& what) {
  const std::string message = "mcap: " + what + " while writing " + path_ + " (temporary " + temp_ + ")";
  if (file_) std::fclose(file_);
  file_ = nullptr;
  std::remove(temp_.c_str());
  throw Error(message);
}

void Writer::put(const void* p, std::size_t n) {
  if (!file_) throw Error("mcap: " + path_ + " is no longer open (an earlier write failed)");
  if (n && std::fwrite(p, 1, n, file_) != n) fail("write of " + std::to_string(n) + " bytes failed: " + errno_text());
  crc_ = crc32(p, n, crc_);
  offset_ += n;
}

void Writer::put_record(Op op, const std::vector<uint8_t>& body) {
  uint8_t head[9];
  head[0] = static_cast<uint8_t>(op);
  for (int i = 0; i < 8; ++i) head[1 + i] = static_cast<uint8_t>(static_cast<uint64_t>(body.size()) >> (8 * i));
  put(head, sizeof head);
  put(body.data(), body.size());
}

uint16_t Writer::add_schema(std::string_view name, std::string_view encoding, std::string_view data) {
  if (schemas_.size() >= std::numeric_limits<uint16_t>::max()) fail("more than 65535 schemas");
  const auto id = static_cast<uint16_t>(schemas_.size() + 1);  // 0 means "no schema"
  schemas_.push_back({std::string(name), std::string(encoding), std::string(data)});
  schema_body(record_, id, name, encoding, data);
  record_into(chunk_, Op::kSchema, record_);  // before any message that needs it, in the same chunk
  return id;
}

uint16_t Writer::add_channel(uint16_t schema_id, std::string_view topic, std::string_view message_encoding) {
  if (channels_.size() >= std::numeric_limits<uint16_t>::max() - 1) fail("more than 65534 channels");
  if (schema_id > schemas_.size())
    fail("channel " + std::string(topic) + " names unknown schema " + std::to_string(schema_id));
  const auto id = static_cast<uint16_t>(channels_.size() + 1);
  channels_.push_back({schema_id, std::string(topic), std::string(message_encoding), 0, {}});
  channel_body(record_, id, schema_id, topic, message_encoding);
  record_into(chunk_, Op::kChannel, record_);
  return id;
}

void Writer::add_message(uint16_t channel_id, uint32_t sequence, uint64_t log_time, uint64_t publish_time,
                         const void* data, std::size_t size) {
  if (channel_id == 0 || channel_id > channels_.size())
    fail("message on unknown channel " + std::to_string(channel_id));
  ChannelRecord& c = channels_[channel_id - 1];
  c.index.emplace_back(log_time, chunk_.size());  // offset of the record in the uncompressed chunk
  ++c.messages;
  u8(chunk_, static_cast<uint8_t>(Op::kMessage));
  u64(chunk_, 2 + 4 + 8 + 8 + size);
  u16(chunk_, channel_id);
  u32(chunk_, sequence);
  u64(chunk_, log_time);
  u64(chunk_, publish_time);
  raw(chunk_, data, size);
  if (!chunk_has_message_ || log_time < chunk_start_) chunk_start_ = log_time;
  if (!chunk_has_message_ || log_time > chunk_end_) chunk_end_ = log_time;
  if (stats_.messages == 0 || log_time < first_time_) first_time_ = log_time;
  if (stats_.messages == 0 || log_time > last_time_) last_time_ = log_time;
  chunk_has_message_ = true;
  ++stats_.messages;
  if (chunk_.size() >= options_.chunk_size) close_chunk();
}

void Writer::close_chunk() {
  if (chunk_.empty()) return;
  const uint32_t chunk_crc = crc32(chunk_.data(), chunk_.size());
  const uint8_t* payload = chunk_.data();
  std::size_t payload_size = chunk_.size();
  std::string_view compression;
  if (options_.compress) {
    compressed_.resize(ZSTD_compressBound(chunk_.size()));
    const std::size_t n = ZSTD_compressCCtx(static_cast<ZSTD_CCtx*>(zstd_), compressed_.data(), compressed_.size(),
                                            chunk_.data(), chunk_.size(), options_.zstd_level);
    if (ZSTD_isError(n)) fail(std::string("zstd compression of a chunk failed: ") + ZSTD_getErrorName(n));
    payload = compressed_.data();
    payload_size = n;
    compression = "zstd";
  }
  ChunkIndex ci{};
  ci.start_time = chunk_has_message_ ? chunk_start_ : 0;
  ci.end_time = chunk_has_message_ ? chunk_end_ : 0;
  ci.offset = offset_;
  record_.clear();
  u64(record_, ci.start_time);
  u64(record_, ci.end_time);
  u64(record_, chunk_.size());  // uncompressed_size
  u32(record_, chunk_crc);
  str(record_, compression);
  u64(record_, payload_size);  // records: uint64 length prefix
  uint8_t head[9];
  head[0] = static_cast<uint8_t>(Op::kChunk);
  const uint64_t length = record_.size() + payload_size;
  for (int i = 0; i < 8; ++i) head[1 + i] = static_cast<uint8_t>(length >> (8 * i));
  put(head, sizeof head);
  put(record_.data(), record_.size());
  put(payload, payload_size);
  ci.length = offset_ - ci.offset;
  // One MessageIndex per channel with messages in this chunk, in channel order.
  const uint64_t index_start = offset_;
  for (std::size_t i = 0; i < channels_.size(); ++i) {
    ChannelRecord& c = channels_[i];
    if (c.index.empty()) continue;
    ci.index_offsets.emplace_back(static_cast<uint16_t>(i + 1), offset_);
    record_.clear();
    u16(record_, static_cast<uint16_t>(i + 1));
    u32(record_, static_cast<uint32_t>(c.index.size() * 16));  // array byte length
    for (const auto& [time, at] : c.index) {
      u64(record_, time);
      u64(record_, at);
    }
    put_record(Op::kMessageIndex, record_);
    c.index.clear();  // keeps its capacity for the next chunk
  }
  ci.index_length = offset_ - index_start;
  ci.compressed_size = payload_size;
  ci.uncompressed_size = chunk_.size();
  chunk_indexes_.push_back(std::move(ci));
  stats_.uncompressed += chunk_.size();
  ++stats_.chunks;
  chunk_.clear();
  chunk_has_message_ = false;
}

WriterStats Writer::finish() {
  if (finished_) return stats_;
  close_chunk();
  // DataEnd: the CRC of everything before it, magic included.
  record_.clear();
  u32(record_, crc_);
  put_record(Op::kDataEnd, record_);

  const uint64_t summary_start = offset_;
  crc_ = 0;  // the summary CRC starts here
  struct Group {
    Op op;
    uint64_t start, length;
  };
  std::vector<Group> groups;
  auto group = [&](Op op, auto&& write_all) {
    const uint64_t start = offset_;
    write_all();
    if (offset_ > start) groups.push_back({op, start, offset_ - start});
  };
  group(Op::kSchema, [&] {
    for (std::size_t i = 0; i < schemas_.size(); ++i) {
      const SchemaRecord& s = schemas_[i];
      schema_body(record_, static_cast<uint16_t>(i + 1), s.name, s.encoding, s.data);
      put_record(Op::kSchema, record_);
    }
  });
  group(Op::kChannel, [&] {
    for (std::size_t i = 0; i < channels_.size(); ++i) {
      const ChannelRecord& c = channels_[i];
      channel_body(record_, static_cast<uint16_t>(i + 1), c.schema_id, c.topic, c.encoding);
      put_record(Op::kChannel, record_);
    }
  });
  group(Op::kStatistics, [&] {
    record_.clear();
    u64(record_, stats_.messages);
    u16(record_, static_cast<uint16_t>(schemas_.size()));
    u32(record_, static_cast<uint32_t>(channels_.size()));
    u32(record_, 0);  // attachments
    u32(record_, 0);  // metadata
    u32(record_, stats_.chunks);
    u64(record_, stats_.messages ? first_time_ : 0);
    u64(record_, stats_.messages ? last_time_ : 0);
    uint32_t with_messages = 0;
    for (const ChannelRecord& c : channels_) with_messages += c.messages ? 1 : 0;
    u32(record_, with_messages * 10);  // map byte length: uint16 key + uint64 value per entry
    for (std::size_t i = 0; i < channels_.size(); ++i) {
      if (!channels_[i].messages) continue;
      u16(record_, static_cast<uint16_t>(i + 1));
      u64(record_, channels_[i].messages);
    }
    put_record(Op::kStatistics, record_);
  });
  group(Op::kChunkIndex, [&] {
    for (const ChunkIndex& ci : chunk_indexes_) {
      record_.clear();
      u64(record_, ci.start_time);
      u64(record_, ci.end_time);
      u64(record_, ci.offset);
      u64(record_, ci.length);
      u32(record_, static_cast<uint32_t>(ci.index_offsets.size() * 10));
      for (const auto& [channel, at] : ci.index_offsets) {
        u16(record_, channel);
        u64(record_, at);
      }
      u64(record_, ci.index_length);
      str(record_, options_.compress ? "zstd" : "");
      u64(record_, ci.compressed_size);
      u64(record_, ci.uncompressed_size);
      put_record(Op::kChunkIndex, record_);
    }
  });
  const uint64_t summary_offset_start = offset_;
  for (const Group& g : groups) {
    record_.clear();
    u8(record_, static_cast<uint8_t>(g.op));
    u64(record_, g.start);
    u64(record_, g.length);
    put_record(Op::kSummaryOffset, record_);
  }
  // Footer: the summary CRC covers the summary up to and including summary_offset_start.
  record_.clear();
  u64(record_, summary_start);
  u64(record_, summary_offset_start);
  uint8_t head[9] = {static_cast<uint8_t>(Op::kFooter), 20, 0, 0, 0, 0, 0, 0, 0};
  put(head, sizeof head);
  put(record_.data(), record_.size());
  const uint32_t summary_crc = crc_;
  record_.clear();
  u32(record_, summary_crc);
  put(record_.data(), record_.size());
  put(kMagic, sizeof kMagic);

  if (std::fflush(file_) != 0) fail("flush failed: " + errno_text());
  if (::fsync(::fileno(file_)) != 0) fail("fsync failed: " + errno_text());
  std::FILE* f = file_;
  file_ = nullptr;
  if (std::fclose(f) != 0) {
    std::remove(temp_.c_str());
    throw Error("mcap: closing " + temp_ + " failed: " + errno_text());
  }
  if (std::rename(temp_.c_str(), path_.c_str()) != 0) {
    const std::string why = errno_text();
    std::remove(temp_.c_str());
    throw Error("mcap: cannot rename " + temp_ + " to " + path_ + ": " + why);
  }
  finished_ = true;
  stats_.bytes = offset_;
  return stats_;
}

}  // namespace trocar::mcap
