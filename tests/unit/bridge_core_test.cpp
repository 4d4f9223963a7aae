// BridgeCore (trocar-bridge's decisions) driven directly with explicit times, no LCM: its far end is
// the firmware's own safety logic (firmware::ServoSupervisor, compiled for the host), so arming,
// disarming, slew and watchdog answer exactly as on the board.
#include "bridge_core.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "servo_supervisor.h"
#include "trocar/error.hpp"

namespace trocar::bridge {
namespace {

using service::kSafetyCommandMaxAge;

// auth.writer of the bridge's inputs, as their LcmNode would sign them.
constexpr int64_t kController = 0x0c0c000000000001;  //!< rcm_controller
constexpr int64_t kMonitor = 0x3030000000000001;     //!< distance_monitor
constexpr int64_t kOperator = 0x0b0b000000000001;    //!< one `trocar safety` invocation

constexpr int64_t kMs = 1000;                     // [us]
constexpr int64_t kTick = 20 * kMs;               // 50 Hz [us]
constexpr int64_t kWall = 1'700'000'000'000'000;  // wall clock = monotonic + kWall [us]
constexpr double kRoundingUs = 1.0;               // a ramped pulse is rounded to whole µs

ArmModel lab_arm() { return load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml"); }
Calibration lab_calibration() {
  return load_calibration(std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml");
}

const std::vector<double> kPoseA = {0.1, 1.0, 0.5, -0.2, -0.3, 1.5};
const std::vector<double> kPoseB = {-0.4, 0.6, 1.2, 0.3, 0.2, 0.5};

//! BridgeCore wired to the firmware's ServoSupervisor through a perfect line, on one manual clock.
class Rig {
 public:
  explicit Rig(BridgeConfig config = {}, ArmModel arm = lab_arm())
      : cal_(lab_calibration()), core_(std::move(arm), cal_, config, now_) {
    state_ = core_.make_state_message();
  }

  // --- time ----------------------------------------------------------------------------------
  //! n servo periods: the firmware's frame and watchdog, then the bridge's tick.
  void step(int n = 1) {
    for (int i = 0; i < n; ++i) {
      now_ += kTick;
      fw_ms_ += 20;
      fw_->step_frames(1);
      wire::Packet reply{};
      if (port_open_ && fw_->poll(fw_ms_, &reply)) deliver(reply);
      std::vector<wire::Packet> arrived;
      arrived.swap(on_the_line_);
      for (const wire::Packet& r : arrived) deliver(r);
      if (!arrived.empty()) pump();
      core_.tick(now_);
      pump();
    }
  }
  //! n periods with the monitor's OK and `q` commanded in each.
  void run(const std::vector<double>& q, int n) {
    for (int i = 0; i < n; ++i) {
      monitor(safety_t::STATE_OK);
      command(q);
      step();
    }
  }

  // --- inputs --------------------------------------------------------------------------------
  service::Verdict command(const std::vector<double>& q) {
    joint_command_t c{};
    c.utime = kWall + now_;
    c.seq = command_seq_++;
    c.mode = joint_command_t::MODE_TRACK;
    c.num_joints = 6;
    c.positions = q;
    c.velocities.assign(6, 0.0);
    c.auth.writer = command_writer;
    const service::Verdict v = core_.on_command(c, now_, kWall + now_);
    pump();
    return v;
  }
  //! A monitor verdict naming the clear it accepted last (none until accept()).
  service::Verdict monitor(std::int8_t state, std::int8_t cause = safety_t::CAUSE_NONE, int64_t seq = -1) {
    safety_t s{};
    s.utime = kWall + now_;
    s.seq = seq >= 0 ? seq : monitor_seq_++;
    s.state = state;
    s.cause = cause;
    s.latched = state == safety_t::STATE_STOP;
    s.reason = state == safety_t::STATE_STOP ? "link 4 clearance 0.001 m < 0.002 m" : "";
    s.source = "distance_monitor";
    s.clear_writer = accepted_.writer;
    s.clear_seq = accepted_.seq;
    s.auth.writer = monitor_writer;
    const service::Verdict v = core_.on_safety(s, now_, kWall + now_);
    pump();
    return v;
  }
  //! An operator's safety command stamped `age` [us] ago by its sender's clock; returns its id.
  service::ClearId operate(std::int8_t request, int64_t age = 0, service::Verdict* verdict = nullptr) {
    safety_command_t c{};
    c.utime = kWall + now_ - age;
    c.seq = operator_seq_++;
    c.request = request;
    c.who = "test";
    c.reason = "unit test";
    c.auth.writer = kOperator;
    const service::Verdict v = core_.on_safety_command(c, now_, kWall + now_);
    if (verdict != nullptr) *verdict = v;
    pump();
    return {kOperator, c.seq};
  }
  //! The monitor accepts `clear`: its verdicts name it from now on.
  void accept(const service::ClearId& clear) { accepted_ = clear; }
  //! An operator's clear that the monitor accepts at once.
  void clear() { accept(operate(safety_command_t::REQUEST_CLEAR)); }
  //! An earlier host session armed the firmware (and died): ARMED, default configuration.
  void arm_firmware_elsewhere() {
    wire::Packet arm = make_arm(0);
    arm.seq = 7;
    wire::Packet reply{};
    fw_->handle(arm, fw_ms_, &reply);
  }
  //! The board resets (power glitch, a DTR pulse): a new firmware on the same open port.
  void reset_firmware() {
    fw_ = std::make_unique<firmware::ServoSupervisor>(wire::kBoardAtmega328p);
    fw_ms_ = 0;
  }

  // --- what happened -------------------------------------------------------------------------
  Pulses expected(const std::vector<double>& q) const {
    Pulses p{};
    EXPECT_EQ(cal_.to_pulses(q.data(), p), MapStatus::kOk);
    return p;
  }
  //! The configuration the firmware runs with (GET_CONFIG asked of a copy: the bridge's line and
  //! the firmware's sequence numbers stay as they are).
  wire::ConfigBody firmware_config() const {
    firmware::ServoSupervisor copy = *fw_;
    wire::Packet ask{};
    ask.type = wire::PacketType::kGetConfig;
    wire::Packet reply{};
    EXPECT_TRUE(copy.handle(ask, fw_ms_, &reply));
    return reply.config;
  }
  //! True when the firmware runs with the bridge's calibration limits and slew, not its defaults.
  ::testing::AssertionResult configured_by_bridge() {
    const wire::ConfigBody c = firmware_config();
    if (c.slew_us_per_s != core_.firmware_slew()) {
      return ::testing::AssertionFailure()
             << "firmware slew " << c.slew_us_per_s << " us/s, bridge's " << core_.firmware_slew() << " us/s";
    }
    for (std::size_t j = 0; j < 6; ++j) {
      if (c.pulse_min_us[j] != cal_.joints[j].min_us || c.pulse_max_us[j] != cal_.joints[j].max_us) {
        return ::testing::AssertionFailure()
               << "joint " << j + 1 << " pulse limits [" << c.pulse_min_us[j] << ", " << c.pulse_max_us[j]
               << "] us, calibration [" << cal_.joints[j].min_us << ", " << cal_.joints[j].max_us << "] us";
      }
    }
    return ::testing::AssertionSuccess();
  }
  Pulses applied() const {
    Pulses p{};
    for (std::size_t i = 0; i < p.size(); ++i) p[i] = fw_->applied_us()[i];
    return p;
  }
  //! Pulses of every non-hold command sent, in order.
  const std::vector<Pulses>& moves() const { return moves_; }
  int count(wire::PacketType type) const {
    int n = 0;
    for (const auto& p : sent_) n += p.type == type ? 1 : 0;
    return n;
  }
  bool logged(const std::string& part) const {
    for (const auto& e : events_) {
      if (e.find(part) != std::string::npos) return true;
    }
    return false;
  }

  BridgeCore& core() { return core_; }
  firmware::ServoSupervisor& fw() { return *fw_; }
  const bridge_status_t& status() const { return status_; }
  const joint_state_t& state() const { return state_; }
  int64_t now() const { return now_; }
  void advance(int64_t dt) { now_ += dt; }
  bool port_present = true;
  //! The port is a pseudo-terminal (the simulated firmware's), as --auto-arm needs.
  bool pseudo_terminal = true;
  //! The firmware's answers reach the bridge one period later (serial latency), not at once.
  bool delay_replies = false;
  //! Disarm packets still to be lost on the line (not reaching the firmware) [count].
  int lose_disarms = 0;
  //! auth.writer of the monitor's verdicts (a restart is a new one) and of the commands.
  int64_t monitor_writer = kMonitor;
  int64_t command_writer = kController;

 private:
  void deliver(const wire::Packet& reply) { core_.on_frame(wire::Status::kOk, reply, now_); }
  void pump() {
    for (int round = 0; round < 16; ++round) {
      const BridgeOutput out = core_.take_output();
      if (out.empty()) return;
      for (std::size_t i = 0; i < out.event_count; ++i) events_.emplace_back(out.events[i].text.data());
      if (out.close_port) port_open_ = false;
      if (out.open_port) {
        port_open_ = port_present;
        if (port_open_) {
          core_.on_port_opened("/dev/sim", pseudo_terminal, now_);
        } else {
          core_.on_port_failed("cannot open /dev/sim: No such file or directory", now_);
        }
      }
      for (std::size_t i = 0; port_open_ && i < out.packet_count; ++i) {
        const wire::Packet& p = out.packets[i];
        sent_.push_back(p);
        if (p.type == wire::PacketType::kCommand && (p.command.flags & wire::kCommandFlagHold) == 0) {
          Pulses q{};
          for (std::size_t j = 0; j < q.size(); ++j) q[j] = p.command.pulse_us[j];
          moves_.push_back(q);
        }
        if (p.type == wire::PacketType::kDisarm && lose_disarms > 0) {
          --lose_disarms;
          continue;
        }
        wire::Packet reply{};
        if (!fw_->handle(p, fw_ms_, &reply)) continue;
        if (delay_replies) {
          on_the_line_.push_back(reply);
        } else {
          deliver(reply);
        }
      }
      if (out.publish_state) core_.fill_state(state_, kWall + now_);
      if (out.publish_status) core_.fill_status(status_, kWall + now_);
    }
  }

  int64_t now_ = 1'000'000;
  std::uint32_t fw_ms_ = 0;
  Calibration cal_;
  BridgeCore core_;
  std::unique_ptr<firmware::ServoSupervisor> fw_ = std::make_unique<firmware::ServoSupervisor>(wire::kBoardAtmega328p);
  bool port_open_ = false;
  service::ClearId accepted_{};
  int64_t command_seq_ = 0, monitor_seq_ = 0, operator_seq_ = 0;
  std::vector<wire::Packet> sent_;
  std::vector<wire::Packet> on_the_line_;  // answers not yet delivered (delay_replies)
  std::vector<Pulses> moves_;
  std::vector<std::string> events_;
  joint_state_t state_{};
  bridge_status_t status_{};
};

BridgeConfig auto_arm() {
  BridgeConfig c;
  c.auto_arm = true;
  return c;
}

//! Largest change of any joint between consecutive commanded pulses, per joint [µs].
std::array<double, 6> largest_steps(const std::vector<Pulses>& moves, std::size_t from) {
  std::array<double, 6> worst{};
  for (std::size_t k = from + 1; k < moves.size(); ++k) {
    for (std::size_t j = 0; j < 6; ++j) {
      worst[j] = std::max(worst[j], std::abs(static_cast<double>(moves[k][j]) - static_cast<double>(moves[k - 1][j])));
    }
  }
  return worst;
}

// --- arming and the latch ------------------------------------------------------------------------

TEST(BridgeCore, StartsLatchedAndArmsOnlyWhenTheMonitorNamesAClearItReceived) {
  Rig rig;
  rig.run(kPoseA, 10);
  EXPECT_EQ(rig.core().link_state(), LinkState::kConnected);
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_EQ(rig.count(wire::PacketType::kArm), 0);
  const service::ClearId clear = rig.operate(safety_command_t::REQUEST_CLEAR);
  rig.run(kPoseA, 10);
  EXPECT_FALSE(rig.core().armed()) << "a clear the monitor has not accepted releases nothing";
  rig.accept(clear);
  rig.run(kPoseA, 60);
  EXPECT_TRUE(rig.core().armed());
  EXPECT_FALSE(rig.core().latch().latched());
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
}

TEST(BridgeCore, AClearTheMonitorDidNotAcceptReleasesNothingWhateverComesNext) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  rig.monitor(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE);
  rig.step();
  ASSERT_TRUE(rig.core().latch().latched());
  const service::ClearId refused = rig.operate(safety_command_t::REQUEST_CLEAR);  // the monitor refuses it
  rig.accept({refused.writer, refused.seq + 7});  // it names another clear (one it accepted elsewhere)
  rig.run(kPoseB, 10);
  rig.monitor(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE);  // and a later stop
  rig.accept(refused);
  rig.monitor(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE);  // naming it, but still STOP
  rig.step(5);
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA)) << "pulses held";
  rig.clear();
  rig.run(kPoseB, 5);
  EXPECT_TRUE(rig.core().armed()) << "a clear received after the stop and accepted releases it";
}

TEST(BridgeCore, AClearReceivedBeforeTheStopDoesNotReleaseIt) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 20);
  const service::ClearId early = rig.operate(safety_command_t::REQUEST_CLEAR);
  rig.accept(early);
  rig.run(kPoseA, 2);
  rig.monitor(safety_t::STATE_STOP, safety_t::CAUSE_JOINT_LIMIT);
  rig.run(kPoseA, 10);  // OK verdicts naming the clear from before the stop
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_FALSE(rig.core().armed());
}

TEST(BridgeCore, MonitorStopLatchesWithItsCauseAndDisarmsHoldingThePulses) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  rig.command(kPoseB);
  rig.monitor(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE);
  EXPECT_EQ(rig.count(wire::PacketType::kDisarm), 1) << "disarmed on the verdict, not a tick later";
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed);
  rig.run(kPoseB, 10);
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
  EXPECT_EQ(rig.core().latch().cause(), safety_t::CAUSE_CLEARANCE);
  EXPECT_EQ(rig.core().forwarding(), Forwarding::kNotArmed);
  EXPECT_TRUE(rig.logged("stop latched (clearance): monitor stop")) << "logged with its cause";
}

TEST(BridgeCore, AnOperatorStopLatchesAndDisarmsWithoutTheMonitor) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  rig.operate(safety_command_t::REQUEST_STOP);
  EXPECT_EQ(rig.count(wire::PacketType::kDisarm), 1);
  rig.run(kPoseB, 10);  // the monitor still says OK
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.core().latch().cause(), safety_t::CAUSE_OPERATOR);
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
}

TEST(BridgeCore, ASilentMonitorIsALatchedStopOnceItWasSeen) {
  Rig rig(auto_arm());
  for (int i = 0; i < 60; ++i) {  // no monitor yet: the start pose goes out, nothing latches
    rig.command(kPoseA);
    rig.step();
  }
  EXPECT_TRUE(rig.core().armed());
  EXPECT_FALSE(rig.core().latch().latched());
  EXPECT_EQ(rig.core().forwarding(), Forwarding::kSafetyMissing);
  rig.run(kPoseA, 10);
  ASSERT_EQ(rig.core().forwarding(), Forwarding::kForwarding);
  for (int i = 0; i < 30; ++i) {  // silent for 0.6 s > safety_timeout 0.5 s
    rig.command(kPoseB);
    rig.step();
  }
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_EQ(rig.core().latch().cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed);
  rig.run(kPoseB, 10);
  EXPECT_FALSE(rig.core().armed()) << "the monitor's return is no clear";
}

TEST(BridgeCore, ARestartedMonitorIsALatchedStopEvenWhenItsSeqContinuesUpward) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 20);
  ASSERT_TRUE(rig.core().armed());
  rig.monitor_writer = kMonitor + 1;  // a new monitor process; its seq goes on upward
  rig.monitor(safety_t::STATE_OK, safety_t::CAUSE_NONE, 1'000);
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_EQ(rig.core().latch().cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed);
}

TEST(BridgeCore, TheSameMonitorWhoseSeqStartsLowerIsOutOfOrderNotARestart) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 20);
  ASSERT_TRUE(rig.core().armed());
  const service::Verdict v = rig.monitor(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE, 0);  // an old seq
  EXPECT_EQ(v.reason, service::Reject::kOutOfOrder) << v.what();
  EXPECT_FALSE(rig.core().latch().latched()) << "a replayed STOP is dropped; the live monitor decides";
}

TEST(BridgeCore, SafetyCommandsAreAppliedWhateverTheirSendersClockSays) {
  // The old gate refused commands more than 1 s old by their utime: an operator host whose clock
  // is behind could not stop the arm. A clear is applied once per (writer, seq).
  Rig rig(auto_arm());
  rig.run(kPoseA, 20);
  service::Verdict v;
  rig.operate(safety_command_t::REQUEST_STOP, kSafetyCommandMaxAge + kMs, &v);
  EXPECT_TRUE(v.ok()) << v.what();
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.core().latch().cause(), safety_t::CAUSE_OPERATOR);
  const service::ClearId clear = rig.operate(safety_command_t::REQUEST_CLEAR, 3'600'000 * kMs, &v);
  EXPECT_TRUE(v.ok()) << v.what();
  rig.accept(clear);
  rig.run(kPoseA, 60);
  EXPECT_FALSE(rig.core().latch().latched());
  EXPECT_TRUE(rig.core().armed());
}

TEST(BridgeCore, AWriterFaultLatchesDisarmsAndHoldsUntilAVerdictNamesAnAcceptedClear) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  rig.core().on_writer_fault(
      "TROCAR_JOINT_COMMAND: second live writer 00000000000000b2 besides the authorised "
      "0c0c000000000001",
      rig.now());
  rig.step();
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_EQ(rig.core().latch().cause(), safety_t::CAUSE_WRITER);
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed);
  rig.run(kPoseB, 30);  // commands and OKs (naming no clear) go on
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA)) << "pulses held";
  EXPECT_TRUE(rig.status().stop_latched);
  EXPECT_EQ(rig.status().stop_cause, safety_t::CAUSE_WRITER);
  rig.clear();
  rig.run(kPoseB, 60);
  EXPECT_FALSE(rig.core().latch().latched());
  EXPECT_TRUE(rig.core().armed());
}

TEST(BridgeCore, JointStateNamesTheWriterOfTheCommandApplied) {
  Rig rig(auto_arm());
  EXPECT_EQ(rig.state().command_writer, 0);
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  EXPECT_EQ(rig.state().command_writer, kController);
  EXPECT_GE(rig.state().command_seq, 0);
}

TEST(BridgeCore, AnOperatorStopAfterAClearFromAClockAheadStillLatches) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 20);
  ASSERT_TRUE(rig.core().armed());
  service::Verdict v;
  rig.operate(safety_command_t::REQUEST_CLEAR, -500 * kMs, &v);  // a host 0.5 s ahead
  ASSERT_TRUE(v.ok()) << v.what();
  rig.operate(safety_command_t::REQUEST_STOP, 0, &v);  // a correct clock, after it
  EXPECT_TRUE(v.ok()) << v.what();
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_FALSE(rig.core().armed());
}

TEST(BridgeCore, WithoutRequiredSafetyAndNoMonitorEverAClearReleasesDirectly) {
  BridgeConfig config;
  config.require_safety = false;
  Rig rig(config);
  for (int i = 0; i < 10; ++i) {
    rig.command(kPoseA);
    rig.step();
  }
  EXPECT_FALSE(rig.core().armed());
  rig.operate(safety_command_t::REQUEST_CLEAR);
  for (int i = 0; i < 60; ++i) {
    rig.command(kPoseA);
    rig.step();
  }
  EXPECT_TRUE(rig.core().armed());
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
}

// Finding: a stop that arrived while the arm packet was on the line left the firmware ARMED under
// a latched stop: the bridge ignored the ack and sent no disarm; the watchdog faulted it later.
TEST(BridgeCore, AStopWhileTheArmPacketIsOnTheLineStillDisarmsTheFirmware) {
  Rig rig(auto_arm());
  rig.delay_replies = true;
  for (int i = 0; i < 50 && rig.count(wire::PacketType::kArm) == 0; ++i) rig.step();
  ASSERT_EQ(rig.count(wire::PacketType::kArm), 1);
  ASSERT_EQ(rig.fw().state(), wire::ArmState::kArmed);
  ASSERT_FALSE(rig.core().armed()) << "the ack is still on the line";
  rig.operate(safety_command_t::REQUEST_STOP);
  ASSERT_TRUE(rig.core().latch().latched());
  rig.step(5);
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed);
  EXPECT_GE(rig.count(wire::PacketType::kDisarm), 1);
  rig.step(20);  // 0.4 s: past the firmware's 0.25 s watchdog
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed) << "disarmed, not left to fault";
  EXPECT_FALSE(rig.core().armed());
}

// Finding: a disarm lost on the line was never sent again.
TEST(BridgeCore, ADisarmLostOnTheLineIsSentAgainWhileTheFirmwareReportsArmed) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  rig.lose_disarms = 1;
  rig.operate(safety_command_t::REQUEST_STOP);
  ASSERT_EQ(rig.count(wire::PacketType::kDisarm), 1);
  ASSERT_EQ(rig.fw().state(), wire::ArmState::kArmed) << "the disarm was lost";
  rig.step(10);  // 0.2 s, inside the firmware's 0.25 s watchdog
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed);
  const int disarms = rig.count(wire::PacketType::kDisarm);
  EXPECT_EQ(disarms, 2) << "sent again once, after the retry interval";
  rig.step(25);
  EXPECT_EQ(rig.count(wire::PacketType::kDisarm), disarms) << "not repeated once the firmware reports DISARMED";
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
}

// Finding: a configuration the firmware refused because an earlier session had left it ARMED was
// taken as applied; the bridge later armed it with the firmware's defaults (slew 2000 us/s).
TEST(BridgeCore, AConfigRefusedBecauseTheFirmwareWasLeftArmedIsSentAgainAfterADisarm) {
  Rig rig;
  rig.arm_firmware_elsewhere();
  rig.run(kPoseA, 10);  // 0.2 s, inside the firmware's watchdog
  EXPECT_EQ(rig.core().link_state(), LinkState::kConnected);
  EXPECT_EQ(rig.fw().state(), wire::ArmState::kDisarmed) << "disarmed by the bridge, not left to its watchdog";
  EXPECT_TRUE(rig.configured_by_bridge());
  rig.clear();
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  EXPECT_TRUE(rig.configured_by_bridge());
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
}

TEST(BridgeCore, AutoArmDoesNotArmAFirmwareFoundArmedByAnEarlierSession) {
  Rig rig(auto_arm());
  rig.arm_firmware_elsewhere();
  rig.run(kPoseA, 20);
  EXPECT_EQ(rig.core().link_state(), LinkState::kConnected);
  EXPECT_TRUE(rig.configured_by_bridge());
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.count(wire::PacketType::kArm), 0);
  EXPECT_NE(std::string(rig.core().latch().reason()).find("--auto-arm refused"), std::string::npos)
      << rig.core().latch().reason();
}

// Finding: after a reset on an open port the firmware ran its power-up defaults (slew 2000 us/s,
// pulse limits 500..2500 us): the bridge configured it only while connecting, then re-armed it so.
TEST(BridgeCore, AFirmwareResetOnAnOpenPortIsConfiguredAgainBeforeItIsArmed) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.configured_by_bridge());
  rig.reset_firmware();
  rig.run(kPoseB, 5);
  EXPECT_TRUE(rig.core().latch().latched());
  EXPECT_TRUE(rig.configured_by_bridge()) << "configured again before any clear";
  rig.clear();
  rig.run(kPoseB, 10);
  ASSERT_TRUE(rig.core().armed());
  EXPECT_TRUE(rig.configured_by_bridge());
  EXPECT_EQ(rig.count(wire::PacketType::kConfig), 2);
}

// A reset of a firmware that never had pulses shows only in its clock going back.
TEST(BridgeCore, AResetSeenOnlyInTheFirmwareClockGoingBackIsConfiguredAgain) {
  Rig rig;
  rig.run(kPoseA, 20);
  ASSERT_TRUE(rig.configured_by_bridge());
  rig.reset_firmware();
  rig.run(kPoseA, 10);
  EXPECT_TRUE(rig.configured_by_bridge());
  rig.clear();
  rig.run(kPoseA, 60);
  ASSERT_TRUE(rig.core().armed());
  EXPECT_TRUE(rig.configured_by_bridge());
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
}

TEST(BridgeCore, AutoArmArmsOnlyAFirmwareAtPowerUpAndOnlyAtTheFirstConnection) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 5);
  EXPECT_TRUE(rig.core().armed());
  EXPECT_EQ(rig.core().arm_attempts(), 1);
  rig.port_present = false;
  rig.core().on_link_lost("unplugged", rig.now());
  rig.run(kPoseA, 5);
  rig.port_present = true;
  rig.reset_firmware();
  rig.run(kPoseA, 150);
  EXPECT_EQ(rig.core().link_state(), LinkState::kConnected);
  EXPECT_FALSE(rig.core().armed()) << "not after a reconnect";
  EXPECT_EQ(rig.core().latch().cause(), safety_t::CAUSE_INTERNAL);
  EXPECT_NE(std::string(rig.core().latch().reason()).find("link lost"), std::string::npos)
      << rig.core().latch().reason();
}

// Finding: --auto-arm armed without any accepted clear on whatever port it had, a real arm's too.
TEST(BridgeCore, AutoArmIsRefusedOnAPortThatIsNotAPseudoTerminal) {
  Rig rig(auto_arm());
  rig.pseudo_terminal = false;
  rig.run(kPoseA, 20);
  EXPECT_EQ(rig.core().link_state(), LinkState::kConnected);
  EXPECT_FALSE(rig.core().armed());
  EXPECT_EQ(rig.count(wire::PacketType::kArm), 0);
  EXPECT_TRUE(rig.logged("--auto-arm refused: /dev/sim is not a pseudo-terminal"));
  rig.clear();
  rig.run(kPoseA, 60);
  EXPECT_TRUE(rig.core().armed()) << "an accepted clear arms it as usual";
  EXPECT_EQ(rig.applied(), rig.expected(kPoseA));
}

TEST(BridgeCore, BridgeStatusCarriesArmedAndTheLatchedStop) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 10);
  EXPECT_TRUE(rig.status().armed);
  EXPECT_FALSE(rig.status().stop_latched);
  rig.monitor(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE);
  rig.step();
  EXPECT_FALSE(rig.status().armed);
  EXPECT_TRUE(rig.status().stop_latched);
  EXPECT_EQ(rig.status().stop_cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_NE(rig.status().stop_reason.find("clearance 0.001 m"), std::string::npos) << rig.status().stop_reason;
  rig.clear();
  rig.run(kPoseA, 3);
  EXPECT_TRUE(rig.status().armed);
  EXPECT_FALSE(rig.status().stop_latched);
  EXPECT_EQ(rig.status().stop_cause, safety_t::CAUSE_NONE);
  EXPECT_EQ(rig.status().stop_reason, "");
}

// --- ramps ---------------------------------------------------------------------------------------

TEST(BridgeCore, EachJointIsRampedAtItsOwnSpeedLimitAndTheFirmwareSlewIsTheFastest) {
  ArmModel arm = lab_arm();
  const double speeds[6] = {0.5, 1.0, 0.25, 1.0, 2.0, 0.8};  // [rad/s]
  for (std::size_t j = 0; j < 6; ++j) arm.joints[j].max_velocity = speeds[j];
  Rig rig(auto_arm(), arm);
  rig.run(kPoseA, 200);
  ASSERT_EQ(rig.applied(), rig.expected(kPoseA));
  EXPECT_EQ(rig.core().firmware_slew(), static_cast<std::uint32_t>(std::ceil(2.0 * 318.3098862)));
  const std::size_t from = rig.moves().size() - 1;
  rig.run(kPoseB, 300);
  EXPECT_EQ(rig.applied(), rig.expected(kPoseB));
  const auto worst = largest_steps(rig.moves(), from);
  for (std::size_t j = 0; j < 6; ++j) {
    const double limit = speeds[j] * 318.3098862 * 0.02;  // [µs per period]
    EXPECT_LE(worst[j], limit + kRoundingUs) << "joint " << j + 1;
    EXPECT_GE(worst[j], limit - kRoundingUs) << "joint " << j + 1 << " moves at its limit";
  }
}

// Chaos campaign, firmware-sim (invariant c of `trocar log check`): the firmware steps its pulses
// once per 20 ms servo frame and reports them every 10 ms, and with an acknowledgement 2 ms after a
// frame now and then. The velocity differenced over one status interval alternated 0 and twice the
// speed (1.9 rad/s at lab_arm's 1.05 rad/s), and five times it over a 2 ms pair (-6.28 rad/s). It is
// the change over the frames it spans: within the firmware's slew speed.
TEST(BridgeCore, VelocityFromStatusesTwiceAFrameAndTwoMsAfterAFrameStaysWithinTheSlewSpeed) {
  const ArmModel arm = lab_arm();
  Rig rig(auto_arm(), arm);
  rig.run(kPoseA, 60);
  ASSERT_EQ(rig.applied(), rig.expected(kPoseA));
  firmware::ServoSupervisor& fw = rig.fw();
  const std::uint32_t ms0 = 60 * 20 + 300;  // the firmware's clock: the rig's 60 frames, then 0.3 s
  std::uint16_t seq = 900;
  joint_state_t js = rig.core().make_state_message();
  std::array<double, 6> worst{};
  auto status_at = [&](std::uint32_t ms, const wire::Packet& ask) {
    wire::Packet reply{};
    if (!fw.handle(ask, ms, &reply)) return;  // a command is not answered at once
    rig.core().on_frame(wire::Status::kOk, reply, rig.now());
    (void)rig.core().take_output();
    rig.core().fill_state(js, kWall + rig.now());
    for (std::size_t j = 0; j < 6; ++j) worst[j] = std::max(worst[j], std::abs(js.velocities[j]));
  };
  status_at(ms0, make_command(seq++, rig.expected(kPoseB)));  // the target: pose B, slewed to
  const Pulses start = rig.applied();
  for (int k = 1; k <= 40; ++k) {  // 0.4 s: every joint still slewing
    const std::uint32_t ms = ms0 + 10 * static_cast<std::uint32_t>(k);
    if (k % 2 == 0) fw.step_frames(1);
    status_at(ms, make_get_status(seq++));
    if (k % 4 == 0) status_at(ms + 2, make_get_status(seq++));  // an acknowledgement 2 ms later
    if (k % 4 == 2) {  // ... or 2 ms before the next frame, and the frame's status 2 ms after it
      status_at(ms + 8, make_get_status(seq++));
      fw.step_frames(1);
      ++k;
      status_at(ms + 10, make_get_status(seq++));
    }
  }
  const Pulses end = rig.applied();
  const double slew_speed_us = std::ceil(rig.core().firmware_slew() / 50.0) * 50.0;  // whole µs per frame [µs/s]
  for (std::size_t j = 0; j < 6; ++j) {
    SCOPED_TRACE("joint " + std::to_string(j + 1));
    const double pulses = std::abs(static_cast<double>(rig.expected(kPoseB)[j]) - rig.expected(kPoseA)[j]);
    // The calibration is linear; the pulses of the poses are rounded to whole µs.
    const double rad_per_us = std::abs(kPoseB[j] - kPoseA[j]) / (pulses - kRoundingUs);
    EXPECT_LE(worst[j], slew_speed_us * rad_per_us) << "above the firmware's slew speed";
    EXPECT_LE(worst[j], arm.joints[j].max_velocity * 1.25) << "above what `trocar log check` allows";
    ASSERT_NE(end[j], start[j]) << "not slewing";
  }
}

TEST(BridgeCore, AfterACommandGapMotionResumesFromTheReportedPulseWithinTheSpeedLimit) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  ASSERT_EQ(rig.applied(), rig.expected(kPoseA));
  for (int i = 0; i < 15; ++i) {  // 0.3 s without commands: hold
    rig.monitor(safety_t::STATE_OK);
    rig.step();
  }
  EXPECT_EQ(rig.core().forwarding(), Forwarding::kNoCommand);
  const std::size_t from = rig.moves().size() - 1;
  rig.run(kPoseB, 1);  // the target moved on meanwhile
  const double limit = rig.core().joint_slew()[2] * 0.02;
  const Pulses a = rig.expected(kPoseA);
  ASSERT_GT(rig.moves().size(), from + 1);
  for (std::size_t j = 0; j < 6; ++j) {
    EXPECT_LE(std::abs(static_cast<double>(rig.moves()[from + 1][j]) - a[j]), limit + kRoundingUs) << "joint " << j + 1;
  }
}

TEST(BridgeCore, AfterAFirmwareResetTheFirstCommandsRampFromTheLastReportedPulse) {
  Rig rig(auto_arm());
  rig.run(kPoseA, 60);
  const Pulses a = rig.applied();
  ASSERT_EQ(a, rig.expected(kPoseA));
  rig.reset_firmware();  // the port stays open; the board comes back disarmed without pulses
  rig.run(kPoseB, 5);
  EXPECT_FALSE(rig.core().armed());
  EXPECT_NE(std::string(rig.core().latch().reason()).find("firmware reset"), std::string::npos)
      << rig.core().latch().reason();
  const std::size_t from = rig.moves().size();
  rig.clear();
  rig.run(kPoseB, 3);
  ASSERT_TRUE(rig.core().armed());
  ASSERT_GT(rig.moves().size(), from + 1);
  EXPECT_EQ(rig.moves()[from], a) << "the first pulses are where the arm was, not the rest pose";
  const double limit = rig.core().joint_slew()[0] * 0.02;
  const auto worst = largest_steps(rig.moves(), from);
  for (std::size_t j = 0; j < 6; ++j) EXPECT_LE(worst[j], limit + kRoundingUs) << "joint " << j + 1;
}

TEST(BridgeCore, APowerUpFirmwareGetsTheRestPoseFirstNeverAControllerTarget) {
  Rig rig(auto_arm());
  rig.run(kPoseB, 8);  // open, ping/config, arm, then the first pulses
  ASSERT_FALSE(rig.moves().empty());
  const JointVector mid = lab_arm().mid_range();
  EXPECT_EQ(rig.moves().front(), rig.expected({mid[0], mid[1], mid[2], mid[3], mid[4], mid[5]}));
}

// --- config --------------------------------------------------------------------------------------

TEST(BridgeCore, ConfigRefusesAFirmwareSlewAboveTheFastestJoint) {
  BridgeConfig c;
  c.slew_us_per_s = 2000;
  try {
    c.validate(lab_arm(), lab_calibration());
    FAIL() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("slew_us_per_s = 2000: expected a finite value in [10, 334]"),
              std::string::npos)
        << e.what();
  }
  c.slew_us_per_s = 300;
  EXPECT_NO_THROW(c.validate(lab_arm(), lab_calibration()));
}

}  // namespace
}  // namespace trocar::bridge
