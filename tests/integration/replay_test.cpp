// Record, then replay: a short real run (arm sim, controller, distance monitor, lcm-logger, the arm
// following a slow TRACK plan so the clearance changes) is recorded on one port; its
// TROCAR_JOINT_STATE and TROCAR_INCISION are then replayed with lcm-logplayer onto another port
// into a fresh trocar-distance-monitor, whose clearance for each joint_state_seq must equal the
// recorded TROCAR_CLEARANCE (the monitor is deterministic: same arm, same ring, same state).
// The run is one bus session (every service started with --session S, as `trocar up` does); the
// recorded messages keep their auth tails (same key, same channel names), so a fresh monitor
// started with the recording's --session S takes the recorded writers as new ones; played a second
// time into the same monitor, every one is a replay. The recording is read back with lcm::LogFile. Nothing asserts how long anything took.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <map>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/service/decode_guard.hpp"
#include "trocar/service/session_key.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kClearanceTol = 1e-9;       // replayed vs recorded clearance [m]
constexpr double kMinClearanceChange = 1e-3;  // the recorded run must move the arm this much nearer/farther [m]
constexpr double kPlanDuration = 3.0;        // joint 1 turns 20 deg in this time [s]

const std::string kSource = TROCAR_SOURCE_DIR;

std::string log_path(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::string(TROCAR_TEST_LOG_DIR) + "/replay_" + info->name() + "_" + what + ".log";
}

//! Decodes one clearance_t from a log event, checking the length fields first (LCM 1.3.1 trusts
//! them). False when the event is not a valid clearance_t.
bool decode_clearance(const lcm::LogEvent& event, clearance_t& out) {
  const auto* data = static_cast<const uint8_t*>(event.data);
  const std::size_t size = static_cast<std::size_t>(event.datalen);
  if (!service::DecodeGuard<clearance_t>::check(data, size).ok()) return false;
  try {
    return out.decode(event.data, 0, event.datalen) == event.datalen;
  } catch (const std::exception&) {
    return false;
  }
}

//! What the recording holds: clearance by joint_state_seq, and event counts per channel.
struct Recording {
  std::map<int64_t, clearance_t> clearance;  //!< recorded TROCAR_CLEARANCE by joint_state_seq
  std::map<std::string, int64_t> events;     //!< events per channel
  int64_t undecodable = 0;                   //!< TROCAR_CLEARANCE events that failed to decode
};

Recording read_recording(const std::string& path) {
  Recording rec;
  lcm::LogFile log(path, "r");
  if (!log.good()) throw std::runtime_error("cannot open recording " + path);
  while (const lcm::LogEvent* event = log.readNextEvent()) {
    ++rec.events[event->channel];
    if (event->channel != "TROCAR_CLEARANCE") continue;
    clearance_t msg;
    if (decode_clearance(*event, msg)) {
      rec.clearance[msg.joint_state_seq] = msg;
    } else {
      ++rec.undecodable;
    }
  }
  return rec;
}

class Replay : public testing::Test {
 protected:
  void SetUp() override {
    record_url_ = udpm_url(unique_port());
    replay_url_ = udpm_url(unique_port());
    ASSERT_NE(record_url_, replay_url_);
  }
  void TearDown() override {
    if (HasFailure()) {
      print_logs({logger_.get(), sim_.get(), monitor_.get(), controller_.get(), fresh_.get(), player_.get()});
    }
  }

  TempDir dir_{"replay"};
  std::string record_url_, replay_url_;
  std::unique_ptr<ChildProcess> logger_, sim_, monitor_, controller_, fresh_, player_;
};

//! Listens on a URL for heartbeats, joint states, controller status and clearance.
struct Listener {
  Listener(const std::string& url, const service::BusKey& key) : lcm(url), writer(lcm, key) {
    lcm.subscribe("TROCAR_HEARTBEAT", &Listener::on_heartbeat, this);
    lcm.subscribe("TROCAR_JOINT_STATE", &Listener::on_state, this);
    lcm.subscribe("TROCAR_RCM_STATUS", &Listener::on_status, this);
    lcm.subscribe("TROCAR_CLEARANCE", &Listener::on_clearance, this);
  }
  void on_heartbeat(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
    if (msg->state.rfind("running", 0) == 0) running.push_back(msg->service);
    if (msg->service == "distance_monitor") monitor_heartbeat = msg->state;
  }
  void on_state(const lcm::ReceiveBuffer*, const std::string&, const joint_state_t* msg) {
    state = *msg;
    ++states;
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const rcm_status_t* msg) { status = *msg; }
  void on_clearance(const lcm::ReceiveBuffer*, const std::string&, const clearance_t* msg) {
    clearance[msg->joint_state_seq] = *msg;
  }
  bool is_running(const std::string& service) const {
    return std::find(running.begin(), running.end(), service) != running.end();
  }

  lcm::LCM lcm;
  TestWriter writer;  // the operator's plan and request, signed with the run's session key
  std::vector<std::string> running;
  std::string monitor_heartbeat;
  joint_state_t state{};
  int64_t states = 0;
  rcm_status_t status{};
  std::map<int64_t, clearance_t> clearance;
};

TEST_F(Replay, AFreshMonitorFedTheRecordedJointStatesPublishesTheRecordedClearance) {
  const std::string arm_path = kSource + "/config/arms/lab_arm.yaml";
  const std::string scenario = kSource + "/config/scenarios/report.yaml";
  const std::string recording = (dir_.path() / "run.lcm").string();
  const service::SessionNonce nonce = service::new_session_nonce();
  const std::string session = service::session_hex(nonce);
  const service::BusKey key = service::load_bus_key("", nonce);

  // --- record a short run on record_url_ ---------------------------------------------------------
  {
    Listener live(record_url_, key);
    ASSERT_TRUE(live.lcm.good()) << record_url_;
    logger_ = std::make_unique<ChildProcess>(TROCAR_LCM_LOGGER,
                                             std::vector<std::string>{"--lcm-url=" + record_url_, recording},
                                             log_path("lcm_logger"));
    sim_ = std::make_unique<ChildProcess>(TROCAR_ARM_SIM_EXE,
                                          std::vector<std::string>{"--lcm-url", record_url_, "--session", session, "--arm",
                                                                   arm_path, "--initial-deg", "5,75,20,45,-30,45"},
                                          log_path("arm_sim"));
    ASSERT_TRUE(pump_until(live.lcm, [&] { return live.is_running("arm_sim"); }, 10.0));
    monitor_ = std::make_unique<ChildProcess>(
        TROCAR_DISTANCE_MONITOR_EXE,
        std::vector<std::string>{"--lcm-url", record_url_, "--session", session, "--arm", arm_path, "--scenario",
                                 scenario},
        log_path("monitor"));
    ASSERT_TRUE(pump_until(live.lcm, [&] { return live.is_running("distance_monitor"); }, 10.0));
    controller_ = std::make_unique<ChildProcess>(
        TROCAR_RCM_CONTROLLER_EXE,
        std::vector<std::string>{"--lcm-url", record_url_, "--session", session, "--arm", arm_path, "--scenario",
                                 scenario},
        log_path("controller"));
    ASSERT_TRUE(pump_until(live.lcm, [&] { return live.is_running("rcm_controller"); }, 10.0));
    ASSERT_TRUE(pump_until(live.lcm, [&] { return live.states > 0; }, 5.0));

    // Joint 1 turns 20 deg: the links sweep past the ring, so the clearance changes.
    const std::vector<double> q0 = live.state.positions;
    const plan_t plan = joint1_turn_plan(q0, live.state.seq, "replay test turn", 20.0 * kDeg, kPlanDuration, 0.0);
    ASSERT_TRUE(live.writer.publish("TROCAR_PLAN", plan));
    pump_for(live.lcm, 0.2);
    const controller_request_t track = track_request(plan, "replay_test");
    ASSERT_TRUE(live.writer.publish("TROCAR_CONTROLLER_REQUEST", track));
    ASSERT_TRUE(pump_until(live.lcm, [&] { return live.status.mode == rcm_status_t::MODE_TRACK; }, 3.0))
        << "TRACK not entered";
    ASSERT_TRUE(pump_until(live.lcm, [&] { return std::abs(live.state.positions[0] - q0[0]) > 19.9 * kDeg; },
                           kPlanDuration + 10.0))
        << "the arm does not follow the plan";
    pump_for(live.lcm, 0.3);  // a few still states at the end

    for (auto* p : {controller_.get(), monitor_.get(), sim_.get()}) {
      const ExitStatus exit = p->stop(SIGTERM, 5.0);
      EXPECT_TRUE(exit.exited && exit.code == 0) << p->log_path();
    }
    pump_for(live.lcm, 0.3);  // datagrams in flight reach the logger
    const ExitStatus exit = logger_->stop(SIGINT, 5.0);
    ASSERT_TRUE(exit.exited) << "lcm-logger did not end on SIGINT";
  }

  const Recording rec = read_recording(recording);
  EXPECT_EQ(rec.undecodable, 0);
  ASSERT_GT(rec.events.count("TROCAR_JOINT_STATE"), 0U) << "no joint state recorded";
  ASSERT_GT(rec.clearance.size(), 100U) << "too few TROCAR_CLEARANCE recorded";
  double lowest = INFINITY, highest = -INFINITY;
  for (const auto& [seq, msg] : rec.clearance) {
    lowest = std::min(lowest, msg.min_clearance);
    highest = std::max(highest, msg.min_clearance);
  }
  ASSERT_GT(highest - lowest, kMinClearanceChange) << "the recorded clearance did not change: the arm did not move";

  // --- replay into a fresh monitor on replay_url_ -----------------------------------------------
  Listener replayed(replay_url_, key);
  ASSERT_TRUE(replayed.lcm.good()) << replay_url_;
  // No replay flag: nothing judges a message by its (recorded) utime any more. --session: the
  // recording's session, without which every replayed datagram is a bad MAC (session_test).
  fresh_ = std::make_unique<ChildProcess>(
      TROCAR_DISTANCE_MONITOR_EXE,
      std::vector<std::string>{"--lcm-url", replay_url_, "--session", session, "--arm", arm_path, "--scenario",
                               scenario},
      log_path("fresh_monitor"));
  ASSERT_TRUE(pump_until(replayed.lcm, [&] { return replayed.is_running("distance_monitor"); }, 10.0));
  auto play = [&](const std::string& tag) {
    player_ = std::make_unique<ChildProcess>(
        TROCAR_LCM_LOGPLAYER,
        std::vector<std::string>{"--lcm-url=" + replay_url_, "--regexp=^TROCAR_(JOINT_STATE|INCISION)$", recording},
        log_path("lcm_logplayer_" + tag));
    const double deadline = monotonic_s() + 120.0;
    while (player_->running() && monotonic_s() < deadline) replayed.lcm.handleTimeout(5);
    const ExitStatus played = player_->wait(1.0);
    EXPECT_TRUE(played.exited && played.code == 0) << "lcm-logplayer did not finish";
    pump_for(replayed.lcm, 0.5);  // the last clearances
  };
  play("first");
  EXPECT_GT(replayed.states, 0) << "lcm-logplayer published no joint state on " << replay_url_;
  const std::map<int64_t, clearance_t> first_pass = replayed.clearance;
  const std::size_t first_count = first_pass.size();

  // The same recording again into the same monitor: every message a replay of one it took.
  replayed.clearance.clear();
  play("second");
  EXPECT_TRUE(pump_until(
      replayed.lcm,
      [&] { return replayed.monitor_heartbeat.find("TROCAR_JOINT_STATE.replayed=") != std::string::npos; }, 3.0))
      << replayed.monitor_heartbeat;
  EXPECT_TRUE(replayed.clearance.empty()) << replayed.clearance.size()
                                          << " clearances from replayed joint states: replays were applied";
  const ExitStatus exit = fresh_->stop(SIGTERM, 5.0);
  EXPECT_TRUE(exit.exited && exit.code == 0) << fresh_->log_path();
  replayed.clearance = first_pass;

  // --- compare ------------------------------------------------------------------------------------
  int64_t matched = 0;
  for (const auto& [seq, got] : replayed.clearance) {
    const auto it = rec.clearance.find(seq);
    if (it == rec.clearance.end()) continue;
    const clearance_t& want = it->second;
    ++matched;
    ASSERT_NEAR(got.min_clearance, want.min_clearance, kClearanceTol) << "joint_state_seq " << seq;
    ASSERT_EQ(got.min_link, want.min_link) << "joint_state_seq " << seq;
    ASSERT_EQ(got.num_links, want.num_links) << "joint_state_seq " << seq;
    for (int k = 0; k < want.num_links; ++k) {
      ASSERT_NEAR(got.link_clearances[static_cast<std::size_t>(k)], want.link_clearances[static_cast<std::size_t>(k)],
                  kClearanceTol)
          << "joint_state_seq " << seq << " link " << k;
    }
    ASSERT_NEAR(got.joint_limit_metric, want.joint_limit_metric, kClearanceTol) << "joint_state_seq " << seq;
  }
  std::cout << "recorded " << rec.clearance.size() << " clearances (min " << lowest << " m, max " << highest
            << " m), replayed monitor published " << first_count << ", matched " << matched << "\n";
  // Local multicast loses next to nothing; half is a loose floor that still proves the replay ran.
  EXPECT_GT(matched, static_cast<int64_t>(rec.clearance.size()) / 2);
}

}  // namespace
}  // namespace trocar::integration
