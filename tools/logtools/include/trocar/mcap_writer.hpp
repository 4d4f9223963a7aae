#pragma once

// A streaming writer of MCAP files (https://mcap.dev/spec, format version 0), written from the
// specification: magic, Header, then zstd-compressed Chunk records (Schema, Channel and Message
// records inside) each followed by its MessageIndex records, DataEnd with the data section's CRC,
// the summary section (Schema, Channel, Statistics and ChunkIndex groups, one SummaryOffset per
// group) and the Footer with the summary CRC, then the magic again. Memory is bounded by one chunk:
// records go into the chunk buffer, which is compressed and written when it reaches chunk_size;
// only the summary (a few dozen bytes per chunk, channel and schema) is kept to the end. The file
// is written as `<path>.tmp-<pid>` and renamed to `path` by finish(), so a reader never sees half a
// file and a failed export leaves nothing behind.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

namespace trocar::mcap {

//! The 8 bytes that start and end every MCAP file ("\x89MCAP0\r\n").
inline constexpr char kMagic[8] = {'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};

//! MCAP record opcodes (spec "Records").
enum class Op : uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kStatistics = 0x0B,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

//! CRC-32 (ISO-HDLC, as zlib's crc32()) of `size` bytes, continuing from `crc` (0 to start).
uint32_t crc32(const void* data, std::size_t size, uint32_t crc = 0);

//! How the writer lays out the file.
struct WriterOptions {
  std::size_t chunk_size = 1u << 20;          //!< a chunk is closed once its records reach this size [bytes]
  int zstd_level = 3;                         //!< zstd compression level of the chunks [-]
  bool compress = true;                       //!< false: chunks stored uncompressed (compression "")
  std::string profile;                        //!< Header profile, "" (no well-known profile)
  std::string library = "trocar log export";  //!< Header library
};

//! What finish() wrote.
struct WriterStats {
  uint64_t messages = 0;      //!< Message records [count]
  uint32_t chunks = 0;        //!< Chunk records [count]
  uint64_t bytes = 0;         //!< size of the file [bytes]
  uint64_t uncompressed = 0;  //!< records inside chunks before compression [bytes]
};

//! Writes one MCAP file; not copyable. Call finish() to complete it: destroyed without it (an
//! exception on the way), the temporary file is removed.
class Writer {
 public:
  //! Creates the temporary file beside `path`. @throw trocar::Error naming it when it cannot.
  explicit Writer(std::string path, WriterOptions options = {});
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  //! Adds a schema (name e.g. "trocar.joint_state_t", encoding e.g. "jsonschema"); returns its id
  //! (from 1). @throw trocar::Error on a write error or after 65535 schemas.
  uint16_t add_schema(std::string_view name, std::string_view encoding, std::string_view data);
  //! Adds a channel on `topic` with messages in `message_encoding` (e.g. "json") of schema
  //! `schema_id`; returns its id (from 1). @throw trocar::Error on a write error or after 65535.
  uint16_t add_channel(uint16_t schema_id, std::string_view topic, std::string_view message_encoding);
  //! Appends one message of channel `channel_id` (log and publish time [ns since the epoch]).
  //! Allocates nothing once the chunk buffer has grown. @throw trocar::Error on a write error.
  void add_message(uint16_t channel_id, uint32_t sequence, uint64_t log_time, uint64_t publish_time, const void* data,
                   std::size_t size);
  //! Writes the last chunk, the summary and the footer, and renames the file to its path.
  //! @throw trocar::Error naming the file and what failed.
  WriterStats finish();

  //! Final path of the file.
  const std::string& path() const { return path_; }
  //! Temporary file written until finish().
  const std::string& temp_path() const { return temp_; }

 private:
  struct ChunkIndex {
    uint64_t start_time, end_time, offset, length;
    std::vector<std::pair<uint16_t, uint64_t>> index_offsets;
    uint64_t index_length, compressed_size, uncompressed_size;
  };
  struct ChannelRecord {
    uint16_t schema_id;
    std::string topic, encoding;
    uint64_t messages = 0;
    std::vector<std::pair<uint64_t, uint64_t>> index;  // (log time, offset in the chunk) this chunk
  };
  struct SchemaRecord {
    std::string name, encoding, data;
  };

  void put(const void* p, std::size_t n);  // to the file, CRC and offset kept
  void put_record(Op op, const std::vector<uint8_t>& body);
  void close_chunk();
  [[noreturn]] void fail(const std::string& what);

  std::string path_;
  std::string temp_;
  WriterOptions options_;
  std::FILE* file_ = nullptr;
  bool finished_ = false;
  uint64_t offset_ = 0;                       // bytes written to the file
  uint32_t crc_ = 0;                          // running CRC of the current section
  std::vector<uint8_t> chunk_;                // records of the open chunk, uncompressed
  std::vector<uint8_t> compressed_;           // the chunk's compressed bytes
  std::vector<uint8_t> record_;               // one record's body being built
  void* zstd_ = nullptr;                      // ZSTD_CCtx*, reused across chunks
  uint64_t chunk_start_ = 0, chunk_end_ = 0;  // log time range of the open chunk [ns]
  bool chunk_has_message_ = false;
  std::vector<SchemaRecord> schemas_;
  std::vector<ChannelRecord> channels_;
  std::vector<ChunkIndex> chunk_indexes_;
  WriterStats stats_;
  uint64_t first_time_ = 0, last_time_ = 0;
};

}  // namespace trocar::mcap
