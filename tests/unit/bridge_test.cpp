// Bridge (trocar-bridge's logic) over memq:// with a ManualClock and a fake transport whose far end
// is a small model of the firmware's protocol rules (pong, config, arm/disarm, commands, FAULT).
#include "bridge.hpp"

#include <gtest/gtest.h>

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

 private:
  FakeFirmware& fw_;
  std::string port_ = "/dev/fake";
};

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
  void publish_safety(std::int8_t state) {
    safety_t s{};
    s.utime = clock_.wall_utime();
    s.seq = safety_seq_++;
    s.state = state;
    s.latched = state == safety_t::STATE_STOP;
    s.source = "distance_monitor";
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
  void request_clear() {
    safety_command_t c{};
    c.utime = clock_.wall_utime();
    c.seq = clear_seq_++;
    c.request = safety_command_t::REQUEST_CLEAR;
    c.who = "test";
    bridge_->node().publish("TROCAR_SAFETY_COMMAND", c);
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
};

const std::vector<double> kPoseA = {0.1, 1.0, 0.5, -0.2, -0.3, 1.5};
const std::vector<double> kPoseB = {-0.4, 0.6, 1.2, 0.3, 0.2, 0.5};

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
  EXPECT_TRUE(states_.empty()) << "no pulses, so no joint state";
}

TEST_F(BridgeTest, AutoArmForwardsCalibratedPulsesAndPublishesTheAppliedAngles) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  run_commanded(kPoseA, 10);
  ASSERT_TRUE(bridge_->armed());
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
  EXPECT_GE(bridge_->status().round_trip_time, 0.0);
  // Moving: velocity by finite difference of the applied pulses over the firmware clock.
  std::vector<double> q = kPoseA;
  q[0] += 0.02;  // about 6 us in one 20 ms period
  run_commanded(q, 1);
  const double dq = calibration_.to_angle(0, expected(q)[0]) - calibration_.to_angle(0, expected(kPoseA)[0]);
  EXPECT_NEAR(states_.back().velocities[0], dq / 0.02, 1e-6);
}

TEST_F(BridgeTest, CommandMappingOutsideThePulseLimitsIsRejectedAndCounted) {
  BridgeConfig config;
  config.auto_arm = true;
  config.limit_tolerance = 0.1;  // past the arm limit, and past the calibration's 10 us margin
  make(config);
  run_commanded(kPoseA, 5);
  std::vector<double> bad = kPoseA;
  bad[1] = -0.09;  // joint 2 limit 0 rad; 1000 - 28.6 us < min 990 us
  run_commanded(bad, 5);
  EXPECT_EQ(bridge_->commands_out_of_range(), 5);
  EXPECT_EQ(bridge_->node().rejected("TROCAR_JOINT_COMMAND", service::Reject::kOutOfRange), 5);
  EXPECT_EQ(fw_.applied, expected(kPoseA)) << "never clamped, never forwarded";
  EXPECT_NE(bridge_->describe().find("TROCAR_JOINT_COMMAND.out_of_range=5"), std::string::npos);
}

TEST_F(BridgeTest, StaleCommandsAreNotForwardedTheFirmwareHolds) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  run_commanded(kPoseA, 5);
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

TEST_F(BridgeTest, SafetyStopDisarmsAndOnlyAClearRequestReArms) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  run_commanded(kPoseA, 5);
  ASSERT_TRUE(bridge_->armed());
  for (int i = 0; i < 5; ++i) {
    publish_safety(safety_t::STATE_STOP);
    publish_command(kPoseB);
    step();
  }
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(fw_.disarms, 1);
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  run_commanded(kPoseB, 5);  // safety OK again, but nobody asked to arm
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  request_clear();
  run_commanded(kPoseB, 5);
  EXPECT_TRUE(bridge_->armed());
  EXPECT_EQ(fw_.applied, expected(kPoseB));
}

TEST_F(BridgeTest, MissingSafetyHoldsWhenRequired) {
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
  run_commanded(kPoseA, 5);
  ASSERT_TRUE(bridge_->armed());
  for (int i = 0; i < 30; ++i) {  // the last verdict stays fresh for safety_timeout (0.5 s)
    publish_command(kPoseB);
    step();
  }
  EXPECT_EQ(bridge_->forwarding(), Forwarding::kSafetyMissing);
  const Pulses held = fw_.applied;
  const int holds = fw_.holds;
  for (int i = 0; i < 10; ++i) {
    publish_command(kPoseA);
    step();
  }
  EXPECT_EQ(fw_.applied, held);
  EXPECT_EQ(fw_.holds, holds + 10);
}

TEST_F(BridgeTest, HangupTakesTheLinkDownReconnectsWithBackoffAndWaitsForAnArmRequest) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  run_commanded(kPoseA, 5);
  ASSERT_TRUE(bridge_->armed());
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
  EXPECT_EQ(fw_.applied, expected(kPoseB));
}

TEST_F(BridgeTest, WatchdogFaultStopsForwardingUntilReArmed) {
  BridgeConfig config;
  config.auto_arm = true;
  make(config);
  run_commanded(kPoseA, 5);
  fw_.fault();
  run_commanded(kPoseB, 5);
  EXPECT_FALSE(bridge_->armed());
  EXPECT_EQ(bridge_->forwarding(), Forwarding::kNotArmed);
  EXPECT_EQ(bridge_->firmware_state(), wire::ArmState::kFault);
  EXPECT_EQ(fw_.applied, expected(kPoseA));
  EXPECT_EQ(statuses_.back().watchdog_trips, 1);
  request_clear();
  run_commanded(kPoseB, 5);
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
}

}  // namespace
}  // namespace trocar::bridge
