#pragma once

// What the integration tests that talk to running services over LCM share: handling the test's
// own LCM instance until a condition holds, a fixture that owns one on a unique URL, and the plan
// and TRACK request that set the arm moving, and signing what the test publishes with the system
// key. Header-only: each test links LCM and the bus signer through trocar_integration_support.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <fstream>
#include <functional>
#include <iterator>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <string>
#include <vector>

#include "process.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/session_key.hpp"

namespace trocar::integration {

//! The system key of the services a test starts: ctest sets TROCAR_KEY_FILE for every test (by
//! hand: export TROCAR_KEY_FILE=<build>/tests/bus.key). @throw trocar::ConfigError when missing.
inline service::BusKey system_key() { return service::BusKey::load(service::resolve_key_path("")); }

//! The bus session `trocar up` / `trocar demo` recorded in `run_dir`/services.json
//! ("bus_session"), "" when there is none.
inline std::string run_session(const std::string& run_dir) {
  std::ifstream in(run_dir + "/services.json");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string field = "\"bus_session\": \"";
  const std::size_t at = text.find(field);
  return at == std::string::npos ? std::string() : text.substr(at + field.size(), 2 * service::kSessionNonceSize);
}

//! The key the services of the run in `run_dir` sign with: its session's key (the system key when
//! it records no session).
inline service::BusKey run_key(const std::string& run_dir) {
  const std::string session = run_session(run_dir);
  if (session.empty()) return system_key();
  return service::load_bus_key("", service::parse_session(session, run_dir + "/services.json"));
}

//! The key the MACs of `recording` verify under: the session in `<recording>.session` (what
//! `trocar up|demo` write), the system key when there is no such file.
inline service::BusKey recording_key(const std::string& recording) {
  return service::load_bus_key("", service::read_session_file(service::session_file_for(recording)));
}

//! The test process as one key holder on its bus: what it publishes is signed as a service's
//! LcmNode signs (a writer id of its own, a counter per channel), so the services accept it.
//! Another TestWriter on the same channel is a second writer.
class TestWriter {
 public:
  //! A writer on `lcm` with the system key and a random id, or `writer` when nonzero.
  explicit TestWriter(lcm::LCM& lcm, int64_t writer = 0) : lcm_(lcm), signer_(system_key(), writer) {}
  //! A writer signing with `key` (e.g. a run's session key, run_key()).
  TestWriter(lcm::LCM& lcm, const service::BusKey& key, int64_t writer = 0) : lcm_(lcm), signer_(key, writer) {}

  //! Encodes, signs and publishes `msg` (its auth field is overwritten); false on failure.
  template <typename T>
  bool publish(const std::string& channel, const T& msg) {
    return service::signed_publish(lcm_, signer_, channel, msg);
  }
  //! Writes a valid auth tail over the last service::kAuthTailSize bytes of `bytes` and publishes
  //! them: a key holder's malformed message (see with_tail for bytes that have no room for one).
  bool publish_bytes(const std::string& channel, std::vector<uint8_t> bytes) {
    if (!signer_.sign(channel, bytes.data(), bytes.size())) return false;
    return lcm_.publish(channel, bytes.data(), static_cast<unsigned>(bytes.size())) == 0;
  }
  //! This writer's id (auth.writer of what it publishes).
  int64_t id() const { return signer_.writer(); }

 private:
  lcm::LCM& lcm_;
  service::BusSigner signer_;
};

//! `bytes` followed by room for an auth tail, for TestWriter::publish_bytes.
inline std::vector<uint8_t> with_tail(std::vector<uint8_t> bytes) {
  bytes.resize(bytes.size() + service::kAuthTailSize, 0);
  return bytes;
}

//! An operator's REQUEST_CLEAR of the latch `verdict` reports: it names the monitor that wrote
//! `verdict` (auth.writer) and its latch_id, as `trocar safety clear` does.
inline safety_command_t clear_request(const safety_t& verdict, int64_t seq, const std::string& who) {
  safety_command_t msg{};
  msg.utime = wall_utime();
  msg.seq = seq;
  msg.request = safety_command_t::REQUEST_CLEAR;
  msg.who = who;
  msg.reason = "test";
  msg.target_writer = verdict.auth.writer;
  msg.target_latch = verdict.latch_id;
  return msg;
}

//! Handles messages on `lcm` until `pred` holds (true) or `timeout_s` [s] passed (pred's last value).
inline bool pump_until(lcm::LCM& lcm, const std::function<bool()>& pred, double timeout_s) {
  const double deadline = monotonic_s() + timeout_s;
  while (monotonic_s() < deadline) {
    lcm.handleTimeout(5);
    if (pred()) return true;
  }
  return pred();
}

//! Handles messages on `lcm` for `seconds` [s].
inline void pump_for(lcm::LCM& lcm, double seconds) {
  const double deadline = monotonic_s() + seconds;
  while (monotonic_s() < deadline) lcm.handleTimeout(5);
}

//! The largest joint motion since start(), from the joint states fed to it.
struct MotionWatch {
  //! Measures from `q` [rad] on.
  void start(const std::vector<double>& q) {
    from = q;
    largest = 0.0;
    on = true;
  }
  //! One joint state's positions [rad]; ignored unless started.
  void feed(const std::vector<double>& q) {
    if (!on) return;
    for (std::size_t i = 0; i < q.size() && i < from.size(); ++i) {
      largest = std::max(largest, std::abs(q[i] - from[i]));
    }
  }
  std::vector<double> from;  //!< positions at start() [rad]
  double largest = 0.0;      //!< largest |q_i - from_i| since start() [rad]
  bool on = false;           //!< started (and not stopped by setting it false)
};

//! A test on a bus of its own: a unique udpm URL and the test's LCM instance on it. A fixture's
//! SetUp calls ASSERT_NO_FATAL_FAILURE(BusTest::SetUp()) before it subscribes.
class BusTest : public testing::Test {
 protected:
  void SetUp() override {
    url_ = udpm_url(unique_port());
    lcm_ = std::make_unique<lcm::LCM>(url_);
    ASSERT_TRUE(lcm_->good()) << url_;
    writer_ = std::make_unique<TestWriter>(*lcm_);
  }

  //! Publishes `msg` signed by the test's writer.
  template <typename T>
  void publish(const std::string& channel, const T& msg) {
    EXPECT_TRUE(writer_->publish(channel, msg)) << "publish on " << channel;
  }

  bool pump_until(const std::function<bool()>& pred, double timeout_s) {
    return integration::pump_until(*lcm_, pred, timeout_s);
  }
  void pump_for(double seconds) { integration::pump_for(*lcm_, seconds); }

  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::unique_ptr<TestWriter> writer_;  //!< the test's key-holding writer on lcm_
};

//! A two-point plan from `q0` (measured in joint state `joint_state_seq`) that turns joint 1 by
//! `angle` [rad] in `duration` [s], the other joints still; joint 1's velocity at both points is
//! `speed` [rad/s] (0: from rest to rest).
inline plan_t joint1_turn_plan(const std::vector<double>& q0, int64_t joint_state_seq, const std::string& name,
                               double angle, double duration, double speed) {
  const int dof = static_cast<int>(q0.size());
  plan_t plan{};
  plan.utime = wall_utime();
  plan.seq = 1;
  plan.name = name;
  plan.joint_state_seq = joint_state_seq;
  plan.num_points = 2;
  plan.num_joints = dof;
  plan.time_from_start = {0.0, duration};
  plan.num_values = 2 * dof;
  for (int k = 0; k < 2; ++k) {
    for (std::size_t i = 0; i < q0.size(); ++i) {
      plan.positions.push_back(q0[i] + (i == 0 && k == 1 ? angle : 0.0));
      plan.velocities.push_back(i == 0 ? speed : 0.0);
    }
  }
  return plan;
}

//! The request to follow `plan` at its own pace (time scale 1), from `who`.
inline controller_request_t track_request(const plan_t& plan, const std::string& who) {
  controller_request_t track{};
  track.utime = wall_utime();
  track.seq = 1;
  track.mode = controller_request_t::MODE_TRACK;
  track.plan_seq = plan.seq;
  track.time_scale = 1.0;
  track.who = who;
  return track;
}

}  // namespace trocar::integration
