// trocar-bridge against the real firmware ELF in simavr (trocar-firmware-sim), over the harness's
// pseudo-terminal: LCM joint commands become calibrated pulses on all six pins within 1 µs; a killed
// bridge leaves the pulses held and the firmware in FAULT after its watchdog (measured in simulated
// time); a restarted bridge moves nothing until re-armed; garbage on the line moves nothing; a
// vanished pty takes the link down and the bridge recovers when it returns; a move is ramped at the
// joints' speed limit (60 deg/s), on the firmware's pins too.
//
// Real processes, real time: RUN_SERIAL, generous timeouts, no timing assertion except the
// watchdog's ±20 %, taken from the firmware's clock and the harness's simulated time.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <termios.h>
#include <unistd.h>

#include <cmath>
#include <functional>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "calibration.hpp"
#include "firmware_harness.hpp"
#include "process.hpp"
#include "system_support.hpp"
#include "trocar/bridge/protocol.hpp"
#include "trocar/bridge_status_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"

namespace {

using trocar::integration::ChildProcess;
using trocar::integration::monotonic_s;
using trocar::integration::wall_utime;
using trocar::bridge::Pulses;
namespace wire = trocar::wire;

constexpr double kPulseTolUs = 1.0;    // commanded (calibrated) vs measured pulse width
constexpr double kWatchdogMs = 250.0;  // firmware default, the bridge's --watchdog-ms default
constexpr double kWatchdogTol = 0.20;  // ±20 %
constexpr double kReportPeriod = 0.01; // harness report period [s]: resolution of the last-command time
constexpr int kSettled = 20;           // consecutive reports (0.2 s, every pin seen) all within tolerance

const std::string kSource = TROCAR_SOURCE_DIR;
const std::string kCalibration = kSource + "/config/calibration/lab_arm.yaml";

std::string log_path(const std::string& name) { return std::string(TROCAR_TEST_LOG_DIR) + "/bridge_firmware_" + name + ".log"; }

//! The harness on the Uno ELF, its pty behind `link`, its output in the log `name`.
class Harness : public trocar::integration::FirmwareHarness {
 public:
  Harness(const std::string& link, const std::string& name)
      : FirmwareHarness(TROCAR_FIRMWARE_SIM, TROCAR_FIRMWARE_UNO_ELF, link, kReportPeriod, log_path(name)) {}
};

//! Largest |measured - expected| over one report, every pulse of every pin that had one (a 10 ms
//! report holds half of a 20 ms servo frame); sets bit i of `seen` for each pin with pulses.
double report_error(const nlohmann::json& r, const Pulses& expected, unsigned& seen) {
  double worst = 0.0;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    if (r["count"][i].get<int>() == 0) continue;
    seen |= 1u << i;
    worst = std::max(worst, std::abs(r["min_us"][i].get<double>() - expected[i]));
    worst = std::max(worst, std::abs(r["max_us"][i].get<double>() - expected[i]));
  }
  return worst;
}

bool no_pulses(const nlohmann::json& r) {
  for (std::size_t i = 0; i < 6; ++i) {
    if (r["count"][i].get<int>() != 0) return false;
  }
  return true;
}

//! The test's side of LCM: the controller (joint commands), the monitor (safety OK, naming the
//! operator's clear it accepted) and the operator (REQUEST_CLEAR), plus what the bridge publishes.
//! One key holder writes all three (signed with the system key).
class Rig {
 public:
  Rig() : url_(trocar::integration::udpm_url(trocar::integration::unique_port())), lcm_(url_) {
    lcm_.subscribe("TROCAR_BRIDGE_STATUS", &Rig::on_status, this);
    lcm_.subscribe("TROCAR_JOINT_STATE", &Rig::on_state, this);
    lcm_.subscribe("TROCAR_HEARTBEAT", &Rig::on_heartbeat, this);
    calibration_ = trocar::bridge::load_calibration(kCalibration);
  }
  const std::string& url() const { return url_; }

  //! trocar-bridge on `link`, logging to `name`.
  std::unique_ptr<ChildProcess> start_bridge(const std::string& link, const std::string& name, bool auto_arm) {
    std::vector<std::string> args = {"--port", link, "--transport", "termios", "--lcm-url", url_,
                                     "--calibration", kCalibration, "--log-level", "debug"};
    if (auto_arm) args.push_back("--auto-arm");
    return std::make_unique<ChildProcess>(TROCAR_BRIDGE_EXE, args, log_path(name));
  }

  Pulses set_pose(const std::vector<double>& q) {
    pose_ = q;
    Pulses p{};
    EXPECT_EQ(calibration_.to_pulses(q.data(), p), trocar::bridge::MapStatus::kOk);
    return p;
  }
  void request_clear() {
    trocar::safety_command_t c{};
    c.utime = wall_utime();
    c.seq = clear_seq_++;
    c.request = trocar::safety_command_t::REQUEST_CLEAR;
    c.who = "bridge_firmware_test";
    c.reason = "re-arm";
    writer_.publish("TROCAR_SAFETY_COMMAND", c);
    accepted_clear_writer_ = writer_.id();  // the monitor accepts it: its verdicts name it from now on
    accepted_clear_seq_ = c.seq;
  }
  //! Publishes command + safety OK every 20 ms and handles LCM until `done()` or `timeout` [s].
  bool pump_until(const std::function<bool()>& done, double timeout) {
    const double t0 = monotonic_s();
    while (monotonic_s() - t0 < timeout) {
      const double now = monotonic_s();
      if (now - last_publish_ >= 0.02) {
        last_publish_ = now;
        publish();
      }
      lcm_.handleTimeout(5);
      if (done()) return true;
    }
    return false;
  }
  //! Pumps until kSettled consecutive reports are within kPulseTolUs of `expected`; returns the
  //! largest error over them.
  std::optional<double> wait_settled(Harness& h, const Pulses& expected, double timeout) {
    int good = 0;
    unsigned seen = 0;
    double worst = 0.0;
    const bool ok = pump_until(
        [&] {
          for (const auto& r : h.poll_lines()) {
            const double e = report_error(r, expected, seen);
            if (e <= kPulseTolUs) {
              worst = std::max(worst, e);
              ++good;
            } else {
              good = 0;
              seen = 0;
              worst = 0.0;
            }
          }
          return good >= kSettled && seen == 0x3Fu;
        },
        timeout);
    if (!ok) return std::nullopt;
    return worst;
  }

  std::optional<trocar::bridge_status_t> status;
  std::optional<trocar::joint_state_t> state;
  std::string bridge_heartbeat;
  bool publishing = true;

 private:
  void publish() {
    if (!publishing) return;
    trocar::safety_t s{};
    s.utime = wall_utime();
    s.seq = safety_seq_++;
    s.state = trocar::safety_t::STATE_OK;
    s.source = "distance_monitor";
    s.clear_writer = accepted_clear_writer_;
    s.clear_seq = accepted_clear_seq_;
    writer_.publish("TROCAR_SAFETY", s);
    trocar::joint_command_t c{};
    c.utime = wall_utime();
    c.seq = command_seq_++;
    c.mode = trocar::joint_command_t::MODE_TRACK;
    c.num_joints = 6;
    c.positions = pose_;
    c.velocities.assign(6, 0.0);
    writer_.publish("TROCAR_JOINT_COMMAND", c);
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const trocar::bridge_status_t* m) { status = *m; }
  void on_state(const lcm::ReceiveBuffer*, const std::string&, const trocar::joint_state_t* m) { state = *m; }
  void on_heartbeat(const lcm::ReceiveBuffer*, const std::string&, const trocar::heartbeat_t* m) {
    if (m->service == "bridge") bridge_heartbeat = m->state;
  }

  std::string url_;
  lcm::LCM lcm_;
  trocar::integration::TestWriter writer_{lcm_};
  trocar::bridge::Calibration calibration_;
  std::vector<double> pose_ = {0, 1.0, 1.0, 0, -0.5, 1.5};
  double last_publish_ = 0.0;
  int64_t safety_seq_ = 0, command_seq_ = 0, clear_seq_ = 0;
  int64_t accepted_clear_writer_ = 0, accepted_clear_seq_ = -1;
};

//! A raw connection to the harness pty beside (or instead of) the bridge.
class RawLink {
 public:
  explicit RawLink(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) throw std::runtime_error("cannot open " + path);
    termios tio{};
    tcgetattr(fd_, &tio);
    cfmakeraw(&tio);
    tcsetattr(fd_, TCSANOW, &tio);
  }
  ~RawLink() { ::close(fd_); }
  RawLink(const RawLink&) = delete;
  RawLink& operator=(const RawLink&) = delete;
  void write_bytes(const std::vector<std::uint8_t>& b) { ASSERT_EQ(::write(fd_, b.data(), b.size()), static_cast<ssize_t>(b.size())); }
  //! The first status packet with state `state` within `timeout` [s].
  std::optional<wire::StatusBody> wait_state(wire::ArmState state, double timeout) {
    const double t0 = monotonic_s();
    while (monotonic_s() - t0 < timeout) {
      pollfd pfd{fd_, POLLIN, 0};
      if (::poll(&pfd, 1, 10) <= 0) continue;
      std::uint8_t buf[256];
      const ssize_t n = ::read(fd_, buf, sizeof(buf));
      if (n <= 0) continue;
      std::optional<wire::StatusBody> found;
      trocar::bridge::feed(acc_, std::span<const std::uint8_t>(buf, static_cast<std::size_t>(n)),
                           [&](wire::Status s, const wire::Packet& p) {
                             if (s == wire::Status::kOk && p.type == wire::PacketType::kStatus && p.status.state == state)
                               found = p.status;
                           });
      if (found) return found;
    }
    return std::nullopt;
  }

 private:
  int fd_ = -1;
  wire::FrameAccumulator acc_;
};

const std::vector<double> kPoseA = {0.3, 0.8, 1.4, -0.6, -0.9, 2.2};
const std::vector<double> kPoseB = {-0.7, 1.6, 0.4, 0.9, 0.3, 0.6};

std::string unique_link(const std::string& name) {
  return "/tmp/trocar-bridge-test-" + std::to_string(getpid()) + "-" + name;
}

//! Every test starts with the harness and an auto-armed bridge on a link of its own, the pins
//! settled at kPoseA.
class BridgeFirmware : public testing::Test {
 protected:
  //! Starts the harness and the bridge on the link `name` (logs `name`_harness, `name`_bridge) and
  //! waits for kPoseA's pulses; settled_error_ is the largest pulse error once settled [us].
  void start_at_pose_a(const std::string& name) {
    link_ = unique_link(name);
    harness_ = std::make_unique<Harness>(link_, name + "_harness");
    bridge_ = rig_.start_bridge(link_, name + "_bridge", true);
    a_ = rig_.set_pose(kPoseA);
    const auto settled = rig_.wait_settled(*harness_, a_, 20.0);
    ASSERT_TRUE(settled) << bridge_->log();
    settled_error_ = *settled;
  }

  Rig rig_;
  std::string link_;
  std::unique_ptr<Harness> harness_;
  std::unique_ptr<ChildProcess> bridge_;
  Pulses a_{};  //!< kPoseA's calibrated pulses
  double settled_error_ = 0.0;
};

TEST_F(BridgeFirmware, JointCommandsOnLcmBecomeTheCalibratedPulsesOnAllSixPins) {
  ASSERT_NO_FATAL_FAILURE(start_at_pose_a("pulses"));
  const Pulses b = rig_.set_pose(kPoseB);  // up to 630 us away: 1.9 s at 333 us/s
  const auto err_b = rig_.wait_settled(*harness_, b, 20.0);
  ASSERT_TRUE(err_b) << bridge_->log();
  std::cout << "[ figures  ] pulse error, worst over " << kSettled << " reports x 6 pins: pose A " << settled_error_
            << " us, pose B " << *err_b << " us\n";
  ASSERT_TRUE(
      rig_.pump_until([&] { return rig_.state && std::abs(rig_.state->positions[0] - kPoseB[0]) < 0.01; }, 5.0));
  const trocar::bridge::Calibration cal = trocar::bridge::load_calibration(kCalibration);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(rig_.state->positions[i], cal.to_angle(static_cast<int>(i), b[i]), 1e-9) << "joint " << i + 1;
  }
  EXPECT_EQ(rig_.state->names[5], "joint6");
  ASSERT_TRUE(rig_.pump_until([&] { return rig_.status && rig_.status->round_trip_time > 0; }, 5.0));
  EXPECT_EQ(rig_.status->link_state, trocar::bridge_status_t::LINK_CONNECTED);
  std::cout << "[ figures  ] round trip command -> status: last " << rig_.status->round_trip_time * 1e3 << " ms, max "
            << rig_.status->round_trip_time_max * 1e3 << " ms\n";
  EXPECT_EQ(bridge_->stop(SIGTERM, 5.0).code, 0);
}

// Finding: the firmware slewed at 2000 us/s (~360 deg/s), six times the joints' 60 deg/s, and the
// bridge sent a far target whole. Measured on the pins: the pulse rate over every 0.1 s window.
TEST_F(BridgeFirmware, AMoveIsRampedAtTheJointSpeedLimitOnThePins) {
  constexpr double kLimitUsPerS = 60.0 * 3.14159265358979 / 180.0 * 318.3098862;  // 333.3
  constexpr int kWindow = 10;                                                     // reports = 0.1 s
  constexpr double kFrameUs = kLimitUsPerS * 0.02;  // a 20 ms servo frame's step: window quantisation
  ASSERT_NO_FATAL_FAILURE(start_at_pose_a("ramp"));
  harness_->poll_lines();
  const std::size_t from = harness_->reports().size();
  const Pulses b = rig_.set_pose(kPoseB);
  const double t0 = monotonic_s();
  ASSERT_TRUE(rig_.wait_settled(*harness_, b, 20.0)) << bridge_->log();
  const double took = monotonic_s() - t0 - kSettled * kReportPeriod;
  const auto& r = harness_->reports();
  double largest_move = 0.0;  // [us]
  for (std::size_t i = 0; i < 6; ++i) {
    largest_move = std::max(largest_move, std::abs(static_cast<double>(b[i]) - static_cast<double>(a_[i])));
  }
  double worst = 0.0;  // largest |change| of a pin's pulse over a window [us]
  for (std::size_t k = from + kWindow; k < r.size(); ++k) {
    for (std::size_t i = 0; i < 6; ++i) {
      const auto& now = r[k]["pulse_us"][i];
      const auto& then = r[k - kWindow]["pulse_us"][i];
      if (!now.is_number() || !then.is_number()) continue;
      worst = std::max(worst, std::abs(now.get<double>() - then.get<double>()));
    }
  }
  const double window_s = kWindow * kReportPeriod;
  std::cout << "[ figures  ] ramp A -> B (largest move " << largest_move << " us): " << took << " s; largest pulse change over " << window_s << " s: " << worst
            << " us (limit " << kLimitUsPerS * window_s << " us + one frame " << kFrameUs << " us)\n";
  EXPECT_LE(worst, kLimitUsPerS * window_s + kFrameUs + kPulseTolUs);
  EXPECT_GE(took, largest_move / kLimitUsPerS * 0.9) << "faster than the speed limit";
  EXPECT_EQ(bridge_->stop(SIGTERM, 5.0).code, 0);
}

TEST_F(BridgeFirmware, KilledBridgeHoldsPulsesFaultsAfterTheWatchdogAndARestartMovesNothingUntilReArmed) {
  ASSERT_NO_FATAL_FAILURE(start_at_pose_a("kill"));
  bridge_->stop(SIGKILL, 5.0);  // no disarm: the firmware's watchdog must act
  RawLink observer(link_);      // listens only: the unsolicited FAULT status
  const auto fault = observer.wait_state(wire::ArmState::kFault, 3.0);
  ASSERT_TRUE(fault) << "no FAULT status after the bridge died";
  EXPECT_EQ(fault->fault, wire::FaultReason::kWatchdog);
  // Last command: the last report whose UART byte count grew (the observer writes nothing).
  harness_->poll_lines();
  const auto& reports = harness_->reports();
  double last_in_s = -1.0;
  for (std::size_t i = reports.size() - 1; i > 0; --i) {
    if (reports[i]["uart_bytes_in"].get<long>() != reports[i - 1]["uart_bytes_in"].get<long>()) {
      last_in_s = reports[i]["sim_time_s"].get<double>() - kReportPeriod / 2;
      break;
    }
  }
  ASSERT_GT(last_in_s, 0.0);
  const double watchdog_ms = fault->uptime_ms - last_in_s * 1e3;
  std::cout << "[ figures  ] watchdog: FAULT " << watchdog_ms << " ms (simulated time, ±" << kReportPeriod * 500
            << " ms) after the last command of the killed bridge\n";
  EXPECT_NEAR(watchdog_ms, kWatchdogMs, kWatchdogMs * kWatchdogTol);
  ASSERT_TRUE(rig_.wait_settled(*harness_, a_, 5.0)) << "pulses not held after the bridge died";

  // A restarted bridge (even with --auto-arm) moves nothing: the firmware is in FAULT.
  rig_.status.reset();
  auto second = rig_.start_bridge(link_, "kill_bridge_2", true);
  rig_.set_pose(kPoseB);
  ASSERT_TRUE(rig_.pump_until(
      [&] { return rig_.status && rig_.status->link_state == trocar::bridge_status_t::LINK_CONNECTED; }, 10.0));
  ASSERT_TRUE(rig_.wait_settled(*harness_, a_, 10.0)) << "the restarted bridge moved a servo without a re-arm";
  rig_.pump_until([] { return false; }, 1.0);
  ASSERT_TRUE(rig_.wait_settled(*harness_, a_, 5.0)) << "the restarted bridge moved a servo without a re-arm";
  EXPECT_NE(rig_.bridge_heartbeat.find("armed=no"), std::string::npos) << rig_.bridge_heartbeat;
  rig_.request_clear();
  const Pulses b = rig_.set_pose(kPoseB);
  ASSERT_TRUE(rig_.wait_settled(*harness_, b, 20.0)) << second->log();
  EXPECT_EQ(second->stop(SIGTERM, 5.0).code, 0);
}

TEST_F(BridgeFirmware, GarbageOnTheLineChangesNoPulse) {
  ASSERT_NO_FATAL_FAILURE(start_at_pose_a("garbage"));
  {
    // A second writer on the line: its bytes reach the firmware between the bridge's frames. The
    // bridge's flock() does not stop a plain open (TIOCEXCL, which would, is not used on a pty).
    RawLink noise(link_);
    std::mt19937 rng(11);
    const double t0 = monotonic_s();
    while (monotonic_s() - t0 < 1.0) {
      std::vector<std::uint8_t> junk = {0x00};
      const std::size_t n = 1 + rng() % 40;
      for (std::size_t i = 0; i < n; ++i) junk.push_back(static_cast<std::uint8_t>(rng()));
      junk.push_back(0x00);
      noise.write_bytes(junk);
      rig_.pump_until([] { return false; }, 0.015);
    }
  }
  harness_->poll_lines();
  const auto held = rig_.wait_settled(*harness_, a_, 5.0);
  ASSERT_TRUE(held) << "garbage moved a servo";
  ASSERT_TRUE(rig_.pump_until(
      [&] { return rig_.status && rig_.status->framing_errors + rig_.status->crc_errors > 0; }, 5.0));
  std::cout << "[ figures  ] after 1 s of garbage: bridge_status crc_errors " << rig_.status->crc_errors
            << ", framing_errors " << rig_.status->framing_errors << "; pulses within " << *held << " us\n";
  EXPECT_NE(rig_.bridge_heartbeat.find("armed=yes"), std::string::npos) << rig_.bridge_heartbeat;
  EXPECT_EQ(bridge_->stop(SIGTERM, 5.0).code, 0);
}

TEST_F(BridgeFirmware, ClosingThePseudoTerminalTakesTheLinkDownAndTheBridgeRecoversWhenItReturns) {
  ASSERT_NO_FATAL_FAILURE(start_at_pose_a("hangup"));
  harness_->stop();  // the master side closes, the link path disappears
  ASSERT_TRUE(rig_.pump_until(
      [&] { return rig_.status && rig_.status->link_state == trocar::bridge_status_t::LINK_DISCONNECTED; }, 10.0))
      << bridge_->log();
  rig_.pump_until([] { return false; }, 1.0);  // retries with backoff meanwhile
  ASSERT_TRUE(bridge_->running());
  harness_ = std::make_unique<Harness>(link_, "hangup_harness_2");  // a new pty behind the same link path
  const double t_back = monotonic_s();
  ASSERT_TRUE(rig_.pump_until(
      [&] { return rig_.status && rig_.status->link_state == trocar::bridge_status_t::LINK_CONNECTED; }, 15.0))
      << bridge_->log();
  const double reconnect_s = monotonic_s() - t_back;
  EXPECT_GE(rig_.status->reconnects, 1);
  std::cout << "[ figures  ] reconnect: link connected " << reconnect_s * 1e3
            << " ms after the pty returned (backoff <= 2 s)\n";
  // Fresh firmware, not re-armed: no pulses at all until asked.
  rig_.pump_until([] { return false; }, 1.0);
  for (const auto& r : harness_->poll_lines()) ASSERT_TRUE(no_pulses(r)) << r.dump();
  rig_.request_clear();
  ASSERT_TRUE(rig_.wait_settled(*harness_, a_, 20.0)) << bridge_->log();
  EXPECT_EQ(bridge_->stop(SIGTERM, 5.0).code, 0);
}

// Finding: --auto-arm armed without any accepted clear whatever the port, a real arm's included. It
// is for the simulated firmware's pseudo-terminal (trocar demo --arm-backend firmware-sim, the tests
// above); on anything else trocar-bridge exits at start-up naming the port.
TEST(TrocarBridge, AutoArmOnAnythingButAPseudoTerminalExitsAtStartUpNamingThePort) {
  const std::vector<std::vector<std::string>> ports = {
      {"--port", "auto"}, {"--port", "/dev/ttyACM7"}, {"--port", "/dev/null", "--transport", "termios"}};
  for (const auto& port : ports) {
    std::vector<std::string> args = port;
    for (const char* a : {"--lcm-url", "memq://", "--auto-arm", "--calibration", kCalibration.c_str()}) {
      args.emplace_back(a);
    }
    ChildProcess bridge(TROCAR_BRIDGE_EXE, args, log_path("auto_arm_refused"));
    const auto end = bridge.wait(5.0);
    EXPECT_TRUE(end.exited && end.code != 0) << port[1] << ": still running or exit 0\n" << bridge.log();
    EXPECT_NE(bridge.log().find("--auto-arm"), std::string::npos) << bridge.log();
    EXPECT_NE(bridge.log().find(port[1] + " is not a pseudo-terminal"), std::string::npos) << bridge.log();
  }
}

}  // namespace
