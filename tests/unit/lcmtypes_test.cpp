// Round trip, size and robustness tests for the generated trocar LCM types (lcmtypes/*.lcm).
//
// Every field is filled with a value no other field holds, so a field dropped, reordered or
// mistyped in a .lcm file fails here rather than in a service.

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <iterator>
#include <memory>
#include <stdexcept>
#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

#include "trocar/bridge_status_t.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/tool_motion_t.hpp"

namespace {

using AllTypes =
    std::tuple<trocar::bridge_status_t, trocar::clearance_t, trocar::controller_request_t,
               trocar::heartbeat_t, trocar::incision_t, trocar::joint_command_t,
               trocar::joint_state_t, trocar::plan_t, trocar::rcm_status_t,
               trocar::safety_command_t, trocar::safety_t, trocar::scenario_status_t,
               trocar::tool_motion_t>;

//! LCM 1.3.1 sends a message in one UDP datagram only below this size [bytes].
constexpr int kDatagramLimit = 64 * 1024;
//! Size plan_t.lcm promises for a plan at its documented maximum [bytes].
constexpr int kPlanDocumentedMax = 35 * 1024;

// Values with every byte nonzero and distinct, so byte-order or width mistakes show.
constexpr int64_t kUtime = 0x0102030405060708;
constexpr int64_t kSeq = 0x1112131415161718;

//! An auth_t with every byte distinct from the rest of the message (the sender's LcmNode writes
//! these; here they only have to survive encoding).
trocar::auth_t sample_auth() {
  trocar::auth_t auth{};
  auth.writer = static_cast<int64_t>(0xA1A2A3A4A5A6A7A8);
  auth.counter = 0x0B0C0D0E0F101112;
  for (int i = 0; i < 32; ++i) auth.mac[i] = static_cast<uint8_t>(0xC0 + i);
  return auth;
}

template <typename Tuple>
struct TypeList;

template <typename... Ts>
struct TypeList<std::tuple<Ts...>> {
  template <typename F>
  static void for_each(F& f) {
    (f.template operator()<Ts>(), ...);
  }
};

//! Calls f.operator()<T>() for every type T in Tuple.
template <typename Tuple, typename F>
void for_each_type(F&& f) {
  TypeList<Tuple>::for_each(f);
}

template <typename T, std::size_t N>
std::vector<T> to_vector(const T (&a)[N]) {
  return std::vector<T>(std::begin(a), std::end(a));
}

template <typename T>
std::vector<uint8_t> encode(const T& msg) {
  const int size = msg.getEncodedSize();
  std::vector<uint8_t> buf(static_cast<std::size_t>(size));
  const int written = msg.encode(buf.data(), 0, size);
  EXPECT_EQ(written, size) << T::getTypeName();
  return buf;
}

template <typename T>
T round_trip(const T& msg) {
  const std::vector<uint8_t> buf = encode(msg);
  T out{};
  const int read = out.decode(buf.data(), 0, static_cast<int>(buf.size()));
  EXPECT_EQ(read, static_cast<int>(buf.size())) << T::getTypeName();
  return out;
}

// One fully populated message of every type, each field distinct from its default. Designated
// initializers name every field: a field added to a .lcm file and not filled here fails to build
// (-Wmissing-field-initializers), and so does one missing from fields() below.
template <typename T>
T sample();

template <>
trocar::joint_state_t sample<trocar::joint_state_t>() {
  return {.utime = kUtime, .seq = kSeq, .command_seq = 0x2122232425262728, .command_writer = 0x2A2B2C2D2E2F3031,
          .num_joints = 3,
          .names = {"shoulder_yaw", "", "wrist-\xc3\xbc"},  // empty and non-ASCII names survive too
          .positions = {0.125, -1.5, 3.0625}, .velocities = {-0.25, 2.75, -1e-9}, .auth = sample_auth()};
}

template <>
trocar::joint_command_t sample<trocar::joint_command_t>() {
  return {.utime = kUtime, .seq = kSeq, .mode = trocar::joint_command_t::MODE_RCM, .source_seq = 0x3132333435363738,
          .num_joints = 2, .positions = {0.5, -0.75}, .velocities = {1.25, -2.5}, .auth = sample_auth()};
}

template <>
trocar::incision_t sample<trocar::incision_t>() {
  return {.utime = kUtime, .seq = kSeq, .centre = {0.1444, -0.1056, -0.3556},
          .rotation = {-4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0}, .radius = 0.045, .tube_radius = 0.0035,
          .linear_velocity = {0.001, 0.003, 0.005}, .angular_velocity = {-0.01, -0.03, -0.05},
          .auth = sample_auth()};
}

template <>
trocar::tool_motion_t sample<trocar::tool_motion_t>() {
  return {.utime = kUtime, .seq = kSeq, .insertion_speed = 0.01, .angular_velocity = {0.1, 0.15, 0.2},
          .auth = sample_auth()};
}

template <>
trocar::rcm_status_t sample<trocar::rcm_status_t>() {
  return {.utime = kUtime, .seq = kSeq, .mode = trocar::rcm_status_t::MODE_TRACK,
          .safety_state = trocar::safety_t::STATE_WARN, .stop_latched = 1,
          .stop_cause = trocar::safety_t::CAUSE_RCM_ERROR, .stop_reason = "|x_c| 2.2e-4 m > 1e-4 m for 0.2 s",
          .x_c = {1e-4, -2e-4}, .x_c_norm = 2.2e-4, .insertion_depth = -0.0125, .tip_position = {0.3, 0.31, 0.32},
          .incision_point = {-0.3, -0.31, -0.32}, .joint_state_seq = 101, .incision_seq = 202, .tool_motion_seq = 303,
          .rejected_non_finite = 1, .rejected_size_mismatch = 2, .rejected_out_of_range = 3,
          .rejected_out_of_order = 4, .rejected_stale = 5, .rejected_wrong_mode = 6, .auth = sample_auth()};
}

template <>
trocar::clearance_t sample<trocar::clearance_t>() {
  return {.utime = kUtime, .seq = kSeq, .joint_state_seq = 0x4142434445464748, .min_clearance = -0.0005,
          .min_link = 4, .arm_point = {0.11, 0.13, 0.15}, .ring_point = {0.14, 0.11, 0.08}, .num_links = 5,
          .link_clearances = {0.2, 0.15, 0.05, 0.01, -0.0005}, .joint_limit_metric = 0.375, .num_joints = 4,
          .joint_limit_terms = {0.0, 0.0625, 0.25, 0.0625}, .min_joint_margin = -0.02, .min_margin_joint = 2,
          .auth = sample_auth()};
}

template <>
trocar::safety_t sample<trocar::safety_t>() {
  return {.utime = kUtime, .seq = kSeq, .state = trocar::safety_t::STATE_STOP, .latched = 1,
          .cause = trocar::safety_t::CAUSE_CLEARANCE, .reason = "link 4 clearance -0.0005 m < 0.002 m",
          .source = "distance_monitor", .latched_utime = 0x5152535455565758, .clear_writer = 0x5A5B5C5D5E5F6061,
          .clear_seq = 0x6263646566676869, .latch_id = 0x6A6B6C6D6E6F7071, .auth = sample_auth()};
}

template <>
trocar::safety_command_t sample<trocar::safety_command_t>() {
  return {.utime = kUtime, .seq = kSeq, .request = trocar::safety_command_t::REQUEST_CLEAR,
          .who = "trocar-cli:alice", .reason = "ring moved clear", .target_writer = 0x7A7B7C7D7E7F8081,
          .target_latch = 0x0203040506070809, .auth = sample_auth()};
}

template <>
trocar::plan_t sample<trocar::plan_t>() {
  return {.utime = kUtime, .seq = kSeq, .name = "approach", .joint_state_seq = 0x6162636465666768, .num_points = 3,
          .num_joints = 2, .time_from_start = {0.0, 0.5, 1.25}, .num_values = 6,
          .positions = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6}, .velocities = {-0.1, -0.2, -0.3, -0.4, -0.5, -0.6},
          .auth = sample_auth()};
}

template <>
trocar::controller_request_t sample<trocar::controller_request_t>() {
  return {.utime = kUtime, .seq = kSeq, .mode = trocar::controller_request_t::MODE_TRACK,
          .plan_seq = 0x7172737475767778, .time_scale = 1.5, .rcm_gain = 12.5, .who = "planner",
          .auth = sample_auth()};
}

template <>
trocar::heartbeat_t sample<trocar::heartbeat_t>() {
  return {.utime = kUtime, .seq = kSeq, .service = "rcm_controller", .pid = 0x01020304, .state = "running",
          .rejections = "rejected=3 TROCAR_JOINT_COMMAND.bad_mac=3", .period = 0.5, .auth = sample_auth()};
}

template <>
trocar::bridge_status_t sample<trocar::bridge_status_t>() {
  return {.utime = kUtime, .seq = kSeq, .link_state = trocar::bridge_status_t::LINK_CONNECTED,
          .port = "/dev/ttyACM0", .round_trip_time = 0.0042, .round_trip_time_max = 0.0173,
          .frames_sent = 1000001, .frames_received = 999990, .crc_errors = 7, .framing_errors = 8,
          .dropped_frames = 9, .late_frames = 10, .watchdog_trips = 11, .reconnects = 12, .armed = 1,
          .stop_latched = 1, .stop_cause = trocar::safety_t::CAUSE_MONITOR_LOST, .stop_reason = "monitor silent 0.6 s",
          .auth = sample_auth()};
}

template <>
trocar::scenario_status_t sample<trocar::scenario_status_t>() {
  return {.utime = kUtime, .seq = kSeq, .scenario = "report", .state = trocar::scenario_status_t::STATE_RUNNING,
          .step_index = 3, .num_steps = 9, .step_kind = "move", .run_index = 1, .v_u = {0.01, 0.1, -0.2, 0.3},
          .step_elapsed = 1.25, .step_duration = 3.0, .detail = "v_u [0.01, 0.1, -0.2, 0.3] for 3 s",
          .auth = sample_auth()};
}

// Every field of a message in .lcm order (fixed arrays as vectors), for one comparison of all of them.
auto auth_fields(const trocar::auth_t& a) { return std::tuple(a.writer, a.counter, to_vector(a.mac)); }
auto fields(const trocar::joint_state_t& m) {
  return std::tuple(m.utime, m.seq, m.command_seq, m.command_writer, m.num_joints, m.names, m.positions, m.velocities,
                    auth_fields(m.auth));
}
auto fields(const trocar::joint_command_t& m) {
  return std::tuple(m.utime, m.seq, m.mode, m.source_seq, m.num_joints, m.positions, m.velocities,
                    auth_fields(m.auth));
}
auto fields(const trocar::incision_t& m) {
  return std::tuple(m.utime, m.seq, to_vector(m.centre), to_vector(m.rotation), m.radius, m.tube_radius,
                    to_vector(m.linear_velocity), to_vector(m.angular_velocity), auth_fields(m.auth));
}
auto fields(const trocar::tool_motion_t& m) {
  return std::tuple(m.utime, m.seq, m.insertion_speed, to_vector(m.angular_velocity), auth_fields(m.auth));
}
auto fields(const trocar::rcm_status_t& m) {
  return std::tuple(m.utime, m.seq, m.mode, m.safety_state, m.stop_latched, m.stop_cause, m.stop_reason,
                    to_vector(m.x_c), m.x_c_norm, m.insertion_depth, to_vector(m.tip_position),
                    to_vector(m.incision_point), m.joint_state_seq, m.incision_seq, m.tool_motion_seq,
                    m.rejected_non_finite, m.rejected_size_mismatch, m.rejected_out_of_range,
                    m.rejected_out_of_order, m.rejected_stale, m.rejected_wrong_mode, auth_fields(m.auth));
}
auto fields(const trocar::clearance_t& m) {
  return std::tuple(m.utime, m.seq, m.joint_state_seq, m.min_clearance, m.min_link, to_vector(m.arm_point),
                    to_vector(m.ring_point), m.num_links, m.link_clearances, m.joint_limit_metric, m.num_joints,
                    m.joint_limit_terms, m.min_joint_margin, m.min_margin_joint, auth_fields(m.auth));
}
auto fields(const trocar::safety_t& m) {
  return std::tuple(m.utime, m.seq, m.state, m.latched, m.cause, m.reason, m.source, m.latched_utime, m.clear_writer,
                    m.clear_seq, m.latch_id, auth_fields(m.auth));
}
auto fields(const trocar::safety_command_t& m) {
  return std::tuple(m.utime, m.seq, m.request, m.who, m.reason, m.target_writer, m.target_latch, auth_fields(m.auth));
}
auto fields(const trocar::plan_t& m) {
  return std::tuple(m.utime, m.seq, m.name, m.joint_state_seq, m.num_points, m.num_joints, m.time_from_start,
                    m.num_values, m.positions, m.velocities, auth_fields(m.auth));
}
auto fields(const trocar::controller_request_t& m) {
  return std::tuple(m.utime, m.seq, m.mode, m.plan_seq, m.time_scale, m.rcm_gain, m.who, auth_fields(m.auth));
}
auto fields(const trocar::heartbeat_t& m) {
  return std::tuple(m.utime, m.seq, m.service, m.pid, m.state, m.rejections, m.period, auth_fields(m.auth));
}
auto fields(const trocar::bridge_status_t& m) {
  return std::tuple(m.utime, m.seq, m.link_state, m.port, m.round_trip_time, m.round_trip_time_max, m.frames_sent,
                    m.frames_received, m.crc_errors, m.framing_errors, m.dropped_frames, m.late_frames,
                    m.watchdog_trips, m.reconnects, m.armed, m.stop_latched, m.stop_cause, m.stop_reason,
                    auth_fields(m.auth));
}
auto fields(const trocar::scenario_status_t& m) {
  return std::tuple(m.utime, m.seq, m.scenario, m.state, m.step_index, m.num_steps, m.step_kind, m.run_index,
                    to_vector(m.v_u), m.step_elapsed, m.step_duration, m.detail, auth_fields(m.auth));
}

//! Largest plan plan_t.lcm documents: MAX_POINTS x MAX_JOINTS and a 63-byte name.
trocar::plan_t max_plan() {
  trocar::plan_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.name = std::string(63, 'p');
  m.joint_state_seq = 1;
  m.num_points = trocar::plan_t::MAX_POINTS;
  m.num_joints = trocar::plan_t::MAX_JOINTS;
  m.num_values = m.num_points * m.num_joints;
  for (int k = 0; k < m.num_points; ++k) {
    m.time_from_start.push_back(0.01 * k);
  }
  for (int i = 0; i < m.num_values; ++i) {
    m.positions.push_back(1e-3 * i);
    m.velocities.push_back(-1e-3 * i);
  }
  return m;
}

// --- Constants -----------------------------------------------------------------------------------

TEST(LcmTypes, ModeConstantsAgreeAcrossCommandStatusAndRequest) {
  using C = trocar::joint_command_t;
  using S = trocar::rcm_status_t;
  using R = trocar::controller_request_t;
  static_assert(C::MODE_HOLD == S::MODE_HOLD && C::MODE_HOLD == R::MODE_HOLD);
  static_assert(C::MODE_TRACK == S::MODE_TRACK && C::MODE_TRACK == R::MODE_TRACK);
  static_assert(C::MODE_RCM == S::MODE_RCM && C::MODE_RCM == R::MODE_RCM);
  EXPECT_NE(C::MODE_HOLD, C::MODE_TRACK);
  EXPECT_NE(C::MODE_TRACK, C::MODE_RCM);
}

TEST(LcmTypes, PlanAllowsAsManyJointsAsAJointState) {
  // lcm-gen emits int32_t constants as members of distinct unnamed enums.
  static_assert(static_cast<int>(trocar::plan_t::MAX_JOINTS) ==
                static_cast<int>(trocar::joint_state_t::MAX_JOINTS));
  SUCCEED();
}

TEST(LcmTypes, SafetyStatesAreOrderedBySeverity) {
  static_assert(trocar::safety_t::STATE_OK < trocar::safety_t::STATE_WARN);
  static_assert(trocar::safety_t::STATE_WARN < trocar::safety_t::STATE_STOP);
  SUCCEED();
}

TEST(LcmTypes, EveryTypeHasADistinctFingerprint) {
  std::vector<int64_t> hashes;
  for_each_type<AllTypes>([&]<typename T>() { hashes.push_back(T::getHash()); });
  for (std::size_t i = 0; i < hashes.size(); ++i) {
    for (std::size_t j = i + 1; j < hashes.size(); ++j) {
      EXPECT_NE(hashes[i], hashes[j]) << "types " << i << " and " << j;
    }
  }
}

// --- Round trips, one per type, every field compared ---------------------------------------------

template <typename T>
class LcmRoundTrip : public testing::Test {};

struct TypeName {
  template <typename T>
  static std::string GetName(int) {
    return T::getTypeName();
  }
};

template <typename Tuple>
struct AsTestTypes;
template <typename... Ts>
struct AsTestTypes<std::tuple<Ts...>> {
  using type = testing::Types<Ts...>;
};
TYPED_TEST_SUITE(LcmRoundTrip, AsTestTypes<AllTypes>::type, TypeName);

TYPED_TEST(LcmRoundTrip, EveryFieldSurvivesEncodeAndDecode) {
  const TypeParam in = sample<TypeParam>();
  EXPECT_EQ(fields(round_trip(in)), fields(in));
}

TEST(LcmTypes, EveryMessageStartsWithUtimeThenSeq) {
  // After the 8-byte fingerprint: big-endian utime, then big-endian seq.
  for_each_type<AllTypes>([]<typename T>() {
    const std::vector<uint8_t> buf = encode(sample<T>());
    ASSERT_GE(buf.size(), 24U) << T::getTypeName();
    uint64_t utime = 0;
    uint64_t seq = 0;
    for (std::size_t i = 0; i < 8; ++i) {
      utime = (utime << 8) | buf[8 + i];
      seq = (seq << 8) | buf[16 + i];
    }
    EXPECT_EQ(static_cast<int64_t>(utime), kUtime) << T::getTypeName();
    EXPECT_EQ(static_cast<int64_t>(seq), kSeq) << T::getTypeName();
  });
}

// --- Size ----------------------------------------------------------------------------------------

TEST(LcmTypes, LargestDocumentedPlanFitsInOneDatagram) {
  const trocar::plan_t plan = max_plan();
  const int size = plan.getEncodedSize();
  EXPECT_LT(size, kDatagramLimit);
  EXPECT_LT(size, kPlanDocumentedMax);
  const trocar::plan_t out = round_trip(plan);
  EXPECT_EQ(out.positions, plan.positions);
  EXPECT_EQ(out.velocities, plan.velocities);
  EXPECT_EQ(out.time_from_start, plan.time_from_start);
}

// --- Robustness ----------------------------------------------------------------------------------

TEST(LcmTypes, DecodingEveryTruncatedPrefixFailsWithoutReadingPastIt) {
  for_each_type<AllTypes>([]<typename T>() {
    const std::vector<uint8_t> full = encode(sample<T>());
    for (std::size_t len = 0; len < full.size(); ++len) {
      // An exactly sized heap copy, so a sanitizer build catches any read beyond len.
      auto prefix = std::make_unique<uint8_t[]>(len + (len == 0 ? 1 : 0));
      std::memcpy(prefix.get(), full.data(), len);
      T out{};
      EXPECT_LT(out.decode(prefix.get(), 0, static_cast<int>(len)), 0)
          << T::getTypeName() << " truncated to " << len << " of " << full.size() << " bytes";
    }
  });
}

TEST(LcmTypes, DecodingAnotherTypesBytesFails) {
  for_each_type<AllTypes>([]<typename T>() {
    const std::vector<uint8_t> buf = encode(sample<T>());
    for_each_type<AllTypes>([&]<typename U>() {
      if constexpr (!std::is_same_v<T, U>) {
        U out{};
        EXPECT_LT(out.decode(buf.data(), 0, static_cast<int>(buf.size())), 0)
            << T::getTypeName() << " bytes decoded as " << U::getTypeName();
      }
    });
  });
}

TEST(LcmTypes, EncodingIntoATooSmallBufferFails) {
  for_each_type<AllTypes>([]<typename T>() {
    const T msg = sample<T>();
    const int size = msg.getEncodedSize();
    std::vector<uint8_t> buf(static_cast<std::size_t>(size));
    EXPECT_LT(msg.encode(buf.data(), 0, size - 1), 0) << T::getTypeName();
  });
}

// LCM 1.3.1's decoder trusts length fields: a negative one makes std::vector::resize throw
// instead of returning < 0. Handlers that decode untrusted bytes must catch (a throw through
// LCM's C dispatch would terminate the process), so the behaviour is pinned here.
TEST(LcmTypes, DecodingANegativeArrayLengthThrowsLengthError) {
  std::vector<uint8_t> buf = encode(sample<trocar::joint_state_t>());
  // hash, utime, seq, command_seq, command_writer, then num_joints (big-endian int32).
  constexpr std::size_t kNumJointsOffset = 5 * 8;
  std::memset(buf.data() + kNumJointsOffset, 0xff, 4);
  trocar::joint_state_t out{};
  EXPECT_THROW(out.decode(buf.data(), 0, static_cast<int>(buf.size())), std::length_error);
}

}  // namespace
