// trocar::service: validation helpers, freshness gate (writer, seq), decode guards, LcmNode over
// memq:// with unsigned, forged, replayed, second-writer, garbage, truncated, negative-length and
// fuzzed datagrams, heartbeat, clocks, loop, options.
#include <CLI/CLI.hpp>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/service/arm_announcement.hpp"
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/decode_guard.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/logging.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/options.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/rate_loop.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/service/stop_signal.hpp"
#include "trocar/service/validation.hpp"

namespace trocar::service {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr const char* kChannel = "TROCAR_JOINT_COMMAND";

//! Number of random datagrams in the fuzz test; raise with TROCAR_FUZZ_CASES.
int fuzz_cases() {
  const char* env = std::getenv("TROCAR_FUZZ_CASES");
  return env != nullptr ? std::atoi(env) : 3000;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

ArmModel lab_arm() {
  return load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
}

joint_command_t valid_command(const ArmModel& arm) {
  joint_command_t msg{};
  msg.utime = 1000;
  msg.seq = 1;
  msg.mode = joint_command_t::MODE_RCM;
  msg.source_seq = 7;
  msg.num_joints = arm.dof();
  const JointVector mid = arm.mid_range();
  msg.positions.assign(mid.data(), mid.data() + mid.size());
  msg.velocities.assign(static_cast<std::size_t>(arm.dof()), 0.0);
  return msg;
}

//! valid_command(arm) changed by `edit` is rejected (no limit tolerance) for `reason`, the
//! message naming each of `texts`.
template <typename Edit>
void expect_rejected(const ArmModel& arm, Edit edit, Reject reason, const std::vector<std::string>& texts) {
  joint_command_t msg = valid_command(arm);
  edit(msg);
  const Verdict v = check_joint_command(msg, arm, 0.0);
  EXPECT_EQ(v.reason, reason) << v.what();
  for (const std::string& text : texts) EXPECT_TRUE(contains(v.what(), text)) << v.what();
}

std::vector<uint8_t> encode(const auto& msg) {
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  EXPECT_EQ(msg.encode(bytes.data(), 0, static_cast<int>(bytes.size())),
            static_cast<int>(bytes.size()));
  return bytes;
}

void put_i32(std::vector<uint8_t>& bytes, std::size_t offset, int32_t value) {
  const auto u = static_cast<uint32_t>(value);
  bytes[offset] = static_cast<uint8_t>(u >> 24);
  bytes[offset + 1] = static_cast<uint8_t>(u >> 16);
  bytes[offset + 2] = static_cast<uint8_t>(u >> 8);
  bytes[offset + 3] = static_cast<uint8_t>(u);
}

//! Offset of joint_command_t.num_joints: fingerprint, utime, seq, mode, source_seq [bytes].
constexpr std::size_t kCommandNumJointsOffset = 8 + 8 + 8 + 1 + 8;

// --- validation ----------------------------------------------------------------------------------

TEST(Validation, AcceptsAValidJointCommand) {
  const ArmModel arm = lab_arm();
  const Verdict v = check_joint_command(valid_command(arm), arm, 0.0);
  EXPECT_TRUE(v.ok()) << v.what();
  EXPECT_STREQ(v.what(), "");
}

TEST(Validation, NonFiniteValueIsNamedByFieldIndexAndValue) {
  const ArmModel arm = lab_arm();
  expect_rejected(arm, [](joint_command_t& m) { m.positions[4] = kNaN; }, Reject::kNonFinite,
                  {"positions[4] = nan rad: expected a finite value"});
  expect_rejected(arm, [](joint_command_t& m) { m.velocities[0] = -kInf; }, Reject::kNonFinite,
                  {"velocities[0] = -inf rad/s"});
}

TEST(Validation, SizeMismatchNamesDeclaredAndExpectedCounts) {
  const ArmModel arm = lab_arm();
  expect_rejected(arm, [](joint_command_t& m) { m.num_joints = 7; }, Reject::kSizeMismatch,
                  {"num_joints = 7: expected 6 (arm dof)"});
  expect_rejected(arm, [](joint_command_t& m) { m.positions.push_back(0.0); }, Reject::kSizeMismatch,
                  {"positions length = 7: expected 6 (num_joints)"});
}

TEST(Validation, JointOutsideItsLimitsIsOutOfRangeUnlessWithinTolerance) {
  const ArmModel arm = lab_arm();
  const auto below = [&arm](joint_command_t& m) { m.positions[0] = arm.joints[0].q_min - 1e-4; };
  expect_rejected(arm, below, Reject::kOutOfRange,
                  {"positions[0] = -1.5709", "outside joint 1 limits [-1.5708, 1.5708] rad"});
  joint_command_t msg = valid_command(arm);
  below(msg);
  EXPECT_TRUE(check_joint_command(msg, arm, 2e-4).ok());
}

TEST(Validation, UnknownModeIsOutOfRange) {
  expect_rejected(lab_arm(), [](joint_command_t& m) { m.mode = -1; }, Reject::kOutOfRange, {"mode = -1"});
}

TEST(Validation, JointStateChecksSizesAndFinitenessButNotLimits) {
  const ArmModel arm = lab_arm();
  joint_state_t msg{};
  msg.num_joints = 6;
  msg.names.assign(6, "j");
  msg.positions.assign(6, 10.0);  // far outside the limits: a fact, not a bad message
  msg.velocities.assign(6, 0.0);
  EXPECT_TRUE(check_joint_state(msg, arm).ok());
  EXPECT_EQ(check_joint_limits("positions", msg.positions.data(), 6, arm, 0.0).reason,
            Reject::kOutOfRange);
  msg.names.pop_back();
  EXPECT_EQ(check_joint_state(msg, arm).reason, Reject::kSizeMismatch);
}

TEST(Validation, IncisionRotationMustBeARotation) {
  incision_t msg{};
  const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::copy(identity, identity + 9, msg.rotation);
  msg.radius = 0.045;
  EXPECT_TRUE(check_incision(msg).ok());
  msg.rotation[0] = 2.0;
  Verdict v = check_incision(msg);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(v.what(), "rotation columns 0.0")) << v.what();
  msg.rotation[0] = -1.0;  // orthonormal but a reflection
  v = check_incision(msg);
  EXPECT_TRUE(contains(v.what(), "determinant")) << v.what();
  msg.rotation[0] = 1.0;
  msg.radius = 0.0;
  EXPECT_TRUE(contains(check_incision(msg).what(), "radius = 0 m: expected > 0"));
  msg.radius = 0.045;
  msg.centre[1] = kNaN;
  EXPECT_EQ(check_incision(msg).reason, Reject::kNonFinite);
}

// make_ring() (common/distance) rejects tube_radius >= radius and accepts any rotation orthonormal
// within 1e-6 with det > 0; check_incision must accept and reject the same messages.
TEST(Validation, IncisionBoundsAreTheOnesMakeRingEnforces) {
  incision_t msg{};
  const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::copy(identity, identity + 9, msg.rotation);
  msg.radius = 0.045;
  msg.tube_radius = 0.045;  // as thick as the ring: no hole
  Verdict v = check_incision(msg);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(v.what(), "tube_radius = 0.045 m: expected 0 <= tube_radius < radius = 0.045 m")) << v.what();
  msg.tube_radius = 0.05;
  EXPECT_EQ(check_incision(msg).reason, Reject::kOutOfRange);
  msg.tube_radius = 0.0449;
  EXPECT_TRUE(check_incision(msg).ok());
  msg.radius = -0.01;
  msg.tube_radius = 0.0;
  EXPECT_TRUE(contains(check_incision(msg).what(), "radius = -0.01 m: expected > 0"));
  msg.radius = 0.045;
  // (1 + 4.9e-7) I: R^T R within 1e-6 of I, det = 1 + 1.47e-6 (make_ring accepts it).
  for (int i = 0; i < 3; ++i) msg.rotation[4 * i] = 1.0 + 4.9e-7;
  EXPECT_TRUE(check_incision(msg).ok()) << check_incision(msg).what();
  for (int i = 0; i < 3; ++i) msg.rotation[4 * i] = 1.0 + 5.1e-7;  // R^T R off by 1.02e-6
  EXPECT_EQ(check_incision(msg).reason, Reject::kOutOfRange);
}

TEST(Validation, PlanTimesMustStartAtZeroAndIncrease) {
  const ArmModel arm = lab_arm();
  plan_t msg{};
  msg.num_points = 2;
  msg.num_joints = 6;
  msg.num_values = 12;
  msg.time_from_start = {0.0, 1.0};
  const JointVector mid = arm.mid_range();
  for (int k = 0; k < 2; ++k) msg.positions.insert(msg.positions.end(), mid.data(), mid.data() + 6);
  msg.velocities.assign(12, 0.0);
  EXPECT_TRUE(check_plan(msg, arm, 0.0).ok());
  msg.time_from_start[1] = 0.0;
  const Verdict v = check_plan(msg, arm, 0.0);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(v.what(), "time_from_start[1] = 0 s: expected > time_from_start[0]"))
      << v.what();
  msg.time_from_start[1] = 1.0;
  msg.positions[7] = 99.0;
  EXPECT_TRUE(contains(check_plan(msg, arm, 0.0).what(), "point 1: positions[1]"));
  msg.num_values = 11;
  EXPECT_EQ(check_plan(msg, arm, 0.0).reason, Reject::kSizeMismatch);
}

TEST(Validation, EnumFieldsOfRequestsAndSafetyAreChecked) {
  controller_request_t request{};
  request.mode = controller_request_t::MODE_HANDS_ON;
  EXPECT_TRUE(check_controller_request(request).ok());
  request.mode = controller_request_t::MODE_HANDS_ON + 1;
  EXPECT_EQ(check_controller_request(request).reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(check_controller_request(request).what(), "MODE_HANDS_ON (3)"));
  request.mode = controller_request_t::MODE_RCM;
  request.rcm_gain = kNaN;
  EXPECT_EQ(check_controller_request(request).reason, Reject::kNonFinite);
  safety_command_t command{};
  command.request = 0;
  EXPECT_EQ(check_safety_command(command).reason, Reject::kOutOfRange);
  command.request = safety_command_t::REQUEST_CLEAR;
  EXPECT_TRUE(check_safety_command(command).ok());
  safety_t safety{};
  safety.state = 9;
  EXPECT_EQ(check_safety(safety).reason, Reject::kOutOfRange);
  tool_motion_t motion{};
  motion.angular_velocity[2] = kInf;
  EXPECT_EQ(check_tool_motion(motion).reason, Reject::kNonFinite);
}

TEST(Validation, WrenchNamesItsFrameAndNonFiniteComponents) {
  wrench_t w{};
  w.frame = wrench_t::FRAME_TOOL;
  w.source = "netft";
  EXPECT_TRUE(check_wrench(w).ok());
  w.frame = 2;
  EXPECT_EQ(check_wrench(w).reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(check_wrench(w).what(), "frame = 2"));
  w.frame = wrench_t::FRAME_BASE;
  w.torque[1] = kNaN;
  EXPECT_EQ(check_wrench(w).reason, Reject::kNonFinite);
  EXPECT_TRUE(contains(check_wrench(w).what(), "torque[1]"));
  w.torque[1] = 0.0;
  w.source = std::string(33, 'x');
  EXPECT_EQ(check_wrench(w).reason, Reject::kOutOfRange);
}

TEST(Validation, TissueAndHandsOnRejectNegativeOrNonFiniteParameters) {
  tissue_t t{};
  t.stiffness = 1000.0;
  EXPECT_TRUE(check_tissue(t).ok());
  t.damping = -1.0;
  EXPECT_EQ(check_tissue(t).reason, Reject::kOutOfRange);
  t.damping = 0.0;
  t.lateral_force[2] = kNaN;
  EXPECT_EQ(check_tissue(t).reason, Reject::kNonFinite);

  hands_on_t h{};
  for (double& m : h.mass) m = 1.0;
  EXPECT_TRUE(check_hands_on(h).ok());
  h.mass[2] = 0.0;
  EXPECT_EQ(check_hands_on(h).reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(check_hands_on(h).what(), "mass[2]"));
  h.mass[2] = 1.0;
  h.law = 5;
  EXPECT_EQ(check_hands_on(h).reason, Reject::kOutOfRange);
  h.law = hands_on_t::LAW_CARTESIAN;
  h.v_u_measured[3] = kNaN;
  EXPECT_EQ(check_hands_on(h).reason, Reject::kNonFinite);
}

TEST(Validation, ArmModelAnnouncementNamesTheFieldValueAndExpectation) {
  ArmModel model;
  model.name = "two_link";
  model.joints = {JointModel{0.3, 0.0, 0.1, 0.0, -1.0, 1.0, 1.0, 0.02}, JointModel{0.2, 0.5, 0.0, 0.1, -2.0, 2.0, 1.0, 0.015}};
  model.tool_length = 0.1;
  model.tool_radius = 0.003;
  model.tool_handle = 0.1;
  arm_model_t msg = arm_model_message(model);
  EXPECT_TRUE(check_arm_model(msg).ok()) << check_arm_model(msg).what();
  const ArmModel back = arm_model_from_message(msg);
  ASSERT_EQ(back.dof(), 2);
  EXPECT_EQ(back.joints[1].alpha, 0.5);
  EXPECT_EQ(back.joints[1].theta_offset, 0.1);
  EXPECT_EQ(back.joints[0].link_radius, 0.02);
  EXPECT_EQ(back.tool_radius, 0.003);
  msg.q_min[1] = 3.0;
  EXPECT_EQ(check_arm_model(msg).reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(check_arm_model(msg).what(), "joint 1 limits q_min = 3")) << check_arm_model(msg).what();
  EXPECT_THROW(arm_model_from_message(msg), ConfigError);
  msg.q_min[1] = -2.0;
  msg.num_joints = arm_model_t::MAX_JOINTS + 1;
  EXPECT_EQ(check_arm_model(msg).reason, Reject::kSizeMismatch);
  msg.num_joints = 2;
  msg.d[0] = kNaN;
  EXPECT_EQ(check_arm_model(msg).reason, Reject::kNonFinite);
  EXPECT_TRUE(contains(check_arm_model(msg).what(), "d[0]")) << check_arm_model(msg).what();
  msg.d[0] = 0.1;
  msg.convention = 2;
  EXPECT_TRUE(contains(check_arm_model(msg).what(), "convention = 2")) << check_arm_model(msg).what();
}

TEST(Validation, LongTextsAreTruncatedNotOverflowed) {
  const std::string field(500, 'x');
  const Verdict v = check_finite(field.c_str(), kNaN, "m");
  EXPECT_EQ(v.reason, Reject::kNonFinite);
  EXPECT_EQ(std::string(v.what()).size(), Verdict::kTextSize - 1);
}

TEST(Validation, EveryReasonHasADistinctName) {
  std::set<std::string> names;
  for (int i = 0; i < kRejectCount; ++i) names.insert(to_string(static_cast<Reject>(i)));
  EXPECT_EQ(names.size(), static_cast<std::size_t>(kRejectCount));
  EXPECT_STREQ(to_string(Reject::kNonFinite), "non_finite");
}

TEST(FreshnessGate, OrdersEachWriterBySeqAndLooksAtNoClock) {
  FreshnessGate gate;
  constexpr int64_t kWriter = 0x1111;
  EXPECT_TRUE(gate.admit(kWriter, 5).ok());
  const Verdict older = gate.admit(kWriter, 4);
  EXPECT_EQ(older.reason, Reject::kOutOfOrder);
  EXPECT_TRUE(contains(older.what(), "seq 4 of writer 0000000000001111")) << older.what();
  EXPECT_TRUE(contains(older.what(), "last accepted seq 5")) << older.what();
  EXPECT_EQ(gate.admit(kWriter, 5).reason, Reject::kOutOfOrder) << "a duplicate is not newer";
  EXPECT_TRUE(gate.admit(kWriter, 6).ok());
  EXPECT_EQ(gate.last_writer(), kWriter);
  EXPECT_EQ(gate.last_seq(), 6);
}

TEST(FreshnessGate, NewWriterIdResetsTheOrder) {
  // A restarted sender is a new writer (LcmNode decides whether it may write): its seq 0 is
  // newer than anything of the old writer, however high the old one's seq was.
  FreshnessGate gate;
  EXPECT_TRUE(gate.admit(0x1111, std::numeric_limits<int64_t>::max()).ok());
  EXPECT_EQ(gate.admit(0x1111, std::numeric_limits<int64_t>::max()).reason, Reject::kOutOfOrder);
  EXPECT_TRUE(gate.admit(0x2222, 0).ok());
  EXPECT_EQ(gate.last_writer(), 0x2222);
  EXPECT_EQ(gate.last_seq(), 0);
  EXPECT_EQ(gate.admit(0x2222, 0).reason, Reject::kOutOfOrder);
}

TEST(FreshnessGate, CheckDoesNotRecordAndResetForgets) {
  FreshnessGate gate;
  EXPECT_FALSE(gate.has_last());
  EXPECT_TRUE(gate.check(0x1111, 3).ok());
  EXPECT_FALSE(gate.has_last());
  gate.accept(0x1111, 3);
  EXPECT_EQ(gate.check(0x1111, 3).reason, Reject::kOutOfOrder);
  gate.reset();
  EXPECT_TRUE(gate.check(0x1111, 3).ok());
}

// --- decode guards -------------------------------------------------------------------------------

TEST(DecodeGuard, NegativeOrHugeLengthFieldIsRejectedBeforeDecode) {
  std::vector<uint8_t> bytes = encode(valid_command(lab_arm()));
  EXPECT_TRUE(DecodeGuard<joint_command_t>::check(bytes.data(), bytes.size()).ok());
  put_i32(bytes, kCommandNumJointsOffset, -1);
  Verdict v = DecodeGuard<joint_command_t>::check(bytes.data(), bytes.size());
  EXPECT_EQ(v.reason, Reject::kBadLength);
  EXPECT_TRUE(contains(v.what(), "num_joints = -1")) << v.what();
  put_i32(bytes, kCommandNumJointsOffset, 0x7fffffff);
  EXPECT_EQ(DecodeGuard<joint_command_t>::check(bytes.data(), bytes.size()).reason,
            Reject::kBadLength);
  put_i32(bytes, kCommandNumJointsOffset, 10);  // 10 x 16 bytes > the 96 + 48 (auth_t) that follow
  EXPECT_EQ(DecodeGuard<joint_command_t>::check(bytes.data(), bytes.size()).reason,
            Reject::kBadLength);
}

TEST(DecodeGuard, ALengthThatWouldReachIntoTheAuthTailIsABadLength) {
  std::vector<uint8_t> bytes = encode(valid_command(lab_arm()));
  // Six joints: 96 bytes of positions and velocities, then the 48 of auth_t. Nine joints (144
  // bytes) fit the datagram only by eating the tail.
  put_i32(bytes, kCommandNumJointsOffset, 9);
  const Verdict v = DecodeGuard<joint_command_t>::check(bytes.data(), bytes.size());
  EXPECT_EQ(v.reason, Reject::kBadLength);
  EXPECT_TRUE(contains(v.what(), "num_joints = 9: expected 0..6")) << v.what();
  put_i32(bytes, kCommandNumJointsOffset, 6);
  EXPECT_TRUE(DecodeGuard<joint_command_t>::check(bytes.data(), bytes.size()).ok());
}

TEST(DecodeGuard, JointStateNameLengthsAreChecked) {
  joint_state_t msg{};
  msg.num_joints = 2;
  msg.names = {"a", "b"};
  msg.positions = {0, 0};
  msg.velocities = {0, 0};
  std::vector<uint8_t> bytes = encode(msg);
  EXPECT_TRUE(DecodeGuard<joint_state_t>::check(bytes.data(), bytes.size()).ok());
  put_i32(bytes, 8 + 32 + 4, 0);  // first name length: 0 (must count the NUL)
  EXPECT_EQ(DecodeGuard<joint_state_t>::check(bytes.data(), bytes.size()).reason,
            Reject::kBadLength);
}

TEST(DecodeGuard, OtherFingerprintsAreLeftToDecode) {
  heartbeat_t hb{};
  hb.service = "x";
  const std::vector<uint8_t> bytes = encode(hb);
  EXPECT_TRUE(DecodeGuard<joint_command_t>::check(bytes.data(), bytes.size()).ok());
  EXPECT_TRUE(DecodeGuard<joint_command_t>::check(bytes.data(), 3).ok());
}

// --- LcmNode over memq:// -------------------------------------------------------------------

//! A fixed bus key (the nodes here do not read TROCAR_KEY_FILE unless a test says so).
BusKey test_key(uint8_t fill = 0x5a) {
  std::array<uint8_t, kKeySize> bytes{};
  bytes.fill(fill);
  return BusKey::from_bytes(bytes);
}

struct CommandSink {
  int received = 0;
  joint_command_t last{};
  MessageInfo info{};
};

class MemqNode : public testing::Test {
 protected:
  MemqNode() : node_("memq://", clock_, test_key()) {
    node_.subscribe<joint_command_t>(kChannel,
                                     [this](const joint_command_t& msg, const MessageInfo& info) {
                                       ++sink_.received;
                                       sink_.last = msg;
                                       sink_.info = info;
                                       EXPECT_EQ(info.channel, kChannel);
                                       return Verdict::accept();
                                     });
    node_.on_writer_fault([this](const WriterFault& fault) {
      faults_.push_back(fault);
      fault_texts_.push_back(fault.describe());
    });
  }
  //! Sends `bytes` as they are (no auth tail written) and dispatches.
  void send_unsigned(const std::vector<uint8_t>& bytes) {
    ASSERT_TRUE(node_.publish_raw(kChannel, bytes.data(), bytes.size()));
    node_.handle_pending();
  }
  //! Sends `bytes` with a valid auth tail of this node written over their last 48 bytes (a key
  //! holder's malformed message) and dispatches.
  void send_signed(const std::vector<uint8_t>& bytes, const std::string& channel = kChannel) {
    ASSERT_TRUE(node_.publish_signed_raw(channel, bytes.data(), bytes.size()));
    node_.handle_pending();
  }
  //! Encodes `msg`, signs it with `signer` on `channel`, sends it and dispatches; returns the bytes.
  std::vector<uint8_t> send_as(BusSigner& signer, const auto& msg, const std::string& channel = kChannel) {
    std::vector<uint8_t> bytes = encode(msg);
    EXPECT_TRUE(signer.sign(channel, bytes.data(), bytes.size()));
    EXPECT_TRUE(node_.publish_raw(channel, bytes.data(), bytes.size()));
    node_.handle_pending();
    return bytes;
  }
  //! Counts in `count` the heartbeat_t that reach a handler on `channel` (each accepted).
  void count_heartbeats(const std::string& channel, int& count) {
    node_.subscribe<heartbeat_t>(channel, [&count](const heartbeat_t&, const MessageInfo&) {
      ++count;
      return Verdict::accept();
    });
  }

  ManualClock clock_;
  LcmNode node_;
  CommandSink sink_;
  std::vector<WriterFault> faults_;
  std::vector<std::string> fault_texts_;
};

TEST_F(MemqNode, ValidMessageReachesTheHandlerWithItsWriterAndCounter) {
  clock_.set(1'234'567);
  ASSERT_TRUE(node_.publish(kChannel, valid_command(lab_arm())));
  EXPECT_EQ(node_.handle_pending(), 1);
  EXPECT_EQ(sink_.received, 1);
  EXPECT_EQ(sink_.last.source_seq, 7);
  EXPECT_EQ(sink_.last.auth.writer, node_.writer());
  EXPECT_EQ(sink_.info.writer, node_.writer());
  EXPECT_EQ(sink_.info.counter, 1);
  EXPECT_EQ(sink_.info.recv_time, 1'234'567);
  EXPECT_EQ(sink_.info.event, WriterEvent::kFirst);
  EXPECT_EQ(node_.accepted(kChannel), 1);
  EXPECT_EQ(node_.rejected_total(), 0);
  EXPECT_EQ(node_.rejection_summary(), "rejected=0");
  EXPECT_TRUE(faults_.empty());
}

TEST_F(MemqNode, UnsignedDatagramsAreCountedUnsignedBeforeAnyDecode) {
  // A plain lcm publisher (no LcmNode): a well-formed message with an empty auth tail, garbage,
  // a short datagram and an empty one. None reaches the decoder.
  send_unsigned(encode(valid_command(lab_arm())));
  send_unsigned({0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0a});
  const std::vector<uint8_t> valid = encode(valid_command(lab_arm()));
  send_unsigned(std::vector<uint8_t>(valid.begin(), valid.begin() + 20));
  send_unsigned({});
  EXPECT_EQ(sink_.received, 0);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kUnsigned), 4);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kUndecodable), 0);
  EXPECT_EQ(node_.rejection_summary(), "rejected=4 TROCAR_JOINT_COMMAND.unsigned=4");
}

TEST_F(MemqNode, MessageSignedWithAnotherKeyIsCountedBadMac) {
  BusSigner forger(test_key(0x77));
  send_as(forger, valid_command(lab_arm()));
  // Random bytes in the tail (a writer id, but no key at all) fail the same way.
  std::vector<uint8_t> bytes = encode(valid_command(lab_arm()));
  for (std::size_t i = bytes.size() - kAuthTailSize; i < bytes.size(); ++i) bytes[i] = static_cast<uint8_t>(i * 37);
  send_unsigned(bytes);
  EXPECT_EQ(sink_.received, 0);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kBadMac), 2);
  EXPECT_EQ(node_.rejection_summary(), "rejected=2 TROCAR_JOINT_COMMAND.bad_mac=2");
  EXPECT_TRUE(faults_.empty()) << "a forger is no writer: it cannot displace the authorised one";
}

TEST_F(MemqNode, ReSentIdenticalSignedDatagramIsCountedReplayed) {
  BusSigner controller(node_.key());
  const std::vector<uint8_t> bytes = send_as(controller, valid_command(lab_arm()));
  ASSERT_EQ(sink_.received, 1);
  send_unsigned(bytes);  // the very same datagram again, as a recorder or an attacker would send it
  EXPECT_EQ(sink_.received, 1);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kReplayed), 1);
  EXPECT_EQ(node_.rejection_summary(), "rejected=1 TROCAR_JOINT_COMMAND.replayed=1");
}

TEST_F(MemqNode, SecondLiveWriterIsRefusedCountedAndReportedWithBothIds) {
  BusSigner controller(node_.key(), 0x00c0ffee00000001);
  BusSigner other(node_.key(), 0x00bad00000000002);
  send_as(controller, valid_command(lab_arm()));
  clock_.advance(500'000);  // the authorised writer was heard 0.5 s ago: it is live
  send_as(other, valid_command(lab_arm()));
  EXPECT_EQ(sink_.received, 1) << "the second writer's command must not reach the handler";
  EXPECT_EQ(node_.rejected(kChannel, Reject::kSecondWriter), 1);
  ASSERT_EQ(faults_.size(), 1U);
  EXPECT_TRUE(faults_[0].second_live);
  EXPECT_EQ(faults_[0].writer, other.writer());
  EXPECT_EQ(faults_[0].other, controller.writer());
  EXPECT_EQ(faults_[0].now, 500'000);
  EXPECT_TRUE(contains(fault_texts_[0], kChannel)) << fault_texts_[0];
  EXPECT_TRUE(contains(fault_texts_[0], "00c0ffee00000001")) << fault_texts_[0];
  EXPECT_TRUE(contains(fault_texts_[0], "00bad00000000002")) << fault_texts_[0];
  EXPECT_EQ(node_.rejection_summary(), "rejected=1 TROCAR_JOINT_COMMAND.second_writer=1");
  // The authorised writer goes on being accepted.
  send_as(controller, valid_command(lab_arm()));
  EXPECT_EQ(sink_.received, 2);
}

TEST_F(MemqNode, WriterChangedAfterASilenceIsPassedOnAsAChangeAndTheOldOneRetired) {
  BusSigner old_controller(node_.key(), 0x0000000000000a01);
  BusSigner new_controller(node_.key(), 0x0000000000000b02);
  send_as(old_controller, valid_command(lab_arm()));
  clock_.advance(1'500'000);  // silent for 1.5 s: a restart
  send_as(new_controller, valid_command(lab_arm()));
  EXPECT_EQ(sink_.received, 2);
  EXPECT_EQ(sink_.info.event, WriterEvent::kChanged);
  EXPECT_EQ(sink_.info.writer, new_controller.writer());
  ASSERT_EQ(faults_.size(), 1U);
  EXPECT_FALSE(faults_[0].second_live);
  EXPECT_EQ(faults_[0].writer, new_controller.writer());
  EXPECT_EQ(faults_[0].other, old_controller.writer());
  EXPECT_TRUE(contains(fault_texts_[0], "changed from 0000000000000a01 to 0000000000000b02")) << fault_texts_[0];
  // The old writer writing again with a newer counter was only quiet: a second live writer.
  send_as(old_controller, valid_command(lab_arm()));
  EXPECT_EQ(sink_.received, 2);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kSecondWriter), 1);
}

TEST_F(MemqNode, HeartbeatAndSafetyCommandChannelsAcceptManyWriters) {
  int heartbeats = 0;
  count_heartbeats(channel::kHeartbeat, heartbeats);
  int commands = 0;
  node_.subscribe<safety_command_t>(channel::kSafetyCommand,
                                    [&commands](const safety_command_t&, const MessageInfo&) {
                                      ++commands;
                                      return Verdict::accept();
                                    });
  BusSigner a(node_.key());
  BusSigner b(node_.key());
  BusSigner c(node_.key());
  heartbeat_t hb{};
  safety_command_t cmd{};
  cmd.request = safety_command_t::REQUEST_STOP;
  for (int round = 0; round < 3; ++round) {
    for (BusSigner* s : {&a, &b, &c}) {
      send_as(*s, hb, channel::kHeartbeat);
      send_as(*s, cmd, channel::kSafetyCommand);
    }
  }
  EXPECT_EQ(heartbeats, 9);
  EXPECT_EQ(commands, 9);
  EXPECT_EQ(node_.rejected_total(), 0) << node_.rejection_summary();
  EXPECT_TRUE(faults_.empty());
}

// --- One operator's clear accepts a restarted process on all its channels -------------------

//! A follower's latch in a MemqNode that watches heartbeats (not subscribed by the "service") and
//! releases on a monitor verdict naming an operator's clear, as the controller does.
class RestartedWriter : public MemqNode {
 protected:
  static constexpr const char* kChannelB = "TROCAR_JOINT_COMMAND_B";
  static constexpr const char* kChannelC = "TROCAR_JOINT_COMMAND_C";

  RestartedWriter() {
    for (const char* ch : {kChannelB, kChannelC}) {
      node_.subscribe<joint_command_t>(ch, [this](const joint_command_t&, const MessageInfo&) {
        ++other_received_;
        return Verdict::accept();
      });
    }
    node_.subscribe<safety_t>(channel::kSafety, [this](const safety_t& msg, const MessageInfo& info) {
      latch_.follower_verdict(msg, info.writer, info.recv_time);
      return Verdict::accept();
    });
    node_.subscribe<safety_command_t>(channel::kSafetyCommand,
                                      [this](const safety_command_t& msg, const MessageInfo& info) {
                                        latch_.follower_command(msg, info.writer, info.recv_time);
                                        return Verdict::accept();
                                      });
    node_.watch_heartbeats(channel::kHeartbeat);
    node_.watch_latch(latch_);
    node_.on_writer_fault([this](const WriterFault& fault) {
      faults_.push_back(fault);
      fault_texts_.push_back(fault.describe());
      latch_.latch(safety_t::CAUSE_WRITER, "writer fault", fault.now);
    });
  }
  //! A heartbeat of `signer`'s process; returns its bytes.
  std::vector<uint8_t> heartbeat(BusSigner& signer) { return send_as(signer, heartbeat_t{}, channel::kHeartbeat); }
  //! The operator's clear, then the monitor's verdict naming it: released.
  void operator_clear() {
    safety_command_t cmd{};
    cmd.request = safety_command_t::REQUEST_CLEAR;
    cmd.seq = clear_seq_++;
    send_as(operator_, cmd, channel::kSafetyCommand);
    safety_t ok{};
    ok.state = safety_t::STATE_OK;
    ok.clear_writer = operator_.writer();
    ok.clear_seq = cmd.seq;
    send_as(monitor_, ok, channel::kSafety);
  }

  SafetyLatch latch_{MonitorWatchConfig{3'600'000'000, false}};
  BusSigner operator_{node_.key(), 0x0000000000000c11};
  BusSigner monitor_{node_.key(), 0x0000000000000e00};
  int other_received_ = 0;
  int64_t clear_seq_ = 1;
};

TEST_F(RestartedWriter, OneClearAcceptsARestartedPlannerOnEveryChannelButNoOtherNewWriter) {
  BusSigner old_planner(node_.key(), 0x0000000000000a01);
  BusSigner new_planner(node_.key(), 0x0000000000000b02);
  BusSigner stranger(node_.key(), 0x0000000000000d03);
  const std::vector<uint8_t> old_heartbeat = heartbeat(old_planner);
  for (const char* ch : {kChannel, kChannelB, kChannelC}) send_as(old_planner, valid_command(lab_arm()), ch);
  ASSERT_TRUE(faults_.empty());
  // kill -9, and a new planner 1.5 s later: heartbeat first, then its first message on A.
  clock_.advance(1'500'000);
  heartbeat(new_planner);
  send_as(new_planner, valid_command(lab_arm()), kChannel);
  ASSERT_EQ(faults_.size(), 1u);
  EXPECT_FALSE(faults_[0].second_live);
  ASSERT_TRUE(latch_.latched());
  // A replay of the old planner's heartbeat before the clear does not make it live (counted).
  ASSERT_TRUE(node_.publish_raw(channel::kHeartbeat, old_heartbeat.data(), old_heartbeat.size()));
  node_.handle_pending();
  EXPECT_EQ(node_.rejected(channel::kHeartbeat, Reject::kReplayed), 1);

  clock_.advance(300'000);
  operator_clear();
  ASSERT_FALSE(latch_.latched());
  EXPECT_TRUE(node_.writers().accepted(new_planner.writer()));
  EXPECT_FALSE(node_.writers().accepted(old_planner.writer()));
  EXPECT_FALSE(node_.writers().accepted(stranger.writer()));

  // The new planner's first message on B: no fault, no latch, passed on.
  clock_.advance(100'000);
  send_as(new_planner, valid_command(lab_arm()), kChannelB);
  EXPECT_EQ(faults_.size(), 1u) << fault_texts_.back();
  EXPECT_FALSE(latch_.latched());
  EXPECT_EQ(other_received_, 3);
  // A different new writer (never accepted) on C still latches.
  heartbeat(stranger);
  send_as(stranger, valid_command(lab_arm()), kChannelC);
  ASSERT_EQ(faults_.size(), 2u);
  EXPECT_FALSE(faults_[1].second_live);
  EXPECT_EQ(faults_[1].writer, stranger.writer());
  EXPECT_TRUE(latch_.latched());
}

TEST_F(RestartedWriter, ASecondLiveWriterAfterTheClearStillLatches) {
  BusSigner old_planner(node_.key(), 0x0000000000000a01);
  BusSigner new_planner(node_.key(), 0x0000000000000b02);
  BusSigner teleop(node_.key(), 0x0000000000000f04);
  send_as(old_planner, valid_command(lab_arm()), kChannel);
  send_as(old_planner, valid_command(lab_arm()), kChannelB);
  clock_.advance(1'500'000);
  heartbeat(new_planner);
  heartbeat(teleop);  // a live process beside the planner: accepted by the clear too
  send_as(new_planner, valid_command(lab_arm()), kChannel);
  operator_clear();
  ASSERT_FALSE(latch_.latched());
  ASSERT_TRUE(node_.writers().accepted(teleop.writer()));
  ASSERT_EQ(faults_.size(), 1u);
  // The accepted teleop writes A while the new planner is live there: two live writers.
  clock_.advance(100'000);
  send_as(teleop, valid_command(lab_arm()), kChannel);
  ASSERT_EQ(faults_.size(), 2u);
  EXPECT_TRUE(faults_[1].second_live);
  EXPECT_TRUE(latch_.latched());
  // The old planner's channel B (silent) taken by the new one: accepted, no third fault.
  send_as(new_planner, valid_command(lab_arm()), kChannelB);
  EXPECT_EQ(faults_.size(), 2u);
  // The old planner, only quiet after all, writes A again: a second live writer (retired rule).
  clock_.advance(200'000);
  send_as(old_planner, valid_command(lab_arm()), kChannel);
  ASSERT_EQ(faults_.size(), 3u);
  EXPECT_TRUE(faults_[2].second_live);
}

TEST_F(RestartedWriter, TheHeartbeatWatchIsCountedLikeAnyChannelAndGivesWayToASubscription) {
  BusSigner planner(node_.key());
  heartbeat(planner);
  heartbeat(planner);
  ASSERT_TRUE(node_.publish_raw(channel::kHeartbeat, "x", 1));
  node_.handle_pending();
  EXPECT_EQ(node_.accepted(channel::kHeartbeat), 2);
  EXPECT_EQ(node_.rejected(channel::kHeartbeat, Reject::kUnsigned), 1);
  // A service's own heartbeat subscription replaces the watch: each datagram is checked once.
  int heartbeats = 0;
  count_heartbeats(channel::kHeartbeat, heartbeats);
  heartbeat(planner);
  EXPECT_EQ(heartbeats, 1);
  EXPECT_EQ(node_.accepted(channel::kHeartbeat), 3);
}

TEST_F(MemqNode, WriterFaultsAreMarkedForLoggingOncePerSecondPerChannelWithTheCountLeftOut) {
  BusSigner controller(node_.key(), 0x00c0ffee00000001);
  BusSigner intruder(node_.key(), 0x00bad00000000002);
  // Both live at 100 ms steps for 2.5 s: a fault reported every 100 ms, one logged per second.
  for (int k = 0; k < 25; ++k) {
    send_as(controller, valid_command(lab_arm()));
    send_as(intruder, valid_command(lab_arm()));
    clock_.advance(100'000);
  }
  EXPECT_EQ(node_.rejected(kChannel, Reject::kSecondWriter), 25);
  ASSERT_EQ(faults_.size(), 25u);
  std::vector<std::size_t> logged;
  for (std::size_t i = 0; i < faults_.size(); ++i) {
    if (faults_[i].log) logged.push_back(i);
  }
  ASSERT_EQ(logged, (std::vector<std::size_t>{0, 10, 20}));
  EXPECT_EQ(faults_[0].unlogged, 0);
  EXPECT_EQ(faults_[10].unlogged, 9);
  EXPECT_TRUE(contains(fault_texts_[10], "[+9 more writer faults on this channel not logged]")) << fault_texts_[10];
  EXPECT_FALSE(contains(fault_texts_[0], "more writer faults")) << fault_texts_[0];
}

TEST_F(MemqNode, SignedGarbageIsCountedUndecodable) {
  std::vector<uint8_t> garbage(100);
  for (std::size_t i = 0; i < garbage.size(); ++i) garbage[i] = static_cast<uint8_t>(i * 13 + 1);
  send_signed(garbage);
  EXPECT_EQ(sink_.received, 0);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kUndecodable), 1);
  EXPECT_EQ(node_.rejection_summary(), "rejected=1 TROCAR_JOINT_COMMAND.undecodable=1");
}

TEST_F(MemqNode, DatagramCutInsideAnArrayIsCountedAsBadLength) {
  // Indistinguishable from a num_joints that claims more than was sent. The cut is deeper than
  // the auth tail, which the sender's signature then writes over the velocities' last bytes.
  std::vector<uint8_t> bytes = encode(valid_command(lab_arm()));
  bytes.resize(bytes.size() - kAuthTailSize - 5);
  send_signed(bytes);
  EXPECT_EQ(sink_.received, 0);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kBadLength), 1);
}

TEST_F(MemqNode, NegativeLengthDatagramIsCountedAndDoesNotThrow) {
  std::vector<uint8_t> bytes = encode(valid_command(lab_arm()));
  put_i32(bytes, kCommandNumJointsOffset, -5);
  EXPECT_NO_THROW(send_signed(bytes));
  put_i32(bytes, kCommandNumJointsOffset, 200'000'000);  // would allocate 3.2 GB unguarded
  EXPECT_NO_THROW(send_signed(bytes));
  EXPECT_EQ(sink_.received, 0);
  EXPECT_EQ(node_.rejected(kChannel, Reject::kBadLength), 2);
}

TEST_F(MemqNode, ThrowingDecodeOfAStringLengthIsCountedAsDecodeException) {
  int heartbeats = 0;
  count_heartbeats("HB", heartbeats);
  heartbeat_t hb{};
  hb.service = "svc";
  std::vector<uint8_t> bytes = encode(hb);
  put_i32(bytes, 8 + 16, -3);  // service string length
  ASSERT_TRUE(node_.publish_signed_raw("HB", bytes.data(), bytes.size()));
  EXPECT_NO_THROW(node_.handle_pending());
  EXPECT_EQ(heartbeats, 0);
  EXPECT_EQ(node_.rejected("HB", Reject::kDecodeException), 1);
}

TEST_F(MemqNode, ThrowingHandlerIsCountedAndContained) {
  node_.subscribe<heartbeat_t>("HB", [](const heartbeat_t&, const MessageInfo&) -> Verdict {
    throw std::runtime_error("boom");
  });
  heartbeat_t hb{};
  ASSERT_TRUE(node_.publish("HB", hb));
  EXPECT_NO_THROW(node_.handle_pending());
  EXPECT_EQ(node_.rejected("HB", Reject::kHandlerException), 1);
}

TEST_F(MemqNode, HandlerVerdictsAreCountedByReason) {
  node_.subscribe<heartbeat_t>("HB", [](const heartbeat_t& msg, const MessageInfo&) {
    return check_finite("period", msg.period, "s");
  });
  heartbeat_t hb{};
  hb.period = kNaN;
  ASSERT_TRUE(node_.publish("HB", hb));
  hb.period = 0.5;
  ASSERT_TRUE(node_.publish("HB", hb));
  node_.handle_pending();
  EXPECT_EQ(node_.rejected("HB", Reject::kNonFinite), 1);
  EXPECT_EQ(node_.accepted("HB"), 1);
  node_.count_rejection("HB", Verdict::reject(Reject::kStale, "used too late"));
  EXPECT_EQ(node_.rejected("HB", Reject::kStale), 1);
}

TEST_F(MemqNode, ChannelNamesAreMatchedExactlyNotAsRegex) {
  int dotted = 0;
  count_heartbeats("A.B", dotted);
  heartbeat_t hb{};
  ASSERT_TRUE(node_.publish("AxB", hb));
  ASSERT_TRUE(node_.publish("A.B", hb));
  node_.handle_pending();
  EXPECT_EQ(dotted, 1);
}

TEST_F(MemqNode, RejectionSummaryNamesEveryChannelAndReason) {
  int heartbeats = 0;
  count_heartbeats("HB", heartbeats);
  send_unsigned(encode(valid_command(lab_arm())));
  BusSigner forger(test_key(0x01));
  send_as(forger, heartbeat_t{}, "HB");
  send_as(forger, heartbeat_t{}, "HB");
  EXPECT_EQ(node_.rejected_total(), 3);
  EXPECT_EQ(node_.rejection_summary(), "rejected=3 TROCAR_JOINT_COMMAND.unsigned=1 HB.bad_mac=2");
}

TEST_F(MemqNode, SeededFuzzOfMutatedDatagramsNeverCrashesAndIsFullyCounted) {
  const std::vector<uint8_t> valid = encode(valid_command(lab_arm()));
  std::mt19937 rng(20240611);
  const int cases = fuzz_cases();
  int sent = 0;
  for (int k = 0; k < cases; ++k) {
    std::vector<uint8_t> bytes = valid;
    switch (k % 4) {
      case 0:  // random bytes of random length
        bytes.resize(rng() % 200);
        for (auto& b : bytes) b = static_cast<uint8_t>(rng());
        break;
      case 1:  // a few flipped bytes after the fingerprint
        for (int n = 0; n < 3; ++n)
          bytes[8 + rng() % (bytes.size() - 8)] = static_cast<uint8_t>(rng());
        break;
      case 2:  // random num_joints
        put_i32(bytes, kCommandNumJointsOffset, static_cast<int32_t>(rng()));
        break;
      default:  // truncated at a random point
        bytes.resize(rng() % bytes.size());
        break;
    }
    // Half as a key holder would send them (they reach DecodeGuard and decode), half unsigned.
    if ((k / 4) % 2 == 0 && bytes.size() >= 8 + kAuthTailSize) {
      ASSERT_TRUE(node_.publish_signed_raw(kChannel, bytes.data(), bytes.size()));
    } else {
      ASSERT_TRUE(node_.publish_raw(kChannel, bytes.data(), bytes.size()));
    }
    ++sent;
    node_.handle_pending();
  }
  EXPECT_EQ(node_.accepted(kChannel) + node_.rejected_total(), sent);
  EXPECT_EQ(sink_.received, node_.accepted(kChannel));
  EXPECT_GT(node_.rejected(kChannel, Reject::kBadLength) + node_.rejected(kChannel, Reject::kUndecodable), 0)
      << "signed cases must reach the decoder: " << node_.rejection_summary();
}

TEST(LcmNode, MissingKeyFileThrowsAConfigErrorNamingThePath) {
  ManualClock clock;
  try {
    LcmNode node("memq://", clock, "/nonexistent/trocar/bus.key");
    FAIL() << "expected trocar::ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(contains(e.what(), "/nonexistent/trocar/bus.key")) << e.what();
  }
}

TEST(LcmNode, KeyFileComesFromTroCarKeyFileWhenNoFlagIsGiven) {
  // ctest sets TROCAR_KEY_FILE for every test; by hand, export it (see tests/CMakeLists.txt).
  const char* path = std::getenv("TROCAR_KEY_FILE");
  if (path == nullptr || path[0] == '\0') GTEST_SKIP() << "TROCAR_KEY_FILE not set";
  ManualClock clock;
  LcmNode node("memq://", clock);
  EXPECT_EQ(node.key().fingerprint(), BusKey::load(path).fingerprint());
}

TEST(LcmNode, BadUrlThrowsAnErrorNamingTheUrl) {
  ManualClock clock;
  try {
    LcmNode node("nosuchprovider://x", clock, test_key());
    FAIL() << "expected trocar::Error";
  } catch (const Error& e) {
    EXPECT_TRUE(contains(e.what(), "'nosuchprovider://x' (from --lcm-url)")) << e.what();
  }
}

TEST(LcmNode, UrlComesFromTheFlagThenTheEnvironmentThenTheDefault) {
  const char* saved = std::getenv("LCM_DEFAULT_URL");
  const std::string saved_value = saved != nullptr ? saved : "";
  setenv("LCM_DEFAULT_URL", "memq://", 1);
  EXPECT_EQ(resolve_lcm_url("udpm://239.255.76.67:7700?ttl=0").source, "--lcm-url");
  EXPECT_EQ(resolve_lcm_url("").url, "memq://");
  EXPECT_EQ(resolve_lcm_url("").source, "LCM_DEFAULT_URL");
  unsetenv("LCM_DEFAULT_URL");
  EXPECT_EQ(resolve_lcm_url("").url, kDefaultLcmUrl);
  EXPECT_EQ(resolve_lcm_url("").source, "default");
  if (saved != nullptr) setenv("LCM_DEFAULT_URL", saved_value.c_str(), 1);
}

TEST(LcmNode, HandleUntilReturnsAtTheDeadline) {
  ManualClock clock;
  LcmNode node("memq://", clock, test_key());
  const int64_t start = monotonic_ns();
  EXPECT_EQ(node.handle_until(start + 20'000'000), 0);
  const int64_t elapsed = monotonic_ns() - start;
  EXPECT_GE(elapsed, 20'000'000);
  EXPECT_LT(elapsed, 2'000'000'000);  // returns, rather than blocking; no timing claim
  EXPECT_EQ(node.handle_timeout(1), 0);
}

// --- heartbeat -----------------------------------------------------------------------------------

TEST(Heartbeat, PublishesAtItsRateWithServicePidAndSequence) {
  ManualClock clock;
  LcmNode node("memq://", clock, test_key());
  std::vector<heartbeat_t> received;
  node.subscribe<heartbeat_t>("TROCAR_HEARTBEAT", [&](const heartbeat_t& msg, const MessageInfo&) {
    received.push_back(msg);
    return Verdict::accept();
  });
  HeartbeatPublisher heartbeat(node, "TROCAR_HEARTBEAT", "unit_test", kDefaultHeartbeatRate, clock);
  int describe_calls = 0;
  for (int64_t t = 0; t <= 2'000'000; t += 10'000) {  // 2 s in 10 ms steps
    clock.set(t);
    heartbeat.tick([&] {
      ++describe_calls;
      return std::string("running; x=1");
    });
    node.handle_pending();
  }
  ASSERT_EQ(received.size(), 5u);  // t = 0, 0.5, 1, 1.5, 2 s
  EXPECT_EQ(describe_calls, 5);
  for (std::size_t k = 0; k < received.size(); ++k) {
    EXPECT_EQ(received[k].seq, static_cast<int64_t>(k));
    EXPECT_EQ(received[k].service, "unit_test");
    EXPECT_EQ(received[k].pid, static_cast<int32_t>(getpid()));
    EXPECT_EQ(received[k].state, "running; x=1");
    EXPECT_DOUBLE_EQ(received[k].period, 0.5);
    EXPECT_EQ(received[k].utime,
              clock.wall_utime() - 2'000'000 + static_cast<int64_t>(k) * 500'000);
  }
}

TEST(Heartbeat, RejectionsFieldCarriesTheNodesRejectionSummary) {
  ManualClock clock;
  LcmNode node("memq://", clock, test_key());
  node.subscribe<joint_command_t>(kChannel,
                                  [](const joint_command_t&, const MessageInfo&) { return Verdict::accept(); });
  std::vector<heartbeat_t> received;
  node.subscribe<heartbeat_t>(channel::kHeartbeat, [&](const heartbeat_t& msg, const MessageInfo&) {
    received.push_back(msg);
    return Verdict::accept();
  });
  const std::vector<uint8_t> bytes = encode(valid_command(lab_arm()));
  ASSERT_TRUE(node.publish_raw(kChannel, bytes.data(), bytes.size()));
  ASSERT_TRUE(node.publish_raw(kChannel, bytes.data(), bytes.size()));
  node.handle_pending();
  HeartbeatPublisher heartbeat(node, channel::kHeartbeat, "unit_test", kDefaultHeartbeatRate, clock);
  ASSERT_TRUE(heartbeat.publish("running"));
  node.handle_pending();
  ASSERT_EQ(received.size(), 1U);
  EXPECT_EQ(received[0].rejections, "rejected=2 TROCAR_JOINT_COMMAND.unsigned=2");
  EXPECT_EQ(received[0].rejections, node.rejection_summary());
}

TEST(Heartbeat, InvalidRateIsRejectedAtConstruction) {
  ManualClock clock;
  LcmNode node("memq://", clock, test_key());
  EXPECT_THROW(HeartbeatPublisher(node, "HB", "x", 0.0, clock), InvalidArgument);
  EXPECT_THROW(HeartbeatPublisher(node, "HB", "x", kNaN, clock), InvalidArgument);
}

// --- clocks, loop, signals, options, logging ---------------------------------------------------

TEST(Clock, ManualClockMovesOnlyWhenTold) {
  ManualClock clock(100, 1000);
  EXPECT_EQ(clock.now(), 100);
  EXPECT_EQ(clock.wall_utime(), 1100);
  clock.advance(50);
  EXPECT_EQ(clock.now(), 150);
  EXPECT_EQ(clock.wall_utime(), 1150);
}

TEST(Clock, SystemClockIsMonotonicAndWallIsNearTheEpochTime) {
  SystemClock clock;
  const int64_t a = clock.now();
  const int64_t b = clock.now();
  EXPECT_LE(a, b);
  EXPECT_GT(clock.wall_utime(), int64_t{1'600'000'000'000'000});
}

TEST(RateLoop, KeepsAbsoluteDeadlinesAndCountsOverruns) {
  RateLoop loop(200.0);  // 5 ms
  EXPECT_DOUBLE_EQ(loop.period(), 0.005);
  const int64_t first_deadline = loop.deadline_ns();
  for (int k = 0; k < 20; ++k) loop.wait();
  const int64_t now = monotonic_ns();
  EXPECT_EQ(loop.ticks(), 20);
  // Deadlines are absolute: tick k never ends before first + k periods, and the schedule does not
  // drift with wake-up latency (only skipped periods move it). The upper bound is loose because
  // ctest -j may starve this process.
  EXPECT_GE(now, first_deadline + 19 * 5'000'000);
  EXPECT_LT(now, first_deadline + 19 * 5'000'000 + 100'000'000);
  EXPECT_EQ(loop.deadline_ns(), first_deadline + (20 + loop.skipped()) * 5'000'000);
  timespec pause{0, 30'000'000};  // lose 6 periods
  nanosleep(&pause, nullptr);
  loop.wait();
  EXPECT_GE(loop.overruns(), 1);
  EXPECT_GE(loop.skipped(), 4);
  EXPECT_THROW(RateLoop(-1.0), InvalidArgument);
}

TEST(StopSignal, SigtermSetsTheStopFlag) {
  reset_stop();
  install_stop_handlers();
  EXPECT_FALSE(stop_requested());
  std::raise(SIGTERM);
  EXPECT_TRUE(stop_requested());
  EXPECT_EQ(stop_signal(), SIGTERM);
  reset_stop();
  EXPECT_FALSE(stop_requested());
  std::signal(SIGTERM, SIG_DFL);
  std::signal(SIGINT, SIG_DFL);
}

TEST(ServiceOptions, ValidatesPrefixRateAndLevel) {
  ServiceOptions options;
  EXPECT_NO_THROW(options.validate());
  options.channel_prefix = "ARM2_";
  EXPECT_EQ(options.channel("TROCAR_JOINT_STATE"), "ARM2_TROCAR_JOINT_STATE");
  options.channel_prefix = "ARM 2";
  EXPECT_THROW(options.validate(), InvalidArgument);
  options.channel_prefix.clear();
  options.heartbeat_rate = 0.0;
  try {
    options.validate();
    FAIL() << "expected InvalidArgument";
  } catch (const InvalidArgument& e) {
    EXPECT_TRUE(contains(e.what(), "--heartbeat-rate 0.000000 Hz: expected")) << e.what();
  }
  options.heartbeat_rate = 2.0;
  options.log_level = "loud";
  EXPECT_THROW(options.validate(), InvalidArgument);
}

TEST(ChannelFlags, ExplicitFlagWinsElseThePrefixPlusTheDefault) {
  std::string state = channel::kJointState;
  std::string command = channel::kJointCommand;
  std::string heartbeat = channel::kHeartbeat;
  ChannelFlags flags;
  flags.add("--state-channel", "joint_state_t output", &state)
      .add("--command-channel", "joint_command_t input", &command)
      .add("--heartbeat-channel", "heartbeat_t output", &heartbeat);
  CLI::App app("test");
  ServiceOptions options;
  add_service_options(app, options);
  flags.add_to(app);
  const char* argv[] = {"test", "--channel-prefix", "ARM2_", "--state-channel", "MY_STATE"};
  app.parse(5, argv);
  flags.apply(options);
  EXPECT_EQ(state, "MY_STATE");
  EXPECT_EQ(command, "ARM2_TROCAR_JOINT_COMMAND");
  EXPECT_EQ(heartbeat, "ARM2_TROCAR_HEARTBEAT");
  EXPECT_NE(app.help().find("(default <prefix>TROCAR_JOINT_COMMAND)"), std::string::npos);
}

TEST(Logging, UnknownLevelIsRejected) {
  EXPECT_THROW(init_logging("unit_test", "loud"), InvalidArgument);
  EXPECT_NO_THROW(init_logging("unit_test", "warn"));
}

}  // namespace
}  // namespace trocar::service
