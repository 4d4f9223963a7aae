// The real trocar-arm-sim process over UDP multicast (a unique port per test): joint state at its
// rate, following (signed) commands, holding when they stop, counting garbage, unsigned, foreign
// and replayed commands without crashing, clean exit.
#include <gtest/gtest.h>
#include <signal.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <lcm/lcm-cpp.hpp>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"

namespace trocar::integration {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kQuantum = 0.18 * kDeg;  // trocar-arm-sim's default command resolution [rad]
constexpr double kStartTimeout = 5.0;     // process start + multicast join [s]
constexpr double kStopTimeout = 1.0;      // SIGTERM to exit, as the issue requires [s]
constexpr const char* kCommand = "TROCAR_JOINT_COMMAND";
//! Offset of joint_command_t.num_joints in an encoding: fingerprint, utime, seq, mode, source_seq.
constexpr std::size_t kNumJointsOffset = 8 + 8 + 8 + 1 + 8;
//! Offset of joint_command_t.positions[0] (after num_joints).
constexpr std::size_t kPositionsOffset = kNumJointsOffset + 4;

class ArmSimProcess : public testing::Test {
 protected:
  void SetUp() override {
    arm_ = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
    url_ = udpm_url(unique_port());
    lcm_ = std::make_unique<lcm::LCM>(url_);
    ASSERT_TRUE(lcm_->good()) << url_;
    writer_ = std::make_unique<TestWriter>(*lcm_);
    lcm_->subscribe("TROCAR_JOINT_STATE", &ArmSimProcess::on_state, this);
    lcm_->subscribe("TROCAR_HEARTBEAT", &ArmSimProcess::on_heartbeat, this);
  }

  void TearDown() override {
    if (sim_ && HasFailure()) std::cerr << "--- trocar-arm-sim log ---\n" << sim_->log();
  }

  void start(const std::vector<std::string>& extra = {}, bool with_url = true,
             const std::vector<std::string>& env = {}) {
    std::vector<std::string> args;
    if (with_url) args = {"--lcm-url", url_};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    sim_ = std::make_unique<ChildProcess>(
        TROCAR_ARM_SIM_EXE, args, std::string(TROCAR_TEST_LOG_DIR) + "/" + info->name() + ".log",
        env);
  }

  //! Handles LCM until pred() holds or `timeout_s` passes; stops early if the process died.
  bool pump_until(const std::function<bool()>& pred, double timeout_s) {
    const double deadline = monotonic_s() + timeout_s;
    while (monotonic_s() < deadline) {
      lcm_->handleTimeout(5);
      if (pred()) return true;
      if (sim_ && !sim_->running()) return false;
    }
    return pred();
  }
  void pump_for(double seconds) {
    pump_until([] { return false; }, seconds);
  }

  bool wait_for_state() {
    return pump_until([this] { return states_ > 0; }, kStartTimeout);
  }

  joint_command_t command(const JointVector& q) {
    joint_command_t msg{};
    msg.utime = wall_utime();
    msg.seq = seq_++;
    msg.mode = joint_command_t::MODE_TRACK;
    msg.source_seq = state_.seq;
    msg.num_joints = static_cast<int32_t>(q.size());
    msg.positions.assign(q.data(), q.data() + q.size());
    msg.velocities.assign(static_cast<std::size_t>(q.size()), 0.0);
    return msg;
  }

  //! Sends `goal` at 100 Hz for `seconds`, handling LCM in between.
  void drive(const JointVector& goal, double seconds) {
    const double end = monotonic_s() + seconds;
    while (monotonic_s() < end) {
      const joint_command_t msg = command(goal);
      EXPECT_TRUE(writer_->publish(kCommand, msg));
      pump_for(0.01);
    }
  }

  //! Publishes `bytes` as they are (unsigned unless they carry a tail already).
  void publish_bytes(const std::vector<uint8_t>& bytes) {
    lcm_->publish(kCommand, bytes.data(), static_cast<unsigned>(bytes.size()));
    pump_for(0.002);  // pace: LCM queues at most 30 messages per subscription
  }
  //! Publishes `bytes` with a valid tail over their last 48 bytes: a key holder's malformed command.
  void publish_signed_bytes(const std::vector<uint8_t>& bytes) {
    EXPECT_TRUE(writer_->publish_bytes(kCommand, bytes));
    pump_for(0.002);
  }
  //! The encoding of `msg`, signed by the test's writer.
  std::vector<uint8_t> signed_encoding(const joint_command_t& msg) {
    std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
    msg.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
    EXPECT_TRUE(signer_.sign(kCommand, bytes.data(), bytes.size()));
    return bytes;
  }

  //! True once the process's heartbeat state contains every one of `parts`.
  bool heartbeat_shows(const std::vector<std::string>& parts, double timeout_s) {
    return pump_until(
        [&] {
          for (const auto& p : parts) {
            if (heartbeat_.find(p) == std::string::npos) return false;
          }
          return true;
        },
        timeout_s);
  }

  void expect_clean_stop(int signal_number) {
    const ExitStatus exit = sim_->stop(signal_number, kStopTimeout);
    EXPECT_FALSE(exit.timed_out) << "still running " << kStopTimeout << " s after signal "
                                 << signal_number;
    EXPECT_TRUE(exit.exited) << "killed by signal " << exit.signal;
    EXPECT_EQ(exit.code, 0);
    EXPECT_LT(exit.seconds, kStopTimeout);
  }

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const joint_state_t* msg) {
    state_ = *msg;
    ++states_;
  }
  void on_heartbeat(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
    if (sim_ && msg->pid == sim_->pid()) {
      heartbeat_ = msg->state;
      heartbeat_msg_ = *msg;
      ++heartbeats_;
    }
  }

  ArmModel arm_;
  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::unique_ptr<TestWriter> writer_;  // the test as the one writer of joint commands
  service::BusSigner signer_{system_key()};  // a second key holder, for hand-made datagrams
  std::unique_ptr<ChildProcess> sim_;
  joint_state_t state_{};
  int states_ = 0;
  heartbeat_t heartbeat_msg_{};
  std::string heartbeat_;
  int heartbeats_ = 0;
  int64_t seq_ = 0;
};

TEST_F(ArmSimProcess, PublishesJointStateAtItsRateFromMidRangeWithAHeartbeat) {
  start();
  ASSERT_TRUE(wait_for_state()) << "no joint state on " << url_;
  const joint_state_t first = state_;
  const int before = states_;
  pump_for(1.0);
  // The rate from the simulator's own seq and utime, so it does not depend on this process
  // keeping up. On a loaded machine the simulator skips late periods rather than bunching them,
  // so only the upper bound is tight (it never publishes faster than its rate); the lower bound
  // just says it kept publishing. Rates are measured by trocar-bench, not asserted here.
  const double rate = static_cast<double>(state_.seq - first.seq) /
                      (static_cast<double>(state_.utime - first.utime) * 1e-6);
  EXPECT_LT(rate, 510.0);
  EXPECT_GT(rate, 100.0);
  EXPECT_GE(states_ - before, 0.9 * static_cast<double>(state_.seq - first.seq));
  ASSERT_EQ(state_.num_joints, 6);
  const JointVector mid = arm_.mid_range();
  for (int i = 0; i < 6; ++i)
    EXPECT_NEAR(state_.positions[static_cast<std::size_t>(i)], mid[i], 1e-12);
  EXPECT_EQ(state_.command_seq, -1);
  ASSERT_TRUE(heartbeat_shows({"running; motion=idle"}, 2.0)) << heartbeat_;
  EXPECT_EQ(heartbeat_msg_.service, "arm_sim");
  EXPECT_DOUBLE_EQ(heartbeat_msg_.period, 0.5);
  expect_clean_stop(SIGTERM);
}

TEST_F(ArmSimProcess, JointStateFollowsCommandsToTheQuantisedTarget) {
  start();
  ASSERT_TRUE(wait_for_state());
  JointVector goal = arm_.mid_range();
  const double offsets_deg[6] = {10.03, -8.0, 5.0, 12.0, -6.0, 20.0};
  for (int i = 0; i < 6; ++i) goal[i] += offsets_deg[i] * kDeg;
  drive(goal, 1.0);  // 20 deg at 60 deg/s takes 0.33 s, then the 20 ms lag settles
  ASSERT_EQ(state_.num_joints, 6);
  for (int i = 0; i < 6; ++i) {
    const double expected = std::nearbyint(goal[i] / kQuantum) * kQuantum;
    EXPECT_NEAR(state_.positions[static_cast<std::size_t>(i)], expected, 1e-6) << "joint " << i;
  }
  EXPECT_EQ(state_.command_seq, seq_ - 1);
  EXPECT_TRUE(heartbeat_shows({"motion=tracking", "rejected=0"}, 2.0)) << heartbeat_;
  expect_clean_stop(SIGTERM);
}

TEST_F(ArmSimProcess, HoldsItsLastPositionWhenCommandsStop) {
  start();
  ASSERT_TRUE(wait_for_state());
  JointVector goal = arm_.mid_range();
  goal[0] += 40 * kDeg;
  drive(goal, 0.2);  // still on the way when the commands stop
  pump_for(0.4);     // > 100 ms command timeout
  const joint_state_t held = state_;
  pump_for(0.5);
  ASSERT_GT(state_.seq, held.seq);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(state_.positions[i], held.positions[i]) << "joint " << i;
    EXPECT_EQ(state_.velocities[i], 0.0) << "joint " << i;
  }
  EXPECT_LT(held.positions[0], goal[0] - 20 * kDeg);
  EXPECT_TRUE(heartbeat_shows({"motion=holding"}, 2.0)) << heartbeat_;
  expect_clean_stop(SIGTERM);
}

TEST_F(ArmSimProcess, GarbageAndInvalidCommandsAreCountedAndDoNotCrashIt) {
  start();
  ASSERT_TRUE(wait_for_state());
  // From a key holder (a valid tail), so what is judged is the content.
  std::mt19937 rng(7);
  constexpr int kGarbage = 40;
  for (int k = 0; k < kGarbage; ++k) {
    std::vector<uint8_t> bytes(8 + rng() % 120);  // at least a fingerprint's worth before the tail
    for (auto& b : bytes) b = static_cast<uint8_t>(rng());
    publish_signed_bytes(with_tail(bytes));
  }
  const JointVector mid = arm_.mid_range();
  joint_command_t negative = command(mid);  // valid fingerprint, num_joints = -1
  std::vector<uint8_t> bytes(static_cast<std::size_t>(negative.getEncodedSize()));
  negative.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  bytes[kNumJointsOffset] = bytes[kNumJointsOffset + 1] = bytes[kNumJointsOffset + 2] =
      bytes[kNumJointsOffset + 3] = 0xff;
  publish_signed_bytes(bytes);

  joint_command_t nan = command(mid);
  nan.positions[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(writer_->publish(kCommand, nan));
  JointVector beyond = mid;
  beyond[1] = arm_.joints[1].q_max + 0.1;
  EXPECT_TRUE(writer_->publish(kCommand, command(beyond)));
  EXPECT_TRUE(writer_->publish(kCommand, command(mid.head(5))));
  // A valid command nobody signed, a few bytes, one signed with another key, one altered after it
  // was signed: none gets as far as being decoded.
  const joint_command_t goal_unsigned = command(mid);
  lcm_->publish(kCommand, &goal_unsigned);
  publish_bytes({0xde, 0xad, 0xbe});
  service::BusSigner foreign(service::BusKey::generate());
  EXPECT_TRUE(service::signed_publish(*lcm_, foreign, kCommand, command(mid)));
  std::vector<uint8_t> altered = signed_encoding(command(mid));
  altered[kPositionsOffset + 7] ^= 0x01;
  publish_bytes(altered);
  pump_for(0.05);

  ASSERT_TRUE(sim_->running()) << "trocar-arm-sim died";
  EXPECT_TRUE(heartbeat_shows(
      {"rejected=" + std::to_string(kGarbage + 8),
       "TROCAR_JOINT_COMMAND.undecodable=" + std::to_string(kGarbage),
       "TROCAR_JOINT_COMMAND.bad_length=1", "TROCAR_JOINT_COMMAND.non_finite=1",
       "TROCAR_JOINT_COMMAND.out_of_range=1", "TROCAR_JOINT_COMMAND.size_mismatch=1",
       "TROCAR_JOINT_COMMAND.unsigned=2", "TROCAR_JOINT_COMMAND.bad_mac=2", "commands=0",
       "motion=idle"},
      2.5))
      << heartbeat_;
  for (std::size_t i = 0; i < 6; ++i)
    EXPECT_NEAR(state_.positions[i], mid[static_cast<int>(i)], 1e-12);

  // Still alive and obeying valid commands.
  JointVector goal = mid;
  goal[5] += 3 * kDeg;
  drive(goal, 0.4);
  EXPECT_NEAR(state_.positions[5], std::nearbyint(goal[5] / kQuantum) * kQuantum, 1e-6);
  EXPECT_NE(sim_->log().find("rejected"), std::string::npos);
  expect_clean_stop(SIGTERM);
}

// Order is (writer, counter) and (writer, seq), never the sender's clock: a datagram received
// twice is a replay, a lower seq is out of order, and a command dated an hour away is applied.
TEST_F(ArmSimProcess, ReplayedAndOlderCommandsAreRefusedWhateverTheirUtime) {
  start();
  ASSERT_TRUE(wait_for_state());
  JointVector goal = arm_.mid_range();
  goal[0] += 4 * kDeg;
  joint_command_t first = command(goal);
  first.utime -= 3'600'000'000;  // an hour ago: the arm's clock is not the judge
  const std::vector<uint8_t> datagram = signed_encoding(first);
  publish_bytes(datagram);
  ASSERT_TRUE(heartbeat_shows({"commands=1"}, 2.5)) << heartbeat_;
  publish_bytes(datagram);  // the same bytes again
  JointVector back = arm_.mid_range();
  joint_command_t older = command(back);
  older.seq = first.seq;  // a new counter, but not a newer seq of this writer
  std::vector<uint8_t> older_bytes = signed_encoding(older);
  publish_bytes(older_bytes);
  EXPECT_TRUE(heartbeat_shows({"TROCAR_JOINT_COMMAND.replayed=1", "TROCAR_JOINT_COMMAND.out_of_order=1",
                               "commands=1"},
                              2.5))
      << heartbeat_;
  pump_for(0.3);
  // Applied (towards goal for the 0.1 s command timeout, then holding), and not sent back by the
  // refused older command.
  EXPECT_GT(state_.positions[0], back[0] + 2 * kDeg);
  EXPECT_EQ(state_.command_seq, first.seq);
  EXPECT_EQ(state_.command_writer, signer_.writer());
  expect_clean_stop(SIGTERM);
}

TEST_F(ArmSimProcess, SigintAlsoExitsCleanly) {
  start();
  ASSERT_TRUE(wait_for_state());
  expect_clean_stop(SIGINT);
  EXPECT_NE(sim_->log().find("stopping (signal 2)"), std::string::npos) << sim_->log();
}

TEST_F(ArmSimProcess, UsesLcmDefaultUrlWhenNoFlagIsGiven) {
  start({"--rate", "100"}, /*with_url=*/false, {"LCM_DEFAULT_URL=" + url_});
  ASSERT_TRUE(wait_for_state()) << "nothing on " << url_ << " from LCM_DEFAULT_URL";
  expect_clean_stop(SIGTERM);
}

TEST_F(ArmSimProcess, HelpPrintsTheFlagsAndExitsZero) {
  start({"--help"});
  const ExitStatus exit = sim_->wait(5.0);
  EXPECT_TRUE(exit.exited);
  EXPECT_EQ(exit.code, 0);
  for (const char* flag : {"--lcm-url", "--arm", "--config", "--initial-deg", "--initial-rad",
                           "--quantum-deg", "--time-constant", "--rate-limit-deg-s",
                           "--command-timeout", "--heartbeat-rate", "--channel-prefix"}) {
    EXPECT_NE(sim_->log().find(flag), std::string::npos) << flag;
  }
}

TEST_F(ArmSimProcess, BadSetupExitsTwoWithAMessageNamingTheProblem) {
  start({"--lcm-url", "bogus://nowhere"}, /*with_url=*/false);
  ExitStatus exit = sim_->wait(5.0);
  EXPECT_EQ(exit.code, 2);
  EXPECT_NE(sim_->log().find("'bogus://nowhere'"), std::string::npos) << sim_->log();
  start({"--initial-deg", "0,200,60,0,0,90"});
  exit = sim_->wait(5.0);
  EXPECT_EQ(exit.code, 2);
  EXPECT_NE(sim_->log().find("initial[1]"), std::string::npos) << sim_->log();
}

}  // namespace
}  // namespace trocar::integration
