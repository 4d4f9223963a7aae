// The real trocar-arm-sim, trocar-rcm-controller, trocar-distance-monitor and trocar-planner over UDP
// multicast (a unique port):
// a short scenario (approach, one short run, return) ends with STATE_DONE and exit code 0.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/scenario_status_t.hpp"

namespace trocar::integration {
namespace {

constexpr double kScenarioTimeout = 45.0;  // the scenario takes about 7 s; the machine is shared [s]

std::string log_path(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::string(TROCAR_TEST_LOG_DIR) + "/planner_" + info->name() + "_" + what + ".log";
}

// The report's ring and start on lab_arm, with steps: approach, 1 s of insertion, return.
std::string write_short_scenario() {
  const auto path = std::filesystem::temp_directory_path() / ("trocar_planner_it_" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(path) << "name: short\n"
                         "arm: " TROCAR_SOURCE_DIR "/config/arms/lab_arm.yaml\n"
                         "units: {length: cm, angle: deg}\n"
                         "start: [5, 75, 20, 45, -30, 45]\n"
                         "incision:\n"
                         "  center: [14.44, -10.653, 15.187]\n"
                         "  rotation:\n"
                         "    - [-0.439385042, 0.642787610, 0.627506872]\n"
                         "    - [0.368687826, 0.766044443, -0.526540785]\n"
                         "    - [-0.819152044, 0.000000000, -0.573576436]\n"
                         "  radius: 4.5\n"
                         "  tube_radius: 0.1\n"
                         "approach: {standoff: 4.0, clearance_margin: 0.5}\n"
                         "runs:\n"
                         "  - {v_u: [1, 0, 0, 0], duration: 1}\n"
                         "steps: [approach, {run: 0}, return]\n";
  return path.string();
}

class PlannerProcess : public BusTest {
 protected:
  void SetUp() override {
    ASSERT_NO_FATAL_FAILURE(BusTest::SetUp());
    lcm_->subscribe("TROCAR_SCENARIO_STATUS", &PlannerProcess::on_status, this);
    scenario_ = write_short_scenario();
  }
  void TearDown() override {
    if (HasFailure()) print_logs({planner_.get(), controller_.get(), monitor_.get(), sim_.get()});
    std::filesystem::remove(scenario_);
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const scenario_status_t* msg) {
    last_ = *msg;
    ++statuses_;
    if (msg->state == scenario_status_t::STATE_RUNNING) kinds_.insert(msg->step_kind);
  }

  std::string scenario_;
  std::unique_ptr<ChildProcess> sim_, controller_, monitor_, planner_;
  scenario_status_t last_{};
  int64_t statuses_ = 0;
  std::set<std::string> kinds_;
};

TEST_F(PlannerProcess, ShortScenarioApproachesRunsReturnsAndExitsZeroWithDone) {
  sim_ = std::make_unique<ChildProcess>(
      TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_, "--initial-deg", "5,75,20,45,-30,45"},
      log_path("arm_sim"));
  // Generous timeouts: on a loaded machine the defaults (0.1 s joint state at the controller, 0.2 s at
  // the monitor) can drop the controller to HOLD or latch a stale-input stop in the middle of a step.
  controller_ = std::make_unique<ChildProcess>(
      TROCAR_RCM_CONTROLLER_EXE,
      std::vector<std::string>{"--lcm-url", url_, "--state-timeout", "0.5", "--safety-timeout", "1"},
      log_path("controller"));
  // The controller requires a safety verdict before TRACK/RCM.
  monitor_ = std::make_unique<ChildProcess>(
      TROCAR_DISTANCE_MONITOR_EXE,
      std::vector<std::string>{"--lcm-url", url_, "--stale-timeout", "1", "--command-stale-timeout", "1"},
      log_path("distance_monitor"));
  planner_ = std::make_unique<ChildProcess>(
      TROCAR_PLANNER_EXE,
      std::vector<std::string>{"--lcm-url", url_, "--scenario", scenario_, "--exit-when-done", "--start-timeout", "20"},
      log_path("planner"));
  const double deadline = monotonic_s() + kScenarioTimeout;
  while (planner_->running() && monotonic_s() < deadline) lcm_->handleTimeout(10);
  for (int i = 0; i < 20; ++i) lcm_->handleTimeout(5);  // datagrams still in flight
  const ExitStatus exit = planner_->wait(1.0);
  EXPECT_TRUE(exit.exited) << "planner did not exit by itself within " << kScenarioTimeout << " s";
  EXPECT_EQ(exit.code, 0);
  ASSERT_GT(statuses_, 0);
  EXPECT_EQ(last_.state, scenario_status_t::STATE_DONE) << last_.detail;
  EXPECT_EQ(last_.num_steps, 3);
  EXPECT_EQ(last_.step_index, 2);
  EXPECT_EQ(kinds_, (std::set<std::string>{"approach", "move", "return"}));  // `run: 0` is reported as a move
  EXPECT_TRUE(controller_->running());
  EXPECT_TRUE(sim_->running());
  EXPECT_TRUE(monitor_->running());
}

}  // namespace
}  // namespace trocar::integration
