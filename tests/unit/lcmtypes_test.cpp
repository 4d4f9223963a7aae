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

template <typename T, std::size_t N>
void fill(T (&a)[N], T first, T step) {
  for (std::size_t i = 0; i < N; ++i) {
    a[i] = first + static_cast<T>(i) * step;
  }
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

// One fully populated message of every type; each returns values distinct from its defaults.
template <typename T>
T sample();

template <>
trocar::joint_state_t sample<trocar::joint_state_t>() {
  trocar::joint_state_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.command_seq = 0x2122232425262728;
  m.num_joints = 3;
  m.names = {"shoulder_yaw", "", "wrist-\xc3\xbc"};  // empty and non-ASCII names survive too
  m.positions = {0.125, -1.5, 3.0625};
  m.velocities = {-0.25, 2.75, -1e-9};
  return m;
}

template <>
trocar::joint_command_t sample<trocar::joint_command_t>() {
  trocar::joint_command_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.mode = trocar::joint_command_t::MODE_RCM;
  m.source_seq = 0x3132333435363738;
  m.num_joints = 2;
  m.positions = {0.5, -0.75};
  m.velocities = {1.25, -2.5};
  return m;
}

template <>
trocar::incision_t sample<trocar::incision_t>() {
  trocar::incision_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  fill(m.centre, 0.1444, -0.25);
  fill(m.rotation, -4.0, 1.0);
  m.radius = 0.045;
  m.tube_radius = 0.0035;
  fill(m.linear_velocity, 0.001, 0.002);
  fill(m.angular_velocity, -0.01, -0.02);
  return m;
}

template <>
trocar::tool_motion_t sample<trocar::tool_motion_t>() {
  trocar::tool_motion_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.insertion_speed = 0.01;
  fill(m.angular_velocity, 0.1, 0.05);
  return m;
}

template <>
trocar::rcm_status_t sample<trocar::rcm_status_t>() {
  trocar::rcm_status_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.mode = trocar::rcm_status_t::MODE_TRACK;
  m.safety_state = trocar::safety_t::STATE_WARN;
  fill(m.x_c, 1e-4, -3e-4);
  m.x_c_norm = 2.2e-4;
  m.insertion_depth = -0.0125;
  fill(m.tip_position, 0.3, 0.01);
  fill(m.incision_point, -0.3, -0.01);
  m.joint_state_seq = 101;
  m.incision_seq = 202;
  m.tool_motion_seq = 303;
  m.rejected_non_finite = 1;
  m.rejected_size_mismatch = 2;
  m.rejected_out_of_range = 3;
  m.rejected_out_of_order = 4;
  m.rejected_stale = 5;
  m.rejected_wrong_mode = 6;
  return m;
}

template <>
trocar::clearance_t sample<trocar::clearance_t>() {
  trocar::clearance_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.joint_state_seq = 0x4142434445464748;
  m.min_clearance = -0.0005;
  m.min_link = 4;
  fill(m.arm_point, 0.11, 0.02);
  fill(m.ring_point, 0.14, -0.03);
  m.num_links = 5;
  m.link_clearances = {0.2, 0.15, 0.05, 0.01, -0.0005};
  m.joint_limit_metric = 0.375;
  m.num_joints = 4;
  m.joint_limit_terms = {0.0, 0.0625, 0.25, 0.0625};
  m.min_joint_margin = -0.02;
  m.min_margin_joint = 2;
  return m;
}

template <>
trocar::safety_t sample<trocar::safety_t>() {
  trocar::safety_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.state = trocar::safety_t::STATE_STOP;
  m.latched = 1;
  m.cause = trocar::safety_t::CAUSE_CLEARANCE;
  m.reason = "link 4 clearance -0.0005 m < 0.002 m";
  m.source = "distance_monitor";
  m.latched_utime = 0x5152535455565758;
  return m;
}

template <>
trocar::safety_command_t sample<trocar::safety_command_t>() {
  trocar::safety_command_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.request = trocar::safety_command_t::REQUEST_CLEAR;
  m.who = "trocar-cli:alice";
  m.reason = "ring moved clear";
  return m;
}

template <>
trocar::plan_t sample<trocar::plan_t>() {
  trocar::plan_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.name = "approach";
  m.joint_state_seq = 0x6162636465666768;
  m.num_points = 3;
  m.num_joints = 2;
  m.time_from_start = {0.0, 0.5, 1.25};
  m.num_values = 6;
  m.positions = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6};
  m.velocities = {-0.1, -0.2, -0.3, -0.4, -0.5, -0.6};
  return m;
}

template <>
trocar::controller_request_t sample<trocar::controller_request_t>() {
  trocar::controller_request_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.mode = trocar::controller_request_t::MODE_TRACK;
  m.plan_seq = 0x7172737475767778;
  m.time_scale = 1.5;
  m.rcm_gain = 12.5;
  m.who = "planner";
  return m;
}

template <>
trocar::heartbeat_t sample<trocar::heartbeat_t>() {
  trocar::heartbeat_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.service = "rcm_controller";
  m.pid = 0x01020304;
  m.state = "running";
  m.period = 0.5;
  return m;
}

template <>
trocar::bridge_status_t sample<trocar::bridge_status_t>() {
  trocar::bridge_status_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.link_state = trocar::bridge_status_t::LINK_CONNECTED;
  m.port = "/dev/ttyACM0";
  m.round_trip_time = 0.0042;
  m.round_trip_time_max = 0.0173;
  m.frames_sent = 1000001;
  m.frames_received = 999990;
  m.crc_errors = 7;
  m.framing_errors = 8;
  m.dropped_frames = 9;
  m.late_frames = 10;
  m.watchdog_trips = 11;
  m.reconnects = 12;
  return m;
}

template <>
trocar::scenario_status_t sample<trocar::scenario_status_t>() {
  trocar::scenario_status_t m{};
  m.utime = kUtime;
  m.seq = kSeq;
  m.scenario = "report";
  m.state = trocar::scenario_status_t::STATE_RUNNING;
  m.step_index = 3;
  m.num_steps = 9;
  m.step_kind = "move";
  m.run_index = 1;
  m.v_u[0] = 0.01;
  m.v_u[1] = 0.1;
  m.v_u[2] = -0.2;
  m.v_u[3] = 0.3;
  m.step_elapsed = 1.25;
  m.step_duration = 3.0;
  m.detail = "v_u [0.01, 0.1, -0.2, 0.3] for 3 s";
  return m;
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

TEST(LcmTypes, JointStateSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::joint_state_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.command_seq, in.command_seq);
  EXPECT_EQ(out.num_joints, in.num_joints);
  EXPECT_EQ(out.names, in.names);
  EXPECT_EQ(out.positions, in.positions);
  EXPECT_EQ(out.velocities, in.velocities);
}

TEST(LcmTypes, JointCommandSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::joint_command_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.mode, in.mode);
  EXPECT_EQ(out.source_seq, in.source_seq);
  EXPECT_EQ(out.num_joints, in.num_joints);
  EXPECT_EQ(out.positions, in.positions);
  EXPECT_EQ(out.velocities, in.velocities);
}

TEST(LcmTypes, IncisionSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::incision_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(to_vector(out.centre), to_vector(in.centre));
  EXPECT_EQ(to_vector(out.rotation), to_vector(in.rotation));
  EXPECT_EQ(out.radius, in.radius);
  EXPECT_EQ(out.tube_radius, in.tube_radius);
  EXPECT_EQ(to_vector(out.linear_velocity), to_vector(in.linear_velocity));
  EXPECT_EQ(to_vector(out.angular_velocity), to_vector(in.angular_velocity));
}

TEST(LcmTypes, ToolMotionSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::tool_motion_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.insertion_speed, in.insertion_speed);
  EXPECT_EQ(to_vector(out.angular_velocity), to_vector(in.angular_velocity));
}

TEST(LcmTypes, RcmStatusSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::rcm_status_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.mode, in.mode);
  EXPECT_EQ(out.safety_state, in.safety_state);
  EXPECT_EQ(to_vector(out.x_c), to_vector(in.x_c));
  EXPECT_EQ(out.x_c_norm, in.x_c_norm);
  EXPECT_EQ(out.insertion_depth, in.insertion_depth);
  EXPECT_EQ(to_vector(out.tip_position), to_vector(in.tip_position));
  EXPECT_EQ(to_vector(out.incision_point), to_vector(in.incision_point));
  EXPECT_EQ(out.joint_state_seq, in.joint_state_seq);
  EXPECT_EQ(out.incision_seq, in.incision_seq);
  EXPECT_EQ(out.tool_motion_seq, in.tool_motion_seq);
  EXPECT_EQ(out.rejected_non_finite, in.rejected_non_finite);
  EXPECT_EQ(out.rejected_size_mismatch, in.rejected_size_mismatch);
  EXPECT_EQ(out.rejected_out_of_range, in.rejected_out_of_range);
  EXPECT_EQ(out.rejected_out_of_order, in.rejected_out_of_order);
  EXPECT_EQ(out.rejected_stale, in.rejected_stale);
  EXPECT_EQ(out.rejected_wrong_mode, in.rejected_wrong_mode);
}

TEST(LcmTypes, ClearanceSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::clearance_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.joint_state_seq, in.joint_state_seq);
  EXPECT_EQ(out.min_clearance, in.min_clearance);
  EXPECT_EQ(out.min_link, in.min_link);
  EXPECT_EQ(to_vector(out.arm_point), to_vector(in.arm_point));
  EXPECT_EQ(to_vector(out.ring_point), to_vector(in.ring_point));
  EXPECT_EQ(out.num_links, in.num_links);
  EXPECT_EQ(out.link_clearances, in.link_clearances);
  EXPECT_EQ(out.joint_limit_metric, in.joint_limit_metric);
  EXPECT_EQ(out.num_joints, in.num_joints);
  EXPECT_EQ(out.joint_limit_terms, in.joint_limit_terms);
  EXPECT_EQ(out.min_joint_margin, in.min_joint_margin);
  EXPECT_EQ(out.min_margin_joint, in.min_margin_joint);
}

TEST(LcmTypes, SafetySurvivesEncodeAndDecode) {
  const auto in = sample<trocar::safety_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.state, in.state);
  EXPECT_EQ(out.latched, in.latched);
  EXPECT_EQ(out.cause, in.cause);
  EXPECT_EQ(out.reason, in.reason);
  EXPECT_EQ(out.source, in.source);
  EXPECT_EQ(out.latched_utime, in.latched_utime);
}

TEST(LcmTypes, SafetyCommandSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::safety_command_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.request, in.request);
  EXPECT_EQ(out.who, in.who);
  EXPECT_EQ(out.reason, in.reason);
}

TEST(LcmTypes, PlanSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::plan_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.name, in.name);
  EXPECT_EQ(out.joint_state_seq, in.joint_state_seq);
  EXPECT_EQ(out.num_points, in.num_points);
  EXPECT_EQ(out.num_joints, in.num_joints);
  EXPECT_EQ(out.time_from_start, in.time_from_start);
  EXPECT_EQ(out.num_values, in.num_values);
  EXPECT_EQ(out.positions, in.positions);
  EXPECT_EQ(out.velocities, in.velocities);
}

TEST(LcmTypes, ControllerRequestSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::controller_request_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.mode, in.mode);
  EXPECT_EQ(out.plan_seq, in.plan_seq);
  EXPECT_EQ(out.time_scale, in.time_scale);
  EXPECT_EQ(out.rcm_gain, in.rcm_gain);
  EXPECT_EQ(out.who, in.who);
}

TEST(LcmTypes, HeartbeatSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::heartbeat_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.service, in.service);
  EXPECT_EQ(out.pid, in.pid);
  EXPECT_EQ(out.state, in.state);
  EXPECT_EQ(out.period, in.period);
}

TEST(LcmTypes, BridgeStatusSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::bridge_status_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.link_state, in.link_state);
  EXPECT_EQ(out.port, in.port);
  EXPECT_EQ(out.round_trip_time, in.round_trip_time);
  EXPECT_EQ(out.round_trip_time_max, in.round_trip_time_max);
  EXPECT_EQ(out.frames_sent, in.frames_sent);
  EXPECT_EQ(out.frames_received, in.frames_received);
  EXPECT_EQ(out.crc_errors, in.crc_errors);
  EXPECT_EQ(out.framing_errors, in.framing_errors);
  EXPECT_EQ(out.dropped_frames, in.dropped_frames);
  EXPECT_EQ(out.late_frames, in.late_frames);
  EXPECT_EQ(out.watchdog_trips, in.watchdog_trips);
  EXPECT_EQ(out.reconnects, in.reconnects);
}

TEST(LcmTypes, ScenarioStatusSurvivesEncodeAndDecode) {
  const auto in = sample<trocar::scenario_status_t>();
  const auto out = round_trip(in);
  EXPECT_EQ(out.utime, in.utime);
  EXPECT_EQ(out.seq, in.seq);
  EXPECT_EQ(out.scenario, in.scenario);
  EXPECT_EQ(out.state, in.state);
  EXPECT_EQ(out.step_index, in.step_index);
  EXPECT_EQ(out.num_steps, in.num_steps);
  EXPECT_EQ(out.step_kind, in.step_kind);
  EXPECT_EQ(out.run_index, in.run_index);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(out.v_u[i], in.v_u[i]) << i;
  EXPECT_EQ(out.step_elapsed, in.step_elapsed);
  EXPECT_EQ(out.step_duration, in.step_duration);
  EXPECT_EQ(out.detail, in.detail);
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
  // hash, utime, seq, command_seq, then num_joints (big-endian int32).
  constexpr std::size_t kNumJointsOffset = 4 * 8;
  std::memset(buf.data() + kNumJointsOffset, 0xff, 4);
  trocar::joint_state_t out{};
  EXPECT_THROW(out.decode(buf.data(), 0, static_cast<int>(buf.size())), std::length_error);
}

}  // namespace
