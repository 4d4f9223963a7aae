// MonitorCore driven with explicit receive times, no LCM: clearance and joint-limit verdicts, the
// authority latch (stop, refused and accepted clears, the clear named in every verdict), stale
// joint states and commands, a lost, restarted or duplicated controller (PeerWatch), and the
// incision bounded over receive time (a walk is not followed).
#include "monitor_core.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "monitor_messages.hpp"
#include "test_support.hpp"
#include "trocar/approach_planner.hpp"
#include "trocar/error.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/bus_auth.hpp"

namespace trocar {
namespace {

using service::Reject;

constexpr int64_t kMs = 1000;                           // [us]
constexpr int64_t kStep = 10 * kMs;                     // joint state period in these tests: 100 Hz [us]
constexpr int64_t kWallOffset = 1'700'000'000'000'000;  // wall clock = monotonic + this [us]
constexpr double kTol = 1e-12;                          // [m]
const std::string kScenario = test::scenario_path("report.yaml");
using test::kDeg;

ArmModel lab_arm() { return load_arm_model(test::arm_path("lab_arm.yaml")); }

//! The report's start [5, 75, 20, 45, -30, 45] deg: clear of the report ring.
JointVector start_pose() { return load_scenario(kScenario).start; }

//! The start pose with joint 1 turned 60 deg: the links swing far from where they were.
JointVector turned_pose() {
  JointVector q = start_pose();
  q[0] += 60.0 * kDeg;
  return q;
}

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

//! Depth of the tool in the inserted pose [m].
constexpr double kInsertedDepth = 0.03;

//! The tool 3 cm deep in a ring: the report approach's goal (tip at the ring centre, along the ring
//! axis) with the ring moved 3 cm back along the tool axis; and the stand-off pose of that plan.
struct InsertedPose {
  JointVector goal;      //!< tip kInsertedDepth past the ring centre [rad]
  JointVector standoff;  //!< the tool out: tip 1 cm before the ring centre, on its axis [rad]
  IncisionSpec ring;     //!< the ring the tool is inserted in
  Eigen::Vector3d axis;  //!< tool axis n_t at the goal [-]
};

const InsertedPose& inserted_pose() {
  static const InsertedPose pose = [] {
    const Scenario scenario = load_scenario(kScenario);
    const IncisionSpec& spec = scenario.incision;
    ApproachSettings settings;
    settings.standoff = scenario.standoff;
    settings.clearance_margin = scenario.clearance_margin;
    const Kinematics kin(lab_arm());
    const ApproachPlanner planner(kin, make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius), settings);
    const ApproachPlan plan = planner.plan(scenario.start, scenario.runs);
    EXPECT_TRUE(plan.ok) << plan.failure;
    ArmFrames frames;
    EXPECT_EQ(kin.forward(plan.goal, frames), Status::kOk);
    InsertedPose p{plan.goal, plan.standoff, spec, frames.tool().linear().col(2)};
    p.ring.center = frames.tool().translation() - kInsertedDepth * p.axis;
    return p;
  }();
  return pose;
}

class MonitorCoreTest : public testing::Test {
 protected:
  //! A core with `config`; the report ring unless config has one or `with_ring` is false.
  //! Every core made is a new process: a new writer id on the bus.
  void make(DistanceMonitorConfig config = {}, bool with_ring = true) {
    if (!config.incision && with_ring) config.incision = load_scenario(kScenario).incision;
    core_ = std::make_unique<MonitorCore>(lab_arm(), config, now_);
    monitor_writer_ = kMonitorWriter + monitors_++;
    core_->set_writer(monitor_writer_);
    events_.clear();
    take(core_->update(now_, wall()));
  }

  int64_t wall() const { return now_ + kWallOffset; }

  //! Records what an output asks to publish; returns its verdict.
  service::Verdict take(const MonitorOutput& out) {
    if (out.safety) {
      safety_ = core_->safety();
      ++safeties_;
    }
    if (out.clearance) {
      clearance_ = core_->clearance();
      ++clearances_;
    }
    for (const MonitorEvent& e : core_->events()) events_.push_back(e);
    core_->clear_events();
    return out.verdict;
  }

  //! Text of the last event of `kind` since make(), "" when none.
  std::string last_event(MonitorEventKind kind) const {
    for (auto it = events_.rbegin(); it != events_.rend(); ++it) {
      if (it->kind == kind) return it->what();
    }
    return "";
  }

  joint_state_t state(const JointVector& q) { return in_.state(q, wall()); }
  joint_command_t command(const JointVector& q) { return in_.command(q, wall()); }

  //! `steps` periods: advance, the joint state `q` (unless !with_state), a command, the update.
  void run(const JointVector& q, int steps, bool with_state = true, bool with_command = false) {
    for (int k = 0; k < steps; ++k) {
      now_ += kStep;
      if (with_state) {
        EXPECT_TRUE(take(core_->on_joint_state(state(q), now_, wall())).ok());
      }
      if (with_command) {
        EXPECT_TRUE(take(core_->on_joint_command(command(q), now_, wall())).ok());
      }
      take(core_->update(now_, wall()));
    }
  }

  //! A safety command stamped now + `age_offset` [us] with the next seq; a clear names this
  //! monitor and the latch_id of the last verdict published, as `trocar safety clear` does.
  safety_command_t safety_command(int8_t request, int64_t age_offset = 0) {
    return in_.operator_command(request, wall() + age_offset, monitor_writer_, safety_.latch_id);
  }
  service::Verdict send(const safety_command_t& msg) { return take(core_->on_safety_command(msg, now_, wall())); }

  //! Sends a fresh clear and expects it refused: not named, `refused` clears refused in all.
  void expect_clear_refused(int64_t refused) {
    const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR);
    EXPECT_TRUE(send(clear).ok());  // valid: refused by the monitor, not rejected
    EXPECT_NE(safety_.clear_seq, clear.seq);
    EXPECT_EQ(core_->clears_refused(), refused);
  }
  //! Sends a fresh clear and expects it accepted: named, the verdict OK.
  void expect_clear_accepted() {
    const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR);
    EXPECT_TRUE(send(clear).ok());
    EXPECT_EQ(safety_.clear_seq, clear.seq);
    EXPECT_EQ(safety_.clear_writer, clear.auth.writer);
    EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  }
  service::Verdict send(const incision_t& msg) { return take(core_->on_incision(msg, now_, wall())); }
  service::Verdict send(const heartbeat_t& msg) { return take(core_->on_heartbeat(msg, now_, wall())); }

  heartbeat_t controller_heartbeat(int32_t pid, double period = 0.05, const char* state = "running") {
    return in_.heartbeat(pid, period, state, wall());
  }

  //! `ring` as an incision_t stamped now with the next seq.
  incision_t incision(const Ring& ring) { return in_.incision_of(ring, wall()); }

  //! A core whose ring has the tool 3 cm deep (inserted_pose()), after 50 ms there.
  const InsertedPose& make_inserted() {
    const InsertedPose& pose = inserted_pose();
    DistanceMonitorConfig config;
    config.incision = pose.ring;
    make(config);
    run(pose.goal, 5);
    EXPECT_TRUE(core_->tool_inserted());
    return pose;
  }

  //! The review's walk: 125 incisions 20 ms apart, each 0.8 mm further along `direction` from the
  //! ring in use (4 cm/s, announced), the arm holding at `q`. Returns how many were accepted.
  int walk_incision(const JointVector& q, const Eigen::Vector3d& direction) {
    const Eigen::Vector3d start = core_->ring()->center;
    Ring ring = *core_->ring();
    int accepted = 0;
    for (int k = 1; k <= 125; ++k) {
      run(q, 2);
      ring.center = start + 0.04 * 0.02 * k * direction;
      incision_t msg = incision(ring);
      for (int i = 0; i < 3; ++i) msg.linear_velocity[i] = 0.04 * direction[i];
      if (send(msg).ok()) ++accepted;
    }
    return accepted;
  }

  //! The report ring moved so that its core circle passes through the middle of link `link`'s
  //! first capsule at pose q: the link penetrates it.
  static IncisionSpec ring_on_link(const JointVector& q, int link) {
    const Kinematics kin(lab_arm());
    ArmFrames frames;
    EXPECT_EQ(kin.forward(q, frames), Status::kOk);
    ArmCapsules capsules;
    kin.capsules(frames, capsules);
    IncisionSpec spec = load_scenario(kScenario).incision;
    for (int k = 0; k < capsules.count; ++k) {
      const Capsule& c = capsules.items[static_cast<std::size_t>(k)];
      if (c.link != link) continue;
      spec.center = 0.5 * (c.p0 + c.p1) - spec.radius * spec.rotation.col(0);  // c(0) = C + r n_c
      return spec;
    }
    ADD_FAILURE() << "link " << link << " has no capsule";
    return spec;
  }

  //! A core whose configured ring is on link 4 at the start pose (a clearance STOP there), after
  //! the stop latched; the turned pose is clear of that ring.
  void latch_on_link() {
    DistanceMonitorConfig config;
    config.incision = ring_on_link(start_pose(), 4);
    make(config);
    run(start_pose(), 2);
    ASSERT_EQ(safety_.state, safety_t::STATE_STOP) << safety_.reason;
    ASSERT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE) << safety_.reason;
  }

  //! auth.writer of the first core made; each later one is the next id [-].
  static constexpr int64_t kMonitorWriter = 0x3030000000000001;

  int64_t now_ = 5'000'000;
  int64_t monitors_ = 0;
  int64_t monitor_writer_ = 0;
  std::unique_ptr<MonitorCore> core_;
  safety_t safety_{};
  int safeties_ = 0;
  clearance_t clearance_{};
  int clearances_ = 0;
  test::MonitorInputs in_;
  std::vector<MonitorEvent> events_;
};

// --- verdicts ------------------------------------------------------------------------------------

TEST_F(MonitorCoreTest, StartPoseWithTheReportRingIsOkWithClearanceAndNamesNoClear) {
  make();
  EXPECT_EQ(safeties_, 1);                         // the first verdict at once
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN);  // no joint state yet
  run(start_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.source, "distance_monitor");
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_EQ(safety_.clear_writer, 0);
  EXPECT_EQ(safety_.latch_id, 0);
  EXPECT_EQ(clearances_, 10);
  ASSERT_EQ(clearance_.link_clearances.size(), 7u);
  EXPECT_GT(clearance_.min_clearance, 0.005);
  EXPECT_NEAR(clearance_.link_clearances[static_cast<std::size_t>(clearance_.min_link)], clearance_.min_clearance,
              kTol);
  double sum = 0.0;
  for (double t : clearance_.joint_limit_terms) sum += t;
  EXPECT_NEAR(clearance_.joint_limit_metric, sum, kTol);
  EXPECT_EQ(clearance_.joint_state_seq, in_.last_state_seq());
  EXPECT_EQ(core_->states_evaluated(), 10);
}

TEST_F(MonitorCoreTest, TheReportApproachPoseWithTheToolThroughTheRingIsOk) {
  const Scenario scenario = load_scenario(kScenario);
  const IncisionSpec& spec = scenario.incision;
  ApproachSettings settings;
  settings.standoff = scenario.standoff;
  settings.clearance_margin = scenario.clearance_margin;
  const ApproachPlanner planner(Kinematics(lab_arm()),
                                make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius), settings);
  const ApproachPlan plan = planner.plan(scenario.start, scenario.runs);
  ASSERT_TRUE(plan.ok) << plan.failure;
  make();
  run(plan.goal, 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_GT(clearance_.min_clearance, 0.005);
  EXPECT_NEAR(clearance_.min_clearance, planner.clearance(plan.goal), kTol);
}

TEST_F(MonitorCoreTest, ClearanceBetweenTheThresholdsIsAWarnAndBelowStopIsALatchedStop) {
  make();
  run(start_pose(), 1);
  const double c0 = clearance_.min_clearance;

  DistanceMonitorConfig warn;
  warn.clearance_warn = c0 + 0.001;
  warn.clearance_stop = c0 - 0.001;
  make(warn);
  run(start_pose(), 5);
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_FALSE(safety_.latched);
  EXPECT_TRUE(contains(safety_.reason, "below warn threshold")) << safety_.reason;

  DistanceMonitorConfig stop;
  stop.clearance_warn = c0 + 0.002;
  stop.clearance_stop = c0 + 0.001;
  make(stop);
  const int64_t first_state = wall() + kStep;
  run(start_pose(), 5);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.latched_utime, first_state);
  EXPECT_TRUE(contains(safety_.reason, "below stop threshold")) << safety_.reason;
}

TEST_F(MonitorCoreTest, JointOutsideItsLimitsIsAStopNotARejection) {
  make();
  run(start_pose(), 2);
  JointVector q = start_pose();
  q[1] = lab_arm().joints[1].q_max + 0.01;
  run(q, 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_JOINT_LIMIT);
  EXPECT_TRUE(contains(safety_.reason, "joint 2")) << safety_.reason;
  EXPECT_EQ(clearance_.min_margin_joint, 1);
  EXPECT_NEAR(clearance_.min_joint_margin, -0.01, 1e-9);

  DistanceMonitorConfig tolerant;
  tolerant.joint_limit_tolerance = 0.02;
  make(tolerant);
  run(q, 3);
  EXPECT_NE(safety_.state, safety_t::STATE_STOP) << safety_.reason;
}

TEST_F(MonitorCoreTest, WithoutAnIncisionTheVerdictIsAWarnNeverOkAndTheFirstIncisionIsTaken) {
  make({}, /*with_ring=*/false);
  run(start_pose(), 20);
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN) << safety_.reason;
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_TRUE(contains(safety_.reason, "no incision known: clearance not evaluated")) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, "TROCAR_INCISION")) << safety_.reason;
  EXPECT_EQ(clearances_, 0);
  // Joint limits are still watched.
  JointVector q = start_pose();
  q[0] = lab_arm().joints[0].q_max + 0.01;
  run(q, 1);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_JOINT_LIMIT);
  // No ring to bound the first incision against: it is taken wherever it is.
  const IncisionSpec spec = load_scenario(kScenario).incision;
  EXPECT_TRUE(send(incision(make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius))).ok());
  run(start_pose(), 2);
  EXPECT_TRUE(send(safety_command(safety_command_t::REQUEST_CLEAR)).ok());
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_GT(clearances_, 0);
}

TEST_F(MonitorCoreTest, SafetyIsPublishedAtItsFixedRateAndAtOnceOnAChange) {
  make();
  run(start_pose(), 2);
  const int before = safeties_;
  run(start_pose(), 100);  // 1 s at 20 Hz
  EXPECT_NEAR(safeties_ - before, 20, 1);
  const int64_t seq = safety_.seq;
  now_ += kMs;
  send(safety_command(safety_command_t::REQUEST_STOP));
  EXPECT_EQ(safety_.seq, seq + 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.utime, wall());
}

// --- the latch and its clear ---------------------------------------------------------------------

TEST_F(MonitorCoreTest, AStopLatchesAndARefusedClearReleasesNothingAndNamesNothingNew) {
  latch_on_link();
  const int64_t latched_at = safety_.latched_utime;
  const safety_command_t refused = safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_TRUE(send(refused).ok());  // valid and fresh: refused by the condition, not by validation
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, -1);  // the refused clear is not named
  EXPECT_EQ(safety_.clear_writer, 0);
  EXPECT_EQ(safety_.latch_id, 1);
  EXPECT_EQ(core_->clears_refused(), 1);
  run(turned_pose(), 20);  // the cause goes away: still latched, still nothing named
  ASSERT_GT(clearance_.min_clearance, 0.005) << "the turned pose must be clear of the ring";
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.latched_utime, latched_at);
  EXPECT_EQ(safety_.clear_seq, -1);
}

TEST_F(MonitorCoreTest, AnAcceptedClearIsNamedInTheNextSafetyVerdictAndInEveryOneAfter) {
  latch_on_link();
  send(safety_command(safety_command_t::REQUEST_CLEAR));  // refused: on the link
  run(turned_pose(), 5);
  const int before = safeties_;
  const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_TRUE(send(clear).ok());
  EXPECT_EQ(safeties_, before + 1);  // published at once
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.latched_utime, 0);
  EXPECT_EQ(safety_.clear_seq, clear.seq);
  EXPECT_EQ(safety_.clear_writer, test::kOperatorWriter);
  run(turned_pose(), 50);
  EXPECT_EQ(safety_.clear_seq, clear.seq);  // every later verdict names it
  EXPECT_EQ(safety_.clear_writer, test::kOperatorWriter);
  // A later refused clear does not replace it.
  run(start_pose(), 1);
  ASSERT_EQ(safety_.state, safety_t::STATE_STOP);
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.clear_seq, clear.seq);
  EXPECT_EQ(core_->clears_refused(), 2);
}

TEST_F(MonitorCoreTest, AClearWithNothingLatchedAndNoCauseIsAcceptedAndNamed) {
  make();
  run(start_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  ASSERT_FALSE(core_->latch().latched());
  const int before = safeties_;
  const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_TRUE(send(clear).ok());
  EXPECT_EQ(safeties_, before + 1);
  EXPECT_EQ(safety_.clear_seq, clear.seq);
  EXPECT_EQ(safety_.clear_writer, clear.auth.writer);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK);
  EXPECT_EQ(core_->clears_refused(), 0);
}

TEST_F(MonitorCoreTest, AClearWhileAStopConditionHoldsButBeforeItLatchedIsRefused) {
  make();
  run(start_pose(), 5);
  now_ += 300 * kMs;  // no joint state for 0.3 s > 0.2 s: stale, not yet latched by an update
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_EQ(core_->clears_refused(), 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
}

TEST_F(MonitorCoreTest, AnOperatorStopLatchesUntilAClearNamingItsLatchAndAReplayedClearIsRefused) {
  make();
  run(start_pose(), 3);
  const safety_command_t early_clear = safety_command(safety_command_t::REQUEST_CLEAR);
  send(early_clear);
  ASSERT_EQ(safety_.clear_seq, early_clear.seq);
  run(start_pose(), 1);
  EXPECT_TRUE(send(safety_command(safety_command_t::REQUEST_STOP)).ok());
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.latch_id, 1);
  EXPECT_TRUE(contains(safety_.reason, "monitor_test")) << safety_.reason;
  run(start_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);

  // The clear from before the stop again: the same (writer, seq) is applied once.
  EXPECT_EQ(send(early_clear).reason, Reject::kOutOfOrder);
  // Its content re-sent by another writer (a recording replayed by a key holder): it names latch
  // 0, not the stop latched since. Refused, and said why.
  safety_command_t replayed = early_clear;
  replayed.auth.writer = test::kOperatorWriter + 99;
  EXPECT_TRUE(send(replayed).ok());
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 1);
  EXPECT_TRUE(contains(last_event(MonitorEventKind::kClearRefused), "latch 0"))
      << last_event(MonitorEventKind::kClearRefused);
  safety_command_t unknown = safety_command(safety_command_t::REQUEST_CLEAR);
  unknown.request = 7;
  EXPECT_EQ(send(unknown).reason, Reject::kOutOfRange);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.clear_seq, early_clear.seq);  // still the one accepted before the stop

  // A clear naming this latch releases, whatever its sender's clock says (1 h behind here).
  run(start_pose(), 200);
  const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR, -3'600'000 * kMs);
  EXPECT_TRUE(send(clear).ok());
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_EQ(safety_.clear_seq, clear.seq);
}

TEST_F(MonitorCoreTest, AClearNamingAnotherMonitorIsRefusedAndOneNamingThisMonitorsLatchIsAccepted) {
  latch_on_link();
  run(turned_pose(), 5);  // the cause is gone: only the naming decides
  ASSERT_TRUE(safety_.latched);
  safety_command_t elsewhere = safety_command(safety_command_t::REQUEST_CLEAR);
  elsewhere.target_writer = monitor_writer_ + 1000;  // meant for another monitor on this bus
  EXPECT_TRUE(send(elsewhere).ok());
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_EQ(core_->clears_refused(), 1);
  const std::string why = last_event(MonitorEventKind::kClearRefused);
  EXPECT_TRUE(contains(why, service::writer_name(monitor_writer_ + 1000))) << why;
  EXPECT_TRUE(contains(why, service::writer_name(monitor_writer_))) << why;
  safety_command_t old_latch = safety_command(safety_command_t::REQUEST_CLEAR);
  old_latch.target_latch = 0;  // the latch before this one
  EXPECT_TRUE(send(old_latch).ok());
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 2);
  // Named right: accepted, and named in the verdict by (writer, seq).
  const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR);
  ASSERT_EQ(clear.target_writer, monitor_writer_);
  ASSERT_EQ(clear.target_latch, 1);
  EXPECT_TRUE(send(clear).ok());
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.clear_writer, clear.auth.writer);
  EXPECT_EQ(safety_.clear_seq, clear.seq);
  EXPECT_EQ(safety_.latch_id, 1);
}

TEST_F(MonitorCoreTest, AMisdirectedClearDoesNotConfirmARejectedIncision) {
  make();
  run(start_pose(), 5);
  const Eigen::Vector3d before = core_->ring()->center;
  Ring ring = *core_->ring();
  ring.center.z() += 0.01;  // 10 mm at once: rejected, a STOP that a clear naming it would confirm
  EXPECT_EQ(send(incision(ring)).reason, Reject::kOutOfRange);
  ASSERT_EQ(safety_.latch_id, 1);
  run(start_pose(), 2);
  safety_command_t replayed = safety_command(safety_command_t::REQUEST_CLEAR);
  replayed.target_latch = 0;  // an old clear: it must decide nothing, the ring included
  send(replayed);
  EXPECT_TRUE(core_->ring()->center.isApprox(before));
  EXPECT_TRUE(last_event(MonitorEventKind::kIncisionConfirmed).empty())
      << last_event(MonitorEventKind::kIncisionConfirmed);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 1);
  // The clear of this latch confirms it.
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_TRUE(core_->ring()->center.isApprox(ring.center));
  EXPECT_FALSE(safety_.latched) << safety_.reason;
}

TEST_F(MonitorCoreTest, ASecondLiveWriterLatchesCauseWriterAndRefusesClearsForOneSecond) {
  make();
  run(start_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  const int before = safeties_;
  take(core_->on_writer_fault("TROCAR_JOINT_STATE: second live writer b besides the authorised a", true, now_, wall()));
  EXPECT_EQ(safeties_, before + 1) << "published at once";
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_WRITER);
  EXPECT_TRUE(safety_.latched);
  EXPECT_TRUE(contains(safety_.reason, "second live writer")) << safety_.reason;
  EXPECT_TRUE(contains(last_event(MonitorEventKind::kWriterFault), "TROCAR_JOINT_STATE"));
  run(start_pose(), 50);  // 0.5 s later: still within the hold
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 1);
  EXPECT_TRUE(contains(last_event(MonitorEventKind::kClearRefused), "two live writers"))
      << last_event(MonitorEventKind::kClearRefused);
  run(start_pose(), 51);  // 1.01 s after the second writer
  expect_clear_accepted();
}

TEST_F(MonitorCoreTest, AChangedWriterLatchesCauseWriterUntilAClearWithoutAHold) {
  make();
  run(start_pose(), 5);
  take(core_->on_writer_fault("TROCAR_JOINT_STATE: writer changed from a to b", false, now_, wall()));
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_WRITER);
  run(start_pose(), 5);
  EXPECT_TRUE(safety_.latched) << "the new writer is accepted only under the latch's rules";
  expect_clear_accepted();
}

TEST_F(MonitorCoreTest, AClearIsRefusedUntilAFreshJointStateWasEvaluatedAgainstARing) {
  make();  // a monitor just started (or restarted): nothing evaluated, the verdict a WARN
  ASSERT_EQ(safety_.state, safety_t::STATE_WARN);
  expect_clear_refused(1);
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_TRUE(contains(last_event(MonitorEventKind::kClearRefused), "no joint state evaluated against a ring"))
      << last_event(MonitorEventKind::kClearRefused);

  // Joint states but no ring: nothing measured either.
  make({}, /*with_ring=*/false);
  run(start_pose(), 5);
  expect_clear_refused(1);
  // The first ring arrives: refused until a joint state was measured against it.
  const IncisionSpec spec = load_scenario(kScenario).incision;
  EXPECT_TRUE(send(incision(make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius))).ok());
  expect_clear_refused(2);
  EXPECT_TRUE(contains(last_event(MonitorEventKind::kClearRefused), "the first ring came after it"))
      << last_event(MonitorEventKind::kClearRefused);
  run(start_pose(), 1);
  expect_clear_accepted();
}

// The restart leg with a real monitor (not a stand-in that names no clear): the new process refuses
// the clear the old one refused, and any other, until it has measured the arm itself.
TEST_F(MonitorCoreTest, ARestartedMonitorRefusesTheClearItsPredecessorRefusedAndEveryOtherUntilItHasMeasured) {
  latch_on_link();
  const safety_command_t refused = safety_command(safety_command_t::REQUEST_CLEAR);
  send(refused);
  ASSERT_EQ(core_->clears_refused(), 1);
  make(core_->config());            // the monitor restarts; the arm is still on the ring
  EXPECT_TRUE(send(refused).ok());  // the old clear again, still within its age limit
  EXPECT_EQ(safety_.clear_seq, -1);
  expect_clear_refused(2);  // and a new one before any joint state
  EXPECT_EQ(safety_.clear_seq, -1);
  run(start_pose(), 2);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE);
  expect_clear_refused(3);
  EXPECT_TRUE(safety_.latched);
  run(turned_pose(), 2);  // off the ring: now a clear is accepted
  expect_clear_accepted();
}

TEST_F(MonitorCoreTest, AnOperatorStopAfterAClearFromAClockAheadLatchesAndIsCheckedForShapeOnly) {
  make();
  run(start_pose(), 5);
  constexpr int64_t kAhead = 0x0b0b0000000000a1;    // an operator host whose clock is ahead
  constexpr int64_t kConsole = 0x0b0b0000000000c1;  // the console, with a correct clock
  // A clear from a host whose clock is 0.5 s ahead, then a stop 0.1 s later from a correct clock.
  const safety_command_t ahead = test::safety_command(safety_command_t::REQUEST_CLEAR, wall() + 500 * kMs, 0, "ahead",
                                                      kAhead, monitor_writer_, safety_.latch_id);
  EXPECT_TRUE(send(ahead).ok());
  EXPECT_EQ(safety_.clear_seq, ahead.seq);
  run(start_pose(), 10);
  EXPECT_TRUE(send(test::safety_command(safety_command_t::REQUEST_STOP, wall(), 0, "console", kConsole)).ok());
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  EXPECT_TRUE(safety_.latched);
  // Shape only: a stop stamped in the future, in the past or repeated applies.
  EXPECT_TRUE(
      send(test::safety_command(safety_command_t::REQUEST_STOP, wall() + 5'000 * kMs, 1, "console", kConsole)).ok());
  EXPECT_TRUE(send(test::safety_command(safety_command_t::REQUEST_STOP, wall(), 0, "console", kConsole)).ok());
  EXPECT_TRUE(
      send(test::safety_command(safety_command_t::REQUEST_STOP, wall() - 2'000 * kMs, 2, "console", kConsole)).ok());
  safety_command_t odd = test::safety_command(safety_command_t::REQUEST_STOP, wall(), 3, "console", kConsole);
  odd.request = 9;
  EXPECT_EQ(send(odd).reason, Reject::kOutOfRange);
  EXPECT_TRUE(safety_.latched);
}

TEST_F(MonitorCoreTest, AClearIsAppliedOnceAndClearsOfDifferentWritersAreNotOrderedAcrossThem) {
  make();
  run(start_pose(), 5);
  constexpr int64_t kA = 0x0b0b0000000000a1;
  constexpr int64_t kB = 0x0b0b0000000000b1;
  constexpr int64_t kConsole = 0x0b0b0000000000c1;
  send(test::safety_command(safety_command_t::REQUEST_STOP, wall(), 0, "console", kConsole));
  ASSERT_TRUE(safety_.latched);
  // Writer B's clock is 0.3 s ahead: its clear releases.
  const safety_command_t b = test::safety_command(safety_command_t::REQUEST_CLEAR, wall() + 300 * kMs, 0, "b", kB,
                                                  monitor_writer_, safety_.latch_id);
  EXPECT_TRUE(send(b).ok());
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, b.seq);
  EXPECT_EQ(safety_.clear_writer, kB);
  run(start_pose(), 5);
  send(test::safety_command(safety_command_t::REQUEST_STOP, wall(), 1, "console", kConsole));
  ASSERT_TRUE(safety_.latched);
  // The same clear again (a repeat, or a replay): ignored, the stop stays.
  EXPECT_EQ(send(b).reason, Reject::kOutOfOrder);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 0);
  // Writer A's clear, seq 0 too and stamped before B's by a correct clock: no replay, it releases.
  const safety_command_t a =
      test::safety_command(safety_command_t::REQUEST_CLEAR, wall(), 0, "a", kA, monitor_writer_, safety_.latch_id);
  ASSERT_LT(a.utime, b.utime);
  EXPECT_TRUE(send(a).ok());
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, a.seq);
  EXPECT_EQ(safety_.clear_writer, kA);
}

TEST_F(MonitorCoreTest, ClearsBeyondTheMemoryWithinOneSecondAreRefusedAndTheirSlotsFreeAsReceiveTimePasses) {
  make();
  run(start_pose(), 5);
  const safety_command_t first = safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_TRUE(send(first).ok());
  for (std::size_t k = 1; k < service::SafetyCommandGate::kFloodLimit; ++k) {
    EXPECT_TRUE(send(safety_command(safety_command_t::REQUEST_CLEAR)).ok());
  }
  const safety_command_t flood = safety_command(safety_command_t::REQUEST_CLEAR);
  const service::Verdict v = send(flood);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_TRUE(contains(v.what(), "clears within")) << v.what();
  EXPECT_NE(safety_.clear_seq, flood.seq);
  EXPECT_EQ(send(first).reason, Reject::kOutOfOrder);  // still remembered
  run(start_pose(), 101);                              // 1.01 s of receive time: every slot is free again
  const safety_command_t later = safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_TRUE(send(later).ok());
  EXPECT_EQ(safety_.clear_seq, later.seq);
  EXPECT_EQ(send(later).reason, Reject::kOutOfOrder);
}

TEST_F(MonitorCoreTest, TheFirstCauseStaysLatchedWhenAnotherStopComesOnTop) {
  make();
  run(start_pose(), 3);
  send(safety_command(safety_command_t::REQUEST_STOP));
  JointVector q = start_pose();
  q[1] = lab_arm().joints[1].q_max + 0.01;
  run(q, 2);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_OPERATOR);
  send(safety_command(safety_command_t::REQUEST_CLEAR));  // refused: the joint limit holds
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 1);
  run(start_pose(), 2);
  EXPECT_TRUE(safety_.latched);  // gone, but latched until a clear
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

// --- stale inputs, controller ---------------------------------------------------------------------

TEST_F(MonitorCoreTest, AStaleJointStateLatchesAStopThatOutlivesFreshStates) {
  make();
  run(start_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK);
  run(start_pose(), 25, /*with_state=*/false);  // 250 ms > 0.2 s
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_TRUE(contains(safety_.reason, "joint state stale")) << safety_.reason;
  run(start_pose(), 5);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(MonitorCoreTest, NoJointStateAtAllIsAWarnThenAStopAfterTheTimeout) {
  make();
  run(start_pose(), 5, false);
  EXPECT_EQ(safety_.state, safety_t::STATE_WARN);
  run(start_pose(), 20, false);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(contains(safety_.reason, "no joint state received")) << safety_.reason;
}

TEST_F(MonitorCoreTest, JointStatesAreOrderedByWriterAndSeqWhateverTheirUtimeSays) {
  for (const bool replay : {false, true}) {
    DistanceMonitorConfig config;
    config.replay = replay;
    make(config);
    constexpr int64_t kDay = 86'400'000'000;  // [us]
    // A day old (a recording, or a host whose clock is behind): taken, in both modes.
    joint_state_t msg = state(start_pose());
    msg.utime -= kDay;
    now_ += kStep;
    EXPECT_TRUE(take(core_->on_joint_state(msg, now_, wall())).ok()) << "replay " << replay;
    // The same seq again is not newer, whatever its utime.
    msg.utime += 2 * kDay;
    EXPECT_EQ(take(core_->on_joint_state(msg, now_, wall())).reason, Reject::kOutOfOrder) << "replay " << replay;
  }
}

TEST_F(MonitorCoreTest, AJointStateDatedInTheFutureDoesNotHoldBackTheOnesAfterIt) {
  // The forged-OK pattern on the monitor's input: a state dated 0.9 s ahead used to make
  // every real state after it "out of order". Now order is (writer, seq) and time is receive time.
  make();
  run(start_pose(), 5);
  joint_state_t ahead = state(start_pose());
  ahead.utime += 900 * kMs;
  now_ += kStep;
  EXPECT_TRUE(take(core_->on_joint_state(ahead, now_, wall())).ok());
  const int64_t evaluated = core_->states_evaluated();
  run(start_pose(), 30);  // 300 ms of real states stamped by a correct clock, all behind `ahead`
  EXPECT_EQ(core_->states_evaluated(), evaluated + 30);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(MonitorCoreTest, AJointStateFromANewWriterResetsTheOrder) {
  make();
  run(start_pose(), 20);  // seq 0..19 of the arm
  joint_state_t restarted = test::joint_state(start_pose(), wall(), 0);
  restarted.auth.writer = test::kArmWriter + 1;  // arm_sim restarted: seq from 0
  now_ += kStep;
  EXPECT_TRUE(take(core_->on_joint_state(restarted, now_, wall())).ok());
  EXPECT_EQ(take(core_->on_joint_state(restarted, now_, wall())).reason, Reject::kOutOfOrder);
}

TEST_F(MonitorCoreTest, JointCommandsThatStopMeanTheControllerIsLost) {
  make();
  run(start_pose(), 10, true, /*with_command=*/true);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  run(start_pose(), 15);  // 150 ms: within the timeout
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  run(start_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_TRUE(contains(safety_.reason, "controller lost: no joint command for")) << safety_.reason;
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(core_->clears_refused(), 1);
  run(start_pose(), 2, true, true);
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(MonitorCoreTest, AControllerHeartbeatMissingForThreePeriodsIsAControllerLostStop) {
  make();
  EXPECT_TRUE(send(controller_heartbeat(101)).ok());
  run(start_pose(), 10);  // 100 ms < 3 periods of 50 ms
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  run(start_pose(), 10);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_TRUE(contains(safety_.reason, "controller lost: no rcm_controller heartbeat")) << safety_.reason;
  send(safety_command(safety_command_t::REQUEST_CLEAR));  // still lost
  EXPECT_EQ(core_->clears_refused(), 1);
  EXPECT_TRUE(send(controller_heartbeat(101)).ok());  // back (same pid): the latch stays until a clear
  run(start_pose(), 1);
  EXPECT_TRUE(safety_.latched);
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(MonitorCoreTest, OtherServicesHeartbeatsAreNoEvidenceAndAStoppingControllerIsLostAtOnce) {
  make();
  heartbeat_t planner = controller_heartbeat(7);
  planner.service = "planner";
  EXPECT_TRUE(send(planner).ok());
  run(start_pose(), 30);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;  // the planner is not watched
  EXPECT_TRUE(send(controller_heartbeat(101, 0.5)).ok());
  run(start_pose(), 1);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_TRUE(send(controller_heartbeat(101, 0.5, "stopping; rejected=0")).ok());
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(contains(safety_.reason, "is stopping")) << safety_.reason;
}

TEST_F(MonitorCoreTest, ARestartedControllerIsANewWriterAndLatchesAStop) {
  make();
  send(controller_heartbeat(101, 0.01));
  run(start_pose(), 2);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  // pid 101 is gone (50 ms > 3 x 10 ms) and its successor speaks before any timeout check ran:
  // no gap was seen, but a new pid is a new writer of joint commands.
  now_ += 50 * kMs;
  EXPECT_TRUE(send(controller_heartbeat(202, 0.01)).ok());
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  // A writer fault naming both writer ids (the heartbeat's auth.writer), as `trocar status` shows them.
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_WRITER) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, "controller restarted: rcm_controller pid 202 writer " +
                                           service::writer_name(kControllerWriter + 202) + " after pid 101 writer " +
                                           service::writer_name(kControllerWriter + 101)))
      << safety_.reason;
  send(controller_heartbeat(202, 0.01));
  run(start_pose(), 1);
  EXPECT_TRUE(safety_.latched);
  send(controller_heartbeat(202, 0.01));
  send(safety_command(safety_command_t::REQUEST_CLEAR));  // 202 alive, one writer: accepted
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(MonitorCoreTest, TwoLiveControllersAreAStopThatHoldsWhileBothAreAlive) {
  make();
  send(controller_heartbeat(101, 0.5));
  run(start_pose(), 2);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  send(controller_heartbeat(202, 0.5));
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_WRITER) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, "two rcm_controller alive")) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, service::writer_name(kControllerWriter + 101))) << safety_.reason;
  EXPECT_TRUE(contains(safety_.reason, service::writer_name(kControllerWriter + 202))) << safety_.reason;
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(core_->clears_refused(), 1);
  // pid 101 stops sending; 202 goes on: after 101's deadline, one writer again.
  for (int k = 0; k < 8; ++k) {
    run(start_pose(), 25);
    send(controller_heartbeat(202, 0.5));
  }
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(MonitorCoreTest, ReplayedOrNonFiniteControllerHeartbeatsDoNotKeepItAlive) {
  make();
  const heartbeat_t hb = controller_heartbeat(101);
  send(hb);
  run(start_pose(), 5);
  EXPECT_EQ(send(hb).reason, Reject::kOutOfOrder);
  heartbeat_t bad = controller_heartbeat(101);
  bad.period = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(send(bad).reason, Reject::kNonFinite);
  bad.period = 0.0;
  EXPECT_EQ(send(bad).reason, Reject::kOutOfRange);
  run(start_pose(), 15);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(contains(safety_.reason, "controller lost")) << safety_.reason;
}

// --- incisions ------------------------------------------------------------------------------------

TEST_F(MonitorCoreTest, TwentyIncisionsWithOneUtimeEachFourPointNineMillimetresFurtherDoNotWalkTheRing) {
  make();
  run(start_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  const service::IncisionLimits& limits = core_->config().incision_limits;
  const Eigen::Vector3d start = core_->ring()->center;
  const Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
  Ring ring = *core_->ring();
  incision_t msg = incision(ring);
  const int64_t t0 = now_;
  int accepted = 0;
  for (int k = 1; k <= 20; ++k) {
    now_ += kMs;   // a burst: 1 ms apart on arrival
    msg.seq += 1;  // same utime, seq + 1: in order for the freshness gate
    for (int i = 0; i < 3; ++i) msg.centre[i] = start[i] + 0.0049 * k * direction[i];
    if (send(msg).ok()) ++accepted;
  }
  const double elapsed = static_cast<double>(now_ - t0) * 1e-6;
  const double moved = (core_->ring()->center - start).norm();
  EXPECT_LE(moved, limits.max_jump + limits.max_speed * elapsed + kTol);
  EXPECT_LT(accepted, 20);
  EXPECT_EQ(core_->incisions_bounded(), 20 - accepted);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_INCISION);
  EXPECT_TRUE(safety_.latched);
  EXPECT_TRUE(contains(safety_.reason, "incision rejected: centre moved")) << safety_.reason;

  // An incision back at the ring in use (within the bound) ends the cause; then a clear is
  // accepted and the ring has not moved.
  run(start_pose(), 2);
  ring.center = core_->ring()->center;
  incision_t back = incision(ring);
  back.seq = msg.seq + 1;  // the burst's writer goes on counting
  EXPECT_TRUE(send(back).ok());
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_TRUE(core_->ring()->center.isApprox(ring.center));
}

TEST_F(MonitorCoreTest, AnIncisionThatResizesOrTurnsTheRingAtOnceIsRejectedAndTheRingKept) {
  make();
  run(start_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  const Ring before = *core_->ring();
  Ring wider = before;
  wider.radius = 0.30;  // the same centre, a ring far from every link
  now_ += kMs;
  const service::Verdict v = send(incision(wider));
  EXPECT_EQ(v.reason, service::Reject::kOutOfRange) << v.what();
  EXPECT_TRUE(contains(v.what(), "keeps its size")) << v.what();
  EXPECT_DOUBLE_EQ(core_->ring()->radius, before.radius);
  Ring turned = before;
  turned.rotation = before.rotation * Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitX()).toRotationMatrix();
  now_ += kMs;
  const service::Verdict w = send(incision(turned));
  EXPECT_EQ(w.reason, service::Reject::kOutOfRange) << w.what();
  EXPECT_TRUE(contains(w.what(), "ring frame turned")) << w.what();
  EXPECT_TRUE(core_->ring()->rotation.isApprox(before.rotation));
}

TEST_F(MonitorCoreTest, AClearConfirmsARejectedIncisionAndIsJudgedAgainstTheConfirmedRing) {
  make();
  run(start_pose(), 5);
  Ring ring = *core_->ring();
  ring.center.z() += 0.01;  // 10 mm at once: rejected, a STOP
  EXPECT_EQ(send(incision(ring)).reason, Reject::kOutOfRange);
  ASSERT_EQ(safety_.cause, safety_t::CAUSE_INCISION);
  run(start_pose(), 2);
  const int before = clearances_;
  // Only the incision stops: the operator's clear confirms where it is now, and is accepted.
  const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR);
  send(clear);
  EXPECT_TRUE(core_->ring()->center.isApprox(ring.center));
  EXPECT_EQ(clearances_, before + 1);  // the last joint state measured against the confirmed ring
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_EQ(safety_.clear_seq, clear.seq);
  // Bounded from the confirmed ring on: 1 mm further is followed.
  ring.center.z() += 0.001;
  EXPECT_TRUE(send(incision(ring)).ok());

  // A rejected incision onto the arm, 25 mm from a ring in use that clears it (within the cap of
  // a confirmation, max_incision_drift 30 mm): the clear confirms it, then is refused for the
  // clearance.
  const IncisionSpec on_link = ring_on_link(start_pose(), 4);
  DistanceMonitorConfig config;
  config.incision_limits.max_jump = 0.0;
  config.incision_limits.max_speed = 0.0;
  config.incision_limits.max_drift = 0.03;
  config.incision = on_link;
  config.incision->center -= 0.025 * on_link.rotation.col(0);
  make(config);
  run(start_pose(), 5);
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  EXPECT_EQ(send(incision(make_ring(on_link.center, on_link.rotation, on_link.radius, on_link.tube_radius))).reason,
            Reject::kOutOfRange);
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_TRUE(core_->ring()->center.isApprox(on_link.center));
  EXPECT_LT(clearance_.min_clearance, 0.0);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 1);
  EXPECT_TRUE(contains(safety_.reason, "incision rejected")) << safety_.reason;  // the first cause stays
}

TEST_F(MonitorCoreTest, TheToolIsInsertedOnlyWhileItsTipIsPastTheIncisionWithinTheToolsLength) {
  const InsertedPose& pose = inserted_pose();
  const auto inserted_with = [&](const Eigen::Vector3d& centre, const JointVector& q) {
    DistanceMonitorConfig config;
    config.incision = pose.ring;
    config.incision->center = centre;
    make(config);
    run(q, 2);
    return core_->tool_inserted();
  };
  const Eigen::Vector3d side = pose.axis.unitOrthogonal();
  EXPECT_TRUE(inserted_with(pose.ring.center, pose.goal));                              // 3 cm deep
  EXPECT_FALSE(inserted_with(pose.ring.center, pose.standoff));                         // 1 cm before it
  EXPECT_FALSE(inserted_with(pose.ring.center + 0.06 * side, pose.goal));               // axis outside the ring
  EXPECT_FALSE(inserted_with(pose.ring.center - 0.15 * pose.axis, pose.goal));          // behind the 12 cm tool
  EXPECT_FALSE(inserted_with(load_scenario(kScenario).incision.center, start_pose()));  // the report's start
}

// The review's walk during HOLD: the tool 3 cm deep and held still, then 125 incisions at 4 cm/s
// along the tool axis towards its tip (which would take the tool "out" if the depth were measured
// against the ring in use). Bounded by max_incision_drift from where the tool went in.
TEST_F(MonitorCoreTest, AWalkAlongTheToolAxisWhileTheToolIsInsertedStopsAtMaxIncisionDrift) {
  const InsertedPose& pose = make_inserted();
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  const double max_drift = core_->config().incision_limits.max_drift;
  const Eigen::Vector3d anchor = core_->ring()->center;
  const int accepted = walk_incision(pose.goal, pose.axis);  // the arm holds at depth
  EXPECT_LE((core_->ring()->center - anchor).norm(), max_drift + kTol);
  EXPECT_LT(accepted, 30);  // 20 mm / 0.8 mm = 25
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_INCISION);
  EXPECT_TRUE(safety_.latched);
  EXPECT_TRUE(contains(safety_.reason, "max_incision_drift")) << safety_.reason;
  // The newest rejected incision is 0.8 mm from the ring in use but beyond the drift bound: a
  // clear does not confirm it (the walk cannot go on one clear at a time).
  const Eigen::Vector3d in_use = core_->ring()->center;
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_TRUE(core_->ring()->center.isApprox(in_use));
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(core_->clears_refused(), 1);
  EXPECT_TRUE(contains(last_event(MonitorEventKind::kClearRefused), "max_incision_drift"))
      << last_event(MonitorEventKind::kClearRefused);
}

TEST_F(MonitorCoreTest, WithTheToolWithdrawnTheIncisionIsBoundedBySpeedAndJumpOnly) {
  const InsertedPose& pose = make_inserted();
  run(pose.standoff, 5);  // the tool out: 1 cm before the incision
  ASSERT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
  const Eigen::Vector3d start = core_->ring()->center;
  EXPECT_EQ(walk_incision(pose.standoff, pose.axis), 125);  // away from the tool
  EXPECT_FALSE(core_->tool_inserted());
  EXPECT_NEAR((core_->ring()->center - start).norm(), 0.1, 1e-9);
  EXPECT_NE(safety_.state, safety_t::STATE_STOP) << safety_.reason;
}

TEST_F(MonitorCoreTest, AClearConfirmsARejectedIncisionOnlyWithinMaxIncisionDriftOfTheRingInUse) {
  make();
  run(start_pose(), 5);
  const Eigen::Vector3d before = core_->ring()->center;
  const double max_drift = core_->config().incision_limits.max_drift;
  Ring ring = *core_->ring();
  ring.center.z() += 0.05;  // 5 cm at once: beyond the jump bound and beyond max_incision_drift
  EXPECT_EQ(send(incision(ring)).reason, Reject::kOutOfRange);
  run(start_pose(), 2);
  send(safety_command(safety_command_t::REQUEST_CLEAR));
  EXPECT_TRUE(core_->ring()->center.isApprox(before));
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, -1);
  EXPECT_EQ(core_->clears_refused(), 1);
  EXPECT_TRUE(contains(last_event(MonitorEventKind::kClearRefused), "max_incision_drift"))
      << last_event(MonitorEventKind::kClearRefused);
  // Within the cap (15 mm < 20 mm): the next clear confirms it.
  ring.center = before + Eigen::Vector3d(0.0, 0.0, 0.75 * max_drift);
  EXPECT_EQ(send(incision(ring)).reason, Reject::kOutOfRange);
  const safety_command_t clear = safety_command(safety_command_t::REQUEST_CLEAR);
  send(clear);
  EXPECT_TRUE(core_->ring()->center.isApprox(ring.center));
  EXPECT_EQ(safety_.clear_seq, clear.seq);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;
}

TEST_F(MonitorCoreTest, AnIncisionMovingWithinTheSpeedBoundIsFollowed) {
  make();
  run(start_pose(), 2);
  Ring ring = *core_->ring();
  const Eigen::Vector3d start = ring.center;
  for (int k = 1; k <= 200; ++k) {  // 2 s at 100 Hz, 40 mm/s along y
    run(start_pose(), 1);
    ring.center = start + Eigen::Vector3d(0.0, 0.04 * k * 0.01, 0.0);
    incision_t msg = incision(ring);
    msg.linear_velocity[1] = 0.04;
    ASSERT_TRUE(send(msg).ok()) << "step " << k;
  }
  EXPECT_NEAR((core_->ring()->center - start).norm(), 0.08, 1e-9);
  EXPECT_EQ(core_->incisions_bounded(), 0);
  EXPECT_NE(safety_.cause, safety_t::CAUSE_INCISION) << safety_.reason;
}

TEST_F(MonitorCoreTest, IncisionLimitsAreConfigurableAndAnnouncedVelocitiesBounded) {
  DistanceMonitorConfig config;
  config.incision_limits.max_jump = 0.03;
  make(config);
  run(start_pose(), 2);
  Ring ring = *core_->ring();
  ring.center.x() += 0.02;  // 20 mm at once: beyond the default 5 mm, within 30 mm
  EXPECT_TRUE(send(incision(ring)).ok());
  EXPECT_TRUE(core_->ring()->center.isApprox(ring.center));
  incision_t fast = incision(ring);
  fast.linear_velocity[0] = 0.06;  // > 0.05 m/s
  EXPECT_EQ(send(fast).reason, Reject::kOutOfRange);
  incision_t spinning = incision(ring);
  spinning.angular_velocity[2] = 1.5;  // > 1 rad/s
  EXPECT_EQ(send(spinning).reason, Reject::kOutOfRange);
  EXPECT_EQ(core_->incisions_bounded(), 2);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_INCISION);
}

TEST_F(MonitorCoreTest, AMalformedIncisionIsRejectedWithoutTouchingTheRingOrTheLatch) {
  make();
  run(start_pose(), 3);
  const Ring before = *core_->ring();
  incision_t thick = incision(before);
  thick.tube_radius = thick.radius;  // not a ring: make_ring would throw, the core must not
  EXPECT_EQ(send(thick).reason, Reject::kOutOfRange);
  incision_t flat = incision(before);
  flat.radius = 0.0;
  EXPECT_EQ(send(flat).reason, Reject::kOutOfRange);
  incision_t nan = incision(before);
  nan.centre[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(send(nan).reason, Reject::kNonFinite);
  run(start_pose(), 2);
  EXPECT_EQ(safety_.state, safety_t::STATE_OK) << safety_.reason;  // shape: not a motion
  EXPECT_EQ(core_->incisions_bounded(), 0);
  EXPECT_TRUE(core_->ring()->center.isApprox(before.center));
  // Not an order point either: a valid one stamped before the bad ones (and a day before, by its
  // sender's clock) still applies.
  incision_t earlier = incision(before);
  earlier.utime = thick.utime - 86'400'000'000;
  EXPECT_TRUE(send(earlier).ok());
}

#if TROCAR_COUNT_ALLOCATIONS
TEST_F(MonitorCoreTest, JointStatesIncisionsSafetyCommandsAndTimeoutsDoNotAllocate) {
  const InsertedPose& pose = make_inserted();
  joint_state_t msg = state(pose.goal);
  joint_state_t out = state(pose.standoff);
  JointVector q = start_pose();
  q[1] = lab_arm().joints[1].q_max + 0.01;
  joint_state_t beyond = state(q);
  incision_t ring = incision(*core_->ring());
  incision_t far = incision(*core_->ring());
  far.centre[2] += 0.05;  // rejected, and beyond what a clear confirms
  constexpr int kSteps = 50;
  std::vector<safety_command_t> commands;
  for (int k = 0; k < kSteps; ++k) {
    commands.push_back(test::safety_command(
        k % 2 == 0 ? safety_command_t::REQUEST_STOP : safety_command_t::REQUEST_CLEAR, 0, k, "allocation_test"));
  }
  // The counter itself works.
  g_allocations = 0;
  g_counting = true;
  std::string heap(64, 'x');
  g_counting = false;
  EXPECT_GT(g_allocations.load(), 0);
  g_allocations = 0;
  g_counting = true;
  int64_t seq = beyond.seq + 1;
  for (int k = 0; k < kSteps; ++k) {
    now_ += kStep;
    joint_state_t& s = (k / 10) % 2 == 0 ? msg : out;  // in and out: the drift bound set and released
    s.utime = wall();
    s.seq = seq++;
    core_->on_joint_state(s, now_, wall());
    ring.utime = wall();
    ring.seq += 1;
    core_->on_incision(ring, now_, wall());
    if (k == kSteps - 9) {  // before a clear: refused
      far.utime = wall();
      far.seq = ring.seq + 1;
      core_->on_incision(far, now_, wall());
    }
    commands[static_cast<std::size_t>(k)].utime = wall();
    core_->on_safety_command(commands[static_cast<std::size_t>(k)], now_, wall());
    core_->on_safety_command(commands[static_cast<std::size_t>(k)], now_, wall());  // a repeat
    core_->update(now_, wall());
    core_->clear_events();
  }
  now_ += 300 * kMs;  // stale: a STOP with its reason text
  core_->update(now_, wall());
  beyond.utime = wall();
  beyond.seq = seq;
  core_->on_joint_state(beyond, now_, wall());  // a joint limit on top
  core_->update(now_, wall());
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
  EXPECT_TRUE(core_->latch().latched());
  EXPECT_GT(core_->clears_refused(), 0);
}
#endif

// --- configuration --------------------------------------------------------------------------------

TEST(MonitorCoreConfig, RejectsBadValuesNamingTheFieldAndTheExpectation) {
  DistanceMonitorConfig config;
  config.clearance_warn = 0.001;  // below stop
  try {
    config.validate();
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(contains(e.what(), "distance_monitor: clearance_warn = 0.001")) << e.what();
    EXPECT_TRUE(contains(e.what(), "[0.002, 0.5] m")) << e.what();
  }
  config = DistanceMonitorConfig{};
  config.stale_timeout = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(config.validate(), ConfigError);
  config = DistanceMonitorConfig{};
  config.incision_limits.max_jump = 1.0;
  try {
    config.validate();
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(contains(e.what(), "max_incision_jump = 1")) << e.what();
  }
  config = DistanceMonitorConfig{};
  config.safety_channel.clear();
  EXPECT_THROW(config.validate(), ConfigError);
}

TEST(MonitorCoreConfig, SupervisionCannotBeConfiguredAway) {
  const auto rejected = [](const DistanceMonitorConfig& config, const std::string& field) {
    try {
      config.validate();
    } catch (const ConfigError& e) {
      EXPECT_TRUE(contains(e.what(), "distance_monitor: " + field)) << e.what();
      return true;
    }
    return false;
  };
  DistanceMonitorConfig config;
  config.clearance_stop = -0.01;  // a link 1 cm inside the ring would be no stop
  EXPECT_TRUE(rejected(config, "clearance_stop"));
  config = DistanceMonitorConfig{};
  config.stale_timeout = 5.0;  // 5 s of motion unwatched
  EXPECT_TRUE(rejected(config, "stale_timeout"));
  config = DistanceMonitorConfig{};
  config.command_stale_timeout = 5.0;
  EXPECT_TRUE(rejected(config, "command_stale_timeout"));
  config = DistanceMonitorConfig{};
  config.joint_limit_tolerance = 0.3;  // 17 deg beyond a limit
  EXPECT_TRUE(rejected(config, "joint_limit_tolerance"));
  config = DistanceMonitorConfig{};
  config.safety_rate = 1.0;  // slower than the followers' 0.5 s watch: they would see a lost monitor
  EXPECT_TRUE(rejected(config, "safety_rate"));
  config = DistanceMonitorConfig{};
  config.loop_rate = 1.0;  // a stale joint state noticed a second late
  EXPECT_TRUE(rejected(config, "loop_rate"));
  // The edges that remain allowed.
  config = DistanceMonitorConfig{};
  config.clearance_stop = 0.0;
  config.stale_timeout = 1.0;
  config.command_stale_timeout = 1.0;
  EXPECT_NO_THROW(config.validate());
}

TEST(MonitorCoreConfig, IncisionLimitDefaultsEqualTheControllers) {
  const DistanceMonitorConfig config;
  EXPECT_EQ(config.incision_limits.max_speed, 0.05);
  EXPECT_EQ(config.incision_limits.max_angular_rate, 1.0);
  EXPECT_EQ(config.incision_limits.max_jump, 5e-3);
}

}  // namespace
}  // namespace trocar
