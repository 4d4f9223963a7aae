// Bridge (trocar-bridge's node around BridgeCore) over memq:// with a ManualClock and a fake transport
// whose far end is a small model of the firmware's protocol rules (pong, config, arm/disarm, commands
// applied at once, FAULT, reset). The test plays the controller, the monitor (whose verdicts name the
// clear it accepted) and the operator.
#include "bridge.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/service/clock.hpp"

namespace trocar::bridge {
namespace {

constexpr int64_t kMs = 1000;          // [us]
constexpr int64_t kTick = 20 * kMs;    // 50 Hz [us]
constexpr double kAngleTol = 0.5 / 318.0;  // half a microsecond of pulse [rad]

//! The far end of the fake line: the firmware's protocol rules, much simplified.
struct FakeFirmware {
  bool present = true;  // false: open() fails (port vanished)
  bool hangup = false;  // next read reports a hang-up
  bool pty = true;      // the port is a pseudo-terminal (the simulated firmware's)
  bool is_open = false;
  wire::ArmState state = wire::ArmState::kDisarmed;
  bool outputs = false;
  Pulses applied{};
  wire::ConfigBody config = wire::default_config();
  std::uint32_t uptime_ms = 0;
  std::uint32_t trips = 0;
  std::vector<wire::Packet> received;  // every valid host packet
  std::deque<std::uint8_t> to_host;
  wire::FrameAccumulator acc;
  int commands = 0, holds = 0, arms = 0, disarms = 0, opens = 0;
  std::vector<Pulses> moves;  // pulses of every command applied, in order

  void reply_status(const wire::Packet& req, wire::RequestResult result, bool unsolicited = false) {
    wire::Packet p{};
    p.type = wire::PacketType::kStatus;
    p.status.ack_seq = req.seq;
    p.status.ack_type = static_cast<std::uint8_t>(req.type);
    p.status.ack_result = result;
    p.status.state = state;
    p.status.fault = state == wire::ArmState::kFault ? wire::FaultReason::kWatchdog : wire::FaultReason::kNone;
    p.status.flags = static_cast<std::uint8_t>((outputs ? wire::kStatusFlagOutputsActive : 0) |
                                               (unsolicited ? wire::kStatusFlagUnsolicited : 0));
    p.status.uptime_ms = uptime_ms;
    for (int i = 0; i < 6; ++i) p.status.applied_us[i] = outputs ? applied[static_cast<std::size_t>(i)] : 0;
    p.status.watchdog_trips = trips;
    push(p);
  }
  void push(const wire::Packet& p) {
    EncodedFrame f;
    encode(p, f);
    for (std::uint8_t b : f.view()) to_host.push_back(b);
  }
  void on_packet(const wire::Packet& p) {
    received.push_back(p);
    switch (p.type) {
      case wire::PacketType::kPing: {
        wire::Packet r{};
        r.type = wire::PacketType::kPong;
        r.pong.token = p.ping.token;
        r.pong.protocol_version = wire::kProtocolVersion;
        push(r);
        break;
      }
      case wire::PacketType::kConfig:
        if (state == wire::ArmState::kArmed) {
          reply_status(p, wire::RequestResult::kRefusedArmed);
        } else {
          config = p.config;
          reply_status(p, wire::RequestResult::kOk);
        }
        break;
      case wire::PacketType::kArm:
        ++arms;
        state = wire::ArmState::kArmed;
        reply_status(p, wire::RequestResult::kOk);
        break;
      case wire::PacketType::kDisarm:
        ++disarms;
        state = wire::ArmState::kDisarmed;
        reply_status(p, wire::RequestResult::kOk);
        break;
      case wire::PacketType::kGetStatus:
        reply_status(p, wire::RequestResult::kOk);
        break;
      case wire::PacketType::kCommand: {
        const bool armed = state == wire::ArmState::kArmed;
        if (armed) {
          if ((p.command.flags & wire::kCommandFlagHold) != 0) {
            ++holds;
          } else {
            ++commands;
            for (int i = 0; i < 6; ++i) applied[static_cast<std::size_t>(i)] = p.command.pulse_us[i];
            outputs = true;
            moves.push_back(applied);
          }
        }
        if ((p.command.flags & wire::kCommandFlagRequestStatus) != 0) {
          reply_status(p, armed ? wire::RequestResult::kOk : wire::RequestResult::kNotArmed);
        }
        break;
      }
      default:
        break;
    }
  }
  //! The watchdog trips: FAULT, unsolicited status.
  void fault() {
    state = wire::ArmState::kFault;
    ++trips;
    wire::Packet none{};
    none.type = wire::PacketType::kCommand;
    reply_status(none, wire::RequestResult::kOk, true);
  }
  //! The board resets with the port open: what the firmware holds in RAM is gone (ServoSupervisor's
  //! constructor): disarmed, no pulses, default configuration, counters and clock from zero.
  void reset() {
    state = wire::ArmState::kDisarmed;
    outputs = false;
    applied = {};
    config = wire::default_config();
    uptime_ms = 0;
    trips = 0;
    acc.reset();
  }
  int count(wire::PacketType type) const {
    int n = 0;
    for (const auto& p : received) n += p.type == type ? 1 : 0;
    return n;
  }
};

class FakeTransport final : public Transport {
 public:
  explicit FakeTransport(FakeFirmware& fw) : fw_(fw) {}
  bool open(std::string& error) override {
    if (!fw_.present) {
      error = "cannot open fake: No such file or directory";
      return false;
    }
    fw_.is_open = true;
    fw_.hangup = false;
    ++fw_.opens;
    return true;
  }
  void close() override { fw_.is_open = false; }
  bool is_open() const override { return fw_.is_open; }
  int poll_fd() const override { return -1; }
  IoStatus read(std::span<std::uint8_t> out, std::size_t& n) override {
    n = 0;
    if (!fw_.is_open || fw_.hangup) return IoStatus::kHangup;
    while (n < out.size() && !fw_.to_host.empty()) {
      out[n++] = fw_.to_host.front();
      fw_.to_host.pop_front();
    }
    return IoStatus::kOk;
  }
  IoStatus write(std::span<const std::uint8_t> bytes) override {
    if (!fw_.is_open || fw_.hangup) return IoStatus::kHangup;
    feed(fw_.acc, bytes, [this](wire::Status s, const wire::Packet& p) {
      if (s == wire::Status::kOk) fw_.on_packet(p);
    });
    return IoStatus::kOk;
  }
  const std::string& port() const override { return port_; }
  bool pseudo_terminal() const override { return fw_.is_open && fw_.pty; }

 private:
  FakeFirmware& fw_;
  std::string port_ = "/dev/fake";
};

const std::vector<double> kPoseA = {0.1, 1.0, 0.5, -0.2, -0.3, 1.5};
const std::vector<double> kPoseB = {-0.4, 0.6, 1.2, 0.3, 0.2, 0.5};
// lab_arm: every joint 60 deg/s x 318.31 us/rad = 333.3 us/s, 6.7 us per 20 ms period.
constexpr double kStepLimitUs = 60.0 * std::numbers::pi / 180.0 * 318.3098862 * 0.02 + 1.0;  // + rounding
constexpr int kSettle = 60;  // periods to ramp between any two poses used here (<= 223 us)

class BridgeTest : public ::testing::Test {
 protected:
  void make(BridgeConfig config = {}) {
    options_.lcm_url = "memq://";
    calibration_ = load_calibration(std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml");
    bridge_ = std::make_unique<Bridge>(load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml"),
                                       calibration_, config, std::make_unique<FakeTransport>(fw_), options_, clock_);
    bridge_->node().subscribe<joint_state_t>("TROCAR_JOINT_STATE", [this](const joint_state_t& m, const auto&) {
      states_.push_back(m);
      return service::Verdict::accept();
    });
    bridge_->node().subscribe<bridge_status_t>("TROCAR_BRIDGE_STATUS", [this](const bridge_status_t& m, const auto&) {
      statuses_.push_back(m);
      return service::Verdict::accept();
    });
  }
  //! --auto-arm (and `config`), then armed and settled at kPoseA.
  void make_armed_at_a(BridgeConfig config = {}) {
    config.auto_arm = true;
    make(config);
    run_commanded(kPoseA, kSettle);
    ASSERT_TRUE(bridge_->armed());
    ASSERT_EQ(fw_.applied, expected(kPoseA));
  }
  //! One servo period: LCM in, serial in, tick, serial in (the answers), LCM out.
  void step(int n = 1) {
    for (int i = 0; i < n; ++i) {
      clock_.advance(kTick);
      fw_.uptime_ms += 20;
      bridge_->node().handle_pending();
      bridge_->service_link();
      bridge_->tick();
      bridge_->service_link();
      bridge_->node().handle_pending();
    }
  }
  //! A monitor verdict naming the clear the monitor accepted last (none until a clear).
  void publish_safety(std::int8_t state, std::int8_t cause = safety_t::CAUSE_NONE) {
    safety_t s{};
    s.utime = clock_.wall_utime();
    s.seq = safety_seq_++;
    s.state = state;
    s.cause = cause;
    s.latched = state == safety_t::STATE_STOP;
    s.reason = state == safety_t::STATE_STOP ? "link 4 clearance 0.001 m < 0.002 m" : "";
    s.source = "distance_monitor";
    s.clear_writer = accepted_clear_writer_;
    s.clear_seq = accepted_clear_seq_;
    bridge_->node().publish("TROCAR_SAFETY", s);
  }
  void publish_command(const std::vector<double>& q) {
    joint_command_t c{};
    c.utime = clock_.wall_utime();
    c.seq = command_seq_++;
    c.mode = joint_command_t::MODE_HOLD;
    c.num_joints = 6;
    c.positions = q;
    c.velocities.assign(6, 0.0);
    bridge_->node().publish("TROCAR_JOINT_COMMAND", c);
  }
  //! An operator's safety command stamped `age` [us] ago by its sender's clock.
  safety_command_t operate(std::int8_t request, int64_t age = 0) {
    safety_command_t c{};
    c.utime = clock_.wall_utime() - age;
    c.seq = clear_seq_++;
    c.request = request;
    c.who = "test";
    bridge_->node().publish("TROCAR_SAFETY_COMMAND", c);
    return c;
  }
  //! An operator's clear; when `accepted` the monitor's verdicts name it from now on.
  void request_clear(bool accepted = true, int64_t age = 0) {
    const safety_command_t c = operate(safety_command_t::REQUEST_CLEAR, age);
    if (accepted) {
      accepted_clear_writer_ = bridge_->node().writer();  // the test sends it through the bridge's node
      accepted_clear_seq_ = c.seq;
    }
  }
  //! Largest change of one joint between consecutive applied commands from moves()[from] on [µs].
  double largest_step(std::size_t from) const {
    double worst = 0.0;
    for (std::size_t k = from + 1; k < fw_.moves.size(); ++k) {
      for (std::size_t j = 0; j < 6; ++j) {
        worst = std::max(worst, std::abs(static_cast<double>(fw_.moves[k][j]) - static_cast<double>(fw_.moves[k - 1][j])));
      }
    }
    return worst;
  }
  //! Steps with safety OK and `q` commanded every period.
  void run_commanded(const std::vector<double>& q, int n) {
    for (int i = 0; i < n; ++i) {
      publish_safety(safety_t::STATE_OK);
      publish_command(q);
      step();
    }
  }
  Pulses expected(const std::vector<double>& q) const {
    Pulses p{};
    EXPECT_EQ(calibration_.to_pulses(q.data(), p), MapStatus::kOk);
    return p;
  }

  FakeFirmware fw_;
  service::ManualClock clock_{1'000'000};
  service::ServiceOptions options_;
  Calibration calibration_;
  std::unique_ptr<Bridge> bridge_;
  std::vector<joint_state_t> states_;
  std::vector<bridge_status_t> statuses_;
  int64_t safety_seq_ = 0, command_seq_ = 0, clear_seq_ = 0;
  int64_t accepted_clear_writer_ = 0, accepted_clear_seq_ = -1;
};

TEST_F(BridgeTest, ConnectsSendsTheCalibrationLimitsAndMovesNothingUntilArmed) {
  make();
  run_commanded(kPoseA, 10);
  EXPECT_EQ(bridge_->link_state(), LinkState::kConnected);
  EXPECT_EQ(fw_.config.pulse_min_us[2], calibration_.joints[2].min_us);
  EXPECT_EQ(fw_.config.pulse_max_us[4], calibration_.joints[4].max_us);
  EXPECT_EQ(bridge_->forwarding(), Forwarding::kNotArmed);
  EXPECT_EQ(fw_.count(wire::PacketType::kCommand), 0);
  EXPECT_EQ(fw_.count(wire::PacketType::kArm), 0);
  ASSERT_FALSE(statuses_.empty());
  EXPECT_EQ(statuses_.back().link_state, bridge_status_t::LINK_CONNECTED);
  EXPECT_TRUE(statuses_.back().stop_latched) << "not armed since start-up";
  EXPECT_TRUE(states_.empty()) << "no pulses, so no joint state";
}

// Finding: the firmware slewed at its default 2000 us/s (~360 deg/s), six times lab_arm's 60 deg/s.
TEST_F(BridgeTest, TheFirmwareSlewLimitIsTheFastestJointsSpeedLimitNotTwoThousandUsPerS) {
  make();
  run_commanded(kPoseA, 10);
  ASSERT_EQ(bridge_->link_state(), LinkState::kConnected);
  EXPECT_EQ(fw_.config.slew_us_per_s, 334u) << "ceil(60 deg/s x 318.31 us/rad)";
}

TEST_F(BridgeTest, AutoArmForwardsCalibratedPulsesAndPublishesTheAppliedAngles) {
  make_armed_at_a();
  EXPECT_EQ(bridge_->forwarding(), Forwarding::kForwarding);
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  ASSERT_FALSE(states_.empty());
  const joint_state_t& s = states_.back();
  ASSERT_EQ(s.num_joints, 6);
  EXPECT_EQ(s.names[0], "joint1");
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(s.positions[i], kPoseA[i], kAngleTol) << i;
    EXPECT_NEAR(s.velocities[i], 0.0, 1e-9) << i;
  }
  EXPECT_GE(s.command_seq, 0);
  EXPECT_EQ(s.command_writer, bridge_->node().writer()) << "who moved the arm: the commands' signer";
  EXPECT_GE(bridge_->status().round_trip_time, 0.0);
  EXPECT_TRUE(statuses_.back().armed);
  // Moving: velocity by finite difference of the applied pulses over the firmware clock.
  std::vector<double> q = kPoseA;
  q[0] += 0.02;  // about 6 us in one 20 ms period, inside the 6.7 us speed limit
  run_commanded(q, 1);
  const double dq = calibration_.to_angle(0, expected(q)[0]) - calibration_.to_angle(0, expected(kPoseA)[0]);
  EXPECT_NEAR(states_.back().velocities[0], dq / 0.02, 1e-6);
}

TEST_F(BridgeTest, CommandMappingOutsideThePulseLimitsIsRejectedAndCounted) {
  BridgeConfig config;
  config.limit_tolerance = 0.1;  // past the arm limit, and past the calibration's 10 us margin
  make_armed_at_a(config);
  std::vector<double> bad = kPoseA;
  bad[1] = -0.09;  // joint 2 limit 0 rad; 1000 - 28.6 us < min 990 us
  run_commanded(bad, 5);
  EXPECT_EQ(bridge_->commands_out_of_range(), 5);
  EXPECT_EQ(bridge_->node().rejected("TROCAR_JOINT_COMMAND", service::Reject::kOutOfRange), 5);
  EXPECT_EQ(fw_.applied, expected(kPoseA)) << "never clamped, never forwarded";
  EXPECT_NE(bridge_->describe().find("TROCAR_JOINT_COMMAND.out_of_range=5"), std::string::npos);
}

TEST_F(BridgeTest, StaleCommandsAreNotForwardedTheFirmwareHolds) {
  make_armed_at_a();
  const int commands = fw_.commands;
  for (int i = 0; i < 10; ++i) {
    publish_safety(safety_t::STATE_OK);
    step();
  }
  EXPECT_EQ(bridge_->forwarding(), Forwarding::kNoCommand);
  EXPECT_LE(fw_.commands, commands + 5);  // within command_timeout (0.1 s) it was still fresh
  EXPECT_GT(fw_.holds, 3) << "hold commands keep the watchdog fed";
  EXPECT_EQ(fw_.applied, expected(kPoseA));
}

// Finding: a REQUEST_CLEAR alone re-armed the bridge after a stop.
TEST_F(BridgeTest, AfterAStopAClearAloneDoesNotReArmOnlyOneTheMonitorAcceptedDoes) {
  make_armed_at_a();
  for (int i = 0; i < 5; ++i) {
    publish_safety(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE);
    publish_command(kPoseB);
    step();
  }
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(fw_.disarms, 1);
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  run_commanded(kPoseB, 5);  // safety OK again, but nobody asked to arm
  EXPECT_FALSE(bridge_->armed());
  request_clear(false);  // the monitor does not accept it: its verdicts name no clear
  run_commanded(kPoseB, 20);
  EXPECT_FALSE(bridge_->armed()) << "a clear the monitor did not accept re-armed the bridge";
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  request_clear();
  run_commanded(kPoseB, 80);
  EXPECT_TRUE(bridge_->armed());
  EXPECT_EQ(fw_.applied, expected(kPoseB));
}

// Finding: an operator's REQUEST_STOP reached the bridge only through the monitor.
TEST_F(BridgeTest, AnOperatorStopDisarmsAtOnceWhileTheMonitorStillSaysOk) {
  make_armed_at_a();
  operate(safety_command_t::REQUEST_STOP);
  run_commanded(kPoseB, 10);
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(fw_.disarms, 1);
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  EXPECT_TRUE(statuses_.back().stop_latched);
  EXPECT_EQ(statuses_.back().stop_cause, safety_t::CAUSE_OPERATOR);
}

TEST_F(BridgeTest, AutoArmSendsTheRestPoseFirstAndWithoutAVerdictHolds) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  for (int i = 0; i < 10; ++i) {
    publish_command(kPoseA);
    step();
  }
  // --auto-arm at power-up needs no verdict (the monitor needs joint state to give one): the rest
  // pose (mid-range) goes out, the controller's commands do not.
  EXPECT_EQ(fw_.arms, 1);
  EXPECT_EQ(fw_.applied, expected({0.0, 62.5 * std::numbers::pi / 180, 62.5 * std::numbers::pi / 180, 0.0,
                                   -30.0 * std::numbers::pi / 180, 90.0 * std::numbers::pi / 180}));
  EXPECT_EQ(bridge_->forwarding(), Forwarding::kSafetyMissing);
  EXPECT_FALSE(states_.empty());
  const int holds = fw_.holds;
  for (int i = 0; i < 10; ++i) {
    publish_command(kPoseA);
    step();
  }
  EXPECT_EQ(fw_.holds, holds + 10);
  EXPECT_FALSE(bridge_->status().stop_latched) << "a monitor never seen is not a lost one";
}

// Finding: a silent monitor only held the bridge; its return resumed motion without a clear.
TEST_F(BridgeTest, ASilentMonitorIsALatchedStopThatDisarms) {
  make_armed_at_a();
  for (int i = 0; i < 30; ++i) {  // no verdict for 0.6 s > safety_timeout 0.5 s
    publish_command(kPoseB);
    step();
  }
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(fw_.disarms, 1);
  EXPECT_EQ(statuses_.back().stop_cause, safety_t::CAUSE_MONITOR_LOST);
  const Pulses held = fw_.applied;  // where the last verdict's 0.5 s of validity took it
  run_commanded(kPoseB, 20);        // the monitor is back
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(fw_.applied, held);
}

// A second monitor on the safety channel while the first is live (a restart faster than the
// 1 s live window, or a key holder posing as the monitor): a writer stop naming both, disarmed.
TEST_F(BridgeTest, ASecondLiveMonitorIsAWriterStopThatDisarms) {
  make_armed_at_a();
  service::BusSigner second(bridge_->node().key(), 0x000000000000a002);
  safety_t ok{};
  ok.utime = clock_.wall_utime();
  ok.seq = 1'000'000;
  ok.state = safety_t::STATE_OK;
  ok.source = "distance_monitor";
  ok.clear_seq = -1;
  ASSERT_TRUE(service::signed_publish(bridge_->node().lcm(), second, "TROCAR_SAFETY", ok));
  step();
  EXPECT_EQ(bridge_->node().rejected("TROCAR_SAFETY", service::Reject::kSecondWriter), 1);
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(statuses_.back().stop_cause, safety_t::CAUSE_WRITER);
  EXPECT_NE(statuses_.back().stop_reason.find("000000000000a002"), std::string::npos) << statuses_.back().stop_reason;
  run_commanded(kPoseB, 10);
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(fw_.applied, expected(kPoseA));
}

// Issue 10: the sender's clock is not looked at; the bridge's old 2 s (then 1 s) age limit refused
// the clear of an operator host whose clock is behind.
TEST_F(BridgeTest, AClearDatedInThePastBySendersClockIsApplied) {
  make();
  run_commanded(kPoseA, 10);
  request_clear(true, 1'500 * kMs);
  run_commanded(kPoseA, 60);
  EXPECT_TRUE(bridge_->armed());
  EXPECT_EQ(bridge_->node().rejected_total(), 0) << bridge_->node().rejection_summary();
}

// Finding: the bridge had no step check; a far command went out whole.
TEST_F(BridgeTest, ACommandStepIsRampedAtTheJointSpeedLimit) {
  make_armed_at_a();
  const std::size_t from = fw_.moves.size() - 1;
  run_commanded(kPoseB, 5);
  EXPECT_LE(largest_step(from), kStepLimitUs);
  EXPECT_NE(fw_.applied, expected(kPoseB)) << "223 us on joint 3 take 34 periods";
  run_commanded(kPoseB, kSettle);
  EXPECT_EQ(fw_.applied, expected(kPoseB));
  EXPECT_LE(largest_step(from), kStepLimitUs);
}

// Finding: after a command gap > 0.1 s the bridge jumped to a target that had moved on.
TEST_F(BridgeTest, AfterACommandGapMotionResumesFromTheReportedPulseNotTheMovedOnTarget) {
  make_armed_at_a();
  for (int i = 0; i < 15; ++i) {  // 0.3 s without commands: hold
    publish_safety(safety_t::STATE_OK);
    step();
  }
  ASSERT_EQ(bridge_->forwarding(), Forwarding::kNoCommand);
  const std::size_t from = fw_.moves.size() - 1;
  run_commanded(kPoseB, 3);
  EXPECT_LE(largest_step(from), kStepLimitUs);
}

// Finding: after a firmware reset the bridge re-armed with the rest pose, then jumped to the target.
TEST_F(BridgeTest, AfterAFirmwareResetTheFirstCommandRampsFromTheLastReportedPulse) {
  make_armed_at_a();
  fw_.reset();
  run_commanded(kPoseB, 5);
  EXPECT_FALSE(bridge_->armed());
  const std::size_t from = fw_.moves.size();
  request_clear();
  run_commanded(kPoseB, 5);
  ASSERT_TRUE(bridge_->armed());
  ASSERT_GT(fw_.moves.size(), from + 1);
  EXPECT_EQ(fw_.moves[from], expected(kPoseA)) << "the first pulses are where the arm was";
  EXPECT_LE(largest_step(from), kStepLimitUs);
  // Re-armed with the bridge's configuration, not the power-up defaults (2000 us/s, 500..2500 us).
  EXPECT_EQ(fw_.count(wire::PacketType::kConfig), 2);
  EXPECT_EQ(fw_.config.slew_us_per_s, 334u);
  for (std::size_t j = 0; j < 6; ++j) {
    EXPECT_EQ(fw_.config.pulse_min_us[j], calibration_.joints[j].min_us) << "joint " << j + 1;
    EXPECT_EQ(fw_.config.pulse_max_us[j], calibration_.joints[j].max_us) << "joint " << j + 1;
  }
}

TEST_F(BridgeTest, HangupTakesTheLinkDownReconnectsWithBackoffAndWaitsForAnAcceptedClear) {
  make_armed_at_a();
  fw_.hangup = true;
  fw_.present = false;
  run_commanded(kPoseB, 3);
  EXPECT_EQ(bridge_->link_state(), LinkState::kDisconnected);
  EXPECT_EQ(statuses_.back().link_state, bridge_status_t::LINK_DISCONNECTED);
  const std::size_t sent = fw_.received.size();
  run_commanded(kPoseB, 50);  // 1 s of retries: nothing reaches the line
  EXPECT_EQ(fw_.received.size(), sent);
  // The port returns with a freshly powered firmware.
  fw_ = FakeFirmware{};
  run_commanded(kPoseB, 150);  // backoff at most 2 s
  EXPECT_EQ(bridge_->link_state(), LinkState::kConnected);
  EXPECT_EQ(statuses_.back().reconnects, 1);
  EXPECT_FALSE(bridge_->armed()) << "--auto-arm applies to the first connection only";
  EXPECT_EQ(fw_.arms, 0);
  request_clear();
  run_commanded(kPoseB, 5);
  EXPECT_TRUE(bridge_->armed());
  ASSERT_FALSE(fw_.moves.empty());
  EXPECT_EQ(fw_.moves.front(), expected(kPoseA)) << "a fresh firmware starts where the arm was";
  run_commanded(kPoseB, kSettle);
  EXPECT_EQ(fw_.applied, expected(kPoseB));
}

TEST_F(BridgeTest, WatchdogFaultStopsForwardingUntilReArmed) {
  make_armed_at_a();
  fw_.fault();
  run_commanded(kPoseB, 5);
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(bridge_->forwarding(), Forwarding::kNotArmed);
  EXPECT_EQ(bridge_->firmware_state(), wire::ArmState::kFault);
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  EXPECT_EQ(statuses_.back().watchdog_trips, 1);
  EXPECT_NE(statuses_.back().stop_reason.find("FAULT"), std::string::npos) << statuses_.back().stop_reason;
  request_clear();
  run_commanded(kPoseB, kSettle);
  EXPECT_EQ(fw_.applied, expected(kPoseB));
}

TEST_F(BridgeTest, GarbageFromTheLineIsCountedAndChangesNothing) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  run_commanded(kPoseA, 5);
  for (std::uint8_t b : {0x05, 0x11, 0x22, 0x00, 0x03, 0x02, 0x01, 0x00}) fw_.to_host.push_back(b);
  run_commanded(kPoseA, 2);
  EXPECT_EQ(bridge_->link_state(), LinkState::kConnected);
  EXPECT_TRUE(bridge_->armed());
  EXPECT_GE(bridge_->status().crc_errors + bridge_->status().framing_errors, 2);
}

TEST_F(BridgeTest, AutoArmDoesNotArmAFirmwareLeftInFaultByAnEarlierBridge) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  fw_.state = wire::ArmState::kFault;
  fw_.outputs = true;
  fw_.applied = expected(kPoseA);
  run_commanded(kPoseB, 20);
  EXPECT_EQ(fw_.arms, 0);
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  ASSERT_FALSE(states_.empty()) << "held pulses are reported as joint state";
  EXPECT_NEAR(states_.back().positions[1], kPoseA[1], kAngleTol);
  // Re-armed by an accepted clear, it moves on from the held pulses, within the speed limit.
  const std::size_t from = fw_.moves.size();
  request_clear();
  run_commanded(kPoseB, 5);
  ASSERT_TRUE(bridge_->armed());
  ASSERT_FALSE(fw_.moves.empty());
  fw_.moves.insert(fw_.moves.begin() + static_cast<std::ptrdiff_t>(from), expected(kPoseA));
  EXPECT_LE(largest_step(from), kStepLimitUs);
}

TEST(BridgeConfig, RejectsValuesNamingFieldAndExpectation) {
  const ArmModel arm = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
  const Calibration cal = load_calibration(std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml");
  BridgeConfig c;
  c.rate = 500;
  try {
    c.validate(arm, cal);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("rate = 500: expected a finite value in (0, 200] Hz"), std::string::npos)
        << e.what();
  }
  c = BridgeConfig{};
  c.initial = {0, -1.0, 0, 0, 0, 0};
  EXPECT_THROW(c.validate(arm, cal), ConfigError);
  c = BridgeConfig{};
  c.slew_us_per_s = wire::kDefaultSlewUsPerS;  // 2000 us/s: six times the joints' speed limit
  EXPECT_THROW(c.validate(arm, cal), ConfigError);
}

}  // namespace
}  // namespace trocar::bridge
