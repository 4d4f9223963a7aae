// The fault campaign (issue 10, part 4): `trocar chaos` with fixed seeds on the running system —
// kill -9 and restart, SIGSTOP/SIGCONT, datagram loss, duplication, reordering and delay through
// the relay between the arm's bus and the rest, wall-clock steps under libfaketime, and on the
// firmware-sim backend line noise and unplugging of the bridge's serial line. The campaign clears
// every stop as the operator once its cause is gone, and `trocar log check` checks both buses'
// recordings: zero invariant violations, every enabled kind injected, stops latched and recovered.
// Faults are counted as chaos.json's fault_counting says: one per kill, per SIGSTOP/SIGCONT pair,
// per clock step, per unplug; one per datagram dropped, duplicated, held back or delayed; one per
// serial byte flipped or dropped. Over the two cases at least 1000 faults (each case its share:
// 800 + 200; the sim case alone makes about 8900, the firmware-sim one about 450). The kinds of the
// issue are all there: the sim case has every kind but the serial ones, the firmware-sim case those.
// Each case prints the command that reproduces it (seeds fixed).
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "process.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

constexpr const char* kLibfaketime = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1";  // `trocar chaos`'s default

struct Campaign {
  std::string name;                // out dir and log name
  std::vector<std::string> args;   // after `trocar chaos`
  std::vector<std::string> kinds;  // every one must have been injected
  int min_faults = 0;              // this case's share of the suite's 1000
  double timeout = 0.0;            // [s]
};

nlohmann::json run_campaign(const Campaign& c) {
  const fs::path out = fs::path(TROCAR_TEST_LOG_DIR) / ("chaos_" + c.name);
  fs::remove_all(out);
  std::vector<std::string> args = {"chaos", "--out", out.string()};
  args.insert(args.end(), c.args.begin(), c.args.end());
  const char* key = std::getenv("TROCAR_KEY_FILE");
  std::string again =
      "TROCAR_KEY_FILE=" + std::string(key != nullptr ? key : "~/.config/trocar/bus.key") + " " + TROCAR_EXE;
  for (const std::string& a : args) again += " " + a;
  std::cout << "reproduce: " << again << "\n" << std::flush;
  const double start = monotonic_s();
  ChildProcess chaos(TROCAR_EXE, args, out.string() + ".log");
  const ExitStatus exit = chaos.wait(c.timeout);
  std::cout << chaos.log() << "(" << monotonic_s() - start << " s)\n";
  EXPECT_TRUE(exit.exited) << "trocar chaos did not finish within " << c.timeout << " s";
  EXPECT_EQ(exit.code, 0) << "see " << out;
  std::ifstream in(out / "chaos.json");
  if (!in) return nullptr;
  return nlohmann::json::parse(in, nullptr, false);
}

void expect_survived(const nlohmann::json& report, const Campaign& c) {
  ASSERT_TRUE(report.is_object()) << "no chaos.json";
  EXPECT_TRUE(report["errors"].empty()) << report["errors"].dump();
  for (const std::string& kind : c.kinds) {
    EXPECT_GE(report["faults"].value(kind, 0), 1) << kind << " was never injected";
  }
  EXPECT_GE(report["faults_total"].get<int64_t>(), c.min_faults);
  // Kills latch a stop (a restart is a new writer); the operator cleared them and the arm moved on.
  EXPECT_GE(report["stops_latched"].get<int>(), 1);
  EXPECT_GE(report["recoveries"].get<int>(), 1);
  // Every stop recovered: each stop waits for an accepted clear (the campaign's stop_pending_clear,
  // even when every participant that latched restarted since) and the arm moved after the last
  // one; unrecovered counts a stop still latched or not cleared, or a clear not followed by motion.
  EXPECT_EQ(report["unrecovered"].get<int>(), 0) << "the last stop was recovered in the wind-down";
  EXPECT_GE(report["clears"]["accepted"].get<int>(), report["recoveries"].get<int>())
      << "a recovery is an accepted clear followed by motion";
  int runs = 0;
  for (const nlohmann::json& p : report["passes"]) runs += p["runs_done"].get<int>();
  EXPECT_GE(runs, 1) << "the scenario got RCM runs done between the faults";
  ASSERT_EQ(report["checks"].size(), 2u) << "both buses recorded and checked";
  for (const nlohmann::json& check : report["checks"]) {
    SCOPED_TRACE("bus " + check["bus"].get<std::string>());
    EXPECT_EQ(check["exit_code"].get<int>(), 0) << check["first"].get<std::string>();
    EXPECT_EQ(check["violations"].get<int>(), 0);
  }
  EXPECT_TRUE(report["checked"].get<bool>());
  EXPECT_EQ(report["violations"].get<int>(), 0);
}

TEST(ChaosCampaign, SimBackendSeed1SurvivesKillsStopsDatagramFaultsAndClockStepsWithZeroViolations) {
  if (!std::filesystem::exists(kLibfaketime)) GTEST_SKIP() << kLibfaketime << " not found: install Debian's faketime";
  const Campaign c{"sim_seed1",
                   {"--seed", "1", "--duration", "60"},
                   {"kill", "stop-cont", "loss", "duplicate", "reorder", "delay", "clock-step"},
                   800,
                   300.0};
  const nlohmann::json report = run_campaign(c);
  expect_survived(report, c);
}

#ifdef TROCAR_HAVE_FIRMWARE_SIM
// Issue 10, chaos seed 2: after SIGCONT of a SIGSTOPped firmware_sim, the firmware ran the bridge's
// commands written while it was stopped (0.2 s of them, sent before the bridge disarmed) at line
// speed, and joint 2 moved while a stop was latched. A real line delivers bytes whatever the MCU
// does: those that reach a halted MCU's UART overrun it (two stay in its FIFO). The simulator now
// drops them and says so (uart_bytes_lost_halted).
TEST(ChaosCampaign, BytesWrittenWhileTheFirmwareSimulatorIsStoppedOverrunItsUartAndAreNotReplayed) {
  const fs::path log = fs::path(TROCAR_TEST_LOG_DIR) / "chaos_halted_uart.log";
  ChildProcess sim(TROCAR_FIRMWARE_SIM, {TROCAR_FIRMWARE_UNO_ELF, "--report-period", "0.1"}, log.string());
  std::string pty;
  for (int k = 0; k < 200 && pty.empty(); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    std::istringstream lines(sim.log());
    for (std::string line; std::getline(lines, line);) {
      const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_object() && j.value("event", "") == "ready") pty = j.value("pty", "");
    }
  }
  ASSERT_FALSE(pty.empty()) << sim.log();
  const int fd = ::open(pty.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  ASSERT_GE(fd, 0) << pty;
  termios tio{};
  ASSERT_EQ(::tcgetattr(fd, &tio), 0);
  ::cfmakeraw(&tio);
  ASSERT_EQ(::tcsetattr(fd, TCSANOW, &tio), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // running, its UART enabled
  ASSERT_EQ(::kill(sim.pid(), SIGSTOP), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // stopped for sure
  const std::vector<uint8_t> bytes(1000, 0x55);                // what a host sends meanwhile (framing garbage)
  const ssize_t written = ::write(fd, bytes.data(), bytes.size());
  ASSERT_EQ(written, static_cast<ssize_t>(bytes.size()));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ASSERT_EQ(::kill(sim.pid(), SIGCONT), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const ExitStatus exit = sim.stop(SIGTERM, 10.0);
  ::close(fd);
  EXPECT_TRUE(exit.exited) << sim.log();
  nlohmann::json bye;
  std::istringstream lines(sim.log());
  for (std::string line; std::getline(lines, line);) {
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_object() && j.value("event", "") == "exit") bye = j;
  }
  ASSERT_TRUE(bye.is_object()) << sim.log();
  EXPECT_GE(bye.value("lag_events", 0), 1) << "the stop was seen as a halt";
  EXPECT_EQ(bye.value("uart_bytes_lost_halted", 0), 998) << "all but the UART FIFO's two bytes overran";
  EXPECT_LE(bye.value("uart_bytes_in", 0), 2) << "the firmware was given the bytes written while it was stopped";
}

TEST(ChaosCampaign, FirmwareSimBackendSeed2SurvivesLineNoiseUnpluggingAndKillsWithZeroViolations) {
  const Campaign c{"firmware_sim_seed2",
                   {"--seed", "2", "--duration", "75", "--arm-backend", "firmware-sim", "--faults",
                    "line-noise,unplug,kill,stop-cont,loss"},
                   {"line-noise", "unplug", "kill", "stop-cont", "loss"},
                   200,
                   240.0};
  const nlohmann::json report = run_campaign(c);
  expect_survived(report, c);
}
#endif

}  // namespace
}  // namespace trocar::integration
