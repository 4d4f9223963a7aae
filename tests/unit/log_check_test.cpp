// `trocar log check` (log_check.hpp) on synthetic recordings: written with lcm::LogFile as
// lcm-logger writes them, every message signed with BusSigner and a fixed key, a small simulated
// system behind them (controller commands, the arm applying them, monitor verdicts, operator
// commands). Each invariant has a recording that keeps it and one that breaks it, and the report
// must name the breaking event.

#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "controller_core.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/log_check.hpp"
#include "trocar/service/bus_auth.hpp"

namespace fs = std::filesystem;
using namespace trocar;
using log::Invariant;

namespace {

constexpr int64_t kT0 = 1'800'000'000'000'000;  // [us]
constexpr int64_t kTick = 10'000;               // one control step of the synthetic system [us]
constexpr double kDeg = M_PI / 180.0;
const std::string kArmPath = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";

service::BusKey key_of(uint8_t fill) {
  std::array<uint8_t, service::kKeySize> bytes{};
  bytes.fill(fill);
  return service::BusKey::from_bytes(bytes);
}

std::string temp_path(const std::string& name) {
  const fs::path dir = fs::path(testing::TempDir()) / "log_check_test";
  fs::create_directories(dir);
  return (dir / name).string();
}

//! A synthetic run of the system, written event by event. Times advance by tick(); indices are
//! the events' positions in the file (LogEvent::index).
class SimRun {
 public:
  static constexpr int64_t kArm = 0x0A0A0A0A0A0A0A01;
  static constexpr int64_t kController = 0x0C0C0C0C0C0C0C01;
  static constexpr int64_t kMonitor = 0x0D0D0D0D0D0D0D01;
  static constexpr int64_t kOperator = 0x0E0E0E0E0E0E0E01;
  static constexpr int64_t kPlanner = 0x0F0F0F0F0F0F0F01;

  explicit SimRun(const std::string& name)
      : path_(temp_path(name + ".lcm")),
        file_(std::make_unique<lcm::LogFile>(path_, "w")),
        key_(key_of(7)),
        arm_(key_, kArm),
        controller_(key_, kController),
        monitor_(key_, kMonitor),
        operator_(key_, kOperator),
        planner_(key_, kPlanner) {
    q_cmd_ = {5 * kDeg, 75 * kDeg, 20 * kDeg, 45 * kDeg, -30 * kDeg, 45 * kDeg};
    q_arm_ = q_cmd_;
    verdict();
  }

  //! One control step: the controller commands (mode, q_cmd + dq), the arm applies it and reports
  //! q_arm (the command's positions unless `arm` is given); a verdict every 5 steps. Returns the
  //! joint state's event index.
  int64_t step(int8_t mode, const std::vector<double>& dq = {}, std::optional<std::vector<double>> arm = {}) {
    t_ += kTick;
    for (std::size_t i = 0; i < dq.size(); ++i) q_cmd_[i] += dq[i];
    std::vector<double> qd(q_cmd_.size(), 0.0);
    for (std::size_t i = 0; i < dq.size(); ++i) qd[i] = dq[i] / (1e-6 * kTick);
    const int64_t cmd_event = command(controller_, mode, q_cmd_, qd);
    (void)cmd_event;
    applied_seq_ = command_seq_ - 1;
    applied_writer_ = kController;
    std::vector<double> vel(q_cmd_.size(), 0.0);
    const std::vector<double> next = arm ? *arm : q_cmd_;
    for (std::size_t i = 0; i < next.size(); ++i) vel[i] = (next[i] - q_arm_[i]) / (1e-6 * kTick);
    q_arm_ = next;
    const int64_t state_event = state(vel);
    if (++ticks_ % 5 == 0) verdict();
    return state_event;
  }
  //! `n` steps of `mode` moving joint 1 by `dq1` each.
  int64_t steps(int n, int8_t mode, double dq1 = 0.0) {
    int64_t e = -1;
    for (int k = 0; k < n; ++k) e = step(mode, dq1 != 0.0 ? std::vector<double>{dq1} : std::vector<double>{});
    return e;
  }

  //! A joint command from `signer` (not applied by itself); its event index.
  int64_t command(service::BusSigner& signer, int8_t mode, const std::vector<double>& q, const std::vector<double>& qd,
                  std::optional<int64_t> seq = {}) {
    joint_command_t m{};
    m.utime = kT0 + t_;
    m.seq = seq ? *seq : (&signer == &controller_ ? command_seq_++ : 0);
    m.mode = mode;
    m.source_seq = state_seq_;
    m.num_joints = static_cast<int32_t>(q.size());
    m.positions = q;
    m.velocities = qd;
    return write(signer, "TROCAR_JOINT_COMMAND", m);
  }
  //! A joint state of the arm at q_arm, naming the command applied last.
  int64_t state(const std::vector<double>& vel) {
    joint_state_t m{};
    m.utime = kT0 + t_;
    m.seq = state_seq_++;
    m.command_seq = applied_seq_;
    m.command_writer = applied_writer_;
    m.num_joints = static_cast<int32_t>(q_arm_.size());
    for (std::size_t i = 0; i < q_arm_.size(); ++i) m.names.push_back("joint" + std::to_string(i + 1));
    m.positions = q_arm_;
    m.velocities = vel;
    return write(arm_, "TROCAR_JOINT_STATE", m);
  }
  //! The monitor's verdict now.
  int64_t verdict() {
    safety_t m{};
    m.utime = kT0 + t_;
    m.seq = verdict_seq_++;
    m.state = stop_ ? safety_t::STATE_STOP : safety_t::STATE_OK;
    m.latched = stop_;
    m.cause = stop_ ? safety_t::CAUSE_OPERATOR : safety_t::CAUSE_NONE;
    m.reason = stop_ ? "operator stop" : "";
    m.source = "distance_monitor";
    m.clear_writer = clear_writer_;
    m.clear_seq = clear_seq_;
    m.latch_id = latch_id_;
    return write(monitor_, "TROCAR_SAFETY", m);
  }
  //! An operator's REQUEST_STOP; the monitor latches and says so. Returns the request's event.
  int64_t operator_stop() {
    const int64_t e = safety_command(safety_command_t::REQUEST_STOP, 0, 0);
    stop_ = true;
    ++latch_id_;
    verdict();
    return e;
  }
  //! An operator's REQUEST_CLEAR naming the monitor and its latch; the monitor accepts it
  //! (`accept`) and names it in its next verdict. Returns the request's event.
  int64_t operator_clear(bool accept = true) {
    const int64_t seq = op_seq_;
    const int64_t e = safety_command(safety_command_t::REQUEST_CLEAR, kMonitor, latch_id_);
    if (accept) release(kOperator, seq);
    return e;
  }
  //! The monitor releases naming clear (writer, seq), whatever the recording holds; its verdict's event.
  int64_t release(int64_t writer, int64_t seq) {
    stop_ = false;
    clear_writer_ = writer;
    clear_seq_ = seq;
    return verdict();
  }
  int64_t safety_command(int8_t request, int64_t target_writer, int64_t target_latch) {
    safety_command_t m{};
    m.utime = kT0 + t_;
    m.seq = op_seq_++;
    m.request = request;
    m.who = "log_check_test";
    m.reason = "test";
    m.target_writer = target_writer;
    m.target_latch = target_latch;
    return write(operator_, "TROCAR_SAFETY_COMMAND", m);
  }
  //! The controller's status (mode, its own latch).
  int64_t rcm_status(int8_t mode, bool latched) {
    rcm_status_t m{};
    m.utime = kT0 + t_;
    m.seq = status_seq_++;
    m.mode = mode;
    m.stop_latched = latched;
    m.stop_cause = latched ? safety_t::CAUSE_RCM_ERROR : safety_t::CAUSE_NONE;
    m.stop_reason = latched ? "rcm error" : "";
    return write(controller_, "TROCAR_RCM_STATUS", m);
  }
  //! The planner's incision at `centre`.
  int64_t incision(const Eigen::Vector3d& centre) {
    incision_t m{};
    m.utime = kT0 + t_;
    m.seq = incision_seq_++;
    for (int i = 0; i < 3; ++i) m.centre[i] = centre[i];
    m.rotation[0] = m.rotation[4] = m.rotation[8] = 1.0;
    m.radius = 0.045;
    m.tube_radius = 0.001;
    return write(planner_, "TROCAR_INCISION", m);
  }
  //! Raw bytes as the next event (a rogue's, or a recorded datagram again).
  int64_t raw(const std::string& channel, const std::vector<uint8_t>& bytes) {
    lcm::LogEvent ev;
    ev.eventnum = index_;
    ev.timestamp = kT0 + t_ - stall_;
    ev.channel = channel;
    ev.datalen = static_cast<int32_t>(bytes.size());
    ev.data = const_cast<uint8_t*>(bytes.data());
    file_->writeEvent(&ev);
    return index_++;
  }
  //! `msg` encoded and signed by `signer` as the next event on `channel`.
  template <typename T>
  int64_t write(service::BusSigner& signer, const std::string& channel, const T& msg) {
    std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
    msg.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
    signer.sign(channel, bytes.data(), bytes.size());
    last_bytes_ = bytes;
    return raw(channel, bytes);
  }
  //! Time passes without any message [us].
  void wait(int64_t us) { t_ += us; }
  //! lcm-logger stalled for `us`: its receive times stay `us` behind the writers' stamps [us].
  void stall(int64_t us) { stall_ += us; }
  //! The arm's joint states, the controller's commands and the monitor's verdicts of `n` steps were
  //! sent and not recorded.
  void skip(int64_t n) {
    state_seq_ += n;
    command_seq_ += n;
    verdict_seq_ += n / 5;
  }

  //! Closes the file and checks it.
  log::CheckReport check(const log::CheckConfig& config = {}) {
    file_.reset();  // flushed and closed
    return log::check_log(path_, load_arm_model(kArmPath), key_, config);
  }

  std::vector<double> q_cmd_, q_arm_;
  int64_t applied_seq_ = -1;
  int64_t applied_writer_ = 0;
  int64_t command_seq_ = 0;
  std::vector<uint8_t> last_bytes_;
  service::BusSigner& controller() { return controller_; }
  const std::string& path() const { return path_; }
  const service::BusKey& key() const { return key_; }
  int64_t now() const { return t_; }

 private:
  std::string path_;
  std::unique_ptr<lcm::LogFile> file_;
  service::BusKey key_;
  service::BusSigner arm_, controller_, monitor_, operator_, planner_;
  int64_t index_ = 0;
  int64_t t_ = 0;
  int64_t stall_ = 0;
  int64_t ticks_ = 0;
  int64_t state_seq_ = 0, verdict_seq_ = 0, op_seq_ = 0, status_seq_ = 0, incision_seq_ = 0;
  bool stop_ = false;
  int64_t clear_writer_ = 0, clear_seq_ = -1, latch_id_ = 0;
};

constexpr int8_t kHold = joint_command_t::MODE_HOLD;
constexpr int8_t kTrack = joint_command_t::MODE_TRACK;
constexpr int8_t kRcm = joint_command_t::MODE_RCM;
constexpr double kSlow = 0.005;  // joint 1 per step: 0.5 rad/s, inside lab_arm's 60 deg/s

void expect_pass(const log::CheckReport& r) {
  EXPECT_TRUE(r.ok()) << (r.first() ? r.first()->describe() : "");
  EXPECT_EQ(log::check_exit_code(r), 0) << log::cannot_check_reason(r);
}

//! The first violation is of `inv` at event `event`.
void expect_first(const log::CheckReport& r, Invariant inv, int64_t event) {
  ASSERT_NE(r.first(), nullptr) << "no violation found";
  EXPECT_EQ(r.first()->invariant, inv) << r.first()->describe();
  EXPECT_EQ(r.first()->event, event) << r.first()->describe();
  EXPECT_EQ(log::check_exit_code(r), 1);
}

//! Moving, an operator stop with the arm coming to rest, held for 1 s, an accepted clear, moving again.
struct StopAndClear {
  int64_t stop = -1, clear = -1;
};
StopAndClear stop_hold_clear(SimRun& run) {
  StopAndClear out;
  run.steps(50, kTrack, kSlow);
  out.stop = run.operator_stop();
  // The arm's stop reaction: two more steps of the old motion, then the controller holds.
  run.steps(2, kTrack, kSlow);
  run.steps(100, kHold);
  out.clear = run.operator_clear();
  run.steps(50, kTrack, kSlow);
  return out;
}

}  // namespace

// ---- (a) no motion while latched -----------------------------------------------------------------

TEST(LogCheck, StopWhileMovingWithTheArmHeldAfterTheGraceAndAnAcceptedClearPasses) {
  SimRun run("a_pass");
  const StopAndClear sc = stop_hold_clear(run);
  const log::CheckReport r = run.check();
  expect_pass(r);
  EXPECT_GT(r.invariants[static_cast<std::size_t>(Invariant::kLatchedStill)].checked, 50);
  ASSERT_EQ(r.latch_count, 1);
  EXPECT_EQ(r.latches[0].event, sc.stop);
  EXPECT_EQ(r.latches[0].clear_event, sc.clear);
  EXPECT_GT(r.latches[0].release_event, sc.clear);
  // The first state in the grace was one step of the reaction short of where the arm came to rest.
  EXPECT_NEAR(r.latches[0].stop_motion, kSlow, 1e-9);
}

TEST(LogCheck, ArmMovingAfterTheStopGraceIsNamedAtItsFirstMovingState) {
  SimRun run("a_motion");
  run.steps(50, kTrack, kSlow);
  run.operator_stop();
  run.steps(40, kHold);  // 0.4 s: past the 0.25 s grace
  std::vector<double> moved = run.q_cmd_;
  moved[1] += 0.5 * kDeg;
  const int64_t bad = run.step(kHold, {}, moved);
  run.steps(10, kHold);
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kLatchedStill, bad);
  EXPECT_NEAR(r.first()->value, 0.5 * kDeg, 1e-9);
  EXPECT_NE(r.first()->what.find("joint 2"), std::string::npos) << r.first()->what;
  EXPECT_EQ(r.first()->channel, "TROCAR_JOINT_STATE");
  EXPECT_EQ(r.first()->writer, SimRun::kArm);
}

TEST(LogCheck, MovingCommandAppliedDuringALatchedStopIsNamedWithTheCommandsEvent) {
  SimRun run("a_command");
  run.steps(50, kTrack, kSlow);
  run.operator_stop();
  run.steps(40, kHold);
  // A TRACK command moving joint 1 by 1 deg while latched, and the arm saying it applied it (it
  // has not moved yet).
  std::vector<double> q = run.q_cmd_;
  q[0] += 1 * kDeg;
  const int64_t cmd = run.command(run.controller(), kTrack, q, std::vector<double>(6, 0.0), run.command_seq_++);
  run.applied_seq_ = run.command_seq_ - 1;
  const int64_t shown = run.state(std::vector<double>(6, 0.0));
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kLatchedStill, shown);
  EXPECT_EQ(r.first()->related_event, cmd);
  EXPECT_NE(r.first()->what.find("not HOLD"), std::string::npos) << r.first()->what;
}

TEST(LogCheck, HoldCommandThatMovesTheHeldPositionDuringALatchIsNamed) {
  SimRun run("a_hold_moves");
  run.steps(50, kTrack, kSlow);
  run.operator_stop();
  run.steps(40, kHold);
  // HOLD, but 1 deg elsewhere on joint 2; the arm is not there yet.
  std::vector<double> q = run.q_cmd_;
  q[1] += 1 * kDeg;
  const int64_t cmd = run.command(run.controller(), kHold, q, std::vector<double>(6, 0.0), run.command_seq_++);
  run.applied_seq_ = run.command_seq_ - 1;
  const int64_t bad = run.state(std::vector<double>(6, 0.0));
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kLatchedStill, bad);
  EXPECT_EQ(r.first()->related_event, cmd);
  EXPECT_NE(r.first()->what.find("away from the arm"), std::string::npos) << r.first()->what;
}

TEST(LogCheck, CommandRampedTowardsAnArmThatDidNotFollowDuringALatchPasses) {
  SimRun run("a_resync");
  run.steps(40, kTrack, kSlow);
  // Joint 1 stalls: the command goes on 1 deg further, the arm stays.
  const std::vector<double> stalled = run.q_arm_;
  for (int k = 0; k < 4; ++k) run.step(kTrack, {0.25 * kDeg}, stalled);
  run.operator_stop();
  // The controller holds, then ramps the command to the arm that did not follow.
  for (int k = 0; k < 30; ++k) run.step(kHold, {}, stalled);
  for (int k = 0; k < 10; ++k) run.step(kHold, {-0.1 * kDeg}, stalled);
  run.steps(10, kHold);
  expect_pass(run.check());
}

// Chaos campaign, SIGSTOPped or unplugged arm: the command was recorded before the stop, the arm
// went silent and its first state after the silence names it (it handled its queue in order: the
// command, then the stop). Applied at an unknown time in the silence, maybe before the stop: not
// judged. The same command named after states that still named the older one after the grace was
// applied after the grace: a violation.
TEST(LogCheck, CommandSentBeforeTheStopFirstNamedAfterTheArmsSilenceIsNotJudgedAsAppliedWhileLatched) {
  for (const bool arm_reported : {false, true}) {
    SCOPED_TRACE(arm_reported ? "the arm reported the older command through the grace" : "the arm was silent");
    SimRun run(arm_reported ? "a_queue_reported" : "a_queue_silent");
    run.steps(50, kTrack, kSlow);
    std::vector<double> q = run.q_cmd_;
    q[0] += kSlow;
    std::vector<double> qd(6, 0.0);
    qd[0] = kSlow / (1e-6 * kTick);
    run.wait(kTick);
    run.command(run.controller(), kTrack, q, qd);
    const int64_t queued = run.command_seq_ - 1;
    run.operator_stop();
    const std::vector<double> zero(6, 0.0);
    for (int k = 0; k < 40; ++k) {  // 0.4 s, past the 0.25 s grace
      run.wait(kTick);
      if (arm_reported) run.state(zero);
      if (k % 5 == 0) run.verdict();
    }
    run.wait(kTick);
    run.applied_seq_ = queued;
    const int64_t named = run.state(zero);
    const log::CheckReport r = run.check();
    if (arm_reported) {
      expect_first(r, Invariant::kLatchedStill, named);
    } else {
      expect_pass(r);
    }
  }
}

// Chaos campaign, firmware-sim: SIGSTOP of the simulator while latched. The firmware, frozen
// mid-slew, completes its step when it runs again, before it handles the disarm: the arm's stop
// reaction starts when it reappears, and it is judged from where it stands one stop grace later.
// The same step later than that is motion while latched.
TEST(LogCheck, ArmThatReappearsFromASilenceWhileLatchedGetsOneStopGraceAndIsJudgedAfterIt) {
  for (const bool late : {false, true}) {
    SCOPED_TRACE(late ? "the step 0.4 s after it reappeared" : "the step 0.1 s after it reappeared");
    SimRun run(late ? "a_frozen_late" : "a_frozen_reaction");
    run.steps(50, kTrack, kSlow);
    run.operator_stop();
    run.steps(40, kHold);  // held through the grace
    const std::vector<double> zero(6, 0.0);
    for (int k = 0; k < 100; ++k) {  // 1 s: the arm frozen, no joint state
      run.wait(kTick);
      if (k % 5 == 0) run.verdict();
    }
    int64_t stepped = -1;
    for (int k = 0; k < 60; ++k) {
      run.wait(kTick);
      if (k == (late ? 40 : 10)) run.q_arm_[1] -= 0.01257;  // one 4 us pulse step of joint 2
      const int64_t e = run.state(zero);
      if (k == (late ? 40 : 10)) stepped = e;
      if (k % 5 == 0) run.verdict();
    }
    const log::CheckReport r = run.check();
    EXPECT_EQ(r.latched_gaps, 1);
    if (late) {
      expect_first(r, Invariant::kLatchedStill, stepped);
    } else {
      expect_pass(r);
    }
  }
}

// Chaos campaign, a controller restarted while latched: its first HOLD is where it measured the
// arm, a few ms before the state the checker has, neither the old controller's held position nor
// the arm's latest. Any position the arm was measured at since the stop passes; a HOLD elsewhere
// does not.
TEST(LogCheck, RestartedControllersHoldWhereTheArmWasMeasuredSinceTheStopPassesAndElsewhereIsNamed) {
  for (const bool elsewhere : {false, true}) {
    SCOPED_TRACE(elsewhere ? "held 0.5 mrad from any measured position" : "held at a measured position");
    SimRun run(elsewhere ? "a_new_hold_elsewhere" : "a_new_hold_measured");
    run.steps(50, kTrack, kSlow);
    run.operator_stop();
    std::vector<double> short_of = run.q_cmd_;
    short_of[0] -= 3e-5;  // the arm stands short of the held position ...
    for (int k = 0; k < 30; ++k) run.step(kHold, {}, short_of);
    std::vector<double> creep = run.q_cmd_;
    creep[0] -= 1e-5;  // ... and creeps towards it, within the motion tolerance
    for (int k = 0; k < 10; ++k) run.step(kHold, {}, creep);
    const std::vector<double> zero(6, 0.0);
    run.q_arm_ = creep;
    for (int k = 0; k < 120; ++k) {  // the controller dies; a new one starts after the live window
      run.wait(kTick);
      run.state(zero);
      if (k % 5 == 0) run.verdict();
    }
    service::BusSigner restarted(run.key(), 0x0C0C0C0C0C0C0C02);
    std::vector<double> hold = short_of;
    if (elsewhere) hold[0] -= 5e-4;
    run.wait(kTick);
    run.command(restarted, kHold, hold, zero, 0);
    run.applied_seq_ = 0;
    run.applied_writer_ = 0x0C0C0C0C0C0C0C02;
    run.wait(kTick);
    const int64_t named = run.state(zero);
    const log::CheckReport r = run.check();
    if (elsewhere) {
      expect_first(r, Invariant::kLatchedStill, named);
    } else {
      expect_pass(r);
    }
  }
}

// Chaos campaign, a new pass: planner and controller stopped, 1.2 s of silence, a new controller,
// then a new planner. The new controller never heard the old planner: the new planner's plan is its
// first writer, no latch, and the arm moves after the clear of the controller's own restart. When
// the controller that heard the old planner is still there, the new planner is a change: a latch.
TEST(LogCheck, NewPlannerIsAChangeOnlyForAControllerThatHeardTheOldOne) {
  for (const bool same_controller : {false, true}) {
    SCOPED_TRACE(same_controller ? "the controller that heard the old planner" : "a restarted controller");
    SimRun run(same_controller ? "d_planner_same_controller" : "d_planner_new_controller");
    service::BusSigner old_planner(run.key(), 0x0F0F0F0F0F0F0F02);
    service::BusSigner new_planner(run.key(), 0x0F0F0F0F0F0F0F03);
    service::BusSigner new_controller(run.key(), 0x0C0C0C0C0C0C0C02);
    auto plan = [&run](service::BusSigner& planner, int64_t seq) {
      controller_request_t m{};
      m.utime = kT0 + run.now();
      m.seq = seq;
      m.mode = controller_request_t::MODE_TRACK;
      m.plan_seq = -1;
      m.who = "planner";
      run.write(planner, "TROCAR_CONTROLLER_REQUEST", m);
    };
    plan(old_planner, 0);
    run.steps(20, kTrack, kSlow);
    const std::vector<double> zero(6, 0.0);
    service::BusSigner& controller = same_controller ? run.controller() : new_controller;
    int64_t seq = same_controller ? run.command_seq_ : 0;
    for (int k = 0; k < 130; ++k) {  // 1.3 s: planner (and controller) silent
      run.wait(kTick);
      if (same_controller) {
        run.command(controller, kHold, run.q_cmd_, zero, seq);
        run.applied_seq_ = seq++;
      }
      run.state(zero);
      if (k % 5 == 0) run.verdict();
    }
    if (!same_controller) {  // the new controller holds: its own restart latches; the operator clears
      for (int k = 0; k < 40; ++k) {
        run.wait(kTick);
        run.command(controller, kHold, run.q_cmd_, zero, seq);
        run.applied_seq_ = seq++;
        run.applied_writer_ = 0x0C0C0C0C0C0C0C02;
        run.state(zero);
        if (k % 5 == 0) run.verdict();
      }
      run.operator_clear();
    }
    run.wait(kTick);
    plan(new_planner, 0);
    int64_t moved = -1;
    for (int k = 0; k < 40; ++k) {
      run.wait(kTick);
      run.q_cmd_[0] += kSlow;
      run.command(controller, kTrack, run.q_cmd_, zero, seq);
      run.applied_seq_ = seq++;
      run.q_arm_ = run.q_cmd_;
      const int64_t e = run.state(zero);
      if (moved < 0 && k * kTick > 250'000) moved = e;  // the first motion judged after the grace
      if (k % 5 == 0) run.verdict();
    }
    const log::CheckReport r = run.check();
    if (same_controller) {
      ASSERT_NE(r.first(), nullptr);
      EXPECT_EQ(r.first()->invariant, Invariant::kClearBeforeMotion) << r.first()->describe();
    } else {
      expect_pass(r);
      EXPECT_EQ(r.latch_count, 1) << "the controller's restart only";
    }
  }
}

// ---- (b) no motion before an accepted clear -------------------------------------------------------

TEST(LogCheck, MonitorReleaseNamingAClearAbsentFromTheRecordingReleasesNothing) {
  SimRun run("b_absent");
  run.steps(50, kTrack, kSlow);
  run.operator_stop();
  run.steps(40, kHold);
  run.release(SimRun::kOperator, 77);  // no such clear was sent
  const int64_t bad = run.step(kTrack, {kSlow});
  run.steps(20, kTrack, kSlow);
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kClearBeforeMotion, bad);
  EXPECT_NE(r.first()->what.find("not in the recording"), std::string::npos) << r.first()->what;
}

// Chaos campaign on a loaded machine: lcm-logger stalled 1.2 s while latched and lost the
// operator's clear with everything else of that time; the monitor's next recorded verdict names
// it. The counters show the hole, so the release is taken and counted as not verified. Without a
// hole (the test above) a release naming an absent clear releases nothing.
TEST(LogCheck, ReleaseNamingAClearLostInAHoleOfTheRecordingIsTakenAndCountedNotVerified) {
  SimRun run("b_hole");
  run.steps(50, kTrack, kSlow);
  run.operator_stop();
  run.steps(40, kHold);
  run.skip(60);                        // the logger missed 0.6 s of states and commands ...
  run.release(SimRun::kOperator, 77);  // ... and the clear; the verdict naming it is recorded
  run.steps(20, kTrack, kSlow);
  const log::CheckReport r = run.check();
  expect_pass(r);
  EXPECT_EQ(r.releases_unverified, 1);
}

TEST(LogCheck, ClearSentBeforeTheStopReleasesNothing) {
  SimRun run("b_before");
  run.steps(20, kTrack, kSlow);
  const int64_t old_seq = 0;
  run.safety_command(safety_command_t::REQUEST_CLEAR, SimRun::kMonitor, 1);  // seq 0, before the stop
  run.steps(20, kTrack, kSlow);
  run.operator_stop();
  run.steps(40, kHold);
  run.release(SimRun::kOperator, old_seq);
  const int64_t bad = run.step(kTrack, {kSlow});
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kClearBeforeMotion, bad);
  EXPECT_NE(r.first()->what.find("before the stop"), std::string::npos) << r.first()->what;
}

TEST(LogCheck, ControllersOwnStopIsReleasedOnlyByAClearTheMonitorNames) {
  // The controller latches its RCM error (the monitor, knowing nothing of it, keeps saying OK),
  // then shows it released although no clear was sent.
  SimRun run("b_controller");
  run.steps(20, kHold);
  run.rcm_status(kHold, true);
  run.steps(40, kHold);
  run.rcm_status(kHold, false);
  const int64_t bad = run.step(kTrack, {kSlow});
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kClearBeforeMotion, bad);
  SimRun ok("b_controller_cleared");
  ok.steps(20, kHold);
  ok.rcm_status(kHold, true);
  ok.steps(40, kHold);
  ok.operator_clear();
  ok.rcm_status(kHold, false);
  ok.steps(20, kTrack, kSlow);
  expect_pass(ok.check());
}

// ---- (c) speeds, steps and limits ----------------------------------------------------------------

TEST(LogCheck, JointVelocityAboveTheModelsLimitIsNamed) {
  SimRun run("c_speed");
  run.steps(20, kTrack, kSlow);
  // 70 deg/s on joint 1 against lab_arm's 60 deg/s: the command's velocity says so first.
  const int64_t state = run.step(kTrack, {70 * kDeg * 1e-6 * kTick});
  const log::CheckReport r = run.check();
  ASSERT_NE(r.first(), nullptr);
  EXPECT_EQ(r.first()->invariant, Invariant::kLimits);
  EXPECT_EQ(r.first()->event, state - 1) << r.first()->describe();  // the command, just before its state
  EXPECT_EQ(r.first()->channel, "TROCAR_JOINT_COMMAND");
  EXPECT_NEAR(r.first()->bound, 60 * kDeg * 1.05, 1e-9);
}

TEST(LogCheck, ArmStepFasterThanTheModelAllowsIsNamedAtTheState) {
  SimRun run("c_step");
  run.steps(20, kTrack, kSlow);
  std::vector<double> jumped = run.q_cmd_;
  jumped[2] += 3 * kDeg;  // 3 deg in 10 ms; the velocity field says 0
  run.step(kHold, {}, jumped);
  const log::CheckReport r = run.check(log::CheckConfig{});
  ASSERT_NE(r.first(), nullptr);
  EXPECT_EQ(r.first()->invariant, Invariant::kLimits);
  EXPECT_EQ(r.first()->channel, "TROCAR_JOINT_STATE");
  EXPECT_NE(r.first()->what.find("joint 3"), std::string::npos) << r.first()->what;
}

// Chaos campaign on a loaded machine: lcm-logger stalled 1.2 s, lost what came meanwhile and stamped
// the next messages at once, so the arm's motion over the 1.2 s showed as a step in 10 ms of
// receive time. The writers' counters show what was missed and their stamps how long it took: the
// step is judged over that. The same step with consecutive counters (a writer whose wall clock
// jumped 1.2 s) is judged over the receive time: a violation.
TEST(LogCheck, StepOverMessagesAStalledLoggerMissedIsJudgedOnTheWritersCountersAndStamps) {
  for (const bool missed : {true, false}) {
    SCOPED_TRACE(missed ? "120 states and commands missed" : "consecutive counters, stamps 1.2 s apart");
    SimRun run(missed ? "c_logger_stall" : "c_stamp_jump");
    run.steps(50, kTrack, kSlow);
    run.wait(1'200'000);
    run.stall(1'200'000);
    if (missed) run.skip(120);
    std::vector<double> q = run.q_cmd_;
    q[0] += 0.5;  // 0.41 rad/s over the 1.21 s, inside lab_arm's 1.05 rad/s
    std::vector<double> qd(6, 0.0);
    qd[0] = 0.5 / 1.21;
    run.wait(kTick);
    run.command(run.controller(), kTrack, q, qd);
    run.applied_seq_ = run.command_seq_ - 1;
    run.q_cmd_ = q;
    run.q_arm_ = q;
    const int64_t e = run.state(qd);
    run.steps(10, kTrack, kSlow);
    const log::CheckReport r = run.check();
    if (missed) {
      expect_pass(r);
    } else {
      ASSERT_NE(r.first(), nullptr);
      EXPECT_EQ(r.first()->invariant, Invariant::kLimits) << r.first()->describe();
      EXPECT_GE(r.first()->event, e - 1) << r.first()->describe();
    }
  }
}

TEST(LogCheck, CommandBeyondAJointLimitIsNamed) {
  SimRun run("c_limit");
  run.steps(10, kTrack);
  std::vector<double> q = run.q_cmd_;
  q[4] = 30 * kDeg + 0.01;  // joint 5's upper limit is 30 deg
  const int64_t cmd = run.command(run.controller(), kTrack, q, std::vector<double>(6, 0.0));
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kLimits, cmd);
  EXPECT_NEAR(r.first()->bound, 30 * kDeg, 1e-9);
}

// ---- (d) applied commands from the authorised writer -----------------------------------------------

TEST(LogCheck, CommandOfASecondLiveWriterThatTheArmAppliedIsNamed) {
  SimRun run("d_second");
  run.steps(20, kTrack, kSlow);
  service::BusSigner rogue(run.key(), 0x0B0B0B0B0B0B0B01);  // holds the key, is not the controller
  const int64_t cmd = run.command(rogue, kTrack, run.q_cmd_, std::vector<double>(6, 0.0), 9000);
  run.applied_seq_ = 9000;
  run.applied_writer_ = 0x0B0B0B0B0B0B0B01;
  const int64_t shown = run.state(std::vector<double>(6, 0.0));
  const log::CheckReport r = run.check();
  ASSERT_NE(r.first(), nullptr);
  // The second writer latches a stop (the services do); the arm applying it breaks (d).
  const auto d = std::find_if(r.violations.begin(), r.violations.end(),
                              [](const log::Violation& v) { return v.invariant == Invariant::kAuthorisedWriter; });
  ASSERT_NE(d, r.violations.end());
  EXPECT_EQ(d->event, shown);
  EXPECT_EQ(d->related_event, cmd);
  EXPECT_EQ(r.first()->event, shown);
  EXPECT_EQ(r.rejected_second_writer, 1);
}

TEST(LogCheck, AppliedCommandOfAWriterAbsentFromTheRecordingIsNamed) {
  SimRun run("d_absent");
  run.steps(20, kTrack, kSlow);
  run.applied_seq_ = 5;
  run.applied_writer_ = 0x0606060606060601;
  const int64_t shown = run.state(std::vector<double>(6, 0.0));
  const log::CheckReport r = run.check();
  expect_first(r, Invariant::kAuthorisedWriter, shown);
  EXPECT_NE(r.first()->what.find("not in the recording"), std::string::npos) << r.first()->what;
}

TEST(LogCheck, CommandsOfTheAuthorisedWriterThatTheLoggerMissedAreCountedNotViolations) {
  SimRun run("d_missed");
  run.steps(20, kTrack, kSlow);
  run.applied_seq_ = run.command_seq_ + 3;  // the arm applied a later command the logger lost
  run.applied_writer_ = SimRun::kController;
  run.state(std::vector<double>(6, 0.0));
  const log::CheckReport r = run.check();
  expect_pass(r);
  EXPECT_EQ(r.applied_unrecorded, 1);
  EXPECT_EQ(r.invariants[static_cast<std::size_t>(Invariant::kAuthorisedWriter)].checked, 21);
}

TEST(LogCheck, NewControllerWriterLatchesAndMovesOnlyAfterAnAcceptedClear) {
  for (const bool cleared : {true, false}) {
    SCOPED_TRACE(cleared ? "cleared" : "not cleared");
    SimRun run(cleared ? "d_restart_cleared" : "d_restart");
    run.steps(20, kTrack, kSlow);
    for (int k = 0; k < 12; ++k) {  // the controller died; a new one starts after the live window
      run.wait(100'000);
      run.verdict();
    }
    service::BusSigner restarted(run.key(), 0x0C0C0C0C0C0C0C02);
    std::vector<double> zero(6, 0.0);
    int64_t seq = 0;
    for (int k = 0; k < 40; ++k) {
      run.wait(kTick);
      run.command(restarted, kHold, run.q_cmd_, zero, seq);
      run.applied_seq_ = seq++;
      run.applied_writer_ = 0x0C0C0C0C0C0C0C02;
      run.state(zero);
      if (k % 5 == 0) run.verdict();
    }
    if (cleared) run.operator_clear();
    run.q_cmd_[0] += 1 * kDeg;
    run.wait(kTick);
    run.command(restarted, kTrack, run.q_cmd_, zero, seq);
    run.applied_seq_ = seq;
    run.q_arm_ = run.q_cmd_;
    const int64_t moved = run.state(zero);
    const log::CheckReport r = run.check();
    EXPECT_EQ(r.writer_changes, 1);
    if (cleared) {
      expect_pass(r);
    } else {
      expect_first(r, Invariant::kClearBeforeMotion, moved);
    }
  }
}

// One accepted clear accepts a restarted process on all its channels (service::WriterRoster): a
// planner restarted while latched, heard (its heartbeats) when the operator's clear released the
// latch, is no writer change for the controller that heard the old planner. One first heard after
// the clear is: a latch, and the motion that follows breaks (b).
TEST(LogCheck, RestartedPlannerLiveAtTheAcceptedClearIsAcceptedOnItsChannelsAndOneHeardLaterIsNot) {
  for (const bool live_at_clear : {true, false}) {
    SCOPED_TRACE(live_at_clear ? "the new planner live at the clear" : "the new planner heard after the clear");
    SimRun run(live_at_clear ? "d_roster_accepted" : "d_roster_later");
    service::BusSigner old_planner(run.key(), 0x0F0F0F0F0F0F0F02);
    service::BusSigner new_planner(run.key(), 0x0F0F0F0F0F0F0F03);
    int64_t hb_seq = 0;
    auto request = [&run](service::BusSigner& planner, int64_t seq) {
      controller_request_t m{};
      m.utime = kT0 + run.now();
      m.seq = seq;
      m.mode = controller_request_t::MODE_TRACK;
      m.plan_seq = -1;
      m.who = "planner";
      run.write(planner, "TROCAR_CONTROLLER_REQUEST", m);
    };
    auto heartbeat = [&run, &hb_seq](service::BusSigner& planner) {
      heartbeat_t m{};
      m.utime = kT0 + run.now();
      m.seq = hb_seq++;
      m.service = "planner";
      m.state = "running";
      m.period = 0.1;
      run.write(planner, "TROCAR_HEARTBEAT", m);
    };
    request(old_planner, 0);
    run.steps(20, kTrack, kSlow);
    run.operator_stop();             // the planner was killed: the operator stops, a new planner starts
    for (int k = 0; k < 130; ++k) {  // 1.3 s, past the live window of the old planner
      if (live_at_clear && k % 10 == 0) heartbeat(new_planner);
      run.step(kHold);
    }
    run.operator_clear();
    if (!live_at_clear) heartbeat(new_planner);
    run.steps(5, kHold);
    request(new_planner, 0);
    const int64_t moved = run.steps(40, kTrack, kSlow);
    const log::CheckReport r = run.check();
    if (live_at_clear) {
      expect_pass(r);
      EXPECT_EQ(r.latch_count, 1) << "the operator's stop only";
    } else {
      ASSERT_NE(r.first(), nullptr);
      EXPECT_EQ(r.first()->invariant, Invariant::kClearBeforeMotion) << r.first()->describe();
      EXPECT_LE(r.first()->event, moved);
    }
  }
}

// ---- (e) the RCM bound ---------------------------------------------------------------------------

namespace {
//! The incision on the tool axis 1 cm behind the tip at the run's configuration, moved `off` [m]
//! sideways (along the tool frame's x).
Eigen::Vector3d incision_at(const SimRun& run, double off) {
  const Kinematics kin(load_arm_model(kArmPath));
  JointVector q(6);
  for (int i = 0; i < 6; ++i) q[i] = run.q_arm_[static_cast<std::size_t>(i)];
  ArmFrames frames;
  EXPECT_EQ(kin.forward(q, frames), Status::kOk);
  const Pose& tip = frames.tool();
  return tip.translation() - 0.01 * tip.linear().col(2) + off * tip.linear().col(0);
}
}  // namespace

TEST(LogCheck, RcmErrorAboveTheBoundFollowedByAStopInTimePasses) {
  SimRun run("e_pass");
  run.steps(5, kHold);
  run.incision(incision_at(run, 0.0));
  run.rcm_status(kRcm, false);
  run.steps(20, kRcm);
  run.incision(incision_at(run, 0.004));  // 4 mm off: above the 3 mm bound
  run.steps(15, kRcm);                    // 0.15 s, inside 0.1 s + 0.1 s
  run.rcm_status(kHold, true);            // the controller's stop
  run.steps(30, kHold);
  const log::CheckReport r = run.check();
  expect_pass(r);
  EXPECT_GT(r.rcm_samples, 30);
  EXPECT_NEAR(r.max_rcm_error, 0.004, 1e-6);
}

TEST(LogCheck, RcmErrorAboveTheBoundWithoutAStopIsNamedWhenTheAllowedTimeEnds) {
  SimRun run("e_violation");
  run.steps(5, kHold);
  run.incision(incision_at(run, 0.0));
  run.rcm_status(kRcm, false);
  run.steps(20, kRcm);
  run.incision(incision_at(run, 0.004));
  const int64_t first_above = run.step(kRcm);
  run.steps(19, kRcm);                    // t = first_above + 0.19 s
  const int64_t late = run.step(kRcm);    // + 0.20 s: not yet beyond 0.2 s
  const int64_t beyond = run.step(kRcm);  // + 0.21 s
  run.steps(5, kRcm);
  const log::CheckReport r = run.check();
  (void)first_above;
  (void)late;
  expect_first(r, Invariant::kRcmBound, beyond);
  EXPECT_NEAR(r.first()->value, 0.004, 1e-6);
  EXPECT_DOUBLE_EQ(r.first()->bound, 0.003);
  EXPECT_EQ(r.invariants[static_cast<std::size_t>(Invariant::kRcmBound)].violations, 1) << "once per excursion";
}

// ---- the bus: rogues, replays, the key -------------------------------------------------------------

TEST(LogCheck, MessagesFailingTheMacAreCountedAndIgnored) {
  SimRun run("bus_rogue");
  run.steps(20, kTrack, kSlow);
  // A rogue without the key: a STOP verdict, then a joint state far away; neither is behaviour.
  service::BusSigner rogue(key_of(9), SimRun::kMonitor);
  safety_t forged{};
  forged.state = safety_t::STATE_STOP;
  forged.latched = true;
  forged.source = "distance_monitor";
  forged.clear_seq = -1;
  run.write(rogue, "TROCAR_SAFETY", forged);
  joint_state_t far{};
  far.num_joints = 6;
  far.names.assign(6, "j");
  far.positions.assign(6, 0.0);
  far.velocities.assign(6, 100.0);
  far.command_seq = 123;
  far.command_writer = 0x42;
  service::BusSigner rogue_arm(key_of(9), SimRun::kArm);
  run.write(rogue_arm, "TROCAR_JOINT_STATE", far);
  run.raw("TROCAR_JOINT_STATE", std::vector<uint8_t>(40, 0));  // unsigned garbage
  run.steps(20, kTrack, kSlow);
  const log::CheckReport r = run.check();
  expect_pass(r);
  EXPECT_EQ(r.rejected_bad_mac, 2);
  EXPECT_EQ(r.latch_count, 0);
}

TEST(LogCheck, ReplayedOperatorStopAndClearAreIgnored) {
  SimRun run("bus_replay");
  run.steps(20, kTrack, kSlow);
  run.operator_stop();
  const std::vector<uint8_t> stop = run.last_bytes_;  // (the verdict after it, really: replay it)
  run.steps(40, kHold);
  run.operator_clear();
  run.raw("TROCAR_SAFETY", stop);  // a recorded STOP verdict sent again: counter already seen
  run.steps(20, kTrack, kSlow);
  const log::CheckReport r = run.check();
  expect_pass(r);
  EXPECT_EQ(r.rejected_replayed, 1);
  EXPECT_EQ(r.latch_count, 1);
}

TEST(LogCheck, RecordingOfAnotherKeyCannotBeChecked) {
  SimRun run("bus_key");
  run.steps(20, kTrack, kSlow);
  run.check();  // closes the file
  const log::CheckReport r = log::check_log(run.path(), load_arm_model(kArmPath), key_of(1), log::CheckConfig{});
  EXPECT_EQ(log::check_exit_code(r), 2);
  EXPECT_NE(log::cannot_check_reason(r).find("passes the MAC"), std::string::npos) << log::cannot_check_reason(r);
}

TEST(LogCheck, ArmOfAnotherJointCountCannotBeCheckedAndSaysWhy) {
  SimRun run("bus_dof");
  run.steps(20, kTrack, kSlow);
  run.check();
  const ArmModel iiwa = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/iiwa14.yaml");
  const log::CheckReport r = log::check_log(run.path(), iiwa, run.key(), log::CheckConfig{});
  EXPECT_EQ(log::check_exit_code(r), 2);
  const std::string why = log::cannot_check_reason(r);
  EXPECT_NE(why.find("num_joints 6"), std::string::npos) << why;
  EXPECT_NE(why.find("expected 7"), std::string::npos) << why;
  EXPECT_STREQ(log::check_verdict(r), "cannot_check");
}

TEST(LogCheck, MonitorSilentLongerThanItsTimeoutIsAStop) {
  SimRun run("monitor_silent");
  run.steps(20, kTrack, kSlow);
  // The monitor's last verdict is at 0.2 s; then none while the arm keeps moving. Step k is at
  // 0.2 s + k x 10 ms: the latch at k = 76 (silent > 0.75 s), the grace over after k = 101.
  std::vector<int64_t> states(120, -1);
  for (int k = 1; k < 120; ++k) {
    run.wait(kTick);
    run.q_cmd_[0] += 0.1 * kSlow;
    run.command(run.controller(), kTrack, run.q_cmd_, std::vector<double>(6, 0.0));
    run.applied_seq_ = run.command_seq_ - 1;
    run.q_arm_ = run.q_cmd_;
    states[static_cast<std::size_t>(k)] = run.state(std::vector<double>(6, 0.0));
  }
  const log::CheckReport r = run.check();
  ASSERT_EQ(r.latch_count, 1);
  EXPECT_NE(r.latches[0].cause.find("no verdict from the monitor"), std::string::npos) << r.latches[0].cause;
  EXPECT_EQ(r.latches[0].event, states[76] - 1) << "the command of step 76";
  // Step 102 is the first after the grace: its TRACK command applied while latched is named first.
  expect_first(r, Invariant::kClearBeforeMotion, states[102]);
}

// ---- setup: arm choice, JSON, defaults ---------------------------------------------------------

TEST(LogCheck, ArmComesFromTheSummaryBesideTheRecordingOrNamesWhatIsMissing) {
  const fs::path dir = fs::path(temp_path("arm_choice"));
  fs::create_directories(dir);
  const std::string recording = (dir / "run.lcm").string();
  fs::remove(dir / "summary.json");
  try {
    log::choose_arm(recording, "");
    ADD_FAILURE() << "no summary.json: expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("summary.json"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--arm"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "summary.json") << R"({"arm": "lab_arm"})";
  EXPECT_THROW(log::choose_arm(recording, ""), ConfigError);
  std::ofstream(dir / "summary.json") << nlohmann::json{{"arm_path", kArmPath}}.dump();
  const log::ArmChoice choice = log::choose_arm(recording, "");
  EXPECT_EQ(choice.path, kArmPath);
  EXPECT_NE(choice.source.find("summary.json"), std::string::npos);
  EXPECT_EQ(log::choose_arm(recording, "/x/arm.yaml").source, "--arm");
}

TEST(LogCheck, JsonNamesTheVerdictCountsPerInvariantAndTheFirstViolation) {
  SimRun run("json");
  run.steps(50, kTrack, kSlow);
  run.operator_stop();
  run.steps(40, kHold);
  std::vector<double> moved = run.q_cmd_;
  moved[0] += 0.5 * kDeg;
  const int64_t bad = run.step(kHold, {}, moved);
  const nlohmann::json j = nlohmann::json::parse(log::check_json(run.check()));
  EXPECT_EQ(j["verdict"], "violation");
  EXPECT_EQ(j["first_violation"]["event"], bad);
  EXPECT_EQ(j["first_violation"]["invariant"], "latched_still");
  EXPECT_EQ(j["first_violation"]["letter"], "a");
  EXPECT_EQ(j["first_violation"]["channel"], "TROCAR_JOINT_STATE");
  EXPECT_EQ(j["first_violation"]["writer"], service::writer_name(SimRun::kArm));
  for (const char* inv : {"latched_still", "clear_before_motion", "limits", "authorised_writer", "rcm_bound"}) {
    EXPECT_TRUE(j["invariants"][inv].contains("checked")) << inv;
    EXPECT_TRUE(j["invariants"][inv].contains("violations")) << inv;
  }
  EXPECT_GT(j["events"].get<int64_t>(), 100);
  EXPECT_EQ(j["latch_count"], 1);
}

TEST(LogCheck, RcmDefaultsAreTheControllersConfig) {
  const log::CheckConfig check;
  const ControllerConfig controller;
  EXPECT_DOUBLE_EQ(check.max_rcm_error, controller.max_rcm_error);
  EXPECT_DOUBLE_EQ(check.rcm_error_timeout, controller.rcm_error_timeout);
  EXPECT_DOUBLE_EQ(check.monitor_timeout, controller.safety_timeout + check.stop_grace);
  EXPECT_EQ(check.safety_source, controller.safety_source);
}
