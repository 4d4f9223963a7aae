// `trocar log export --format mcap` on a real lcm-logger recording of trocar-arm-sim and
// trocar-distance-monitor, read back by @mcap/core under node (tools/logtools/mcap_check/
// read_back.mjs): every message, its channel, log time and every field equal to the recording as
// trocar's own log reader decodes it.

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "process.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"

namespace fs = std::filesystem;
using namespace trocar;
using namespace trocar::integration;
using Json = nlohmann::json;

namespace {

// The recording's message as JSON, built here with nlohmann from the decoded message (not with
// the export's own writer), so the comparison checks the export's encoding too.
struct ExpectedJson {
  Json& out;
  template <typename X>
  void value(const char* name, const X& x) {
    if constexpr (std::is_same_v<X, bool> || std::is_floating_point_v<X>) {
      out[name] = x;
    } else {
      out[name] = static_cast<int64_t>(x);
    }
  }
  void text(const char* name, const std::string& s) { out[name] = s; }
  void fixed(const char* name, const double* p, int n) { out[name] = std::vector<double>(p, p + n); }
  template <typename X>
  void list(const char* name, const std::vector<X>& v) {
    out[name] = v;
  }
  template <typename A>
  void auth(const char* name, const A& a) {
    out[name] = {{"writer", a.writer}, {"counter", a.counter}, {"mac", std::vector<int>(a.mac, a.mac + sizeof a.mac)}};
  }
};

struct Expected {
  int64_t log_time_ns;
  int64_t publish_time_ns;
  std::string schema;
  Json message;
};

// Every decodable trocar message of `log`, per channel in recording order.
std::map<std::string, std::vector<Expected>> decode_recording(const std::string& log) {
  std::map<std::string, std::vector<Expected>> out;
  log::LogReader reader(log);
  log::TypeList messages;
  log::LogEvent ev;
  while (reader.next(ev)) {
    log::with_type(log::find_type(ev.data, ev.size), [&]<typename T>(std::type_identity<T>) {
      T& msg = std::get<T>(messages);
      if (log::decode_checked(ev.data, ev.size, msg) != log::DecodeError::kNone) return;
      Json j = Json::object();
      ExpectedJson v{j};
      log::fields(msg, v);
      out[std::string(ev.channel)].push_back({ev.utime * 1000, (msg.utime > 0 ? msg.utime : ev.utime) * 1000,
                                              std::string("trocar.") + T::getTypeName(), std::move(j)});
    });
  }
  return out;
}

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (int i = 0; i < 5; ++i) {  // five tab-separated columns, then the JSON (which has no tabs)
    const std::size_t end = line.find(sep, start);
    if (end == std::string::npos) break;
    parts.push_back(line.substr(start, end - start));
    start = end + 1;
  }
  parts.push_back(line.substr(start));
  return parts;
}

}  // namespace

TEST(McapExport, ARealRecordingReadBackByMcapCoreHasEveryMessageEqual) {
  const std::string node = TROCAR_NODE;
  const fs::path check = fs::path(TROCAR_SOURCE_DIR) / "tools/logtools/mcap_check";
  if (!fs::exists(node)) GTEST_SKIP() << "node not found (apt-get install nodejs): cannot run @mcap/core";
  if (!fs::exists(check / "node_modules/@mcap/core") || !fs::exists(check / "node_modules/fzstd")) {
    GTEST_SKIP() << "no " << (check / "node_modules/@mcap/core") << ": run `npm ci` in " << check
                 << " (scripts/setup.sh)";
  }
  const std::string url = udpm_url(unique_port());
  const fs::path dir = fs::temp_directory_path() / ("trocar_mcap_integration_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path log_path = dir / "run.lcm";
  const std::string logs = TROCAR_TEST_LOG_DIR;
  {
    ChildProcess logger(TROCAR_LCM_LOGGER, {"-q", "--lcm-url=" + url, log_path.string()}, logs + "/mcap_logger.log");
    ChildProcess sim(TROCAR_ARM_SIM_EXE, {"--lcm-url", url}, logs + "/mcap_arm_sim.log");
    ChildProcess monitor(TROCAR_DISTANCE_MONITOR_EXE, {"--lcm-url", url}, logs + "/mcap_distance_monitor.log");
    // Joint states (100 Hz), clearances and heartbeats: ~40 kB is about 1.5 s of them. At most 20 s.
    const double deadline = monotonic_s() + 20.0;
    while (monotonic_s() < deadline && (!fs::exists(log_path) || fs::file_size(log_path) < 40'000)) {
      ASSERT_TRUE(sim.running()) << sim.log();
      ASSERT_TRUE(monitor.running()) << monitor.log();
      ASSERT_TRUE(logger.running()) << logger.log();
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    EXPECT_TRUE(monitor.stop(SIGTERM, 5.0).exited);
    EXPECT_TRUE(sim.stop(SIGTERM, 5.0).exited);
    logger.stop(SIGINT, 5.0);
  }
  const std::map<std::string, std::vector<Expected>> expected = decode_recording(log_path.string());
  for (const char* channel : {"TROCAR_JOINT_STATE", "TROCAR_CLEARANCE", "TROCAR_HEARTBEAT"}) {
    ASSERT_TRUE(expected.count(channel)) << "the recording has no " << channel;
  }

  // The command as a user runs it.
  const fs::path mcap = dir / "run.mcap";
  ChildProcess exporter(TROCAR_EXE, {"log", "export", log_path.string(), "--format", "mcap", "--out", mcap.string()},
                        logs + "/mcap_export.log");
  const ExitStatus exported = exporter.wait(30.0);
  ASSERT_TRUE(exported.exited && exported.code == 0) << exporter.log();
  EXPECT_NE(exporter.log().find("TROCAR_JOINT_STATE: " + std::to_string(expected.at("TROCAR_JOINT_STATE").size()) +
                                " messages (joint_state_t)"),
            std::string::npos)
      << exporter.log();
  for (const auto& entry : fs::directory_iterator(dir)) {
    EXPECT_EQ(entry.path().string().find(".tmp-"), std::string::npos) << "left behind: " << entry.path();
  }

  const fs::path out_path = dir / "read_back.out";
  ChildProcess reader(node, {(check / "read_back.mjs").string(), mcap.string()}, out_path.string());
  const ExitStatus read = reader.wait(30.0);
  ASSERT_TRUE(read.exited && read.code == 0) << reader.log().substr(0, 4000);

  std::vector<std::string> lines;
  {
    std::ifstream in(out_path);
    for (std::string line; std::getline(in, line);) lines.push_back(std::move(line));
  }
  std::size_t total = 0;
  Json summary;
  std::map<std::string, std::vector<std::vector<std::string>>> got;  // per topic, by sequence
  for (const std::string& line : lines) {
    if (line.rfind("#summary ", 0) == 0) {
      summary = Json::parse(line.substr(9));
      continue;
    }
    std::vector<std::string> cols = split(line, '\t');
    ASSERT_EQ(cols.size(), 6u) << line.substr(0, 300);
    auto& topic = got[cols[0]];
    const std::size_t seq = std::stoul(cols[3]);
    if (topic.size() <= seq) topic.resize(seq + 1);
    ASSERT_TRUE(topic[seq].empty()) << cols[0] << " sequence " << seq << " twice";
    topic[seq] = std::move(cols);
    ++total;
  }
  std::size_t expected_total = 0;
  for (const auto& [channel, messages] : expected) {
    expected_total += messages.size();
    ASSERT_TRUE(got.count(channel)) << channel << " missing from the MCAP";
    const auto& topic = got.at(channel);
    ASSERT_EQ(topic.size(), messages.size()) << channel;
    for (std::size_t i = 0; i < messages.size(); ++i) {
      const std::vector<std::string>& g = topic[i];
      ASSERT_EQ(g.size(), 6u) << channel << " message " << i << " missing";
      const Expected& e = messages[i];
      ASSERT_EQ(std::stoll(g[1]), e.log_time_ns) << channel << " message " << i << " log time";
      ASSERT_EQ(std::stoll(g[2]), e.publish_time_ns) << channel << " message " << i << " publish time";
      ASSERT_EQ(g[4], e.schema) << channel << " message " << i;
      ASSERT_EQ(Json::parse(g[5]), e.message)
          << channel << " message " << i << "\n  got      " << g[5] << "\n  expected " << e.message.dump();
    }
  }
  EXPECT_EQ(total, expected_total);
  EXPECT_EQ(summary.value("messages", -1), static_cast<int>(expected_total)) << summary.dump();
  EXPECT_EQ(summary.value("stream_messages", -1), static_cast<int>(expected_total)) << summary.dump();
  EXPECT_EQ(summary.value("channels", -1), static_cast<int>(expected.size())) << summary.dump();
  std::cerr << "mcap_export_test: " << expected_total << " messages on " << expected.size() << " channels, "
            << fs::file_size(log_path) << " bytes of log, " << fs::file_size(mcap) << " bytes of MCAP\n";
  fs::remove_all(dir);
}
