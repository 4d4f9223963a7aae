// The real firmware (avr-gcc ELF) in simavr through trocar-firmware-sim, driven over its
// pseudo-terminal by a tiny client speaking the real protocol: commanded pulses appear on all six
// pins within 1 µs, the slew limit and clamps hold, the watchdog trips after 250 ms ± 20 % and holds
// the pulses until an explicit re-arm, garbage and a restarted host move nothing.
//
// Each test starts its own simulator (fresh firmware, power-up state) and runs in real time.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <functional>
#include <iostream>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "trocar/bridge/protocol.hpp"

namespace {

using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;
using trocar::bridge::Pulses;
namespace wire = trocar::wire;
using wire::Packet;
using wire::PacketType;

constexpr double kPulseTolUs = 1.0;    // commanded vs measured pulse width
constexpr double kWatchdogMs = 250.0;  // firmware default
constexpr double kWatchdogTol = 0.20;  // ±20 %
constexpr int kSettledReports = 3;     // consecutive 0.1 s reports that must all be within tolerance

// ---- the simulator process -------------------------------------------------------------------------

//! trocar-firmware-sim as a child process; its JSON lines are collected by a reader thread.
class Simulator {
 public:
  explicit Simulator(const std::string& elf, const std::string& mmcu = "atmega328p") {
    int fds[2];
    if (pipe(fds) != 0) throw std::runtime_error("pipe failed");
    pid_ = fork();
    if (pid_ == 0) {
      dup2(fds[1], STDOUT_FILENO);
      close(fds[0]);
      close(fds[1]);
      execl(TROCAR_FIRMWARE_SIM, TROCAR_FIRMWARE_SIM, elf.c_str(), "--mmcu", mmcu.c_str(), "--report-period", "0.1",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    close(fds[1]);
    out_ = fdopen(fds[0], "r");
    reader_ = std::thread([this] { read_lines(); });
    const auto ready = wait_line([](const nlohmann::json& j) { return j["event"] == "ready"; }, 20s);
    if (!ready) throw std::runtime_error("trocar-firmware-sim did not start");
    pty_ = (*ready)["pty"].get<std::string>();
  }

  ~Simulator() {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    reader_.join();
    std::fclose(out_);
  }

  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  const std::string& pty() const { return pty_; }

  //! The first line, not seen by an earlier wait, for which `match` holds.
  std::optional<nlohmann::json> wait_line(const std::function<bool(const nlohmann::json&)>& match,
                                          Clock::duration timeout) {
    std::unique_lock lock(mutex_);
    const auto deadline = Clock::now() + timeout;
    while (true) {
      while (!lines_.empty()) {
        nlohmann::json j = std::move(lines_.front());
        lines_.pop_front();
        if (j.contains("lag_events")) lag_events_ = j["lag_events"].get<int>();
        if (match(j)) return j;
      }
      if (closed_ || cv_.wait_until(lock, deadline) == std::cv_status::timeout) {
        if (lines_.empty()) return std::nullopt;
      }
    }
  }

  //! Drops every line received so far (reports from before the current step).
  void discard_lines() {
    std::lock_guard lock(mutex_);
    for (const auto& j : lines_) {
      if (j.contains("lag_events")) lag_events_ = j["lag_events"].get<int>();
    }
    lines_.clear();
  }

  //! Times the simulator fell behind wall time and restarted its pacing, up to the last line read.
  int lag_events() const {
    std::lock_guard lock(mutex_);
    return lag_events_;
  }

 private:
  void read_lines() {
    char buf[4096];
    while (std::fgets(buf, sizeof(buf), out_) != nullptr) {
      auto j = nlohmann::json::parse(buf, nullptr, false);
      if (j.is_discarded()) continue;
      std::lock_guard lock(mutex_);
      lines_.push_back(std::move(j));
      cv_.notify_all();
    }
    std::lock_guard lock(mutex_);
    closed_ = true;
    cv_.notify_all();
  }

  pid_t pid_ = -1;
  std::FILE* out_ = nullptr;
  std::thread reader_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<nlohmann::json> lines_;
  bool closed_ = false;
  int lag_events_ = 0;
  std::string pty_;
};

// ---- the test client -------------------------------------------------------------------------------

//! A raw termios connection to the firmware's pty: sends packets with increasing sequence numbers,
//! receives whole packets. send() may be called from a second thread.
class Link {
 public:
  explicit Link(const std::string& path, std::uint16_t first_seq = 0) : seq_(first_seq) {
    fd_ = open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) throw std::runtime_error("cannot open " + path);
    termios tio{};
    tcgetattr(fd_, &tio);
    cfmakeraw(&tio);
    cfsetispeed(&tio, B115200);
    cfsetospeed(&tio, B115200);
    tcsetattr(fd_, TCSANOW, &tio);
  }
  ~Link() { close(fd_); }
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;

  //! Sends `p` with the next sequence number; returns that number.
  std::uint16_t send(Packet p) {
    std::lock_guard lock(write_mutex_);
    p.seq = seq_++;
    trocar::bridge::EncodedFrame f;
    EXPECT_EQ(trocar::bridge::encode(p, f), wire::Status::kOk);
    write_all(f.view());
    return p.seq;
  }

  //! Writes raw bytes (garbage tests).
  void send_raw(std::span<const std::uint8_t> bytes) {
    std::lock_guard lock(write_mutex_);
    write_all(bytes);
  }

  //! The next packet from the firmware, or nullopt after `timeout`.
  std::optional<Packet> receive(Clock::duration timeout) {
    const auto deadline = Clock::now() + timeout;
    while (true) {
      if (!pending_.empty()) {
        Packet p = pending_.front();
        pending_.pop_front();
        return p;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() < 0) return std::nullopt;
      pollfd pfd{fd_, POLLIN, 0};
      if (poll(&pfd, 1, static_cast<int>(left.count()) + 1) <= 0) continue;
      std::uint8_t buf[256];
      const ssize_t n = read(fd_, buf, sizeof(buf));
      if (n <= 0) continue;
      trocar::bridge::feed(accumulator_, std::span<const std::uint8_t>(buf, static_cast<std::size_t>(n)),
                           [&](wire::Status s, const Packet& p) {
                             if (s == wire::Status::kOk) pending_.push_back(p);
                           });
    }
  }

  //! The first packet for which `match` holds, skipping others, or nullopt after `timeout`.
  std::optional<Packet> receive_until(const std::function<bool(const Packet&)>& match, Clock::duration timeout) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      auto p = receive(deadline - Clock::now());
      if (p && match(*p)) return p;
    }
    return std::nullopt;
  }

  //! Sends `request` and returns the status answering it (matched by ack_seq).
  std::optional<wire::StatusBody> request_status(const Packet& request, Clock::duration timeout = 2s) {
    const std::uint16_t seq = send(request);
    const auto p = receive_until(
        [&](const Packet& r) { return r.type == PacketType::kStatus && r.status.ack_seq == seq; }, timeout);
    if (!p) return std::nullopt;
    return p->status;
  }

 private:
  void write_all(std::span<const std::uint8_t> bytes) {
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = write(fd_, bytes.data() + done, bytes.size() - done);
      if (n > 0) {
        done += static_cast<std::size_t>(n);
      } else {
        pollfd pfd{fd_, POLLOUT, 0};
        poll(&pfd, 1, 10);
      }
    }
  }

  int fd_ = -1;
  std::mutex write_mutex_;
  std::uint16_t seq_;
  wire::FrameAccumulator accumulator_;
  std::deque<Packet> pending_;
};

//! Sends a command every 20 ms (the 50 Hz servo rate) from its own thread, as the bridge will.
class CommandStream {
 public:
  CommandStream(Link& link, const Pulses& pulses) : link_(link), pulses_(pulses) {
    thread_ = std::thread([this] {
      auto next = Clock::now();
      while (!stop_) {
        Pulses p;
        {
          std::lock_guard lock(mutex_);
          p = pulses_;
        }
        link_.send(trocar::bridge::make_command(0, p));
        next += 20ms;
        std::this_thread::sleep_until(next);
      }
    });
  }
  ~CommandStream() { stop(); }
  CommandStream(const CommandStream&) = delete;
  CommandStream& operator=(const CommandStream&) = delete;

  void set(const Pulses& pulses) {
    std::lock_guard lock(mutex_);
    pulses_ = pulses;
  }
  //! Stops sending; returns when the last command has been written.
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }

 private:
  Link& link_;
  std::mutex mutex_;
  Pulses pulses_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// ---- helpers ---------------------------------------------------------------------------------------

bool is_pulses(const nlohmann::json& j) { return j["event"] == "pulses"; }

//! Largest |measured - expected| over one report, every pulse of every pin; +inf if a pin had none.
double report_error(const nlohmann::json& report, const Pulses& expected) {
  double worst = 0.0;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    if (report["count"][i].get<int>() == 0) return INFINITY;
    worst = std::max(worst, std::abs(report["min_us"][i].get<double>() - expected[i]));
    worst = std::max(worst, std::abs(report["max_us"][i].get<double>() - expected[i]));
  }
  return worst;
}

//! Waits for kSettledReports consecutive reports within kPulseTolUs of `expected`; returns the
//! largest error over those reports, or nullopt on timeout.
std::optional<double> wait_settled(Simulator& sim, const Pulses& expected, Clock::duration timeout) {
  const auto deadline = Clock::now() + timeout;
  int good = 0;
  double worst = 0.0;
  while (Clock::now() < deadline) {
    const auto r = sim.wait_line(is_pulses, deadline - Clock::now());
    if (!r) break;
    const double e = report_error(*r, expected);
    if (e <= kPulseTolUs) {
      worst = std::max(worst, e);
      if (++good == kSettledReports) return worst;
    } else {
      good = 0;
      worst = 0.0;
    }
  }
  return std::nullopt;
}

std::optional<wire::StatusBody> arm(Link& link) { return link.request_status(trocar::bridge::make_arm(0)); }

//! Arms the firmware over `link` and streams `pose` until the pins settle on it (then the stream
//! stops); the largest pulse error once settled, nullopt when arming or settling failed.
std::optional<double> settle_armed(Simulator& sim, Link& link, const Pulses& pose) {
  if (!arm(link)) return std::nullopt;
  CommandStream stream(link, pose);
  return wait_settled(sim, pose, 5s);
}

constexpr Pulses kFirstPose = {1100, 1250, 1400, 1550, 1700, 1850};
constexpr Pulses kSecondPose = {1900, 1800, 1650, 1350, 1200, 1000};

// ---- tests -----------------------------------------------------------------------------------------

TEST(FirmwareSim, AnswersPingWithItsIdentityAndStartsDisarmedWithoutPulses) {
  Simulator sim(TROCAR_FIRMWARE_UNO_ELF);
  Link link(sim.pty());
  link.send(trocar::bridge::make_ping(0, 0xC0FFEE));
  const auto pong = link.receive_until([](const Packet& p) { return p.type == PacketType::kPong; }, 2s);
  ASSERT_TRUE(pong);
  EXPECT_EQ(pong->pong.token, 0xC0FFEEu);
  EXPECT_EQ(pong->pong.protocol_version, wire::kProtocolVersion);
  EXPECT_EQ(pong->pong.board, wire::kBoardAtmega328p);
  const auto status = link.request_status(trocar::bridge::make_get_status(0));
  ASSERT_TRUE(status);
  EXPECT_EQ(status->state, wire::ArmState::kDisarmed);
  EXPECT_EQ(status->flags & wire::kStatusFlagOutputsActive, 0);
  sim.discard_lines();
  const auto report = sim.wait_line(is_pulses, 2s);
  ASSERT_TRUE(report);
  for (int i = 0; i < 6; ++i) EXPECT_EQ((*report)["count"][i].get<int>(), 0) << "pin " << i;
}

TEST(FirmwareSim, CommandedPulsesAppearOnAllSixPinsWithinOneMicrosecond) {
  Simulator sim(TROCAR_FIRMWARE_UNO_ELF);
  Link link(sim.pty());
  const auto armed = arm(link);
  ASSERT_TRUE(armed);
  ASSERT_EQ(armed->state, wire::ArmState::kArmed);

  CommandStream stream(link, kFirstPose);
  const auto first = wait_settled(sim, kFirstPose, 5s);
  ASSERT_TRUE(first) << "pulses never matched the first pose";
  stream.set(kSecondPose);  // up to 850 µs away: 0.43 s at the default 2000 µs/s
  const auto second = wait_settled(sim, kSecondPose, 5s);
  ASSERT_TRUE(second) << "pulses never matched the second pose";
  std::cout << "[ figures  ] pulse error, worst over " << kSettledReports << " reports x 6 pins: first pose " << *first
            << " us, second pose " << *second << " us\n";
  const auto report = sim.wait_line(is_pulses, 1s);
  ASSERT_TRUE(report);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR((*report)["period_us"][i].get<double>(), 20000.0, 1.0) << "pin " << i;
}

TEST(FirmwareSim, SlewRateLimitsEveryStepAndClampsApplyTheLimits) {
  Simulator sim(TROCAR_FIRMWARE_UNO_ELF);
  Link link(sim.pty());
  wire::ConfigBody config = wire::default_config();
  config.slew_us_per_s = 1000;
  config.pulse_min_us[5] = 1200;  // joint 6 limited to [1200, 1800]
  config.pulse_max_us[5] = 1800;
  const auto configured = link.request_status(trocar::bridge::make_config(0, config));
  ASSERT_TRUE(configured);
  EXPECT_EQ(configured->ack_result, wire::RequestResult::kOk);
  ASSERT_TRUE(arm(link));
  const auto refused = link.request_status(trocar::bridge::make_config(0, config));
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->ack_result, wire::RequestResult::kRefusedArmed);

  const Pulses start = {1000, 1000, 1000, 1000, 1000, 1000};
  const Pulses start_clamped = {1000, 1000, 1000, 1000, 1000, 1200};
  CommandStream stream(link, start);
  ASSERT_TRUE(wait_settled(sim, start_clamped, 5s));
  const Pulses target = {2000, 1500, 1000, 1000, 1000, 2000};  // joint 6 clamped to 1800
  stream.set(target);
  // At 1000 µs/s joint 1 needs 1 s for 1000 µs; consecutive 0.1 s reports must differ by <= 100 µs
  // (plus a frame of rounding) and the whole move must take about a second.
  double previous = 1000.0;
  double max_step = 0.0;
  const auto t0 = Clock::now();
  while (previous < 2000.0 - kPulseTolUs && Clock::now() - t0 < 5s) {
    const auto r = sim.wait_line(is_pulses, 1s);
    ASSERT_TRUE(r);
    const double now = (*r)["max_us"][0].get<double>();
    max_step = std::max(max_step, now - previous);
    previous = now;
  }
  const double move_s = std::chrono::duration<double>(Clock::now() - t0).count();
  std::cout << "[ figures  ] slew 1000 us/s: largest change per 0.1 s report " << max_step << " us, 1000 us in "
            << move_s << " s\n";
  EXPECT_LE(max_step, 100.0 + 20.0 + kPulseTolUs);
  EXPECT_GT(move_s, 0.8);
  const Pulses expected = {2000, 1500, 1000, 1000, 1000, 1800};
  ASSERT_TRUE(wait_settled(sim, expected, 3s));
  const auto status = link.request_status(trocar::bridge::make_get_status(0));
  ASSERT_TRUE(status);
  EXPECT_NE(status->flags & wire::kStatusFlagClamped, 0);
  EXPECT_EQ(status->applied_us[5], 1800);
}

TEST(FirmwareSim, WatchdogFaultsAfter250msHoldsThePulsesAndRefusesMotionUntilRearmed) {
  Simulator sim(TROCAR_FIRMWARE_UNO_ELF);
  Link link(sim.pty());
  ASSERT_TRUE(settle_armed(sim, link, kFirstPose));
  // The host goes quiet after one last command, whose status gives the firmware clock at receipt.
  const int lag_before = sim.lag_events();
  const auto last = link.request_status(trocar::bridge::make_command(0, kFirstPose, wire::kCommandFlagRequestStatus));
  const auto t_last = Clock::now();
  ASSERT_TRUE(last);
  ASSERT_EQ(last->state, wire::ArmState::kArmed);
  const auto fault = link.receive_until(
      [](const Packet& p) { return p.type == PacketType::kStatus && p.status.state == wire::ArmState::kFault; }, 2s);
  const auto t_fault = Clock::now();
  ASSERT_TRUE(fault);
  EXPECT_EQ(fault->status.fault, wire::FaultReason::kWatchdog);
  EXPECT_NE(fault->status.flags & wire::kStatusFlagUnsolicited, 0);
  EXPECT_EQ(fault->status.watchdog_trips, 1u);
  const double firmware_ms = static_cast<double>(fault->status.uptime_ms - last->uptime_ms);
  const double wall_ms = std::chrono::duration<double, std::milli>(t_fault - t_last).count();
  std::cout << "[ figures  ] watchdog: FAULT " << firmware_ms << " ms after the last command (firmware clock), "
            << wall_ms << " ms (wall clock, host side)\n";
  EXPECT_NEAR(firmware_ms, kWatchdogMs, kWatchdogMs * kWatchdogTol);
  sim.discard_lines();
  if (sim.lag_events() == lag_before) {
    EXPECT_NEAR(wall_ms, kWatchdogMs, kWatchdogMs * kWatchdogTol);
  } else {
    std::cout << "[ note     ] simulator fell behind wall time during the wait; wall-clock check skipped\n";
  }

  // Held: the same pulses keep coming, and new commands are refused.
  ASSERT_TRUE(wait_settled(sim, kFirstPose, 2s));
  const auto refused =
      link.request_status(trocar::bridge::make_command(0, kSecondPose, wire::kCommandFlagRequestStatus));
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->ack_result, wire::RequestResult::kNotArmed);
  EXPECT_EQ(refused->state, wire::ArmState::kFault);
  {
    CommandStream stream(link, kSecondPose);
    ASSERT_TRUE(wait_settled(sim, kFirstPose, 2s)) << "a command moved a servo while in FAULT";
  }
  // Explicit re-arm: motion again.
  const auto rearmed = arm(link);
  ASSERT_TRUE(rearmed);
  EXPECT_EQ(rearmed->state, wire::ArmState::kArmed);
  CommandStream stream(link, kSecondPose);
  ASSERT_TRUE(wait_settled(sim, kSecondPose, 5s));
}

TEST(FirmwareSim, GarbageOnTheLineChangesNoPulse) {
  Simulator sim(TROCAR_FIRMWARE_UNO_ELF);
  Link link(sim.pty());
  ASSERT_TRUE(arm(link));
  CommandStream stream(link, kFirstPose);
  ASSERT_TRUE(wait_settled(sim, kFirstPose, 5s));
  std::mt19937 rng(7);
  const auto t0 = Clock::now();
  while (Clock::now() - t0 < 1s) {
    // Random bytes closed by a delimiter, so the junk is a frame of its own and the commands around
    // it survive (unterminated junk swallows the next command, and enough of that trips the watchdog:
    // also no motion, but not what this test is about).
    std::vector<std::uint8_t> junk(1 + rng() % 40);
    for (auto& b : junk) b = static_cast<std::uint8_t>(rng());
    junk.push_back(0x00);
    link.send_raw(junk);
    std::this_thread::sleep_for(15ms);
  }
  sim.discard_lines();
  const auto held = wait_settled(sim, kFirstPose, 2s);
  ASSERT_TRUE(held) << "garbage moved a servo";
  const auto status = link.request_status(trocar::bridge::make_get_status(0));
  ASSERT_TRUE(status);
  EXPECT_EQ(status->state, wire::ArmState::kArmed);
  EXPECT_GT(status->crc_errors + status->framing_errors + status->rejected, 0u);
  std::cout << "[ figures  ] after 1 s of garbage: crc_errors " << status->crc_errors << ", framing_errors "
            << status->framing_errors << ", rejected " << status->rejected << ", dropped " << status->dropped
            << "; pulses within " << *held << " us\n";
}

TEST(FirmwareSim, ARestartedHostMovesNothingUntilItRearms) {
  Simulator sim(TROCAR_FIRMWARE_UNO_ELF);
  {
    Link first(sim.pty(), 1000);
    ASSERT_TRUE(settle_armed(sim, first, kFirstPose));
  }
  // A new host process: its sequence numbers restart at 0, behind the old host's, so even before the
  // watchdog trips its commands are stale.
  Link second(sim.pty(), 0);
  const auto stale =
      second.request_status(trocar::bridge::make_command(0, kSecondPose, wire::kCommandFlagRequestStatus));
  ASSERT_TRUE(stale);
  EXPECT_EQ(stale->ack_result, wire::RequestResult::kStaleSequence);
  {
    CommandStream stream(second, kSecondPose);
    ASSERT_TRUE(wait_settled(sim, kFirstPose, 2s)) << "the restarted host moved a servo without arming";
  }
  ASSERT_TRUE(arm(second));
  CommandStream stream(second, kSecondPose);
  ASSERT_TRUE(wait_settled(sim, kSecondPose, 5s));
}

TEST(FirmwareSim, MegaBuildDrivesTheSamePulsesOnItsPins) {
  Simulator sim(TROCAR_FIRMWARE_MEGA_ELF, "atmega2560");
  Link link(sim.pty());
  link.send(trocar::bridge::make_ping(0, 1));
  const auto pong = link.receive_until([](const Packet& p) { return p.type == PacketType::kPong; }, 2s);
  ASSERT_TRUE(pong);
  EXPECT_EQ(pong->pong.board, wire::kBoardAtmega2560);
  const auto err = settle_armed(sim, link, kFirstPose);
  ASSERT_TRUE(err);
  std::cout << "[ figures  ] Mega: pulse error " << *err << " us\n";
}

}  // namespace
