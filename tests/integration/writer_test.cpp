// One authorised writer per command channel, on the real system (trocar-arm-sim, -distance-monitor,
// -rcm-controller over UDP multicast, a unique port per test):
//  - a second key-holding rcm_controller started beside the running one is a latched stop;
//    `trocar safety clear` is refused while both live, and accepted once the intruder is gone; the
//    arm never follows the intruder;
//  - a controller killed with SIGKILL and started again is a new writer: a latched stop until an
//    operator's clear, and nothing moves before it (a TRACK request to the new one is refused);
//  - in both cases the stop is a writer fault (CAUSE_WRITER) whose reason names both writer ids,
//    whichever the monitor hears first: the other controller's heartbeat or its first command;
//  - a planner killed with SIGKILL mid-scenario and started again is a new writer on each of its
//    channels: one operator's clear accepts it on all of them, and its scenario runs to the end
//    without a second latch.
// Nothing asserts how long anything took.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <numbers>
#include <set>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/bus_auth.hpp"

namespace trocar::integration {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kStartTimeout = 15.0;  // process start, multicast join, first messages [s]
constexpr double kFaultTimeout = 5.0;   // a writer fault to a latched verdict [s]
constexpr double kClearTimeout = 15.0;  // the intruder gone (1 s live window, 1.5 s heartbeats) to a clear [s]
constexpr double kStill = 1e-9;         // arm_sim holds exactly (quantised command) [rad]

const std::string kSource = TROCAR_SOURCE_DIR;

class WriterFaults : public BusTest {
 protected:
  void SetUp() override {
    ASSERT_NO_FATAL_FAILURE(BusTest::SetUp());
    lcm_->subscribe("TROCAR_JOINT_STATE", &WriterFaults::on_state, this);
    lcm_->subscribe("TROCAR_JOINT_COMMAND", &WriterFaults::on_command, this);
    lcm_->subscribe("TROCAR_RCM_STATUS", &WriterFaults::on_status, this);
    lcm_->subscribe("TROCAR_SAFETY", &WriterFaults::on_safety, this);
    lcm_->subscribe("TROCAR_HEARTBEAT", &WriterFaults::on_heartbeat, this);
    lcm_->subscribe("TROCAR_SCENARIO_STATUS", &WriterFaults::on_scenario, this);
    const std::string arm = kSource + "/config/arms/lab_arm.yaml";
    sim_ = std::make_unique<ChildProcess>(
        TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_, "--arm", arm, "--initial-deg", kStart},
        log_path("arm_sim"));
    ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout)) << "no joint state";
    // Generous timeouts: a loaded machine must not make a stale-input stop of its own.
    monitor_ = std::make_unique<ChildProcess>(
        TROCAR_DISTANCE_MONITOR_EXE,
        std::vector<std::string>{"--lcm-url", url_, "--arm", arm, "--scenario", kScenario, "--stale-timeout", "1",
                                 "--command-stale-timeout", "1"},
        log_path("monitor"));
    controller_ = start_controller("first");
    ASSERT_TRUE(pump_until([this] { return !command_writers_.empty() && statuses_ > 0; }, kStartTimeout))
        << "no joint command";
    first_ = *command_writers_.begin();
    ASSERT_NO_FATAL_FAILURE(clear_until_ok());
    pump_for(0.5);  // the arm settles on the controller's first (quantised) hold
  }

  void TearDown() override {
    if (HasFailure()) print_logs({sim_.get(), monitor_.get(), controller_.get(), second_.get(), planner_.get()});
    if (!scenario_path_.empty()) std::filesystem::remove(scenario_path_);
  }

  //! The report's scenario (kScenario) cut to its first run: approach, 3 s of insertion, return.
  std::string write_short_scenario() {
    scenario_path_ = (std::filesystem::temp_directory_path() / ("trocar_writer_it_" + std::to_string(::getpid()) + ".yaml")).string();
    std::ifstream report(kScenario);
    std::ofstream out(scenario_path_);
    for (std::string line; std::getline(report, line);) {
      if (line.rfind("arm:", 0) == 0) line = "arm: " + kSource + "/config/arms/lab_arm.yaml";  // was relative
      out << line << "\n";
      if (line.rfind("runs:", 0) == 0) break;
    }
    out << "  - {v_u: [1, 0, 0, 0], duration: 3}\n"
           "steps: [approach, {run: 0}, return]\n";
    return scenario_path_;
  }

  std::unique_ptr<ChildProcess> start_planner(const std::string& tag, const std::string& scenario) {
    return std::make_unique<ChildProcess>(
        TROCAR_PLANNER_EXE,
        std::vector<std::string>{"--lcm-url", url_, "--scenario", scenario, "--exit-when-done", "--start-timeout", "60"},
        log_path("planner_" + tag));
  }

  std::string log_path(const std::string& what) const {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    return std::string(TROCAR_TEST_LOG_DIR) + "/writer_" + info->name() + "_" + what + ".log";
  }

  std::unique_ptr<ChildProcess> start_controller(const std::string& tag) {
    return std::make_unique<ChildProcess>(
        TROCAR_RCM_CONTROLLER_EXE,
        std::vector<std::string>{"--lcm-url", url_, "--arm", kSource + "/config/arms/lab_arm.yaml", "--scenario",
                                 kScenario, "--state-timeout", "0.5", "--safety-timeout", "1"},
        log_path("controller_" + tag));
  }

  //! `trocar safety clear` on this bus; its output in `out`.
  ExitStatus safety_clear(const std::string& tag, std::string& out) {
    ChildProcess cli(TROCAR_EXE, {"safety", "clear", "--lcm-url", url_, "--who", "writer_test", "--timeout", "3"},
                     log_path("safety_clear_" + tag));
    ExitStatus status{};
    // The CLI waits for verdicts: keep this process's LCM queue drained meanwhile.
    const double deadline = monotonic_s() + 30.0;
    while (cli.running() && monotonic_s() < deadline) lcm_->handleTimeout(5);
    status = cli.wait(5.0);
    out = cli.log();
    return status;
  }

  //! Clears whatever start-up latched until the verdict is OK and the controller released.
  void clear_until_ok() {
    ASSERT_TRUE(pump_until(
        [this] {
          if (safety_.state == safety_t::STATE_OK && !status_.stop_latched) return true;
          publish("TROCAR_SAFETY_COMMAND", clear_request(safety_, clear_seq_++, "writer_test"));
          pump_for(0.3);
          return safety_.state == safety_t::STATE_OK && !status_.stop_latched;
        },
        kStartTimeout))
        << "safety " << int(safety_.state) << ": " << safety_.reason << "; controller: " << status_.stop_reason;
  }


  //! A 10 deg turn of joint 1 in 2 s from where the arm is, and the TRACK request to follow it.
  void request_turn(const std::string& who) {
    const plan_t plan = joint1_turn_plan(state_.positions, state_.seq, "writer test turn", 10.0 * kDeg, 2.0, 0.0);
    plan_t p = plan;
    p.seq = plan_seq_++;
    publish("TROCAR_PLAN", p);
    pump_for(0.2);
    controller_request_t track = track_request(p, who);
    track.seq = request_seq_++;
    publish("TROCAR_CONTROLLER_REQUEST", track);
  }

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const joint_state_t* msg) {
    state_ = *msg;
    ++states_;
    motion_.feed(msg->positions);
  }
  void on_command(const lcm::ReceiveBuffer*, const std::string&, const joint_command_t* msg) {
    command_writers_.insert(msg->auth.writer);
    last_command_writer_ = msg->auth.writer;
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const rcm_status_t* msg) {
    ++statuses_;
    if (msg->auth.writer == controller_writer_ || controller_writer_ == 0) status_ = *msg;
    if (watch_relatch_ && msg->stop_latched) relatched_ = "controller: " + msg->stop_reason;
  }
  void on_scenario(const lcm::ReceiveBuffer*, const std::string&, const scenario_status_t* msg) {
    scenario_ = *msg;
  }
  void on_safety(const lcm::ReceiveBuffer*, const std::string&, const safety_t* msg) {
    if (msg->source == "distance_monitor") safety_ = *msg;
    if (watch_relatch_ && msg->source == "distance_monitor" && msg->latched) relatched_ = "monitor: " + msg->reason;
  }
  void on_heartbeat(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
    if (msg->service == "distance_monitor") monitor_heartbeat_ = msg->state;
    if (msg->service == "arm_sim") arm_heartbeat_ = msg->state;
  }

  int64_t start_intruder();
  int64_t restart_controller();
  int64_t await_new_writer(const char* who);
  void expect_writer_stop_naming(int64_t first, int64_t second);

  //! The writers of joint commands heard since the first, other than `known`.
  std::set<int64_t> writers_besides(const std::set<int64_t>& known) const {
    std::set<int64_t> out;
    for (const int64_t w : command_writers_) {
      if (known.count(w) == 0) out.insert(w);
    }
    return out;
  }

  static constexpr const char* kStart = "5,75,20,45,-30,45";  // the report's start [deg]
  const std::string kScenario = kSource + "/config/scenarios/report.yaml";

  std::unique_ptr<ChildProcess> sim_, monitor_, controller_, second_, planner_;
  std::string scenario_path_;
  scenario_status_t scenario_{};
  bool watch_relatch_ = false;  //!< from the clear on: any latched stop is recorded in relatched_
  std::string relatched_;
  joint_state_t state_{};
  int64_t states_ = 0;
  rcm_status_t status_{};
  int64_t statuses_ = 0;
  int64_t controller_writer_ = 0;  //!< whose rcm_status_t is kept (0: anyone's)
  safety_t safety_{};
  std::string monitor_heartbeat_;
  std::string arm_heartbeat_;
  std::set<int64_t> command_writers_;
  int64_t last_command_writer_ = 0;
  int64_t first_ = 0;  //!< the first controller's writer id
  MotionWatch motion_;  //!< the arm from the fault on
  int64_t clear_seq_ = 1, plan_seq_ = 1, request_seq_ = 1;
};

//! A second controller started beside the first: its writer id once its commands are heard, and
//! the monitor's verdict latched.
int64_t WriterFaults::start_intruder() {
  second_ = start_controller("intruder");
  return await_new_writer("the second controller");
}

//! A controller killed with SIGKILL and started again: the new writer id once its commands are
//! heard, and the monitor's verdict latched.
int64_t WriterFaults::restart_controller() {
  const ExitStatus killed = controller_->stop(SIGKILL, 5.0);
  EXPECT_EQ(killed.signal, SIGKILL);
  controller_ = start_controller("restarted");
  return await_new_writer("the restarted controller");
}

//! Waits for joint commands from a writer other than the first controller and for the monitor's
//! latched verdict; that writer's id, 0 when none was heard.
int64_t WriterFaults::await_new_writer(const char* who) {
  EXPECT_TRUE(pump_until([this] { return !writers_besides({first_}).empty(); }, kStartTimeout))
      << "no joint command from " << who;
  if (writers_besides({first_}).empty()) return 0;
  EXPECT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_STOP && safety_.latched; }, kFaultTimeout))
      << safety_.reason;
  return *writers_besides({first_}).begin();
}

//! The verdict is a writer fault (CAUSE_WRITER) whose reason names both writers as
//! service::writer_name prints them, and so is the running controller's stop.
void WriterFaults::expect_writer_stop_naming(int64_t first, int64_t second) {
  const std::string a = service::writer_name(first);
  const std::string b = service::writer_name(second);
  ASSERT_EQ(a.size(), 16u);
  // Whichever the monitor hears first (the other controller's heartbeat, by pid, or its first
  // command), the stop is a writer fault naming both ids.
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_WRITER) << safety_.reason;
  EXPECT_NE(safety_.reason.find(a), std::string::npos) << "writer " << a << " not in: " << safety_.reason;
  EXPECT_NE(safety_.reason.find(b), std::string::npos) << "writer " << b << " not in: " << safety_.reason;
  ASSERT_TRUE(pump_until([this] { return status_.stop_latched; }, kFaultTimeout)) << status_.stop_reason;
}

// The issue: "a second live writer is a latched stop whose reason names both writers".
TEST_F(WriterFaults, ASecondControllersStopIsAWriterFaultNamingBothWriterIds) {
  controller_writer_ = first_;  // the running controller's status (the intruder latches too)
  const int64_t intruder = start_intruder();
  ASSERT_NE(intruder, 0);
  expect_writer_stop_naming(first_, intruder);
}

// ... "a writer that restarted (new id) is accepted only under the rules of the safety latch".
TEST_F(WriterFaults, ARestartedControllersStopIsAWriterFaultNamingTheOldAndTheNewWriterIds) {
  const int64_t restarted = restart_controller();
  ASSERT_NE(restarted, 0);
  controller_writer_ = restarted;
  expect_writer_stop_naming(first_, restarted);
}

TEST_F(WriterFaults, ASecondControllerIsALatchedStopAndAClearIsRefusedWhileBothLive) {
  controller_writer_ = first_;  // the running controller's status (the intruder latches too)
  motion_.start(state_.positions);
  const int64_t intruder = start_intruder();
  ASSERT_NE(intruder, 0);
  // The running controller (arm_sim has no latch of its own) follows the monitor's stop.
  ASSERT_TRUE(pump_until([this] { return status_.stop_latched; }, kFaultTimeout)) << status_.stop_reason;

  // Refused while both live: the clear is an operator's word on one writer, not on two.
  std::string out;
  ExitStatus s = safety_clear("both_live", out);
  EXPECT_TRUE(s.exited && s.code == 1) << out;
  EXPECT_NE(out.find("clear refused"), std::string::npos) << out;
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(second_->running() && controller_->running());

  // The intruder gone, a clear is accepted (once its heartbeats and commands have aged out).
  const ExitStatus killed = second_->stop(SIGKILL, 5.0);
  EXPECT_EQ(killed.signal, SIGKILL);
  const double deadline = monotonic_s() + kClearTimeout;
  bool cleared = false;
  int attempts = 0;
  while (!cleared && monotonic_s() < deadline) {
    pump_for(0.5);
    s = safety_clear("after_" + std::to_string(++attempts), out);
    cleared = s.exited && s.code == 0;
  }
  EXPECT_TRUE(cleared) << attempts << " attempts; last:\n" << out;
  EXPECT_NE(out.find("cleared"), std::string::npos) << out;
  EXPECT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_OK && !status_.stop_latched; }, 3.0))
      << safety_.reason << " / " << status_.stop_reason;
  // The arm held through all of it: it never followed either controller anywhere.
  EXPECT_LT(motion_.largest, kStill) << "the arm moved";
  EXPECT_EQ(last_command_writer_, first_);
  EXPECT_NE(sim_->log().find("second_writer"), std::string::npos)
      << "arm_sim never saw (and refused) the second writer's commands";
  // Released everywhere: the arm follows the controller that stayed.
  request_turn("writer_test");
  EXPECT_TRUE(pump_until([this] { return motion_.largest > 2.0 * kDeg; }, 10.0))
      << "the arm does not follow the controller after the clear (mode " << int(status_.mode)
      << "); arm_sim: " << arm_heartbeat_;
}

TEST_F(WriterFaults, ARestartedControllerIsALatchedStopUntilAnOperatorsClearAndNothingMovesBeforeIt) {
  motion_.start(state_.positions);
  const int64_t restarted = restart_controller();
  ASSERT_NE(restarted, 0);
  controller_writer_ = restarted;
  ASSERT_TRUE(pump_until([this] { return status_.auth.writer == controller_writer_; }, 3.0));

  // Latched until a clear: a TRACK request to the new controller is refused, nothing moves.
  pump_for(2.0);  // past the live window of the old writer: the new one is arm_sim's writer now
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  request_turn("writer_test");
  pump_for(1.5);
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);
  EXPECT_TRUE(status_.stop_latched) << status_.stop_reason;
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_LT(motion_.largest, kStill) << "the arm moved before an operator's clear";
  EXPECT_EQ(last_command_writer_, restarted);

  // The operator's clear (through `trocar safety clear`) releases it; then the arm follows a plan.
  std::string out;
  bool cleared = false;
  const double deadline = monotonic_s() + kClearTimeout;
  for (int attempt = 1; !cleared && monotonic_s() < deadline; ++attempt) {
    const ExitStatus s = safety_clear(std::to_string(attempt), out);
    cleared = s.exited && s.code == 0;
    if (!cleared) pump_for(0.5);
  }
  ASSERT_TRUE(cleared) << out;
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_OK && !status_.stop_latched; }, 3.0))
      << safety_.reason << " / " << status_.stop_reason;
  EXPECT_LT(motion_.largest, kStill) << "the arm moved before the TRACK request";
  request_turn("writer_test");
  EXPECT_TRUE(pump_until([this] { return motion_.largest > 2.0 * kDeg; }, 10.0))
      << "the arm does not follow the restarted controller after the clear (mode " << int(status_.mode)
      << "); arm_sim: " << arm_heartbeat_;
}

// Issue 10, "restarted planner": a planner is a new writer on the incision, plan, request and tool
// motion channels; the operator's one clear accepts it on every one of them.
TEST_F(WriterFaults, ARestartedPlannerIsAcceptedOnAllItsChannelsByOneClearAndItsScenarioRunsToTheEnd) {
  const std::string scenario = write_short_scenario();
  planner_ = start_planner("first", scenario);
  ASSERT_TRUE(pump_until([this] { return scenario_.state == scenario_status_t::STATE_RUNNING && scenario_.step_index >= 1; },
                         45.0))
      << "the first planner's scenario never reached its run step: state " << int(scenario_.state) << " "
      << scenario_.detail;
  const int64_t first_planner = scenario_.auth.writer;
  const ExitStatus killed = planner_->stop(SIGKILL, 5.0);
  EXPECT_EQ(killed.signal, SIGKILL);
  pump_for(1.5);  // past the live window: the next planner is a restart, not a second writer
  planner_ = start_planner("restarted", scenario);
  // The new planner's first message on a controller input (its incision) is a writer change: latched.
  ASSERT_TRUE(pump_until([this] { return status_.stop_latched; }, kStartTimeout)) << "no latch for the new planner";
  EXPECT_EQ(status_.stop_cause, safety_t::CAUSE_WRITER) << status_.stop_reason;
  EXPECT_NE(status_.stop_reason.find(service::writer_name(first_planner)), std::string::npos) << status_.stop_reason;
  pump_for(0.5);

  // One operator's clear: `trocar safety clear`, once.
  std::string out;
  const ExitStatus cleared = safety_clear("one", out);
  ASSERT_TRUE(cleared.exited && cleared.code == 0) << out;
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_OK && !status_.stop_latched; }, 3.0))
      << safety_.reason << " / " << status_.stop_reason;
  watch_relatch_ = true;
  // The new planner writes its plans, requests and tool motions (channels it had not written
  // before the clear) and its scenario runs to the end: no second latch anywhere.
  const double deadline = monotonic_s() + 60.0;
  while (planner_->running() && monotonic_s() < deadline) lcm_->handleTimeout(10);
  pump_for(0.2);
  const ExitStatus done = planner_->wait(1.0);
  EXPECT_TRUE(done.exited && done.code == 0) << "planner: " << planner_->log();
  EXPECT_EQ(scenario_.state, scenario_status_t::STATE_DONE) << scenario_.detail;
  EXPECT_NE(scenario_.auth.writer, first_planner);
  EXPECT_EQ(relatched_, "") << "a second latch after the operator's clear";
  EXPECT_TRUE(controller_->running() && monitor_->running() && sim_->running());
}

}  // namespace
}  // namespace trocar::integration
