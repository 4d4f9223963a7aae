// DistanceMonitor over memq:// with a manual clock: clearance and safety verdicts, the latch and
// its clear, stale inputs, a lost controller, bad input, and a moving incision.
#include "distance_monitor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "experiment.hpp"
#include "trocar/error.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/clock.hpp"

namespace trocar {
namespace {

using service::Reject;

constexpr int64_t kMs = 1000;        // [us]
constexpr int64_t kStep = 10 * kMs;  // joint state period in these tests: 100 Hz [us]
const std::string kScenario = std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml";

ArmModel lab_arm() { return load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml"); }

//! The report scenario's approach pose on lab_arm (tool tip at the ring centre), computed once.
const JointVector& approach_pose() {
  static const JointVector q = [] {
    ExperimentOptions options;
    options.scenario = kScenario;
    const ExperimentSummary summary = run_experiment(options);
    EXPECT_TRUE(summary.approach.reachable);
    JointVector out(static_cast<int>(summary.approach.q.size()));
    for (int i = 0; i < out.size(); ++i) out[i] = summary.approach.q[static_cast<std::size_t>(i)];
    return out;
  }();
  return q;
}

class DistanceMonitorTest : public testing::Test {
 protected:
  //! A monitor with `config`; the report scenario's incision unless config has one or
  //! `default_incision` is false.
  void make(DistanceMonitorConfig config = {}, bool default_incision = true) {
    if (!config.incision && default_incision) config.incision = load_scenario(kScenario).incision;
    service::ServiceOptions options;
    options.lcm_url = "memq://";
    config.apply_prefix(options);
    monitor_ = std::make_unique<DistanceMonitor>(lab_arm(), config, options, clock_);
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

  joint_state_t state(const JointVector& q) {
    joint_state_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = state_seq_++;
    msg.command_seq = -1;
    msg.num_joints = static_cast<int32_t>(q.size());
    for (int i = 0; i < q.size(); ++i) msg.names.push_back("joint" + std::to_string(i + 1));
    msg.positions.assign(q.data(), q.data() + q.size());
    msg.velocities.assign(static_cast<std::size_t>(q.size()), 0.0);
    return msg;
  }

  //! Runs `steps` periods: advance the clock, publish the joint state `q` (unless no_state), tick.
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

  joint_command_t command(const JointVector& q) {
    joint_command_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = command_seq_++;
    msg.mode = joint_command_t::MODE_HOLD;
    msg.source_seq = -1;
    msg.num_joints = static_cast<int32_t>(q.size());
    msg.positions.assign(q.data(), q.data() + q.size());
    msg.velocities.assign(static_cast<std::size_t>(q.size()), 0.0);
    return msg;
  }

  void send_incision(const Ring& ring) { send_incision(incision(ring)); }
  void send_incision(const incision_t& msg) {
    node().publish("TROCAR_INCISION", msg);
    node().handle_pending();
  }
  //! `ring` as an incision_t stamped now with the next seq.
  incision_t incision(const Ring& ring) {
    incision_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = incision_seq_++;
    for (int i = 0; i < 3; ++i) {
      msg.centre[i] = ring.center[i];
      for (int j = 0; j < 3; ++j) msg.rotation[3 * i + j] = ring.rotation(i, j);
    }
    msg.radius = ring.radius;
    msg.tube_radius = ring.tube_radius;
    return msg;
  }

  //! Sends a safety command stamped now + `age_offset` [us] with the next seq (or `seq` if >= 0).
  void send_safety_command(int8_t request, int64_t age_offset = 0, int64_t seq = -1) {
    safety_command_t msg{};
    msg.utime = clock_.wall_utime() + age_offset;
    msg.seq = seq >= 0 ? seq : safety_command_seq_++;
    msg.request = request;
    msg.who = "distance_monitor_test";
    msg.reason = "test";
    node().publish("TROCAR_SAFETY_COMMAND", msg);
    node().handle_pending();
    node().handle_pending();  // the safety_t published in response
  }

  //! A ring (report radius) whose core circle passes through the middle of link `link`'s first
  //! capsule at pose q: the link penetrates it.
  Ring ring_on_link(const JointVector& q, int link) {
    const Kinematics kin(lab_arm());
    ArmFrames frames;
    EXPECT_EQ(kin.forward(q, frames), Status::kOk);
    ArmCapsules capsules;
    kin.capsules(frames, capsules);
    Ring ring = *monitor_->ring();
    for (int k = 0; k < capsules.count; ++k) {
      const Capsule& c = capsules.items[static_cast<std::size_t>(k)];
      if (c.link != link) continue;
      const Eigen::Vector3d mid = 0.5 * (c.p0 + c.p1);
      ring.center = mid - ring.radius * ring.rotation.col(0);  // c(0) = C + r n_c = mid
      return ring;
    }
    ADD_FAILURE() << "link " << link << " has no capsule";
    return ring;
  }

  Ring ring_far_away() {
    Ring ring = *monitor_->ring();
    ring.center += Eigen::Vector3d(2.0, 2.0, 2.0);
    return ring;
  }

  service::ManualClock clock_{0};
  std::unique_ptr<DistanceMonitor> monitor_;
  safety_t safety_{};
  int safeties_ = 0;
  clearance_t clearance_{};
  int clearances_ = 0;
  std::string heartbeat_;
  int64_t state_seq_ = 0;
  int64_t command_seq_ = 0;
  int64_t incision_seq_ = 0;
  int64_t safety_command_seq_ = 0;
};

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

TEST_F(DistanceMonitorTest, ReportApproachPoseIsOkWithClearancePublished) {
  make();
  run(approach_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.source, "distance_monitor");
  EXPECT_EQ(clearances_, 10);
  EXPECT_EQ(clearance_.num_links, 7);
  ASSERT_EQ(clearance_.link_clearances.size(), 7u);
  ASSERT_EQ(clearance_.num_joints, 6);
  EXPECT_GT(clearance_.min_clearance, 0.005);
  EXPECT_GE(clearance_.min_link, 0);
  EXPECT_LT(clearance_.min_link, 7);
  EXPECT_NEAR(clearance_.link_clearances[static_cast<std::size_t>(clearance_.min_link)], clearance_.min_clearance,
              1e-12);
  EXPECT_GT(clearance_.min_joint_margin, 0.0);
  double sum = 0.0;
  for (double t : clearance_.joint_limit_terms) sum += t;
  EXPECT_NEAR(clearance_.joint_limit_metric, sum, 1e-12);
  EXPECT_EQ(clearance_.joint_state_seq, state_seq_ - 1);
  EXPECT_EQ(node().rejected_total(), 0);
  EXPECT_GE(safeties_, 2);  // initial verdict, change to OK, 20 Hz
}

TEST_F(DistanceMonitorTest, ReplayModeEvaluatesRecordedStatesHoweverOldAndStillChecksTheirOrder) {
  DistanceMonitorConfig config;
  config.replay = true;
  make(config);
  constexpr int64_t kDay = 86'400'000'000;  // a recording made yesterday [us]
  for (int k = 0; k < 3; ++k) {
    clock_.advance(kStep);
    joint_state_t msg = state(approach_pose());
    msg.utime -= kDay;
    node().publish("TROCAR_JOINT_STATE", msg);
    node().handle_pending();
    monitor_->tick();
    node().handle_pending();
  }
  EXPECT_EQ(clearances_, 3);
  EXPECT_EQ(clearance_.joint_state_seq, state_seq_ - 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  joint_state_t replayed = state(approach_pose());
  replayed.utime -= 2 * kDay;  // older than the last one: out of order, replay or not
  node().publish("TROCAR_JOINT_STATE", replayed);
  node().handle_pending();
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", service::Reject::kOutOfOrder), 1);
  EXPECT_EQ(clearances_, 3);
}

TEST_F(DistanceMonitorTest, WithoutReplayModeARecordedStateIsStale) {
  make();
  joint_state_t msg = state(approach_pose());
  msg.utime -= 86'400'000'000;
  node().publish("TROCAR_JOINT_STATE", msg);
  node().handle_pending();
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", service::Reject::kStale), 1);
  EXPECT_EQ(clearances_, 0);
}

TEST_F(DistanceMonitorTest, ClearanceBetweenTheThresholdsIsAWarnAndBelowStopIsALatchedStop) {
  make();
  run(approach_pose(), 1);
  const double c0 = clearance_.min_clearance;

  DistanceMonitorConfig warn;
  warn.clearance_warn = c0 + 0.001;
  warn.clearance_stop = c0 - 0.001;
  make(warn);
  run(approach_pose(), 5);
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_FALSE(safety_.latched);
  EXPECT_TRUE(contains(safety_.reason, "below warn threshold")) << safety_.reason;

  DistanceMonitorConfig stop;
  stop.clearance_warn = c0 + 0.002;
  stop.clearance_stop = c0 + 0.001;
  make(stop);
  const int64_t first_state = clock_.wall_utime() + kStep;
  run(approach_pose(), 5);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.latched_utime, first_state);
  EXPECT_TRUE(contains(safety_.reason, "below stop threshold")) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, "clearance ")) << safety_.reason;
}

TEST_F(DistanceMonitorTest, IncisionOnTheArmLatchesAStopThatOnlyAClearReleases) {
  make();
  run(approach_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  send_incision(ring_on_link(approach_pose(), 4));
  run(approach_pose(), 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_LT(clearance_.min_clearance, 0.0);
  EXPECT_TRUE(contains(safety_.reason, "below stop threshold 0.002 m")) << safety_.reason;

  // The cause goes away: still latched.
  send_incision(ring_far_away());
  run(approach_pose(), 20);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_GT(clearance_.min_clearance, 0.5);

  send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.latched_utime, 0);
  EXPECT_EQ(monitor_->clears_refused(), 0);
}

TEST_F(DistanceMonitorTest, ClearIsRefusedWhileTheConditionHolds) {
  make();
  run(approach_pose(), 2);
  send_incision(ring_on_link(approach_pose(), 6));
  run(approach_pose(), 2);
  ASSERT_EQ(safety_.state, safety_t::STATE_STOP);
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  run(approach_pose(), 2);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(monitor_->clears_refused(), 1);
  EXPECT_TRUE(contains(monitor_->status(), "clears_refused=1")) << monitor_->status();
}

TEST_F(DistanceMonitorTest, StaleJointStateLatchesAStop) {
  make();
  run(approach_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK);
  run(approach_pose(), 25, /*with_state=*/false);  // 250 ms > 0.2 s
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_TRUE(contains(safety_.reason, "joint state stale")) << safety_.reason;
  run(approach_pose(), 5);  // fresh again: still latched until cleared
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(DistanceMonitorTest, NoJointStateAtAllLatchesAStopAfterTheTimeout) {
  make();
  run(approach_pose(), 5, false);
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN);  // waiting, not yet stale
  run(approach_pose(), 20, false);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(contains(safety_.reason, "no joint state received")) << safety_.reason;
}

TEST_F(DistanceMonitorTest, JointCommandsThatStopMeanTheControllerIsLost) {
  make();
  run(approach_pose(), 10, true, /*with_command=*/true);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  run(approach_pose(), 15, true, false);  // 150 ms: within the timeout
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  run(approach_pose(), 10, true, false);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_TRUE(contains(safety_.reason, "controller lost: no joint command for")) << safety_.reason;
  send_safety_command(safety_command_t::REQUEST_CLEAR);  // still lost: refused
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(monitor_->clears_refused(), 1);
  run(approach_pose(), 2, true, true);  // a controller is back
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(DistanceMonitorTest, MissingControllerHeartbeatMeansTheControllerIsLost) {
  make();
  heartbeat_t hb{};
  hb.service = "rcm_controller";
  hb.pid = 1;
  hb.state = "running";
  hb.period = 0.05;
  hb.utime = clock_.wall_utime();
  node().publish("TROCAR_HEARTBEAT", hb);
  run(approach_pose(), 10);  // 100 ms < 3 periods of 50 ms
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  run(approach_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(contains(safety_.reason, "controller lost: no rcm_controller heartbeat")) << safety_.reason;
}

TEST_F(DistanceMonitorTest, NaNGarbageAndOutOfOrderStatesAreRejectedCountedAndNotApplied) {
  make();
  run(approach_pose(), 3);
  const int64_t evaluated = monitor_->states_evaluated();
  JointVector bad = approach_pose();
  bad[2] = std::numeric_limits<double>::quiet_NaN();
  node().publish("TROCAR_JOINT_STATE", state(bad));
  joint_state_t five = state(approach_pose());
  five.num_joints = 5;
  five.positions.pop_back();
  five.velocities.pop_back();
  five.names.pop_back();
  node().publish("TROCAR_JOINT_STATE", five);
  joint_state_t old = state(approach_pose());
  old.utime -= 50 * kMs;
  node().publish("TROCAR_JOINT_STATE", old);
  const unsigned char garbage[] = {0xde, 0xad, 0xbe, 0xef, 0x01, 0x02, 0x03};
  node().publish_raw("TROCAR_JOINT_STATE", garbage, sizeof garbage);
  node().publish_raw("TROCAR_INCISION", garbage, sizeof garbage);
  incision_t nan_incision{};
  nan_incision.utime = clock_.wall_utime();
  nan_incision.radius = std::numeric_limits<double>::quiet_NaN();
  node().publish("TROCAR_INCISION", nan_incision);
  node().handle_pending();
  EXPECT_EQ(monitor_->states_evaluated(), evaluated);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kNonFinite), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kSizeMismatch), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kOutOfOrder), 1);
  EXPECT_EQ(node().rejected("TROCAR_JOINT_STATE", Reject::kUndecodable), 1);
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kUndecodable), 1);
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kNonFinite), 1);
  clock_.advance(1000 * kMs);  // heartbeat due
  run(approach_pose(), 1);
  EXPECT_TRUE(contains(heartbeat_, "TROCAR_JOINT_STATE.non_finite=1")) << heartbeat_;
  EXPECT_TRUE(contains(heartbeat_, "TROCAR_INCISION.undecodable=1")) << heartbeat_;
  EXPECT_TRUE(contains(heartbeat_, "rejected=6")) << heartbeat_;
}

TEST_F(DistanceMonitorTest, JointOutsideItsLimitsIsAStopNotARejection) {
  make();
  run(approach_pose(), 2);
  const ArmModel arm = lab_arm();
  JointVector q = approach_pose();
  q[1] = arm.joints[1].q_max + 0.01;
  run(q, 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_JOINT_LIMIT);
  EXPECT_TRUE(contains(safety_.reason, "joint 2")) << safety_.reason;
  EXPECT_EQ(clearance_.min_margin_joint, 1);
  EXPECT_NEAR(clearance_.min_joint_margin, -0.01, 1e-9);
  EXPECT_EQ(node().rejected_total(), 0);

  DistanceMonitorConfig tolerant;
  tolerant.joint_limit_tolerance = 0.02;
  make(tolerant);
  run(q, 3);
  EXPECT_NE(safety_.state, safety_t::STATE_STOP) << safety_.reason;
}

TEST_F(DistanceMonitorTest, OperatorStopLatchesUntilCleared) {
  make();
  run(approach_pose(), 3);
  send_safety_command(safety_command_t::REQUEST_STOP);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  run(approach_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(DistanceMonitorTest, SafetyIsPublishedAtItsFixedRate) {
  make();
  run(approach_pose(), 2);
  const int before = safeties_;
  run(approach_pose(), 100);  // 1 s at 20 Hz
  EXPECT_NEAR(safeties_ - before, 20, 1);
}

TEST_F(DistanceMonitorTest, WithoutAnIncisionTheVerdictIsAWarnNeverOk) {
  make({}, /*default_incision=*/false);
  ASSERT_FALSE(monitor_->ring().has_value());
  run(approach_pose(), 50);
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN) << safety_.reason;
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_FALSE(safety_.latched);
  EXPECT_TRUE(contains(safety_.reason, "no incision known: clearance not evaluated")) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, "TROCAR_INCISION")) << safety_.reason;
  EXPECT_EQ(clearances_, 0);  // nothing to measure against
  EXPECT_EQ(monitor_->states_evaluated(), 50);

  // The joint limits are still watched: a joint outside them is a STOP even without a ring.
  JointVector q = approach_pose();
  q[0] = lab_arm().joints[0].q_max + 0.01;
  run(q, 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_JOINT_LIMIT);

  // An incision arrives: clearance is evaluated, and the latch clears to OK.
  const IncisionSpec spec = load_scenario(kScenario).incision;
  send_incision(make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius));
  run(approach_pose(), 3);
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_GT(clearances_, 0);
}

TEST_F(DistanceMonitorTest, IncisionMakeRingRefusesIsRejectedCountedAndChangesNothing) {
  make();
  run(approach_pose(), 3);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  const Ring before = *monitor_->ring();
  const Ring on_link = ring_on_link(approach_pose(), 4);  // would be a STOP if applied

  // tube_radius >= radius: a torus that is not a ring. make_ring throws; the monitor must not.
  incision_t thick = incision(on_link);
  thick.tube_radius = thick.radius;
  send_incision(thick);
  thick = incision(on_link);
  thick.tube_radius = 2.0 * thick.radius;
  send_incision(thick);
  // A reflection (det -1) and a radius of 0.
  incision_t mirrored = incision(on_link);
  for (int j = 0; j < 3; ++j) mirrored.rotation[6 + j] = -mirrored.rotation[6 + j];
  send_incision(mirrored);
  incision_t flat = incision(on_link);
  flat.radius = 0.0;
  send_incision(flat);
  run(approach_pose(), 3);
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kOutOfRange), 4);
  EXPECT_EQ(node().accepted("TROCAR_INCISION"), 0);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_TRUE(monitor_->ring()->center.isApprox(before.center));
  EXPECT_EQ(monitor_->ring()->tube_radius, before.tube_radius);

  // Latched (operator stop): the same bad incisions neither clear nor change the latch.
  send_safety_command(safety_command_t::REQUEST_STOP);
  ASSERT_EQ(safety_.state, safety_t::STATE_STOP);
  const int64_t latched_at = safety_.latched_utime;
  thick = incision(on_link);
  thick.tube_radius = 1.5 * thick.radius;
  send_incision(thick);
  run(approach_pose(), 3);
  EXPECT_EQ(node().rejected("TROCAR_INCISION", Reject::kOutOfRange), 5);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  EXPECT_EQ(safety_.latched_utime, latched_at);
  EXPECT_TRUE(contains(monitor_->status(), "TROCAR_INCISION.out_of_range=5")) << monitor_->status();

  // A bad incision is not an order point either: a valid one stamped before it still applies.
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  incision_t earlier = incision(ring_far_away());
  earlier.utime = thick.utime - 1;
  earlier.seq = 0;
  send_incision(earlier);
  run(approach_pose(), 2);
  EXPECT_EQ(node().accepted("TROCAR_INCISION"), 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(DistanceMonitorTest, StaleReplayedOrMalformedClearsDoNotReleaseALatch) {
  make();
  run(approach_pose(), 3);
  send_safety_command(safety_command_t::REQUEST_CLEAR);  // nothing latched: accepted, no effect
  const int64_t old_clear_seq = safety_command_seq_ - 1;
  const int64_t old_clear_utime = clock_.wall_utime();
  ASSERT_EQ(safety_.state, safety_t::STATE_OK);
  run(approach_pose(), 1);
  send_safety_command(safety_command_t::REQUEST_STOP);
  ASSERT_EQ(safety_.state, safety_t::STATE_STOP);
  ASSERT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);

  // The old clear again (a replay): not newer than the stop.
  safety_command_t replay{};
  replay.utime = old_clear_utime;
  replay.seq = old_clear_seq;
  replay.request = safety_command_t::REQUEST_CLEAR;
  replay.who = "replay";
  node().publish("TROCAR_SAFETY_COMMAND", replay);
  node().handle_pending();
  // A clear stamped 2 s ago (stuck sender), one from 2 s ahead, an unknown request, garbage.
  send_safety_command(safety_command_t::REQUEST_CLEAR, -2'000 * kMs);
  send_safety_command(safety_command_t::REQUEST_CLEAR, +2'000 * kMs);
  send_safety_command(7);
  const unsigned char garbage[] = {0x01, 0x02, 0x03};
  node().publish_raw("TROCAR_SAFETY_COMMAND", garbage, sizeof garbage);
  run(approach_pose(), 5);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  EXPECT_EQ(node().rejected("TROCAR_SAFETY_COMMAND", Reject::kOutOfOrder), 1);
  EXPECT_EQ(node().rejected("TROCAR_SAFETY_COMMAND", Reject::kStale), 1);
  EXPECT_EQ(node().rejected("TROCAR_SAFETY_COMMAND", Reject::kOutOfRange), 2);
  EXPECT_EQ(node().rejected("TROCAR_SAFETY_COMMAND", Reject::kUndecodable), 1);
  EXPECT_EQ(monitor_->clears_refused(), 0);  // refused by validation, not by the condition

  // The first cause stays latched: a clearance stop on top does not replace it.
  send_incision(ring_on_link(approach_pose(), 4));
  run(approach_pose(), 2);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  send_safety_command(safety_command_t::REQUEST_CLEAR);  // refused: the clearance stop holds
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(monitor_->clears_refused(), 1);
  send_incision(ring_far_away());
  run(approach_pose(), 2);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);  // still latched until a valid, fresh clear
  send_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_FALSE(safety_.latched);
}

TEST_F(DistanceMonitorTest, StaleOrNonFiniteControllerHeartbeatsDoNotKeepTheControllerAlive) {
  make();
  heartbeat_t hb{};
  hb.service = "rcm_controller";
  hb.pid = 1;
  hb.state = "running";
  hb.period = 0.05;
  hb.utime = clock_.wall_utime();
  hb.seq = 0;
  node().publish("TROCAR_HEARTBEAT", hb);
  run(approach_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  // From now on only bad heartbeats: a replay of the first, one stamped 2 s ago, NaN and inf
  // periods, a zero period. None counts: 3 periods later the controller is lost.
  node().publish("TROCAR_HEARTBEAT", hb);
  heartbeat_t old = hb;
  old.seq = 1;
  old.utime = clock_.wall_utime() - 2'000 * kMs;
  node().publish("TROCAR_HEARTBEAT", old);
  heartbeat_t bad = hb;
  bad.seq = 2;
  bad.utime = clock_.wall_utime();
  bad.period = std::numeric_limits<double>::quiet_NaN();
  node().publish("TROCAR_HEARTBEAT", bad);
  bad.period = std::numeric_limits<double>::infinity();
  node().publish("TROCAR_HEARTBEAT", bad);
  bad.period = 0.0;
  node().publish("TROCAR_HEARTBEAT", bad);
  run(approach_pose(), 15);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(contains(safety_.reason, "controller lost: no rcm_controller heartbeat")) << safety_.reason;
  EXPECT_EQ(node().rejected("TROCAR_HEARTBEAT", Reject::kOutOfOrder), 1);
  EXPECT_EQ(node().rejected("TROCAR_HEARTBEAT", Reject::kStale), 1);
  EXPECT_EQ(node().rejected("TROCAR_HEARTBEAT", Reject::kNonFinite), 2);
  EXPECT_EQ(node().rejected("TROCAR_HEARTBEAT", Reject::kOutOfRange), 1);
}

TEST(DistanceMonitorConfig, RejectsBadValuesNamingTheField) {
  DistanceMonitorConfig config;
  config.clearance_warn = 0.001;  // below stop
  try {
    config.validate();
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(contains(e.what(), "clearance_warn = 0.001")) << e.what();
  }
  config = DistanceMonitorConfig{};
  config.stale_timeout = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(config.validate(), ConfigError);
}

}  // namespace
}  // namespace trocar
