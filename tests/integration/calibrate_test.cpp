// `trocar calibrate` against the real firmware ELF in simavr (trocar-firmware-sim), over the
// harness's pseudo-terminal, with keys on stdin (line mode): a jog moves the measured pulse on that
// joint's pin by the jog amount within 1 µs; zero, direction and limits set with keys are exactly
// what the written YAML holds, read back with trocar-bridge's own loader; a bad key, a pulse outside
// the firmware's range or limits in the wrong order give a clear message and write nothing; while a
// trocar-bridge holds the port, calibrate is refused naming it.
//
// Real processes, real time: RUN_SERIAL, generous timeouts, no timing assertion. Keys go through a
// FIFO, so the test waits for the firmware's pulses between keys instead of sleeping.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "calibration.hpp"
#include "firmware_harness.hpp"
#include "process.hpp"

namespace {

namespace fs = std::filesystem;
using trocar::integration::ChildProcess;
using trocar::integration::ExitStatus;
using trocar::integration::monotonic_s;
using trocar::integration::TempDir;

constexpr double kPulseTolUs = 1.0;     // commanded vs measured pulse width [µs]
constexpr double kReportPeriod = 0.01;  // harness report period [s]
constexpr int kSettled = 10;            // consecutive reports within tolerance on the pin
constexpr double kTimeout = 30.0;       // any one wait [s]

const std::string kSource = TROCAR_SOURCE_DIR;
const std::string kFrom = kSource + "/config/calibration/lab_arm.yaml";

//! trocar-firmware-sim on the Uno ELF with its pty behind `dir`/fw.pty, its log `dir`/harness.log.
class Harness : public trocar::integration::FirmwareHarness {
 public:
  explicit Harness(const fs::path& dir)
      : FirmwareHarness(TROCAR_FIRMWARE_SIM, TROCAR_FIRMWARE_UNO_ELF, (dir / "fw.pty").string(), kReportPeriod,
                        (dir / "harness.log").string()) {}

  //! Waits until kSettled consecutive reports show every pulse of channel `channel` within
  //! kPulseTolUs of `expected_us`; returns the largest error over them, nullopt on timeout.
  std::optional<double> wait_pulse(std::size_t channel, double expected_us) {
    int good = 0;
    double worst = 0.0;
    const double t0 = monotonic_s();
    while (monotonic_s() - t0 < kTimeout) {
      for (const auto& r : poll_lines()) {
        if (r["count"][channel].get<int>() == 0) continue;  // no pulse in this half frame
        const double e = std::max(std::abs(r["min_us"][channel].get<double>() - expected_us),
                                  std::abs(r["max_us"][channel].get<double>() - expected_us));
        if (e <= kPulseTolUs) {
          worst = std::max(worst, e);
          if (++good >= kSettled) return worst;
        } else {
          good = 0;
          worst = 0.0;
        }
      }
      usleep(10'000);
    }
    return std::nullopt;
  }
};

std::vector<std::string> calibrate_args(const Harness& h, const fs::path& out) {
  return {TROCAR_EXE, "calibrate", "--port", h.link(), "--transport",
          "termios",  "--from",    kFrom,    "--out",  out.string()};
}

std::string shell_quoted(const std::vector<std::string>& args) {
  std::string s;
  for (const std::string& a : args) s += " '" + a + "'";
  return s;
}

//! `trocar calibrate` reading its keys from a FIFO the test writes to, one line at a time.
class Session {
 public:
  Session(const Harness& h, const fs::path& dir, const fs::path& out) : fifo_((dir / "keys").string()) {
    if (::mkfifo(fifo_.c_str(), 0600) != 0) throw std::runtime_error("mkfifo " + fifo_ + " failed");
    process_ = std::make_unique<ChildProcess>(
        "/bin/sh", std::vector<std::string>{"-c", "exec" + shell_quoted(calibrate_args(h, out)) + " < '" + fifo_ + "'"},
        (dir / "calibrate.log").string());
    // The shell opens the FIFO for reading; until then a non-blocking open for writing fails (ENXIO).
    const double t0 = monotonic_s();
    while (fd_ < 0 && monotonic_s() - t0 < kTimeout) {
      fd_ = ::open(fifo_.c_str(), O_WRONLY | O_NONBLOCK | O_CLOEXEC);
      if (fd_ < 0) usleep(10'000);
    }
    if (fd_ < 0) throw std::runtime_error("calibrate did not open its stdin FIFO: " + process_->log());
    ::fcntl(fd_, F_SETFL, 0);
  }
  ~Session() { close_input(); }
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  void keys(const std::string& lines) {
    ASSERT_EQ(::write(fd_, lines.data(), lines.size()), static_cast<ssize_t>(lines.size()));
  }
  void close_input() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  //! Waits until the output holds `text` (true) or the process ended / the timeout passed.
  bool wait_output(const std::string& text) {
    const double t0 = monotonic_s();
    while (monotonic_s() - t0 < kTimeout) {
      if (process_->log().find(text) != std::string::npos) return true;
      if (!process_->running()) return process_->log().find(text) != std::string::npos;
      usleep(10'000);
    }
    return false;
  }
  ExitStatus wait() { return process_->wait(kTimeout); }
  std::string log() const { return process_->log(); }

 private:
  std::string fifo_;
  std::unique_ptr<ChildProcess> process_;
  int fd_ = -1;
};

//! `trocar calibrate` with all its keys from a file; returns how it ended, its output in `output`.
ExitStatus run_with_keys(const Harness& h, const fs::path& dir, const std::string& name, const std::string& keys,
                         const fs::path& out, std::string& output) {
  const fs::path key_file = dir / (name + ".keys");
  std::ofstream(key_file) << keys;
  ChildProcess p("/bin/sh", {"-c", "exec" + shell_quoted(calibrate_args(h, out)) + " < '" + key_file.string() + "'"},
                 (dir / (name + ".log")).string());
  const ExitStatus s = p.wait(kTimeout);
  output = p.log();
  return s;
}

TEST(Calibrate, JogMovesThePinByTheJogAndTheKeysAreExactlyWhatTheWrittenFileHolds) {
  TempDir dir("calibrate-test");
  Harness harness(dir.path());
  const fs::path out = dir.path() / "my_arm.yaml";
  const trocar::bridge::Calibration from = trocar::bridge::load_calibration(kFrom);
  const std::size_t channel = 1;  // joint 2 on D3
  const double start = from.joints[channel].zero_us;

  Session session(harness, dir.path(), out);
  ASSERT_TRUE(session.wait_output("armed on")) << session.log();
  const auto at_start = harness.wait_pulse(channel, start);
  ASSERT_TRUE(at_start) << "joint 2 not at its starting zero " << start << " us\n" << session.log();

  // Jog +210 us: ] (step 10 -> 100), + +, [ (step 10), +.
  session.keys("2\n]\n+\n+\n[\n+\n");
  const double jogged = start + 210.0;
  const auto at_jog = harness.wait_pulse(channel, jogged);
  ASSERT_TRUE(at_jog) << "joint 2 did not reach " << jogged << " us after a +210 us jog\n" << session.log();
  std::cout << "[ figures  ] joint 2 pulse: " << start << " us (error " << *at_start << " us) -> jog +210 us -> "
            << jogged << " us (error " << *at_jog << " us)\n";

  // Zero here, reverse, lower limit 200 us below, upper limit 300 us above (via g), print, write.
  session.keys("z\nr\n]\n-\n-\nn\n");
  ASSERT_TRUE(harness.wait_pulse(channel, jogged - 200.0)) << session.log();
  session.keys("g " + std::to_string(static_cast<int>(jogged) + 300) + "\nx\np\n");
  ASSERT_TRUE(harness.wait_pulse(channel, jogged + 300.0)) << session.log();
  session.keys("w\n");
  const ExitStatus s = session.wait();
  ASSERT_TRUE(s.exited) << session.log();
  EXPECT_EQ(s.code, 0) << session.log();
  EXPECT_NE(session.log().find("wrote " + out.string()), std::string::npos) << session.log();
  // Disarmed at the end: the firmware holds the last pulse.
  EXPECT_TRUE(harness.wait_pulse(channel, jogged + 300.0)) << "pulse not held after the session";

  ASSERT_TRUE(fs::exists(out)) << session.log();
  const trocar::bridge::Calibration cal = trocar::bridge::load_calibration(out.string());
  EXPECT_EQ(cal.arm, from.arm);
  for (std::size_t i = 0; i < cal.joints.size(); ++i) {
    const auto& got = cal.joints[i];
    const auto& was = from.joints[i];
    EXPECT_EQ(got.us_per_rad, was.us_per_rad) << "joint " << i + 1 << ": the gain is kept from --from";
    if (i == channel) continue;
    EXPECT_EQ(got.zero_us, was.zero_us) << "joint " << i + 1 << " untouched";
    EXPECT_EQ(got.direction, was.direction) << "joint " << i + 1 << " untouched";
    EXPECT_EQ(got.min_us, was.min_us) << "joint " << i + 1 << " untouched";
    EXPECT_EQ(got.max_us, was.max_us) << "joint " << i + 1 << " untouched";
  }
  const auto& j2 = cal.joints[channel];
  EXPECT_EQ(j2.zero_us, jogged);
  EXPECT_EQ(j2.direction, -from.joints[channel].direction);
  EXPECT_EQ(j2.min_us, static_cast<std::uint16_t>(jogged - 200.0));
  EXPECT_EQ(j2.max_us, static_cast<std::uint16_t>(jogged + 300.0));
}

TEST(Calibrate, ABadKeyAPulseOutsideTheFirmwareRangeOrInvertedLimitsSayWhyAndWriteNothing) {
  TempDir dir("calibrate-test");
  Harness harness(dir.path());
  struct Case {
    const char* name;
    std::string keys;
    std::string message;
  };
  // lab_arm joint 2: limits [990, 1705] us.
  const std::vector<Case> cases = {
      {"bad_key", "2\n+\nk\nw\n", "line 3: unknown key 'k'"},
      {"two_keys", "2\n+-\nw\n", "line 2: unknown key '+-'"},
      {"stray_argument", "2\n+ 5\nw\n", "line 2: unexpected '5' after key '+'"},
      {"pulse_out_of_range", "2\ng 2600\nx\nw\n", "line 2: joint 2: pulse 2600 us outside the firmware's hard range"},
      {"pulse_not_a_number", "2\ng 15o0\nw\n", "line 2: g: '15o0' is not a whole number of us"},
      {"jog_out_of_range", "2\ng 2500\n+\nx\nw\n", "line 3: joint 2: pulse 2510 us outside the firmware's hard range"},
      {"min_above_max", "2\ng 1800\nn\nw\n", "joints[1].min_us: 1800: expected < max_us 1705"},
      {"no_write", "2\n+\nn\n", "end of input without 'w': nothing written"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const fs::path out = dir.path() / (std::string(c.name) + ".yaml");
    std::string output;
    const ExitStatus s = run_with_keys(harness, dir.path(), c.name, c.keys, out, output);
    ASSERT_TRUE(s.exited) << output;
    EXPECT_EQ(s.code, 1) << output;
    EXPECT_NE(output.find(c.message), std::string::npos) << "expected '" << c.message << "' in\n" << output;
    EXPECT_EQ(output.find("wrote "), std::string::npos) << output;
    EXPECT_FALSE(fs::exists(out)) << out;
    EXPECT_FALSE(fs::exists(out.string() + ".tmp")) << out;
  }
  // The limits message names the file that was not written.
  std::string output;
  run_with_keys(harness, dir.path(), "min_above_max_again", "2\ng 1800\nn\nw\n", dir.path() / "x.yaml", output);
  EXPECT_NE(output.find("not written: calibration: " + (dir.path() / "x.yaml").string()), std::string::npos) << output;
}

// Finding: nothing stopped `trocar calibrate` from opening the port a running bridge drives.
TEST(Calibrate, IsRefusedNamingThePortWhileABridgeHoldsIt) {
  TempDir dir("calibrate-test");
  Harness harness(dir.path());
  ChildProcess bridge(TROCAR_BRIDGE_EXE,
                      {"--port", harness.link(), "--transport", "termios", "--lcm-url", "memq://", "--calibration",
                       kFrom},
                      (dir.path() / "bridge.log").string());
  const double t0 = monotonic_s();
  while (bridge.log().find("link connected") == std::string::npos && monotonic_s() - t0 < kTimeout) usleep(10'000);
  ASSERT_NE(bridge.log().find("link connected"), std::string::npos) << bridge.log();
  const fs::path out = dir.path() / "refused.yaml";
  std::string output;
  const ExitStatus s = run_with_keys(harness, dir.path(), "refused", "q\n", out, output);
  ASSERT_TRUE(s.exited) << output;
  EXPECT_EQ(s.code, 2) << output;
  EXPECT_NE(output.find("serial port " + harness.link() + " is in use"), std::string::npos) << output;
  EXPECT_FALSE(fs::exists(out));
  usleep(300'000);
  EXPECT_EQ(bridge.log().find("link lost"), std::string::npos) << "the bridge's link was disturbed\n" << bridge.log();
  EXPECT_EQ(bridge.stop(SIGTERM, 5.0).code, 0) << bridge.log();
}

TEST(Calibrate, HelpListsTheFlags) {
  ChildProcess p(TROCAR_EXE, {"calibrate", "--help"}, std::string(TROCAR_TEST_LOG_DIR) + "/calibrate_help.log");
  const ExitStatus s = p.wait(kTimeout);
  EXPECT_TRUE(s.exited && s.code == 0) << p.log();
  for (const char* flag : {"--port", "--transport", "--baud", "--from", "--out", "--step"}) {
    EXPECT_NE(p.log().find(flag), std::string::npos) << flag << "\n" << p.log();
  }
}

}  // namespace
