// DistanceMonitorNode over memq:// with a manual clock: the wiring of every channel to MonitorCore
// (decisions are tested in monitor_core_test.cpp): clearance_t and safety_t published, rejected
// input counted per channel and reason in the heartbeat, operator commands, controller heartbeats
// and incisions reaching the core, replay mode.
#include "distance_monitor.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "monitor_messages.hpp"
#include "test_support.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/clock.hpp"

namespace trocar {
namespace {

using service::Reject;

constexpr int64_t kMs = 1000;        // [us]
constexpr int64_t kStep = 10 * kMs;  // joint state period in these tests: 100 Hz [us]
const std::string kScenario = test::scenario_path("report.yaml");

ArmModel lab_arm() { return load_arm_model(test::arm_path("lab_arm.yaml")); }

//! The report's start: clear of the report ring.
JointVector start_pose() { return load_scenario(kScenario).start; }

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

class DistanceMonitorTest : public testing::Test {
 protected:
  //! A monitor with `config` on memq://; the report scenario's incision unless config has one.
  void make(DistanceMonitorConfig config = {}) {
    if (!config.incision) config.incision = load_scenario(kScenario).incision;
    service::ServiceOptions options;
    options.lcm_url = "memq://";
    monitor_ = std::make_unique<DistanceMonitorNode>(lab_arm(), config, options, clock_);
    node().subscribe<safety_t>("TROCAR_SAFETY", [this](const safety_t& msg, const service::MessageInfo&) {
      safety_ = msg;
      ++safeties_;
      return service::Verdict::accept();
    });
    node().subscribe<clearance_t>("TROCAR_CLEARANCE", [this](const clearance_t& msg, const service::MessageInfo&) {
      clearance_ = msg;
      ++clearances_;
      return service::Verdict::accept();
    });
    node().subscribe<heartbeat_t>("TROCAR_HEARTBEAT", [this](const heartbeat_t& msg, const service::MessageInfo&) {
      if (msg.service == kDistanceMonitorService) heartbeat_ = msg.state;
      return service::Verdict::accept();
    });
    node().handle_pending();
  }

  service::LcmNode& node() { return monitor_->node(); }
  const MonitorCore& core() { return monitor_->core(); }

  joint_state_t state(const JointVector& q) { return in_.state(q, clock_.wall_utime()); }
  joint_command_t command(const JointVector& q) { return in_.command(q, clock_.wall_utime()); }

  //! `steps` periods: advance the clock, publish the joint state `q` (and a command), tick.
  void run(const JointVector& q, int steps, bool with_state = true, bool with_command = false) {
    for (int k = 0; k < steps; ++k) {
      clock_.advance(kStep);
      if (with_state) node().publish("TROCAR_JOINT_STATE", state(q));
      if (with_command) node().publish("TROCAR_JOINT_COMMAND", command(q));
      node().handle_pending();
      monitor_->tick();
      node().handle_pending();
    }
  }

  //! `ring` as an incision_t stamped now with the next seq.
  incision_t incision(const Ring& ring) { return in_.incision_of(ring, clock_.wall_utime()); }
  void send_incision(const incision_t& msg) {
    node().publish("TROCAR_INCISION", msg);
    node().handle_pending();
    node().handle_pending();  // the safety_t published in response
  }

  //! Sends a safety command stamped now + `age_offset` [us] with the next seq; a clear names this
  //! monitor (its node's writer) and the latch_id of the last verdict heard, as the CLI does.
  safety_command_t send_safety_command(int8_t request, int64_t age_offset = 0) {
    return send(in_.operator_command(request, clock_.wall_utime() + age_offset, node().writer(), safety_.latch_id));
  }
  safety_command_t send(const safety_command_t& msg) {
    node().publish("TROCAR_SAFETY_COMMAND", msg);
    node().handle_pending();
    node().handle_pending();  // the safety_t published in response
    return msg;
  }

  heartbeat_t controller_heartbeat() { return in_.heartbeat(1, 0.05, "running", clock_.wall_utime()); }

  service::ManualClock clock_{0};
  std::unique_ptr<DistanceMonitorNode> monitor_;
  safety_t safety_{};
  int safeties_ = 0;
  clearance_t clearance_{};
  int clearances_ = 0;
  std::string heartbeat_;
  test::MonitorInputs in_;
};

TEST_F(DistanceMonitorTest, JointStatesArePublishedAsClearanceAndAnOkVerdictAtItsFixedRate) {
  make();
  run(start_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_EQ(safety_.source, "distance_monitor");
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_EQ(clearances_, 10);
  EXPECT_EQ(clearance_.num_links, 7);
  ASSERT_EQ(clearance_.link_clearances.size(), 7u);
  EXPECT_EQ(clearance_.num_joints, 6);
  EXPECT_EQ(clearance_.joint_state_seq, in_.last_state_seq());
  EXPECT_EQ(node().rejected_total(), 0);
  const int before = safeties_;
  run(start_pose(), 100);  // 1 s at 20 Hz
  EXPECT_NEAR(safeties_ - before, 20, 1);
}

TEST_F(DistanceMonitorTest, ReplayModeEvaluatesRecordedStatesHoweverOldAndStillChecksTheirSeqOrder) {
  DistanceMonitorConfig config;
  config.replay = true;
  make(config);
  constexpr int64_t kDay = 86'400'000'000;  // a recording made yesterday [us]
  for (int k = 0; k < 3; ++k) {
    clock_.advance(kStep);
    joint_state_t msg = state(start_pose());
    msg.utime -= kDay;
    node().publish("TROCAR_JOINT_STATE", msg);
    node().handle_pending();
    monitor_->tick();
    node().handle_pending();
  }
  EXPECT_EQ(clearances_, 3);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  joint_state_t replayed = state(start_pose());
  replayed.seq = in_.last_state_seq() - 1;  // not above the last one: out of order, replay or not
  node().publish("TROCAR_JOINT_STATE", replayed);
  node().handle_pending();
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kOutOfOrder), 1);
  EXPECT_EQ(clearances_, 3);
}

TEST_F(DistanceMonitorTest, WithoutReplayModeAStateDatedYesterdayIsEvaluatedToo) {
  // The sender's utime is another host's clock, for logs only: freshness is the receive time.
  make();
  joint_state_t msg = state(start_pose());
  msg.utime -= 86'400'000'000;
  node().publish("TROCAR_JOINT_STATE", msg);
  node().handle_pending();
  EXPECT_EQ(node().rejected_total(), 0) << node().rejection_summary();
  EXPECT_EQ(clearances_, 1);
}

TEST_F(DistanceMonitorTest, NaNGarbageAndOutOfOrderInputIsRejectedCountedAndNamedInTheHeartbeat) {
  make();
  run(start_pose(), 3);
  const int64_t evaluated = core().states_evaluated();
  const int64_t last_seq = in_.last_state_seq();
  JointVector bad = start_pose();
  bad[2] = std::numeric_limits<double>::quiet_NaN();
  node().publish("TROCAR_JOINT_STATE", state(bad));
  joint_state_t five = state(start_pose());
  five.num_joints = 5;
  five.positions.pop_back();
  five.velocities.pop_back();
  five.names.pop_back();
  node().publish("TROCAR_JOINT_STATE", five);
  joint_state_t old = state(start_pose());
  old.seq = last_seq;  // the last accepted seq again
  node().publish("TROCAR_JOINT_STATE", old);
  const unsigned char garbage[] = {0xde, 0xad, 0xbe, 0xef, 0x01, 0x02, 0x03};
  node().publish_raw("TROCAR_JOINT_STATE", garbage, sizeof garbage);
  node().publish_raw("TROCAR_INCISION", garbage, sizeof garbage);
  node().publish_raw("TROCAR_JOINT_COMMAND", garbage, sizeof garbage);
  const std::vector<unsigned char> signed_garbage(80, 0xde);  // a key holder's garbage reaches decode
  node().publish_signed_raw("TROCAR_JOINT_STATE", signed_garbage.data(), signed_garbage.size());
  incision_t nan_incision{};
  nan_incision.utime = clock_.wall_utime();
  nan_incision.radius = std::numeric_limits<double>::quiet_NaN();
  node().publish("TROCAR_INCISION", nan_incision);
  node().handle_pending();
  EXPECT_EQ(core().states_evaluated(), evaluated);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kNonFinite), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kSizeMismatch), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kOutOfOrder), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kUnsigned), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kUndecodable), 1);
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kUnsigned), 1);
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kNonFinite), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_COMMAND", Reject::kUnsigned), 1);
  clock_.advance(1000 * kMs);  // heartbeat due
  run(start_pose(), 1);
  EXPECT_TRUE(contains(heartbeat_, "TROCAR_JOINT_STATE.non_finite=1")) << heartbeat_;
  EXPECT_TRUE(contains(heartbeat_, "TROCAR_INCISION.unsigned=1")) << heartbeat_;
  EXPECT_TRUE(contains(heartbeat_, "rejected=8")) << heartbeat_;
  EXPECT_TRUE(contains(heartbeat_, "states=")) << heartbeat_;
}

TEST_F(DistanceMonitorTest, OperatorCommandsReachTheLatchAndTheAcceptedClearIsPublished) {
  make();
  run(start_pose(), 3);
  send_safety_command(safety_command_t::REQUEST_STOP);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.latch_id, 1);
  EXPECT_EQ(safety_.auth.writer, node().writer());
  // A clear naming the latch before this one (a replay, dated 2 s ago), one naming another
  // monitor, an unknown request and unsigned garbage: nothing released.
  send(in_.operator_command(safety_command_t::REQUEST_CLEAR, clock_.wall_utime() - 2'000 * kMs, node().writer(), 0));
  send(in_.operator_command(safety_command_t::REQUEST_CLEAR, clock_.wall_utime(), node().writer() + 1, 1));
  send_safety_command(7);
  const unsigned char garbage[] = {0x01, 0x02, 0x03};
  node().publish_raw("TROCAR_SAFETY_COMMAND", garbage, sizeof garbage);
  run(start_pose(), 5);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_TRUE(contains(monitor_->status(), "clears_refused=2")) << monitor_->status();
  EXPECT_EQ(node().rejected("TROCAR_SAFETY_COMMAND", Reject::kOutOfRange), 1);
  EXPECT_EQ(node().rejected("TROCAR_SAFETY_COMMAND", Reject::kUnsigned), 1);
  // A joint beyond its limit: the clear is refused and counted in the heartbeat.
  JointVector q = start_pose();
  q[1] = lab_arm().joints[1].q_max + 0.01;
  run(q, 1);
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_TRUE(contains(monitor_->status(), "clears_refused=3")) << monitor_->status();
  run(start_pose(), 2);
  const safety_command_t clear = send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, clear.seq);
  EXPECT_EQ(safety_.clear_writer, node().writer());  // the clear's signer (this node, in the test)
}

TEST_F(DistanceMonitorTest, ControllerHeartbeatsAndCommandsReachTheCoreAndBadOnesAreCounted) {
  make();
  node().publish("TROCAR_HEARTBEAT", controller_heartbeat());
  run(start_pose(), 5, true, /*with_command=*/true);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  heartbeat_t bad = controller_heartbeat();
  bad.period = std::numeric_limits<double>::quiet_NaN();
  node().publish("TROCAR_HEARTBEAT", bad);
  bad = controller_heartbeat();
  bad.seq = 0;  // the first heartbeat's seq again: a replay must not keep the controller alive
  node().publish("TROCAR_HEARTBEAT", bad);
  run(start_pose(), 15, true, true);  // commands go on, the heartbeat does not: 150 ms > 3 x 50 ms
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(contains(safety_.reason, "controller lost: no rcm_controller heartbeat")) << safety_.reason;
  EXPECT_EQ(node().rejected("TROCAR_HEARTBEAT", Reject::kNonFinite), 1);
  EXPECT_EQ(node().rejected("TROCAR_HEARTBEAT", Reject::kOutOfOrder), 1);
  EXPECT_GT(node().accepted("TROCAR_JOINT_COMMAND"), 0);
}

TEST_F(DistanceMonitorTest, ASecondLiveWriterOfJointStatesLatchesAWriterStopAndIsCounted) {
  make();
  run(start_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  service::BusSigner second(node().key(), 0x00000000005ec0d2);
  ASSERT_TRUE(service::signed_publish(node().lcm(), second, "TROCAR_JOINT_STATE", state(start_pose())));
  node().handle_pending();
  node().handle_pending();  // the safety_t published in response
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kSecondWriter), 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_WRITER);
  EXPECT_TRUE(safety_.latched);
  EXPECT_TRUE(contains(safety_.reason, "00000000005ec0d2")) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, service::writer_name(node().writer()))) << safety_.reason;
}

TEST_F(DistanceMonitorTest, AnIncisionThatJumpsIsRejectedCountedAndStopsWithTheRingKept) {
  make();
  run(start_pose(), 3);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  const Ring before = *core().ring();
  Ring near = before;
  near.center.z() += 0.001;  // 1 mm: followed
  send_incision(incision(near));
  EXPECT_TRUE(core().ring()->center.isApprox(near.center));
  Ring far = before;
  far.center.z() += 0.05;  // 50 mm at once: not followed
  send_incision(incision(far));
  EXPECT_TRUE(core().ring()->center.isApprox(near.center));
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kOutOfRange), 1);
  EXPECT_EQ(node().accepted("TROCAR_INCISION"), 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_INCISION);
  EXPECT_TRUE(contains(monitor_->status(), "incisions_bounded=1")) << monitor_->status();
  // A malformed one is a plain rejection: shape, not motion.
  incision_t thick = incision(near);
  thick.tube_radius = thick.radius;
  send_incision(thick);
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kOutOfRange), 2);
  EXPECT_EQ(core().incisions_bounded(), 1);
}

TEST_F(DistanceMonitorTest, WithoutAnIncisionNoClearanceIsPublishedAndTheVerdictIsAWarn) {
  DistanceMonitorConfig config;
  service::ServiceOptions options;
  options.lcm_url = "memq://";
  monitor_ = std::make_unique<DistanceMonitorNode>(lab_arm(), config, options, clock_);
  node().subscribe<clearance_t>("TROCAR_CLEARANCE", [this](const clearance_t&, const service::MessageInfo&) {
    ++clearances_;
    return service::Verdict::accept();
  });
  node().subscribe<safety_t>("TROCAR_SAFETY", [this](const safety_t& msg, const service::MessageInfo&) {
    safety_ = msg;
    return service::Verdict::accept();
  });
  ASSERT_FALSE(core().ring().has_value());
  run(start_pose(), 20);
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, "TROCAR_INCISION")) << safety_.reason;
  EXPECT_EQ(clearances_, 0);
  const IncisionSpec spec = load_scenario(kScenario).incision;
  send_incision(incision(make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius)));
  run(start_pose(), 2);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_EQ(clearances_, 2);
}

}  // namespace
}  // namespace trocar
