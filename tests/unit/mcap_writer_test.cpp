// The MCAP writer against the specification (https://mcap.dev/spec) read by a small parser here:
// record layout, CRCs, chunk boundaries and indexes, an empty log, a bad output path; and the JSON
// the export puts in it (schema fields = the .lcm fields, values exact, auth block included).

#include <gtest/gtest.h>
#include <unistd.h>
#include <zstd.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <regex>
#include <string>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/mcap_export.hpp"
#include "trocar/mcap_writer.hpp"

namespace fs = std::filesystem;
using namespace trocar;
using Bytes = std::vector<uint8_t>;

namespace {

// Little-endian cursor over record bodies.
struct Cursor {
  const uint8_t* p;
  std::size_t n;
  std::size_t at = 0;
  uint64_t le(int bytes) {
    if (at + static_cast<std::size_t>(bytes) > n) throw std::runtime_error("cursor: past the end");
    uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) v |= uint64_t{p[at + static_cast<std::size_t>(i)]} << (8 * i);
    at += static_cast<std::size_t>(bytes);
    return v;
  }
  std::string str() {
    const auto len = static_cast<std::size_t>(le(4));
    std::string s(reinterpret_cast<const char*>(p + at), len);
    at += len;
    return s;
  }
};

struct Record {
  mcap::Op op;
  uint64_t offset;  // of the opcode
  Bytes body;
};

// Records of bytes[from, to).
std::vector<Record> parse_records(const Bytes& bytes, std::size_t from, std::size_t to) {
  std::vector<Record> out;
  Cursor c{bytes.data(), to, from};
  while (c.at < to) {
    const uint64_t offset = c.at;
    const auto op = static_cast<mcap::Op>(c.le(1));
    const auto len = static_cast<std::size_t>(c.le(8));
    EXPECT_LE(c.at + len, to) << "record at " << offset << " runs past its section";
    out.push_back({op, offset,
                   Bytes(bytes.begin() + static_cast<std::ptrdiff_t>(c.at),
                         bytes.begin() + static_cast<std::ptrdiff_t>(c.at + len))});
    c.at += len;
  }
  return out;
}

Bytes read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), {});
}

struct Chunk {
  uint64_t start, end, uncompressed_size;
  uint32_t crc;
  std::string compression;
  Bytes records;  // decompressed
};

Chunk parse_chunk(const Record& r) {
  Cursor c{r.body.data(), r.body.size()};
  Chunk k{};
  k.start = c.le(8);
  k.end = c.le(8);
  k.uncompressed_size = c.le(8);
  k.crc = static_cast<uint32_t>(c.le(4));
  k.compression = c.str();
  const auto size = static_cast<std::size_t>(c.le(8));
  EXPECT_EQ(c.at + size, r.body.size());
  k.records.resize(static_cast<std::size_t>(k.uncompressed_size));
  if (k.compression == "zstd") {
    const std::size_t n = ZSTD_decompress(k.records.data(), k.records.size(), r.body.data() + c.at, size);
    EXPECT_FALSE(ZSTD_isError(n)) << ZSTD_getErrorName(n);
    EXPECT_EQ(n, k.uncompressed_size);
  } else {
    std::memcpy(k.records.data(), r.body.data() + c.at, size);
  }
  return k;
}

class McapWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("trocar_mcap_unit_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // `messages` messages of 40 bytes alternating on two channels, log time 1000 + 10 i ns.
  fs::path write(int messages, std::size_t chunk_size, bool compress = true) {
    const fs::path path = dir_ / "out.mcap";
    mcap::WriterOptions options;
    options.chunk_size = chunk_size;
    options.compress = compress;
    mcap::Writer w(path.string(), options);
    const uint16_t schema = w.add_schema("trocar.test_t", "jsonschema", R"({"type":"object"})");
    const uint16_t a = w.add_channel(schema, "A", "json");
    const uint16_t b = w.add_channel(schema, "B", "json");
    for (int i = 0; i < messages; ++i) {
      std::string data = "{\"i\":" + std::to_string(i) + "}";
      data.resize(40, ' ');
      w.add_message(i % 2 ? b : a, static_cast<uint32_t>(i / 2), 1000u + 10u * static_cast<uint64_t>(i),
                    2000u + static_cast<uint64_t>(i), data.data(), data.size());
    }
    stats_ = w.finish();
    return path;
  }

  fs::path dir_;
  mcap::WriterStats stats_;
};

struct Layout {
  std::vector<Record> data, summary, offsets;
  uint64_t summary_start = 0, summary_offset_start = 0;
  uint32_t summary_crc = 0;
};

Layout layout(const Bytes& f) {
  Layout l;
  EXPECT_GE(f.size(), 16u + 9u + 20u);
  EXPECT_EQ(std::memcmp(f.data(), mcap::kMagic, 8), 0) << "no leading magic";
  EXPECT_EQ(std::memcmp(f.data() + f.size() - 8, mcap::kMagic, 8), 0) << "no trailing magic";
  const std::size_t footer = f.size() - 8 - 9 - 20;
  EXPECT_EQ(f[footer], static_cast<uint8_t>(mcap::Op::kFooter));
  Cursor c{f.data(), f.size(), footer + 9};
  l.summary_start = c.le(8);
  l.summary_offset_start = c.le(8);
  l.summary_crc = static_cast<uint32_t>(c.le(4));
  l.data = parse_records(f, 8, static_cast<std::size_t>(l.summary_start));
  l.summary =
      parse_records(f, static_cast<std::size_t>(l.summary_start), static_cast<std::size_t>(l.summary_offset_start));
  l.offsets = parse_records(f, static_cast<std::size_t>(l.summary_offset_start), footer);
  return l;
}

std::vector<mcap::Op> ops(const std::vector<Record>& records) {
  std::vector<mcap::Op> out;
  for (const Record& r : records) out.push_back(r.op);
  return out;
}

}  // namespace

TEST(McapCrc, MatchesTheIsoHdlcCheckValue) {
  constexpr char kCheck[] = "123456789";
  EXPECT_EQ(mcap::crc32(kCheck, 9), 0xCBF43926u);
  EXPECT_EQ(mcap::crc32(kCheck + 4, 5, mcap::crc32(kCheck, 4)), 0xCBF43926u) << "continuing a CRC";
  // Every length and alignment against the bit-at-a-time definition.
  Bytes data(300);
  uint32_t x = 12345;
  for (uint8_t& b : data) b = static_cast<uint8_t>((x = x * 1103515245u + 12345u) >> 24);
  for (std::size_t n = 0; n <= data.size(); n += 7) {
    uint32_t c = 0xFFFFFFFFu;
    for (std::size_t i = 0; i < n; ++i) {
      c ^= data[i];
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    }
    EXPECT_EQ(mcap::crc32(data.data(), n), ~c) << n << " bytes";
    EXPECT_EQ(mcap::crc32(data.data() + n / 3, n - n / 3, mcap::crc32(data.data(), n / 3)), ~c) << n << " bytes split";
  }
}

TEST_F(McapWriterTest, RecordsFollowTheSpecLayoutFromMagicToFooter) {
  const Bytes f = read_file(write(3, 1u << 20));
  const Layout l = layout(f);
  using mcap::Op;
  const std::vector<Op> data = {Op::kHeader, Op::kChunk, Op::kMessageIndex, Op::kMessageIndex, Op::kDataEnd};
  EXPECT_EQ(ops(l.data), data);
  const std::vector<Op> summary = {Op::kSchema, Op::kChannel, Op::kChannel, Op::kStatistics, Op::kChunkIndex};
  EXPECT_EQ(ops(l.summary), summary);
  ASSERT_EQ(l.offsets.size(), 4u);  // one SummaryOffset per group
  for (std::size_t i = 0; i < l.offsets.size(); ++i) {
    Cursor c{l.offsets[i].body.data(), l.offsets[i].body.size()};
    const auto group = static_cast<Op>(c.le(1));
    const uint64_t start = c.le(8);
    const uint64_t length = c.le(8);
    EXPECT_EQ(f[static_cast<std::size_t>(start)], static_cast<uint8_t>(group)) << "group " << i;
    const std::vector<Op> groups = {Op::kSchema, Op::kChannel, Op::kStatistics, Op::kChunkIndex};
    EXPECT_EQ(group, groups[i]);
    EXPECT_LE(start + length, l.summary_offset_start);
  }
  Cursor header{l.data[0].body.data(), l.data[0].body.size()};
  EXPECT_EQ(header.str(), "") << "profile";
  EXPECT_EQ(header.str(), "trocar log export") << "library";

  Cursor ch{l.summary[1].body.data(), l.summary[1].body.size()};
  EXPECT_EQ(ch.le(2), 1u) << "channel id";
  EXPECT_EQ(ch.le(2), 1u) << "schema id";
  EXPECT_EQ(ch.str(), "A");
  EXPECT_EQ(ch.str(), "json");
  EXPECT_EQ(ch.le(4), 0u) << "empty metadata map";

  Cursor st{l.summary[3].body.data(), l.summary[3].body.size()};
  EXPECT_EQ(st.le(8), 3u) << "message_count";
  EXPECT_EQ(st.le(2), 1u) << "schema_count";
  EXPECT_EQ(st.le(4), 2u) << "channel_count";
  EXPECT_EQ(st.le(4), 0u);
  EXPECT_EQ(st.le(4), 0u);
  EXPECT_EQ(st.le(4), 1u) << "chunk_count";
  EXPECT_EQ(st.le(8), 1000u) << "message_start_time";
  EXPECT_EQ(st.le(8), 1020u) << "message_end_time";
  EXPECT_EQ(st.le(4), 20u) << "channel_message_counts byte length";
  EXPECT_EQ(st.le(2), 1u);
  EXPECT_EQ(st.le(8), 2u) << "messages on A";
  EXPECT_EQ(st.le(2), 2u);
  EXPECT_EQ(st.le(8), 1u) << "messages on B";
  EXPECT_EQ(stats_.messages, 3u);
  EXPECT_EQ(stats_.bytes, f.size());
}

TEST_F(McapWriterTest, ChunkDataEndAndSummaryCrcsMatchTheBytes) {
  const Bytes f = read_file(write(5, 1u << 20));
  const Layout l = layout(f);
  const Chunk chunk = parse_chunk(l.data[1]);
  EXPECT_EQ(chunk.compression, "zstd");
  EXPECT_EQ(chunk.crc, mcap::crc32(chunk.records.data(), chunk.records.size()));
  const Record& data_end = l.data.back();
  ASSERT_EQ(data_end.op, mcap::Op::kDataEnd);
  Cursor de{data_end.body.data(), data_end.body.size()};
  EXPECT_EQ(de.le(4), mcap::crc32(f.data(), static_cast<std::size_t>(data_end.offset)));
  const std::size_t footer_crc_at = f.size() - 8 - 4;
  EXPECT_EQ(l.summary_crc,
            mcap::crc32(f.data() + l.summary_start, footer_crc_at - static_cast<std::size_t>(l.summary_start)));
  EXPECT_NE(l.summary_crc, 0u);
}

TEST_F(McapWriterTest, ChunksCloseAtTheirSizeAndEveryIndexPointsAtItsMessage) {
  constexpr std::size_t kChunk = 300;
  const Bytes f = read_file(write(40, kChunk));
  const Layout l = layout(f);
  std::vector<Record> chunk_indexes;
  for (const Record& r : l.summary) {
    if (r.op == mcap::Op::kChunkIndex) chunk_indexes.push_back(r);
  }
  // A Message record is 9 + 22 + 40 = 71 bytes: 5 fit before a chunk reaches 300 bytes.
  ASSERT_GT(chunk_indexes.size(), 5u);
  EXPECT_EQ(chunk_indexes.size(), stats_.chunks);
  uint64_t messages = 0;
  uint64_t previous_end = 0;
  for (std::size_t k = 0; k < chunk_indexes.size(); ++k) {
    Cursor ci{chunk_indexes[k].body.data(), chunk_indexes[k].body.size()};
    const uint64_t start_time = ci.le(8), end_time = ci.le(8), offset = ci.le(8), length = ci.le(8);
    const auto map_bytes = static_cast<std::size_t>(ci.le(4));
    std::vector<std::pair<uint64_t, uint64_t>> index_offsets;
    for (std::size_t i = 0; i < map_bytes / 10; ++i) {
      const uint64_t channel = ci.le(2);
      index_offsets.emplace_back(channel, ci.le(8));
    }
    const uint64_t index_length = ci.le(8);
    EXPECT_EQ(ci.str(), "zstd");
    const uint64_t compressed = ci.le(8), uncompressed = ci.le(8);
    EXPECT_LE(start_time, end_time);
    EXPECT_GE(start_time, previous_end) << "chunks in time order";
    previous_end = end_time;

    const std::vector<Record> at =
        parse_records(f, static_cast<std::size_t>(offset), static_cast<std::size_t>(offset + length));
    ASSERT_EQ(at.size(), 1u);
    ASSERT_EQ(at[0].op, mcap::Op::kChunk);
    const Chunk chunk = parse_chunk(at[0]);
    EXPECT_EQ(chunk.uncompressed_size, uncompressed);
    EXPECT_EQ(chunk.start, start_time);
    EXPECT_EQ(at[0].body.size(), 8 + 8 + 8 + 4 + 4 + 4 + 8 + compressed);
    if (k + 1 < chunk_indexes.size()) {
      EXPECT_GE(uncompressed, kChunk) << "chunk " << k << " closed early";
      EXPECT_LT(uncompressed, kChunk + 71 + 200) << "chunk " << k << " grew past one message over its size";
    }
    const std::vector<Record> indexes = parse_records(f, static_cast<std::size_t>(offset + length),
                                                      static_cast<std::size_t>(offset + length + index_length));
    ASSERT_EQ(indexes.size(), index_offsets.size());
    for (std::size_t i = 0; i < indexes.size(); ++i) {
      EXPECT_EQ(indexes[i].op, mcap::Op::kMessageIndex);
      EXPECT_EQ(indexes[i].offset, index_offsets[i].second);
      Cursor mi{indexes[i].body.data(), indexes[i].body.size()};
      EXPECT_EQ(mi.le(2), index_offsets[i].first);
      const auto entries = static_cast<std::size_t>(mi.le(4)) / 16;
      for (std::size_t e = 0; e < entries; ++e) {
        const uint64_t time = mi.le(8);
        const auto rec = static_cast<std::size_t>(mi.le(8));
        ASSERT_LT(rec, chunk.records.size());
        EXPECT_EQ(chunk.records[rec], static_cast<uint8_t>(mcap::Op::kMessage));
        Cursor m{chunk.records.data(), chunk.records.size(), rec + 9};
        EXPECT_EQ(m.le(2), index_offsets[i].first) << "channel";
        m.le(4);
        EXPECT_EQ(m.le(8), time) << "log time";
        const uint64_t i_msg = (time - 1000) / 10;
        EXPECT_EQ(m.le(8), 2000 + i_msg) << "publish time";
        ++messages;
      }
    }
  }
  EXPECT_EQ(messages, 40u);
}

TEST_F(McapWriterTest, UncompressedChunksAreStoredAsTheyAre) {
  const Bytes f = read_file(write(4, 1u << 20, false));
  const Chunk chunk = parse_chunk(layout(f).data[1]);
  EXPECT_EQ(chunk.compression, "");
  EXPECT_EQ(chunk.crc, mcap::crc32(chunk.records.data(), chunk.records.size()));
}

TEST_F(McapWriterTest, AnEmptyLogExportsAValidFileWithNoChunks) {
  const fs::path log = dir_ / "empty.lcm";
  std::ofstream(log).close();
  log::McapExportOptions options;
  options.out_file = (dir_ / "empty.mcap").string();
  const log::McapExportResult r = log::export_mcap(log.string(), options);
  EXPECT_EQ(r.messages, 0);
  EXPECT_EQ(r.chunks, 0u);
  const Layout l = layout(read_file(options.out_file));
  const std::vector<mcap::Op> data = {mcap::Op::kHeader, mcap::Op::kDataEnd};
  EXPECT_EQ(ops(l.data), data);
  const std::vector<mcap::Op> summary = {mcap::Op::kStatistics};
  EXPECT_EQ(ops(l.summary), summary);
  EXPECT_EQ(l.offsets.size(), 1u);
}

TEST_F(McapWriterTest, ABadOutputPathThrowsNamingItAndLeavesNoFile) {
  const std::string bad = (dir_ / "no_such_dir" / "out.mcap").string();
  try {
    mcap::Writer w(bad);
    FAIL() << "no error for " << bad;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("No such file or directory"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(dir_ / "no_such_dir"));
  // A writer given up half-way (an exception in the export) removes its temporary file.
  const std::string good = (dir_ / "given_up.mcap").string();
  {
    mcap::Writer w(good);
    w.add_channel(w.add_schema("s", "jsonschema", "{}"), "A", "json");
    w.add_message(1, 0, 1, 1, "{}", 2);
    EXPECT_TRUE(fs::exists(w.temp_path()));
  }
  EXPECT_TRUE(fs::is_empty(dir_)) << "left behind: " << fs::directory_iterator(dir_)->path();
  log::McapExportOptions options;
  options.out_file = bad;
  const fs::path log = dir_ / "empty.lcm";
  std::ofstream(log).close();
  EXPECT_THROW(log::export_mcap(log.string(), options), Error);
  EXPECT_THROW(log::export_mcap((dir_ / "missing.lcm").string(), {good, 1u << 20, {}}), Error);
  EXPECT_FALSE(fs::exists(good));
}

TEST_F(McapWriterTest, UnknownAndUndecodableEventsAreCountedAndLeftOut) {
  joint_state_t js{};
  js.utime = 1766035200000000;
  js.num_joints = 2;
  js.names = {"a", "b"};
  js.positions = {0.5, -0.25};
  js.velocities = {0.0, 1.0};
  js.auth.writer = 7;
  Bytes encoded(static_cast<std::size_t>(js.getEncodedSize()));
  ASSERT_GT(js.encode(encoded.data(), 0, static_cast<int>(encoded.size())), 0);
  const uint8_t unknown[16] = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  Bytes log_bytes;
  log::append_event(log_bytes, 0, 1000, "TROCAR_JOINT_STATE", encoded.data(), static_cast<uint32_t>(encoded.size()));
  log::append_event(log_bytes, 1, 1001, "OTHER", unknown, sizeof unknown);
  log::append_event(log_bytes, 2, 1002, "TROCAR_JOINT_STATE", encoded.data(), 20);  // cut short
  log::append_event(log_bytes, 3, 1003, "TROCAR_JOINT_STATE", encoded.data(), static_cast<uint32_t>(encoded.size()));
  const fs::path log_path = dir_ / "mixed.lcm";
  std::ofstream(log_path, std::ios::binary)
      .write(reinterpret_cast<const char*>(log_bytes.data()), static_cast<std::streamsize>(log_bytes.size()));
  log::McapExportOptions options;
  options.out_file = (dir_ / "mixed.mcap").string();
  const log::McapExportResult r = log::export_mcap(log_path.string(), options);
  EXPECT_EQ(r.events, 4);
  EXPECT_EQ(r.messages, 2);
  EXPECT_EQ(r.unknown_type_events, 1);
  EXPECT_EQ(r.unknown_channels, std::vector<std::string>{"OTHER"});
  ASSERT_EQ(r.channels.size(), 1u);
  EXPECT_EQ(r.channels[0].channel, "TROCAR_JOINT_STATE");
  EXPECT_EQ(r.channels[0].messages, 2);
  EXPECT_EQ(r.channels[0].decode_errors, 1);

  const Layout l = layout(read_file(options.out_file));
  const Chunk chunk = parse_chunk(l.data[1]);
  std::string expected_json;
  log::append_message_json(js, expected_json);
  const std::vector<Record> records = parse_records(chunk.records, 0, chunk.records.size());
  std::vector<uint64_t> times;
  for (const Record& rec : records) {
    if (rec.op == mcap::Op::kSchema) {
      Cursor c{rec.body.data(), rec.body.size()};
      c.le(2);
      EXPECT_EQ(c.str(), "trocar.joint_state_t");
      EXPECT_EQ(c.str(), "jsonschema");
      EXPECT_EQ(c.str(), log::mcap_json_schema(log::type_id_of<joint_state_t>()));
    }
    if (rec.op != mcap::Op::kMessage) continue;
    Cursor c{rec.body.data(), rec.body.size()};
    c.le(2);
    c.le(4);
    times.push_back(c.le(8));
    EXPECT_EQ(c.le(8), 1766035200000000000u) << "publish time = the message's utime [ns]";
    EXPECT_EQ(std::string(rec.body.begin() + 22, rec.body.end()), expected_json);
  }
  EXPECT_EQ(times, (std::vector<uint64_t>{1000000, 1003000})) << "log time = lcm-logger's [ns]";
}

// Field names of `type` (e.g. joint_state_t) in declaration order, from lcmtypes/<type>.lcm.
std::vector<std::string> lcm_fields(const std::string& type) {
  std::ifstream in(std::string(TROCAR_SOURCE_DIR) + "/lcmtypes/" + type + ".lcm");
  EXPECT_TRUE(in) << type;
  const std::regex field(R"(^\s*(?!const\b)[A-Za-z_][A-Za-z0-9_]*\s+([A-Za-z_][A-Za-z0-9_]*)\s*(\[[^\]]*\])?\s*;)");
  std::vector<std::string> names;
  bool in_struct = false;  // after the struct's "{": not `package trocar;`
  for (std::string line; std::getline(in, line);) {
    in_struct = in_struct || line.find('{') != std::string::npos;
    std::smatch m;
    if (in_struct && std::regex_search(line, m, field)) names.push_back(m[1]);
  }
  return names;
}

TEST(McapJson, EverySchemaHasEveryFieldOfItsLcmFileInOrder) {
  for (log::TypeId id = 0; id < log::kNumTypes; ++id) {
    const std::string name = log::type_name(id);
    const auto schema = nlohmann::ordered_json::parse(log::mcap_json_schema(id));
    EXPECT_EQ(schema["title"], "trocar." + name);
    EXPECT_EQ(log::mcap_schema_name(id), "trocar." + name);
    std::vector<std::string> keys;
    for (const auto& [key, value] : schema["properties"].items()) keys.push_back(key);
    EXPECT_EQ(keys, lcm_fields(name)) << name;
    EXPECT_GE(keys.size(), 4u) << name;
  }
  EXPECT_THROW(log::mcap_json_schema(log::kUnknownType), Error);
}

TEST(McapJson, AMessageReadsBackExactlyWithItsAuthBlock) {
  joint_state_t m{};
  m.utime = 1766035200123456;
  m.seq = -3;
  m.command_seq = std::numeric_limits<int64_t>::max();
  m.num_joints = 3;
  m.names = {"j\"1\\", "tab\there", "\xc3\xa9"};
  m.positions = {0.1, -1e-300, 1.0 / 3.0};
  m.velocities = {std::nan(""), 2.5, -0.0};
  m.auth.writer = -8070450532247928832;  // beyond 2^53: a JSON reader must keep int64s
  m.auth.counter = 42;
  for (int i = 0; i < 32; ++i) m.auth.mac[i] = static_cast<uint8_t>(255 - i);
  std::string text;
  log::append_message_json(m, text);
  const auto j = nlohmann::json::parse(text);
  EXPECT_EQ(j["utime"].get<int64_t>(), m.utime);
  EXPECT_EQ(j["seq"].get<int64_t>(), -3);
  EXPECT_EQ(j["command_seq"].get<int64_t>(), m.command_seq);
  EXPECT_EQ(j["names"].get<std::vector<std::string>>(), m.names);
  EXPECT_EQ(j["positions"][0].get<double>(), 0.1);
  EXPECT_EQ(j["positions"][1].get<double>(), -1e-300);
  EXPECT_EQ(j["positions"][2].get<double>(), 1.0 / 3.0);
  EXPECT_TRUE(j["velocities"][0].is_null()) << "NaN has no JSON form";
  EXPECT_EQ(j["velocities"][2].get<double>(), 0.0);
  EXPECT_EQ(j["auth"]["writer"].get<int64_t>(), m.auth.writer);
  EXPECT_EQ(j["auth"]["counter"].get<int64_t>(), 42);
  ASSERT_EQ(j["auth"]["mac"].size(), 32u);
  EXPECT_EQ(j["auth"]["mac"][0].get<int>(), 255);
  EXPECT_EQ(j["auth"]["mac"][31].get<int>(), 224);
}
