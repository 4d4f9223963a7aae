// `trocar spy` under Xvfb against a running system (arm sim, distance monitor, controller on a
// unique port): lcm-spy must report every project type it found on the class path ("Found N LCM
// types", N = the .lcm files in lcmtypes/), and its channel table must show each live trocar
// channel with its trocar type (not "?? <fingerprint>") and no undecodable message. The table is
// read by a test-only lcm-spy plugin (spy_probe/TrocarSpyProbe.java, on $CLASSPATH, which
// `trocar spy` keeps), which also opens the TROCAR_RCM_STATUS viewer. A screenshot (xwd, netpbm)
// goes to the test log dir, and also to $TROCAR_SPY_SCREENSHOT when set (docs/images/lcm-spy.png).
#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "process.hpp"
#include "trocar/heartbeat_t.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

const std::string kSource = TROCAR_SOURCE_DIR;
constexpr double kSpyTimeout = 60.0;  // generous: a JVM start on a loaded 2-core machine [s]

std::string log_path(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::string(TROCAR_TEST_LOG_DIR) + "/spy_" + info->name() + "_" + what + ".log";
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

std::vector<std::string> split(const std::string& text, char sep) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(text);
  while (std::getline(in, part, sep)) parts.push_back(part);
  return parts;
}

//! lcm-spy's channel table as the probe wrote it: cells by channel and column name.
struct SpyTable {
  std::vector<std::string> columns;
  std::map<std::string, std::map<std::string, std::string>> rows;  //!< channel -> column -> cell
  std::vector<std::vector<int>> frames;                            //!< x, y, width, height per window
};

SpyTable parse_probe(const std::string& text) {
  SpyTable table;
  for (const std::string& line : split(text, '\n')) {
    if (line.rfind("columns ", 0) == 0) table.columns = split(line.substr(8), '\t');
    if (line.rfind("frame ", 0) == 0) {
      std::istringstream in(line.substr(6));
      std::vector<int> b(4, 0);
      in >> b[0] >> b[1] >> b[2] >> b[3];
      table.frames.push_back(b);
    }
    if (line.rfind("row ", 0) != 0) continue;
    const std::vector<std::string> cells = split(line.substr(4), '\t');
    if (cells.empty()) continue;
    auto& row = table.rows[cells[0]];
    for (std::size_t c = 0; c < cells.size() && c < table.columns.size(); ++c) row[table.columns[c]] = cells[c];
  }
  return table;
}

//! The project's types: one per lcmtypes/*.lcm file.
std::vector<std::string> project_types() {
  std::vector<std::string> types;
  for (const auto& entry : fs::directory_iterator(kSource + "/lcmtypes")) {
    if (entry.path().extension() == ".lcm") types.push_back(entry.path().stem().string());
  }
  std::sort(types.begin(), types.end());
  return types;
}

bool wait_until(const std::function<bool()>& pred, double timeout_s) {
  const double deadline = monotonic_s() + timeout_s;
  while (monotonic_s() < deadline) {
    if (pred()) return true;
    ::usleep(100'000);
  }
  return pred();
}

class Spy : public testing::Test {
 protected:
  void SetUp() override { url_ = udpm_url(unique_port()); }
  void TearDown() override {
    // Everything this test started ends here, failed or not: spy first, then services, then X.
    for (auto* p : {spy_.get(), controller_.get(), monitor_.get(), sim_.get(), xvfb_.get()}) {
      if (p && p->running()) p->stop(SIGTERM, 5.0);
    }
    if (HasFailure()) print_logs({xvfb_.get(), spy_.get(), sim_.get(), monitor_.get(), controller_.get()});
  }

  //! Runs `trocar args...` to its end with `env` added; its output in `output`.
  ExitStatus trocar(const std::string& label, const std::vector<std::string>& args, std::string& output,
                    const std::vector<std::string>& env = {}) {
    ChildProcess child(TROCAR_EXE, args, log_path(label), env);
    const ExitStatus status = child.wait(30.0);
    output = child.log();
    return status;
  }

  //! Starts Xvfb on a free display (-displayfd); returns ":N", or "" when it did not start.
  std::string start_xvfb() {
    xvfb_ = std::make_unique<ChildProcess>(TROCAR_XVFB,
                                           std::vector<std::string>{"-displayfd", "1", "-screen", "0", "1480x620x24",
                                                                    "-nolisten", "tcp"},
                                           log_path("xvfb"));
    std::string display;
    wait_until(
        [&] {
          for (const std::string& line : split(xvfb_->log(), '\n')) {
            if (!line.empty() && std::all_of(line.begin(), line.end(), [](char c) { return std::isdigit(c); })) {
              display = ":" + line;
              return true;
            }
          }
          return !xvfb_->running();
        },
        20.0);
    return display;
  }

  //! Starts the services on url_ and waits for their running heartbeats.
  void start_system() {
    const std::string arm = kSource + "/config/arms/lab_arm.yaml";
    const std::string scenario = kSource + "/config/scenarios/report.yaml";
    lcm::LCM lcm(url_);
    ASSERT_TRUE(lcm.good()) << url_;
    std::vector<std::string> running;
    struct Handler {
      std::vector<std::string>* running;
      void on(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
        if (msg->state.rfind("running", 0) == 0) running->push_back(msg->service);
      }
    } handler{&running};
    lcm.subscribe("TROCAR_HEARTBEAT", &Handler::on, &handler);
    auto wait_running = [&](const std::string& service) {
      const double deadline = monotonic_s() + 15.0;
      while (monotonic_s() < deadline) {
        lcm.handleTimeout(20);
        if (std::find(running.begin(), running.end(), service) != running.end()) return true;
      }
      return false;
    };
    sim_ = std::make_unique<ChildProcess>(
        TROCAR_ARM_SIM_EXE,
        std::vector<std::string>{"--lcm-url", url_, "--arm", arm, "--initial-deg", "5,75,20,45,-30,45"},
        log_path("arm_sim"));
    ASSERT_TRUE(wait_running("arm_sim"));
    monitor_ = std::make_unique<ChildProcess>(
        TROCAR_DISTANCE_MONITOR_EXE, std::vector<std::string>{"--lcm-url", url_, "--arm", arm, "--scenario", scenario},
        log_path("monitor"));
    ASSERT_TRUE(wait_running("distance_monitor"));
    controller_ = std::make_unique<ChildProcess>(
        TROCAR_RCM_CONTROLLER_EXE,
        std::vector<std::string>{"--lcm-url", url_, "--arm", arm, "--scenario", scenario}, log_path("controller"));
    ASSERT_TRUE(wait_running("rcm_controller"));
  }

  TempDir dir_{"spy"};
  std::string url_;
  std::unique_ptr<ChildProcess> xvfb_, sim_, monitor_, controller_, spy_;
};

TEST_F(Spy, PrintCommandNamesJavaAndTheThreeJarsAndMissingPartsAreNamed) {
  std::string out;
  ExitStatus s = trocar("print", {"spy", "--print-command", "--lcm-url", url_}, out);
  ASSERT_TRUE(s.exited && s.code == 0) << out;
  for (const char* part : {"java", "trocar_lcmtypes.jar", "lcm.jar", "jchart2d.jar", "lcm.spy.Spy"}) {
    EXPECT_NE(out.find(part), std::string::npos) << part << " not in: " << out;
  }
  EXPECT_NE(out.find("--lcm-url=" + url_), std::string::npos) << out;

  s = trocar("no_display", {"spy", "--lcm-url", url_}, out, {"DISPLAY="});
  EXPECT_TRUE(s.exited && s.code == 2) << out;
  EXPECT_NE(out.find("$DISPLAY is not set"), std::string::npos) << out;

  s = trocar("bad_jar", {"spy", "--types-jar", (dir_.path() / "nope.jar").string()}, out, {"DISPLAY=:0"});
  EXPECT_TRUE(s.exited && s.code == 2) << out;
  EXPECT_NE(out.find("--types-jar " + (dir_.path() / "nope.jar").string() + ": no such file"), std::string::npos)
      << out;
}

TEST_F(Spy, UnderXvfbFindsEveryProjectTypeAndDecodesTheLiveChannels) {
  const std::string display = start_xvfb();
  ASSERT_FALSE(display.empty()) << "Xvfb did not report a display";
  start_system();
  if (HasFatalFailure()) return;

  const fs::path table_path = dir_.path() / "spy-table.txt";
  spy_ = std::make_unique<ChildProcess>(
      TROCAR_EXE, std::vector<std::string>{"spy", "--lcm-url", url_}, log_path("trocar_spy"),
      std::vector<std::string>{"DISPLAY=" + display, "CLASSPATH=" + std::string(TROCAR_SPY_PROBE_JAR),
                               "TROCAR_SPY_PROBE_OUT=" + table_path.string()});

  // Every project type, found by scanning the class path.
  const std::vector<std::string> types = project_types();
  ASSERT_FALSE(types.empty());
  const std::string found = "Found " + std::to_string(types.size()) + " LCM types";
  ASSERT_TRUE(wait_until([&] { return spy_->log().find(found) != std::string::npos || !spy_->running(); },
                         kSpyTimeout))
      << "expected \"" << found << "\"";
  ASSERT_NE(spy_->log().find(found), std::string::npos) << spy_->log();
  wait_until([&] { return spy_->log().find(" plugins") != std::string::npos || !spy_->running(); }, kSpyTimeout);
  EXPECT_NE(spy_->log().find("Found 1 plugins"), std::string::npos) << "the probe plugin was not loaded (once)";

  // Every live channel decoded with its trocar type.
  const std::map<std::string, std::string> live = {
      {"TROCAR_JOINT_STATE", "joint_state_t"}, {"TROCAR_JOINT_COMMAND", "joint_command_t"},
      {"TROCAR_RCM_STATUS", "rcm_status_t"},   {"TROCAR_CLEARANCE", "clearance_t"},
      {"TROCAR_SAFETY", "safety_t"},           {"TROCAR_HEARTBEAT", "heartbeat_t"}};
  SpyTable table;
  const bool complete = wait_until(
      [&] {
        table = parse_probe(read_file(table_path));
        for (const auto& [channel, type] : live) {
          auto it = table.rows.find(channel);
          if (it == table.rows.end() || it->second["Type"] != type || it->second["Num Msgs"] == "0") return false;
        }
        return true;
      },
      kSpyTimeout);
  ASSERT_TRUE(spy_->running()) << "lcm-spy ended";
  ASSERT_TRUE(complete) << "lcm-spy's table:\n" << read_file(table_path);
  for (const auto& [channel, row] : table.rows) {
    const std::string type = row.count("Type") ? row.at("Type") : "";
    EXPECT_EQ(type.rfind("??", 0), std::string::npos) << channel << " shown with an unknown type: " << type;
    EXPECT_TRUE(std::find(types.begin(), types.end(), type) != types.end()) << channel << ": " << type;
    EXPECT_EQ(row.count("Undecodable") ? row.at("Undecodable") : "?", "0") << channel;
  }
  EXPECT_EQ(spy_->log().find("Spy.messageReceived ex"), std::string::npos) << spy_->log();
  std::cout << "lcm-spy's table:\n" << read_file(table_path);

  // For the screenshot: the rcm_status_t viewer, placed beside the table by the probe. (Opening a
  // viewer races with lcm-spy's receive thread, which may count one message undecodable: a
  // NullPointerException inside lcm-spy 1.3.1, so the table was checked before.)
  std::ofstream(table_path.string() + ".open") << "TROCAR_RCM_STATUS\n";
  ASSERT_TRUE(wait_until(
      [&] {
        table = parse_probe(read_file(table_path));
        const bool beside = std::any_of(table.frames.begin(), table.frames.end(),
                                        [](const std::vector<int>& b) { return b[0] > 0; });
        return (table.frames.size() >= 2 && beside) || !spy_->running();
      },
      kSpyTimeout))
      << "no viewer window: " << read_file(table_path);
  ASSERT_TRUE(spy_->running()) << "lcm-spy ended";
  ::sleep(3);  // not a check: lets the rate columns fill in for the picture
  table = parse_probe(read_file(table_path));

  // Screenshot of both windows (main table and the viewer), cropped to them.
  const fs::path xwd = dir_.path() / "screen.xwd";
  ChildProcess shot(TROCAR_XWD, {"-root", "-silent", "-display", display, "-out", xwd.string()}, log_path("xwd"));
  ASSERT_TRUE(shot.wait(30.0).exited) << shot.log();
  int width = 0, height = 0;
  for (const std::vector<int>& b : table.frames) {
    width = std::max(width, b[0] + b[2]);
    height = std::max(height, b[1] + b[3]);
  }
  const fs::path png = fs::path(TROCAR_TEST_LOG_DIR) / "lcm-spy.png";
  const std::string convert = std::string(TROCAR_XWDTOPNM) + " '" + xwd.string() + "' 2>/dev/null | " +
                              TROCAR_PNMCUT + " -left 0 -top 0 -width " + std::to_string(std::min(width, 1480)) +
                              " -height " + std::to_string(std::min(height, 620)) + " 2>/dev/null | " +
                              TROCAR_PNMTOPNG + " > '" + png.string() + "' 2>/dev/null";
  ChildProcess sh("/bin/sh", {"-c", convert}, log_path("png"));
  const ExitStatus converted = sh.wait(60.0);
  ASSERT_TRUE(converted.exited && converted.code == 0) << sh.log();
  const std::string bytes = read_file(png);
  ASSERT_GT(bytes.size(), 1000U) << png;
  EXPECT_EQ(bytes.substr(1, 3), "PNG") << png;
  std::cout << "screenshot: " << png.string() << "\n";
  if (const char* copy = std::getenv("TROCAR_SPY_SCREENSHOT"); copy != nullptr && *copy != '\0') {
    std::error_code ec;
    fs::copy_file(png, copy, fs::copy_options::overwrite_existing, ec);
    EXPECT_FALSE(ec) << "copy to " << copy << ": " << ec.message();
  }
}

}  // namespace
}  // namespace trocar::integration
