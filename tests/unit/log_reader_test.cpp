// LogReader, analyze_log and export_csv on synthetic logs: written with LCM's own lcm::LogFile
// (exact round trip) and with append_event (damage placed byte-exactly).

#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/log_export.hpp"
#include "trocar/log_info.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"

namespace fs = std::filesystem;
using namespace trocar;

namespace {

constexpr int64_t kT0 = 1'700'000'000'000'000;  // [us]

fs::path temp_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("trocar_log_test_" + std::to_string(::getpid())) / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

template <typename T>
std::vector<uint8_t> encode(const T& msg) {
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  return bytes;
}

joint_state_t state(int64_t seq, int joints = 3) {
  joint_state_t m{};
  m.utime = kT0 + seq * 10'000;
  m.seq = seq;
  m.command_seq = seq - 1;
  m.num_joints = joints;
  for (int j = 0; j < joints; ++j) {
    m.names.push_back(std::string(1, 'j').append(std::to_string(j + 1)));
    m.positions.push_back(0.1 * j + 1e-3 * static_cast<double>(seq));
    m.velocities.push_back(-0.5 * j);
  }
  return m;
}

heartbeat_t heartbeat(int64_t seq) {
  heartbeat_t m{};
  m.utime = kT0 + seq * 500'000;
  m.seq = seq;
  m.service = "arm_sim";
  m.pid = 42;
  m.state = "running; note=\"quoted\", comma";
  m.period = 0.5;
  return m;
}

struct Event {
  std::string channel;
  int64_t utime;
  std::vector<uint8_t> data;
};

// 100 joint states at 100 Hz and 3 heartbeats, in time order.
std::vector<Event> sample_events() {
  std::vector<Event> events;
  for (int64_t i = 0; i < 100; ++i) {
    events.push_back({"TROCAR_JOINT_STATE", kT0 + i * 10'000, encode(state(i))});
    if (i % 40 == 0) events.push_back({"TROCAR_HEARTBEAT", kT0 + i * 10'000 + 1, encode(heartbeat(i / 40))});
  }
  return events;
}

std::vector<uint8_t> serialise(const std::vector<Event>& events, std::vector<std::size_t>* offsets = nullptr) {
  std::vector<uint8_t> out;
  for (std::size_t i = 0; i < events.size(); ++i) {
    if (offsets) offsets->push_back(out.size());
    log::append_event(out, static_cast<int64_t>(i), events[i].utime, events[i].channel, events[i].data.data(),
                      static_cast<uint32_t>(events[i].data.size()));
  }
  return out;
}

void write_file(const fs::path& path, const std::vector<uint8_t>& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

// Writes `bytes` as <dir>/<file> and exports it into <dir>/csv with the default options.
log::ExportResult export_bytes(const fs::path& dir, const std::string& file, const std::vector<uint8_t>& bytes) {
  write_file(dir / file, bytes);
  log::ExportOptions options;
  options.out_dir = (dir / "csv").string();
  return log::export_csv((dir / file).string(), options);
}

std::vector<log::LogEvent> read_all(const fs::path& path, std::vector<std::vector<uint8_t>>* payloads,
                                    std::vector<log::LogDamage>* damage, log::LogReaderOptions options = {}) {
  log::LogReader reader(path.string(), options);
  std::vector<log::LogEvent> events;
  log::LogEvent ev;
  while (reader.next(ev)) {
    events.push_back(ev);
    if (payloads) payloads->emplace_back(ev.data, ev.data + ev.size);
  }
  if (damage) *damage = reader.damage();
  return events;
}

std::vector<std::vector<std::string>> read_csv(const fs::path& path) {
  // RFC 4180 subset: quoted fields with "" escapes, no newlines inside quotes (trocar writes none).
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::string cell;
    bool quoted = false;
    for (std::size_t i = 0; i < line.size(); ++i) {
      const char c = line[i];
      if (quoted) {
        if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
          cell += '"';
          ++i;
        } else if (c == '"') {
          quoted = false;
        } else {
          cell += c;
        }
      } else if (c == '"') {
        quoted = true;
      } else if (c == ',') {
        cells.push_back(cell);
        cell.clear();
      } else {
        cell += c;
      }
    }
    cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

}  // namespace

TEST(LogReader, ReadsBackExactlyWhatLcmLogFileWrote) {
  const fs::path dir = temp_dir("roundtrip");
  const fs::path path = dir / "a.lcm";
  const std::vector<Event> events = sample_events();
  {
    lcm::LogFile file(path.string(), "w");
    ASSERT_TRUE(file.good());
    for (const Event& e : events) {
      lcm::LogEvent ev{};
      ev.timestamp = e.utime;
      ev.channel = e.channel;
      ev.datalen = static_cast<int32_t>(e.data.size());
      ev.data = const_cast<uint8_t*>(e.data.data());
      ASSERT_EQ(file.writeEvent(&ev), 0);
    }
  }
  std::vector<std::vector<uint8_t>> payloads;
  std::vector<log::LogDamage> damage;
  // A small buffer makes events straddle refills.
  log::LogReaderOptions options;
  options.buffer_size = 100;
  const auto read = read_all(path, &payloads, &damage, options);
  ASSERT_EQ(read.size(), events.size());
  EXPECT_TRUE(damage.empty());
  for (std::size_t i = 0; i < events.size(); ++i) {
    EXPECT_EQ(read[i].index, static_cast<int64_t>(i));
    EXPECT_EQ(read[i].event_number, static_cast<int64_t>(i));
    EXPECT_EQ(read[i].utime, events[i].utime);
    EXPECT_EQ(payloads[i], events[i].data) << "event " << i;
  }
  // And lcm::LogFile reads what append_event wrote.
  const fs::path mine = dir / "b.lcm";
  write_file(mine, serialise(events));
  lcm::LogFile file(mine.string(), "r");
  std::size_t n = 0;
  while (const lcm::LogEvent* ev = file.readNextEvent()) {
    ASSERT_LT(n, events.size());
    EXPECT_EQ(ev->channel, events[n].channel);
    EXPECT_EQ(std::vector<uint8_t>(static_cast<uint8_t*>(ev->data), static_cast<uint8_t*>(ev->data) + ev->datalen),
              events[n].data);
    ++n;
  }
  EXPECT_EQ(n, events.size());
}

TEST(LogReader, ZeroLengthFileHasNoEventsAndNoDamage) {
  const fs::path path = temp_dir("empty") / "empty.lcm";
  write_file(path, {});
  std::vector<log::LogDamage> damage;
  EXPECT_TRUE(read_all(path, nullptr, &damage).empty());
  EXPECT_TRUE(damage.empty());
  const log::LogInfo info = log::analyze_log(path.string());
  EXPECT_EQ(info.events, 0);
  EXPECT_EQ(info.duration_s(), 0.0);
}

TEST(LogReader, MissingFileThrowsNamingThePath) {
  try {
    log::LogReader reader("/nonexistent/x.lcm");
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/x.lcm"), std::string::npos);
  }
}

TEST(LogReader, TruncatedTailKeepsEveryCompleteEventAndNamesTheOffset) {
  const std::vector<Event> events = sample_events();
  std::vector<std::size_t> offsets;
  std::vector<uint8_t> bytes = serialise(events, &offsets);
  const std::size_t last = offsets.back();
  for (std::size_t cut : {last + 10, last + 40}) {  // inside the header, inside the data
    const fs::path path = temp_dir("truncated" + std::to_string(cut)) / "t.lcm";
    write_file(path, std::vector<uint8_t>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(cut)));
    std::vector<log::LogDamage> damage;
    const auto read = read_all(path, nullptr, &damage);
    EXPECT_EQ(read.size(), events.size() - 1);
    ASSERT_EQ(damage.size(), 1u);
    EXPECT_EQ(damage[0].offset, last);
    EXPECT_EQ(damage[0].event_index, static_cast<int64_t>(events.size() - 1));
    EXPECT_EQ(damage[0].resume_offset, cut);
    const std::string text = damage[0].describe();
    EXPECT_NE(text.find("byte offset " + std::to_string(last)), std::string::npos) << text;
    EXPECT_NE(text.find("event index " + std::to_string(events.size() - 1)), std::string::npos) << text;
  }
}

TEST(LogReader, FlippedSyncWordLosesOnlyThatEvent) {
  const std::vector<Event> events = sample_events();
  std::vector<std::size_t> offsets;
  std::vector<uint8_t> bytes = serialise(events, &offsets);
  const std::size_t k = 50;
  bytes[offsets[k]] ^= 0xFF;
  const fs::path path = temp_dir("sync") / "s.lcm";
  write_file(path, bytes);
  std::vector<std::vector<uint8_t>> payloads;
  std::vector<log::LogDamage> damage;
  const auto read = read_all(path, &payloads, &damage);
  ASSERT_EQ(read.size(), events.size() - 1);
  ASSERT_EQ(damage.size(), 1u);
  EXPECT_EQ(damage[0].offset, offsets[k]);
  EXPECT_EQ(damage[0].resume_offset, offsets[k + 1]);
  EXPECT_EQ(damage[0].event_index, static_cast<int64_t>(k));
  EXPECT_NE(damage[0].what.find("sync word 0x12A1DA01"), std::string::npos) << damage[0].what;
  for (std::size_t i = 0; i < read.size(); ++i) {
    const std::size_t original = i < k ? i : i + 1;
    EXPECT_EQ(payloads[i], events[original].data) << "event " << i;
    EXPECT_EQ(read[i].offset, offsets[original]);
  }
}

TEST(LogReader, GarbageDataLengthResumesAtTheNextHeader) {
  const std::vector<Event> events = sample_events();
  std::vector<std::size_t> offsets;
  const std::vector<uint8_t> clean = serialise(events, &offsets);
  const std::size_t k = 20;
  // Impossible (negative, beyond the limit), and plausible but running past the next events.
  for (uint32_t length : {0xFFFFFFF0u, 0x7FFFFFFFu, 5000u}) {
    std::vector<uint8_t> bytes = clean;
    for (int b = 0; b < 4; ++b) bytes[offsets[k] + 24 + b] = static_cast<uint8_t>(length >> (24 - 8 * b));
    const fs::path path = temp_dir("length" + std::to_string(length)) / "l.lcm";
    write_file(path, bytes);
    std::vector<std::vector<uint8_t>> payloads;
    std::vector<log::LogDamage> damage;
    const auto read = read_all(path, &payloads, &damage);
    ASSERT_EQ(read.size(), events.size() - 1) << "length " << length;
    ASSERT_EQ(damage.size(), 1u);
    EXPECT_EQ(damage[0].offset, offsets[k]);
    EXPECT_EQ(damage[0].resume_offset, offsets[k + 1]);
    EXPECT_NE(damage[0].what.find("data length"), std::string::npos) << damage[0].what;
    EXPECT_EQ(payloads[k], events[k + 1].data);
    EXPECT_EQ(payloads.back(), events.back().data);
  }
}

TEST(LogReader, GarbageBetweenEventsIsSkipped) {
  const std::vector<Event> events = sample_events();
  std::vector<std::size_t> offsets;
  std::vector<uint8_t> bytes = serialise(events, &offsets);
  const std::vector<uint8_t> junk(777, 0xED);  // many false sync starts
  bytes.insert(bytes.begin() + static_cast<std::ptrdiff_t>(offsets[10]), junk.begin(), junk.end());
  const fs::path path = temp_dir("junk") / "j.lcm";
  write_file(path, bytes);
  std::vector<log::LogDamage> damage;
  log::LogReaderOptions options;
  options.buffer_size = 256;
  const auto read = read_all(path, nullptr, &damage, options);
  EXPECT_EQ(read.size(), events.size());
  ASSERT_EQ(damage.size(), 1u);
  EXPECT_EQ(damage[0].offset, offsets[10]);
  EXPECT_EQ(damage[0].resume_offset, offsets[10] + junk.size());
}

TEST(LogTypes, FindsEveryTypeByFingerprintAndRejectsHugeLengthsBeforeDecode) {
  const auto bytes = encode(state(7));
  EXPECT_EQ(log::find_type(bytes.data(), bytes.size()), log::type_id_of<joint_state_t>());
  EXPECT_STREQ(log::type_name(log::type_id_of<joint_state_t>()), "joint_state_t");
  for (log::TypeId id = 0; id < log::kNumTypes; ++id) {
    uint8_t fp[8];
    const uint64_t h = static_cast<uint64_t>(log::type_hash(id));
    for (int i = 0; i < 8; ++i) fp[i] = static_cast<uint8_t>(h >> (56 - 8 * i));
    EXPECT_EQ(log::find_type(fp, 8), id);
  }
  std::vector<uint8_t> bad = bytes;
  bad[8 + 32] = 0x7F;  // num_joints = 0x7F000003 (after utime, seq, command_seq, command_writer)
  joint_state_t msg{};
  std::string why;
  EXPECT_EQ(log::decode_checked(bad.data(), bad.size(), msg, &why), log::DecodeError::kBadLength);
  EXPECT_NE(why.find("num_joints"), std::string::npos) << why;
  EXPECT_EQ(log::decode_checked(bytes.data(), bytes.size() - 3, msg, &why), log::DecodeError::kUndecodable);
}

TEST(LogInfo, CountsRatesGapsSeqGapsDecodeErrorsAndDamage) {
  std::vector<Event> events;
  for (int64_t i = 0; i < 200; ++i) {
    if (i == 120 || i == 121 || i == 122) continue;  // 3 seq missing, a 40 ms gap
    events.push_back({"TROCAR_JOINT_STATE", kT0 + i * 10'000, encode(state(i))});
  }
  std::vector<uint8_t> broken = encode(state(500));
  broken[8 + 32] = 0x40;  // huge num_joints
  events.push_back({"TROCAR_JOINT_STATE", kT0 + 200 * 10'000, broken});
  events.push_back({"OTHER_TYPE", kT0 + 1, std::vector<uint8_t>(20, 0x11)});
  std::vector<std::size_t> offsets;
  std::vector<uint8_t> bytes = serialise(events, &offsets);
  bytes[offsets[50] + 1] ^= 0x01;  // damage
  const fs::path path = temp_dir("info") / "i.lcm";
  write_file(path, bytes);
  const log::LogInfo info = log::analyze_log(path.string());
  EXPECT_EQ(info.events, static_cast<int64_t>(events.size()) - 1);
  const log::ChannelInfo* c = info.find("TROCAR_JOINT_STATE");
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->type, log::type_id_of<joint_state_t>());
  EXPECT_EQ(c->count, 196 + 1);  // 197 good minus the damaged one, plus the undecodable one
  EXPECT_NEAR(c->max_gap_s, 0.040, 1e-9);
  EXPECT_NEAR(c->max_gap_end_s, 1.23, 1e-9);
  EXPECT_EQ(c->seq_gaps, 2);  // the damaged 50 and 120..122; the undecodable one has no seq
  EXPECT_EQ(c->seq_missing, 1 + 3);
  EXPECT_EQ(c->decode_errors, 1);
  EXPECT_NE(c->first_decode_error.find("bad_length"), std::string::npos) << c->first_decode_error;
  EXPECT_NEAR(c->rate_hz(), static_cast<double>(c->count - 1) / 2.0, 1e-9);
  EXPECT_EQ(info.unknown_type_events, 1);
  EXPECT_EQ(info.damage_count, 1);
  ASSERT_EQ(info.damage.size(), 1u);
  EXPECT_EQ(info.damage[0].offset, offsets[50]);
  std::ostringstream text;
  log::print_info(info, text);
  EXPECT_NE(text.str().find("damage at byte offset " + std::to_string(offsets[50])), std::string::npos) << text.str();
  EXPECT_NE(log::info_json(info).find("\"seq_missing\": 4"), std::string::npos);
}

TEST(LogExport, WritesOneCsvPerChannelWithExactValuesAndExportsPastDamage) {
  const std::vector<Event> events = sample_events();
  std::vector<std::size_t> offsets;
  std::vector<uint8_t> bytes = serialise(events, &offsets);
  bytes[offsets[30]] = 0;  // damage one joint state in the middle
  const fs::path dir = temp_dir("export");
  const log::ExportResult result = export_bytes(dir, "e.lcm", bytes);
  EXPECT_EQ(result.passes, 1);
  EXPECT_EQ(result.damage_count, 1);
  ASSERT_EQ(result.channels.size(), 2u);
  const auto rows = read_csv(dir / "csv" / "TROCAR_JOINT_STATE.csv");
  ASSERT_EQ(rows.size(), 1u + 99u);  // header + 100 states - 1 damaged
  const std::vector<std::string> header = {"time_s",      "log_utime",    "utime",        "seq",
                                           "command_seq", "command_writer", "num_joints", "names_0",
                                           "names_1",     "names_2",      "positions_0",  "positions_1",
                                           "positions_2", "velocities_0", "velocities_1", "velocities_2",
                                           "auth_writer", "auth_counter"};
  EXPECT_EQ(rows[0], header);
  // Row of seq 77: every value reads back to the same double.
  const joint_state_t expected = state(77);
  const auto& row = *std::find_if(rows.begin() + 1, rows.end(), [](const auto& r) { return r[3] == "77"; });
  ASSERT_EQ(row.size(), header.size());
  EXPECT_EQ(std::stod(row[0]), static_cast<double>(expected.utime - kT0) / 1e6);
  EXPECT_EQ(std::stoll(row[1]), expected.utime);
  EXPECT_EQ(row[7], "j1");
  for (int j = 0; j < 3; ++j) {
    EXPECT_EQ(std::stod(row[10 + static_cast<std::size_t>(j)]), expected.positions[static_cast<std::size_t>(j)]);
    EXPECT_EQ(std::stod(row[13 + static_cast<std::size_t>(j)]), expected.velocities[static_cast<std::size_t>(j)]);
  }
  const auto beats = read_csv(dir / "csv" / "TROCAR_HEARTBEAT.csv");
  ASSERT_EQ(beats.size(), 4u);
  EXPECT_EQ(beats[1][6], heartbeat(0).state);  // quotes and commas survive
}

TEST(LogExport, ArraysThatGrowLaterGetColumnsForTheLongestInASecondPass) {
  std::vector<Event> events;
  for (int64_t i = 0; i < 10; ++i) {
    events.push_back({"TROCAR_JOINT_STATE", kT0 + i * 10'000, encode(state(i, i < 5 ? 2 : 4))});
  }
  const fs::path dir = temp_dir("grow");
  const log::ExportResult result = export_bytes(dir, "g.lcm", serialise(events));
  EXPECT_EQ(result.passes, 2);
  const auto rows = read_csv(dir / "csv" / "TROCAR_JOINT_STATE.csv");
  ASSERT_EQ(rows.size(), 11u);
  EXPECT_EQ(rows[0].size(), 9u + 3u * 4u);  // 7 before the arrays, auth_writer and auth_counter after
  EXPECT_EQ(rows[1].size(), rows[0].size());
  EXPECT_EQ(rows[1][8], "j2");
  EXPECT_EQ(rows[1][9], "");  // 2 joints: the 3rd and 4th name cells are empty
  EXPECT_EQ(rows[10][10], "j4");
  EXPECT_EQ(result.channels[0].columns, 21);
}

TEST(LogExport, ChannelsWithTheSameFileNameKeepTheirOwnFilesInTheSecondPass) {
  // "A_B" and "A B" both sanitise to A_B.csv; the second gets A_B_.csv, in both passes.
  std::vector<Event> events;
  for (int64_t i = 0; i < 6; ++i) {
    events.push_back({"A_B", kT0 + i * 10'000, encode(state(i, 2))});
    events.push_back({"A B", kT0 + i * 10'000 + 5'000, encode(state(i, i < 3 ? 2 : 3))});  // grows: 2nd pass
  }
  const fs::path dir = temp_dir("same_name");
  const log::ExportResult result = export_bytes(dir, "s.lcm", serialise(events));
  EXPECT_EQ(result.passes, 2);
  const auto narrow = read_csv(dir / "csv" / "A_B.csv");
  const auto wide = read_csv(dir / "csv" / "A_B_.csv");
  ASSERT_EQ(narrow.size(), 7u);
  ASSERT_EQ(wide.size(), 7u);
  EXPECT_EQ(narrow[0].size(), 9u + 3u * 2u);  // A_B never grew
  EXPECT_EQ(wide[0].size(), 9u + 3u * 3u);    // A B did: rewritten in its own file
  for (const log::ExportedChannel& c : result.channels) {
    EXPECT_EQ(fs::path(c.file).filename().string(), c.channel == "A_B" ? "A_B.csv" : "A_B_.csv") << c.channel;
  }
}

TEST(LogExport, ChannelsBeyondTheLimitAreCountedNotOpened) {
  std::vector<Event> events;
  const int channels = static_cast<int>(log::kMaxExportChannels) + 10;
  for (int i = 0; i < channels; ++i) {
    events.push_back({"CH" + std::to_string(i), kT0 + i * 1'000, encode(state(i, 2))});
  }
  const fs::path dir = temp_dir("many");
  const log::ExportResult result = export_bytes(dir, "m.lcm", serialise(events));
  EXPECT_EQ(result.channels.size(), log::kMaxExportChannels);
  EXPECT_EQ(result.overflow_events, 10);
  const log::LogInfo info = log::analyze_log((dir / "m.lcm").string());
  EXPECT_EQ(info.channels.size(), static_cast<std::size_t>(channels));  // info lists up to 4096
  EXPECT_EQ(info.overflow_events, 0);
}
