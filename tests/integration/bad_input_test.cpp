// Bad input across services (issue 3): the real trocar-arm-sim, trocar-rcm-controller and
// trocar-distance-monitor over UDP multicast (a unique port), and on every channel each of them
// subscribes to: raw garbage, a valid fingerprint with a truncated body, negative, huge and
// inconsistent length fields, NaN and +-inf, out-of-range values and enums, wrong sizes, stale,
// future and out-of-order timestamps. Every rejection must show in the receiver's heartbeat
// details (`rejected=` and `<CHANNEL>.<reason>=`) and, for the controller, in rcm_status_t's
// rejected_* counters; nothing may be applied and no process may die.
//
// Every injected message carries a seq >= kBadSeq (except the few valid reference messages the
// out-of-order cases need), so one that was applied shows up in the seqs the services report.
// No timing assertions: counters are awaited with generous timeouts.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <lcm/lcm-cpp.hpp>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/decode_guard.hpp"
#include "trocar/tool_motion_t.hpp"

namespace trocar::integration {
namespace {

constexpr double kStartTimeout = 10.0;          // process start, multicast join, first messages [s]
constexpr double kCountTimeout = 10.0;          // injected messages to counters in a heartbeat [s]
constexpr double kStopTimeout = 2.0;            // SIGTERM to exit [s]
constexpr int64_t kBadSeq = 1'000'000'000'000;  // seq of injected messages [-]
constexpr int64_t kHour = 3'600'000'000;        // [us]
constexpr int64_t kMs = 1'000;                  // [us]
constexpr double kHoldTol = 0.02;               // arm_sim drift allowed while holding (quantum 0.18 deg) [rad]
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

const char* const kArmSim = "arm_sim";
const char* const kController = "rcm_controller";
const char* const kMonitor = "distance_monitor";

//! Channels each service subscribes to (services/*/README.md).
const std::map<std::string, std::vector<std::string>>& subscriptions() {
  static const std::map<std::string, std::vector<std::string>> table = {
      {kArmSim, {"TROCAR_JOINT_COMMAND"}},
      {kController,
       {"TROCAR_JOINT_STATE", "TROCAR_INCISION", "TROCAR_TOOL_MOTION", "TROCAR_PLAN", "TROCAR_CONTROLLER_REQUEST",
        "TROCAR_SAFETY", "TROCAR_SAFETY_COMMAND"}},
      {kMonitor,
       {"TROCAR_JOINT_STATE", "TROCAR_JOINT_COMMAND", "TROCAR_INCISION", "TROCAR_SAFETY_COMMAND", "TROCAR_HEARTBEAT"}}};
  return table;
}

//! Value of `key` in a heartbeat state "running; a=1 b=2 ..."; 0 when absent (counters are
//! printed only when nonzero).
int64_t detail(const std::string& state, const std::string& key) {
  const std::size_t semicolon = state.find("; ");
  if (semicolon == std::string::npos) return 0;
  std::istringstream in(state.substr(semicolon + 2));
  std::string token;
  while (in >> token) {
    const std::size_t eq = token.find('=');
    if (eq != std::string::npos && token.compare(0, eq, key) == 0 && eq == key.size()) {
      try {
        return std::stoll(token.substr(eq + 1));
      } catch (const std::exception&) {
        return 0;
      }
    }
  }
  return 0;
}

template <typename T>
std::vector<uint8_t> encode(const T& msg) {
  std::vector<uint8_t> out(static_cast<std::size_t>(msg.getEncodedSize()));
  const int n = msg.encode(out.data(), 0, static_cast<int>(out.size()));
  if (n != static_cast<int>(out.size())) ADD_FAILURE() << "encode of " << T::getTypeName() << " failed";
  return out;
}

int32_t read_i32(const std::vector<uint8_t>& bytes, std::size_t offset) {
  uint32_t u = 0;
  for (std::size_t i = 0; i < 4; ++i) u = (u << 8) | bytes.at(offset + i);
  return static_cast<int32_t>(u);
}

//! The encoding of `msg` with the big-endian int32 at `offset` replaced by `value`; the field
//! must hold `expected` before (so a wrong offset fails the test instead of testing nothing).
template <typename T>
std::vector<uint8_t> with_i32(const T& msg, std::size_t offset, int32_t expected, int32_t value) {
  std::vector<uint8_t> bytes = encode(msg);
  EXPECT_EQ(read_i32(bytes, offset), expected) << T::getTypeName() << " offset " << offset;
  const auto u = static_cast<uint32_t>(value);
  for (std::size_t i = 0; i < 4; ++i) bytes.at(offset + i) = static_cast<uint8_t>(u >> (24 - 8 * i));
  return bytes;
}

//! The first `size` bytes of the encoding of `msg`.
template <typename T>
std::vector<uint8_t> truncated(const T& msg, std::size_t size) {
  std::vector<uint8_t> bytes = encode(msg);
  bytes.resize(std::min(size, bytes.size()));
  return bytes;
}

// Offsets of length fields in the encodings (8-byte fingerprint first, then the fields in order).
constexpr std::size_t kFingerprint = 8;
constexpr std::size_t kCommandNumJoints = kFingerprint + 8 + 8 + 1 + 8;    // utime seq mode source_seq
constexpr std::size_t kStateNumJoints = kFingerprint + 8 + 8 + 8;          // utime seq command_seq
constexpr std::size_t kPlanName = kFingerprint + 8 + 8;                    // utime seq
constexpr std::size_t kHeartbeatService = kFingerprint + 8 + 8;            // utime seq
constexpr std::size_t kSafetyCommandWho = kFingerprint + 8 + 8 + 1;        // utime seq request
constexpr std::size_t kRequestWho = kFingerprint + 8 + 8 + 1 + 8 + 8 + 8;  // .. plan_seq scale gain
constexpr std::size_t kSafetyReason = kFingerprint + 8 + 8 + 1 + 1 + 1;    // .. state latched cause

//! A rejection a service must count: the sum of its counters `keys` (usually one) must grow by n.
struct Expectation {
  std::string service;
  std::vector<std::string> keys;
  int64_t n = 0;
};

class BadInput : public BusTest {
 protected:
  void SetUp() override {
    arm_ = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
    incision_ = load_scenario(std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml").incision;
    ASSERT_NO_FATAL_FAILURE(BusTest::SetUp());
    // Raw handlers that decode in try/catch: this test sends corrupt datagrams that a typed
    // lcm-cpp handler would throw on inside LCM's C dispatch.
    for (const char* channel :
         {"TROCAR_JOINT_STATE", "TROCAR_JOINT_COMMAND", "TROCAR_RCM_STATUS", "TROCAR_SAFETY", "TROCAR_HEARTBEAT"}) {
      lcm_->subscribe(channel, &BadInput::on_raw, this);
    }
    sim_ = start(TROCAR_ARM_SIM_EXE, kArmSim, {});
    ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout)) << "no joint state\n" << sim_->log();
    // Generous monitor timeouts (the largest it accepts): a loaded machine must not make a
    // stale-input STOP during the test.
    monitor_ = start(TROCAR_DISTANCE_MONITOR_EXE, kMonitor, {"--stale-timeout", "1", "--command-stale-timeout", "1"});
    // --require-safety=false: the controller's safety state then changes only on a safety_t it
    // accepts, so an injected STOP that got through would show, and a late monitor would not.
    controller_ = start(TROCAR_RCM_CONTROLLER_EXE, kController, {"--require-safety=false"});
    ASSERT_TRUE(pump_until(
        [this] {
          return !heartbeat_[kArmSim].empty() && !heartbeat_[kController].empty() && !heartbeat_[kMonitor].empty() &&
                 statuses_ > 0 && controller_commands_ > 10;
        },
        kStartTimeout))
        << "services did not come up";
    // A slow start can latch a stale-input stop: clear it, then the verdict must be OK.
    ASSERT_TRUE(pump_until(
        [this] {
          if (safety_.state == safety_t::STATE_OK) return true;
          send_safety_command(safety_command_t::REQUEST_CLEAR, 0, ref_seq_++);
          pump_for(0.2);
          return safety_.state == safety_t::STATE_OK;
        },
        kStartTimeout))
        << "safety " << int(safety_.state) << ": " << safety_.reason;
    ASSERT_TRUE(
        pump_until([this] { return heartbeat_[kController].find("safety=ok") != std::string::npos; }, kStartTimeout))
        << heartbeat_[kController];
    hold_ = state_.positions;
    watching_ = true;
  }

  void TearDown() override {
    if (HasFailure()) print_logs({sim_.get(), controller_.get(), monitor_.get()});
  }

  std::unique_ptr<ChildProcess> start(const char* exe, const std::string& name, std::vector<std::string> extra) {
    std::vector<std::string> args{"--lcm-url", url_};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    return std::make_unique<ChildProcess>(
        exe, args, std::string(TROCAR_TEST_LOG_DIR) + "/bad_input_" + info->name() + "." + name + ".log");
  }

  bool all_running() { return sim_->running() && controller_->running() && monitor_->running(); }

  // --- what the services publish ------------------------------------------------------------

  //! Decodes what the services publish; the test's own corrupt datagrams come back here too, so
  //! length fields are checked first (LCM 1.3.1's decode reads out of bounds on a huge one).
  template <typename T>
  static bool decode(const lcm::ReceiveBuffer* rbuf, T& msg) {
    if (!service::DecodeGuard<T>::check(static_cast<const uint8_t*>(rbuf->data), rbuf->data_size).ok()) {
      return false;
    }
    try {
      return msg.decode(rbuf->data, 0, static_cast<int>(rbuf->data_size)) >= 0;
    } catch (const std::exception&) {
      return false;
    }
  }

  pid_t pid_of(const std::string& service) const {
    const ChildProcess* child = service == kArmSim       ? sim_.get()
                                : service == kController ? controller_.get()
                                : service == kMonitor    ? monitor_.get()
                                                         : nullptr;
    return child != nullptr ? child->pid() : -1;
  }

  void on_raw(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    if (channel == "TROCAR_JOINT_STATE") {
      joint_state_t msg{};
      if (!decode(rbuf, msg) || msg.seq >= kBadSeq || static_cast<int>(msg.positions.size()) != arm_.dof()) return;
      if (msg.names.empty() || msg.names[0] != "joint1") return;  // a test reference, not the arm
      state_ = msg;
      ++states_;
      if (watching_) {
        for (int i = 0; i < arm_.dof(); ++i) {
          const double q = msg.positions[static_cast<std::size_t>(i)];
          const double d = std::isfinite(q) ? std::abs(q - hold_[static_cast<std::size_t>(i)]) : kInf;
          max_drift_ = std::max(max_drift_, d);
        }
      }
    } else if (channel == "TROCAR_JOINT_COMMAND") {
      joint_command_t msg{};
      if (!decode(rbuf, msg) || msg.seq >= kBadSeq || msg.source_seq == -2) return;  // -2: ours
      command_ = msg;
      ++controller_commands_;
    } else if (channel == "TROCAR_RCM_STATUS") {
      rcm_status_t msg{};
      if (!decode(rbuf, msg)) return;
      status_ = msg;
      ++statuses_;
      if (watching_) {
        if (msg.mode != rcm_status_t::MODE_HOLD) ++applied_["controller mode left HOLD"];
        if (msg.joint_state_seq >= kBadSeq) ++applied_["controller used an injected joint state"];
        if (msg.incision_seq >= kBadSeq) ++applied_["controller used an injected incision"];
        if (msg.tool_motion_seq >= kBadSeq) ++applied_["controller used an injected tool motion"];
        if (expect_safety_ok_ && msg.safety_state != safety_t::STATE_OK) ++applied_["controller safety not OK"];
      }
    } else if (channel == "TROCAR_SAFETY") {
      safety_t msg{};
      if (!decode(rbuf, msg) || msg.source != kMonitor || msg.seq >= kBadSeq) return;
      safety_ = msg;
      if (watching_ && expect_safety_ok_ && msg.state != safety_t::STATE_OK) {
        ++applied_["monitor safety not OK: " + msg.reason];
      }
    } else if (channel == "TROCAR_HEARTBEAT") {
      heartbeat_t msg{};
      if (!decode(rbuf, msg) || msg.pid != pid_of(msg.service)) return;  // only the real services
      heartbeat_[msg.service] = msg.state;
      last_heartbeat_[msg.service] = msg;
      ++heartbeats_[msg.service];
      if (watching_ && msg.service == kArmSim && detail(msg.state, "command_seq") >= kBadSeq) {
        ++applied_["arm_sim applied an injected command"];
      }
    }
  }

  // --- injection ----------------------------------------------------------------------------

  //! Publishes `bytes` on `channel`; every service subscribed to it must count it under `reason`,
  //! or under `overrides[service]` (an empty override: that service accepts it, not counted).
  void send(const std::string& channel, const std::vector<uint8_t>& bytes, const std::string& reason,
            const std::map<std::string, std::vector<std::string>>& overrides = {}) {
    lcm_->publish(channel, bytes.data(), static_cast<unsigned>(bytes.size()));
    for (const auto& [service, channels] : subscriptions()) {
      if (std::find(channels.begin(), channels.end(), channel) == channels.end()) continue;
      std::vector<std::string> reasons{reason};
      if (const auto it = overrides.find(service); it != overrides.end()) reasons = it->second;
      if (reasons.empty()) continue;
      std::vector<std::string> keys;
      for (const std::string& r : reasons) keys.push_back(channel + "." + r);
      expect(service, keys, 1);
      total_[service] += 1;
      // rcm_status_t's counters are per reason: only single-reason expectations are exact.
      if (service == kController && reasons.size() == 1) controller_reasons_[reasons[0]] += 1;
    }
    pump_for(0.002);  // let the receivers keep up
  }
  template <typename T>
  void send(const std::string& channel, const T& msg, const std::string& reason,
            const std::map<std::string, std::vector<std::string>>& overrides = {}) {
    send(channel, encode(msg), reason, overrides);
  }

  void expect(const std::string& service, const std::vector<std::string>& keys, int64_t n) {
    for (Expectation& e : expectations_) {
      if (e.service == service && e.keys == keys) {
        e.n += n;
        return;
      }
    }
    expectations_.push_back({service, keys, n});
  }

  //! Counters of every service before injecting (so earlier rejections do not count).
  void snapshot() {
    baseline_heartbeat_ = heartbeat_;
    baseline_status_ = status_;
  }

  int64_t sum(const std::string& state, const std::vector<std::string>& keys) const {
    int64_t total = 0;
    for (const std::string& key : keys) total += detail(state, key);
    return total;
  }

  //! Waits until every expectation and every service's rejected= total is reached; reports the
  //! ones that are not.
  void await_counts() {
    auto met = [this](const Expectation& e) {
      return sum(heartbeat_[e.service], e.keys) >= sum(baseline_heartbeat_[e.service], e.keys) + e.n;
    };
    auto totals_met = [this] {
      for (const auto& [service, n] : total_) {
        if (detail(heartbeat_[service], "rejected") < detail(baseline_heartbeat_[service], "rejected") + n) {
          return false;
        }
      }
      return true;
    };
    pump_until(
        [&] {
          for (const Expectation& e : expectations_) {
            if (!met(e)) return false;
          }
          return totals_met();
        },
        kCountTimeout);
    for (const Expectation& e : expectations_) {
      std::string keys;
      for (const std::string& k : e.keys) keys += (keys.empty() ? "" : " + ") + k;
      EXPECT_TRUE(met(e)) << e.service << ": " << keys << " expected +" << e.n << ", baseline "
                          << sum(baseline_heartbeat_[e.service], e.keys) << ", now "
                          << sum(heartbeat_[e.service], e.keys) << "\n  heartbeat: " << heartbeat_[e.service];
    }
    for (const auto& [service, n] : total_) {
      EXPECT_GE(detail(heartbeat_[service], "rejected"), detail(baseline_heartbeat_[service], "rejected") + n)
          << service << " rejected= total\n  heartbeat: " << heartbeat_[service];
    }
  }

  // --- valid messages to corrupt ------------------------------------------------------------

  int64_t bad_seq() { return bad_seq_++; }

  joint_command_t command() {
    joint_command_t msg{};
    msg.utime = wall_utime();
    msg.seq = bad_seq();
    msg.mode = joint_command_t::MODE_HOLD;
    msg.source_seq = -2;  // marks the test's own commands
    msg.num_joints = arm_.dof();
    msg.positions = hold_;
    msg.velocities.assign(hold_.size(), 0.0);
    return msg;
  }
  joint_state_t state() {
    joint_state_t msg{};
    msg.utime = wall_utime();
    msg.seq = bad_seq();
    msg.command_seq = -1;
    msg.num_joints = arm_.dof();
    for (int i = 0; i < arm_.dof(); ++i) msg.names.push_back("joint" + std::to_string(i + 1));
    msg.positions = hold_;
    msg.velocities.assign(hold_.size(), 0.0);
    return msg;
  }
  incision_t incision(int64_t seq) {
    incision_t msg{};
    msg.utime = wall_utime();
    msg.seq = seq;
    for (int i = 0; i < 3; ++i) {
      msg.centre[i] = incision_.center[i];
      for (int j = 0; j < 3; ++j) msg.rotation[3 * i + j] = incision_.rotation(i, j);
    }
    msg.radius = incision_.radius;
    msg.tube_radius = incision_.tube_radius;
    return msg;
  }
  tool_motion_t tool_motion(int64_t seq) {
    tool_motion_t msg{};
    msg.utime = wall_utime();
    msg.seq = seq;
    return msg;
  }
  plan_t plan(int64_t seq) {
    plan_t msg{};
    msg.utime = wall_utime();
    msg.seq = seq;
    msg.name = "approach";
    msg.joint_state_seq = state_.seq;
    msg.num_points = 2;
    msg.num_joints = arm_.dof();
    msg.time_from_start = {0.0, 1.0};
    msg.num_values = 2 * arm_.dof();
    for (int k = 0; k < 2; ++k) msg.positions.insert(msg.positions.end(), hold_.begin(), hold_.end());
    msg.velocities.assign(msg.positions.size(), 0.0);
    return msg;
  }
  controller_request_t request(int64_t seq, int8_t mode = controller_request_t::MODE_HOLD) {
    controller_request_t msg{};
    msg.utime = wall_utime();
    msg.seq = seq;
    msg.mode = mode;
    msg.plan_seq = -1;
    msg.time_scale = 1.0;
    msg.rcm_gain = 0.0;
    msg.who = "bad_input_test";
    return msg;
  }
  //! A STOP: if one of these were applied, the controller would report safety=stop.
  safety_t safety() {
    safety_t msg{};
    msg.utime = wall_utime();
    msg.seq = bad_seq();
    msg.state = safety_t::STATE_STOP;
    msg.latched = true;
    msg.cause = safety_t::CAUSE_OPERATOR;
    msg.reason = "bad_input_test";
    msg.source = kMonitor;
    msg.latched_utime = msg.utime;
    return msg;
  }
  safety_command_t safety_command(int8_t request, int64_t seq) {
    safety_command_t msg{};
    msg.utime = wall_utime();
    msg.seq = seq;
    msg.request = request;
    msg.who = "bad_input_test";
    msg.reason = "test";
    return msg;
  }
  void send_safety_command(int8_t request, int64_t age_offset, int64_t seq) {
    safety_command_t msg = safety_command(request, seq);
    msg.utime += age_offset;
    lcm_->publish("TROCAR_SAFETY_COMMAND", &msg);
  }
  //! A heartbeat claiming to be the controller's.
  heartbeat_t heartbeat() {
    heartbeat_t msg{};
    msg.utime = wall_utime();
    msg.seq = bad_seq();
    msg.service = kController;
    msg.pid = 1;
    msg.state = "running";
    msg.period = 0.5;
    return msg;
  }

  //! Random bytes (seeded): no fingerprint of any trocar type.
  std::vector<uint8_t> random_bytes(std::size_t n) {
    std::vector<uint8_t> out(n);
    for (uint8_t& b : out) b = static_cast<uint8_t>(rng_() & 0xff);
    return out;
  }

  //! The timestamps every channel checks: `make()` stamped an hour ago is stale, an hour ahead is
  //! out of range.
  template <typename Make>
  void send_bad_times(const std::string& channel, Make make) {
    auto m = make();
    m.utime -= kHour;
    send(channel, m, "stale");
    m = make();
    m.utime += kHour;
    send(channel, m, "out_of_range");
  }

  //! Sends `msg` changed by `edit` on `channel`: every service subscribed to it must count it under
  //! `reason`.
  template <typename T, typename Edit>
  void send_changed(const std::string& channel, T msg, const std::string& reason, Edit edit) {
    edit(msg);
    send(channel, msg, reason);
  }

  //! Publishes the valid `reference` (accepted) and returns it 1 ms older under an injected seq:
  //! not newer than what the receivers hold.
  template <typename T>
  T older_than(const std::string& channel, const T& reference) {
    lcm_->publish(channel, &reference);
    pump_for(0.05);
    T m = reference;
    m.seq = bad_seq();
    m.utime -= kMs;
    return m;
  }

  //! Garbage every channel gets: random bytes, and a valid fingerprint with a truncated body.
  template <typename T>
  void send_garbage(const std::string& channel, const T& valid) {
    send(channel, random_bytes(64), "undecodable");
    send(channel, random_bytes(3), "undecodable");
    send(channel, truncated(valid, kFingerprint + 10), "undecodable");
  }

  ArmModel arm_;
  IncisionSpec incision_;
  std::unique_ptr<ChildProcess> sim_;
  std::unique_ptr<ChildProcess> controller_;
  std::unique_ptr<ChildProcess> monitor_;
  std::mt19937 rng_{20240611};

  joint_state_t state_{};
  int states_ = 0;
  joint_command_t command_{};
  int controller_commands_ = 0;
  rcm_status_t status_{};
  int statuses_ = 0;
  safety_t safety_{};
  std::map<std::string, std::string> heartbeat_;
  std::map<std::string, heartbeat_t> last_heartbeat_;
  std::map<std::string, int> heartbeats_;

  std::vector<double> hold_;
  bool watching_ = false;
  bool expect_safety_ok_ = true;
  double max_drift_ = 0.0;
  std::map<std::string, int> applied_;  // evidence that a bad input was applied, by what

  int64_t bad_seq_ = kBadSeq;
  int64_t ref_seq_ = 1;  // seqs of the valid reference messages
  std::vector<Expectation> expectations_;
  std::map<std::string, int64_t> total_;
  std::map<std::string, int64_t> controller_reasons_;
  std::map<std::string, std::string> baseline_heartbeat_;
  rcm_status_t baseline_status_{};
};

TEST_F(BadInput, EveryKindOnEverySubscribedChannelIsRejectedCountedAndNotApplied) {
  snapshot();
  const int dof = arm_.dof();
  const double q_max0 = arm_.joints[0].q_max;

  // TROCAR_JOINT_COMMAND: arm_sim and distance_monitor.
  {
    const std::string ch = "TROCAR_JOINT_COMMAND";
    send_garbage(ch, command());
    send(ch, with_i32(command(), kCommandNumJoints, dof, -1), "bad_length");
    send(ch, with_i32(command(), kCommandNumJoints, dof, std::numeric_limits<int32_t>::max()), "bad_length");
    send(ch, with_i32(command(), kCommandNumJoints, dof, dof + 1), "bad_length");  // claims more than sent
    send(ch, truncated(command(), encode(command()).size() - 12), "bad_length");   // cut inside an array
    send_changed(ch, command(), "non_finite", [](auto& m) { m.positions[2] = kNaN; });
    send_changed(ch, command(), "non_finite", [](auto& m) { m.velocities[0] = kInf; });
    send_changed(ch, command(), "non_finite", [](auto& m) { m.positions[1] = -kInf; });
    // Beyond the limit, also beyond the monitor's 0.1 rad tolerance.
    send_changed(ch, command(), "out_of_range", [&](auto& m) { m.positions[0] = q_max0 + 0.5; });
    send_changed(ch, command(), "out_of_range", [](auto& m) { m.mode = 9; });
    send_changed(ch, command(), "size_mismatch", [&](auto& m) {
      m.num_joints = dof - 1;
      m.positions.pop_back();
      m.velocities.pop_back();
    });
    send_changed(ch, command(), "size_mismatch", [&](auto& m) {
      m.num_joints = dof + 1;
      m.positions.push_back(0.0);
      m.velocities.push_back(0.0);
    });
    send_bad_times(ch, [this] { return command(); });
    // A replay of the controller's latest command: one of the two copies is not newer (or, on a
    // starved machine, the replay is already stale).
    ASSERT_GT(controller_commands_, 0);
    send(ch, encode(command_), "out_of_order",
         {{kArmSim, {"out_of_order", "stale"}}, {kMonitor, {"out_of_order", "stale"}}});
  }

  // TROCAR_JOINT_STATE: rcm_controller and distance_monitor.
  {
    const std::string ch = "TROCAR_JOINT_STATE";
    send_garbage(ch, state());
    send(ch, with_i32(state(), kStateNumJoints, dof, -1), "bad_length");
    send(ch, with_i32(state(), kStateNumJoints, dof, std::numeric_limits<int32_t>::max()), "bad_length");
    send(ch, with_i32(state(), kStateNumJoints, dof, 100), "bad_length");
    send_changed(ch, state(), "non_finite", [](auto& m) { m.positions[3] = kNaN; });
    send_changed(ch, state(), "non_finite", [](auto& m) { m.velocities[5] = -kInf; });
    send_changed(ch, state(), "size_mismatch", [&](auto& m) {
      m.num_joints = dof - 1;
      m.names.pop_back();
      m.positions.pop_back();
      m.velocities.pop_back();
    });
    send_bad_times(ch, [this] { return state(); });
    joint_state_t replay = state_;
    send(ch, encode(replay), "out_of_order",
         {{kController, {"out_of_order", "stale"}}, {kMonitor, {"out_of_order", "stale"}}});
  }

  // TROCAR_INCISION: rcm_controller and distance_monitor.
  {
    const std::string ch = "TROCAR_INCISION";
    send_garbage(ch, incision(bad_seq()));
    send_changed(ch, incision(bad_seq()), "non_finite", [](auto& m) { m.centre[1] = kNaN; });
    send_changed(ch, incision(bad_seq()), "non_finite", [](auto& m) { m.radius = kInf; });
    send_changed(ch, incision(bad_seq()), "non_finite", [](auto& m) { m.linear_velocity[2] = -kInf; });
    send_changed(ch, incision(bad_seq()), "out_of_range", [](auto& m) { m.radius = -0.01; });
    // Not orthonormal.
    send_changed(ch, incision(bad_seq()), "out_of_range", [](auto& m) {
      for (double& r : m.rotation) r *= 2.0;
    });
    // A torus with no hole: make_ring() refuses it, so must check_incision.
    send_changed(ch, incision(bad_seq()), "out_of_range", [](auto& m) { m.tube_radius = m.radius; });
    send_changed(ch, incision(bad_seq()), "out_of_range", [](auto& m) { m.utime += kHour; });
    // Order: a valid reference (the scenario's own incision: no change), then older ones.
    const incision_t reference = incision(ref_seq_++);
    auto m = older_than(ch, reference);
    send(ch, m, "out_of_order", {{kMonitor, {"out_of_order", "stale"}}});
    m.utime = reference.utime - kHour;
    // Both the monitor and the controller reject an incision older than 1 s as stale.
    send(ch, m, "stale");
  }

  // TROCAR_TOOL_MOTION: rcm_controller.
  {
    const std::string ch = "TROCAR_TOOL_MOTION";
    send_garbage(ch, tool_motion(bad_seq()));
    send_changed(ch, tool_motion(bad_seq()), "non_finite", [](auto& m) { m.insertion_speed = kNaN; });
    send_changed(ch, tool_motion(bad_seq()), "non_finite", [](auto& m) { m.angular_velocity[1] = kInf; });
    send_changed(ch, tool_motion(bad_seq()), "out_of_range", [](auto& m) { m.insertion_speed = 10.0; });  // 10 m/s
    send_bad_times(ch, [this] { return tool_motion(bad_seq()); });
    const tool_motion_t reference = tool_motion(ref_seq_++);  // v_u = 0, unused in HOLD
    auto m = older_than(ch, reference);
    send(ch, m, "out_of_order", {{kController, {"out_of_order", "stale"}}});  // stale if this test is slow
  }

  // TROCAR_PLAN: rcm_controller. No valid plan before the TRACK request below.
  {
    const std::string ch = "TROCAR_PLAN";
    send_garbage(ch, plan(bad_seq()));
    const int32_t name_length = static_cast<int32_t>(std::strlen("approach")) + 1;
    send(ch, with_i32(plan(bad_seq()), kPlanName, name_length, -1), "bad_length");
    send(ch, with_i32(plan(bad_seq()), kPlanName, name_length, std::numeric_limits<int32_t>::max()), "bad_length");
    const std::size_t num_points = kPlanName + 4 + static_cast<std::size_t>(name_length) + 8;
    send(ch, with_i32(plan(bad_seq()), num_points, 2, -1), "bad_length");
    send(ch, with_i32(plan(bad_seq()), num_points, 2, std::numeric_limits<int32_t>::max()), "bad_length");
    send_changed(ch, plan(bad_seq()), "non_finite", [](auto& m) { m.time_from_start[1] = kInf; });
    send_changed(ch, plan(bad_seq()), "non_finite", [](auto& m) { m.positions[7] = kNaN; });
    send_changed(ch, plan(bad_seq()), "out_of_range",
                 [&](auto& m) { m.positions[static_cast<std::size_t>(dof)] = q_max0 + 0.5; });
    send_changed(ch, plan(bad_seq()), "out_of_range", [](auto& m) { m.time_from_start[0] = 0.5; });
    send_changed(ch, plan(bad_seq()), "size_mismatch", [](auto& m) {
      m.num_points = 0;
      m.time_from_start.clear();
      m.num_values = 0;
      m.positions.clear();
      m.velocities.clear();
    });
    send_changed(ch, plan(bad_seq()), "size_mismatch", [&](auto& m) {
      m.num_values = dof;  // not num_points * num_joints
      m.positions.resize(static_cast<std::size_t>(dof));
      m.velocities.resize(static_cast<std::size_t>(dof));
    });
    send_changed(ch, plan(bad_seq()), "out_of_range", [](auto& m) { m.utime += kHour; });
    // Not one of those is a plan: TRACK must be refused.
    send("TROCAR_CONTROLLER_REQUEST", request(bad_seq(), controller_request_t::MODE_TRACK), "wrong_mode");
  }

  // TROCAR_CONTROLLER_REQUEST: rcm_controller.
  {
    const std::string ch = "TROCAR_CONTROLLER_REQUEST";
    send_garbage(ch, request(bad_seq()));
    send(ch, with_i32(request(bad_seq()), kRequestWho, 15, -1), "decode_exception");
    send(ch, with_i32(request(bad_seq()), kRequestWho, 15, std::numeric_limits<int32_t>::max()), "undecodable");
    send_changed(ch, request(bad_seq(), controller_request_t::MODE_TRACK), "non_finite",
                 [](auto& m) { m.time_scale = kNaN; });
    send_changed(ch, request(bad_seq(), controller_request_t::MODE_RCM), "non_finite",
                 [](auto& m) { m.rcm_gain = kInf; });
    send_changed(ch, request(bad_seq()), "out_of_range", [](auto& m) { m.mode = 9; });
    send_bad_times(ch, [this] { return request(bad_seq(), controller_request_t::MODE_RCM); });
    const controller_request_t reference = request(ref_seq_++);  // HOLD while holding: no change
    auto m = older_than(ch, reference);
    m.mode = controller_request_t::MODE_RCM;
    send(ch, m, "out_of_order", {{kController, {"out_of_order", "stale"}}});
  }

  // TROCAR_SAFETY: rcm_controller. Every injected verdict is a STOP: applied, it would show.
  {
    const std::string ch = "TROCAR_SAFETY";
    send_garbage(ch, safety());
    const int32_t reason_length = static_cast<int32_t>(std::strlen("bad_input_test")) + 1;
    send(ch, with_i32(safety(), kSafetyReason, reason_length, -1), "decode_exception");
    send(ch, with_i32(safety(), kSafetyReason, reason_length, std::numeric_limits<int32_t>::max()), "undecodable");
    send_changed(ch, safety(), "out_of_range", [](auto& m) { m.state = 7; });
    send_changed(ch, safety(), "out_of_range", [](auto& m) { m.cause = 9; });
    send_changed(ch, safety(), "out_of_range", [](auto& m) { m.utime += kHour; });
    // Older than 1 s: a replayed verdict.
    send_changed(ch, safety(), "stale", [](auto& m) { m.utime -= kHour; });
  }

  // TROCAR_SAFETY_COMMAND: distance_monitor and rcm_controller (SafetyCommandGate: a stop is judged
  // by its age only, and any stop that passes latches, so the only other bad stop is an old one; a
  // clear must be near the receiver's clock and is applied once).
  {
    const std::string ch = "TROCAR_SAFETY_COMMAND";
    const int8_t stop = safety_command_t::REQUEST_STOP;
    const int8_t clear = safety_command_t::REQUEST_CLEAR;
    send_garbage(ch, safety_command(stop, bad_seq()));
    const int32_t who_length = static_cast<int32_t>(std::strlen("bad_input_test")) + 1;
    send(ch, with_i32(safety_command(stop, bad_seq()), kSafetyCommandWho, who_length, -1), "decode_exception");
    send(ch, with_i32(safety_command(stop, bad_seq()), kSafetyCommandWho, who_length, 0x7fffffff), "undecodable");
    send(ch, safety_command(7, bad_seq()), "out_of_range");
    send_changed(ch, safety_command(stop, bad_seq()), "stale", [](auto& m) { m.utime -= kHour; });
    send_changed(ch, safety_command(clear, bad_seq()), "out_of_range", [](auto& m) { m.utime += kHour; });
    // A clear while nothing is latched changes nothing; the same clear again is a replay.
    const safety_command_t reference = safety_command(clear, ref_seq_++);
    lcm_->publish(ch, &reference);
    pump_for(0.05);
    send(ch, reference, "out_of_order");
  }

  // TROCAR_HEARTBEAT: distance_monitor (the controller's heartbeats are its liveness input).
  {
    const std::string ch = "TROCAR_HEARTBEAT";
    send_garbage(ch, heartbeat());
    const int32_t service_length = static_cast<int32_t>(std::strlen(kController)) + 1;
    send(ch, with_i32(heartbeat(), kHeartbeatService, service_length, -1), "decode_exception");
    send(ch, with_i32(heartbeat(), kHeartbeatService, service_length, 0x7fffffff), "undecodable");
    send_changed(ch, heartbeat(), "non_finite", [](auto& m) { m.period = kNaN; });
    send_changed(ch, heartbeat(), "non_finite", [](auto& m) { m.period = kInf; });
    send_changed(ch, heartbeat(), "out_of_range", [](auto& m) { m.period = 0.0; });
    send_changed(ch, heartbeat(), "out_of_range", [](auto& m) { m.period = 1e6; });
    send_bad_times(ch, [this] { return heartbeat(); });
    ASSERT_TRUE(last_heartbeat_.count(kController));
    send(ch, encode(last_heartbeat_[kController]), "out_of_order", {{kMonitor, {"out_of_order", "stale"}}});
  }

  await_counts();

  // rcm_status_t.rejected_* carry the controller's counts (the six mapped reasons).
  ASSERT_TRUE(pump_until([this] { return status_.utime > wall_utime() - 500 * kMs; }, kCountTimeout));
  pump_for(0.2);
  EXPECT_GE(status_.rejected_non_finite, baseline_status_.rejected_non_finite + controller_reasons_["non_finite"]);
  EXPECT_GE(status_.rejected_size_mismatch,
            baseline_status_.rejected_size_mismatch + controller_reasons_["size_mismatch"]);
  EXPECT_GE(status_.rejected_out_of_range,
            baseline_status_.rejected_out_of_range + controller_reasons_["out_of_range"]);
  EXPECT_GE(status_.rejected_out_of_order,
            baseline_status_.rejected_out_of_order + controller_reasons_["out_of_order"]);
  EXPECT_GE(status_.rejected_stale, baseline_status_.rejected_stale + controller_reasons_["stale"]);
  EXPECT_GE(status_.rejected_wrong_mode, baseline_status_.rejected_wrong_mode + controller_reasons_["wrong_mode"]);

  // Still running and answering: a fresh heartbeat from each.
  EXPECT_TRUE(all_running());
  const std::map<std::string, int> before = heartbeats_;
  EXPECT_TRUE(pump_until(
      [&] {
        for (const char* s : {kArmSim, kController, kMonitor}) {
          if (heartbeats_[s] <= before.at(s)) return false;
        }
        return true;
      },
      kCountTimeout));

  // Nothing applied.
  for (const auto& [what, n] : applied_) ADD_FAILURE() << what << " (" << n << " times)";
  EXPECT_LT(max_drift_, kHoldTol) << "arm_sim moved while every command but the controller's hold was bad";
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_NE(heartbeat_[kController].find("mode=hold"), std::string::npos) << heartbeat_[kController];
  EXPECT_NE(heartbeat_[kController].find("safety=ok"), std::string::npos) << heartbeat_[kController];
  EXPECT_NE(heartbeat_[kMonitor].find("safety=ok"), std::string::npos) << heartbeat_[kMonitor];
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);

  for (auto* child : {sim_.get(), controller_.get(), monitor_.get()}) {
    const ExitStatus exit = child->stop(SIGTERM, kStopTimeout);
    EXPECT_TRUE(exit.exited) << child->log_path();
    EXPECT_EQ(exit.code, 0) << child->log_path();
  }
}

TEST_F(BadInput, JointStateBeyondTheLimitsIsRejectedByTheControllerAndAStopForTheMonitor) {
  // Not a rejection for the monitor: a joint beyond its limits is a fact it must act on.
  snapshot();
  expect_safety_ok_ = false;
  joint_state_t m = state();
  m.positions[1] = arm_.joints[1].q_max + 0.2;  // beyond the controller's 2 deg tolerance
  send("TROCAR_JOINT_STATE", m, "out_of_range", {{kMonitor, {}}});
  await_counts();
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_STOP; }, kCountTimeout)) << safety_.reason;
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_JOINT_LIMIT);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);
  for (const auto& [what, n] : applied_) ADD_FAILURE() << what << " (" << n << " times)";
  // The arm's own states are back inside the limits: a clear is accepted.
  ASSERT_TRUE(pump_until(
      [this] {
        send_safety_command(safety_command_t::REQUEST_CLEAR, 0, ref_seq_++);
        pump_for(0.2);
        return safety_.state == safety_t::STATE_OK;
      },
      kCountTimeout))
      << safety_.reason;
  EXPECT_TRUE(all_running());
}

// The first incision and plan a controller receives are held to the same 1 s age limit as later ones.
TEST_F(BadInput, ControllerRejectsAStaleFirstIncisionAndPlan) {
  snapshot();
  incision_t old_incision = incision(bad_seq());
  old_incision.utime -= kHour;
  send("TROCAR_INCISION", old_incision, "stale");
  plan_t old_plan = plan(bad_seq());
  old_plan.utime -= kHour;
  send("TROCAR_PLAN", old_plan, "stale");
  await_counts();
  for (const auto& [what, n] : applied_) ADD_FAILURE() << what << " (" << n << " times)";
}

}  // namespace
}  // namespace trocar::integration
