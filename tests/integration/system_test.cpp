// The whole system as users run it, every service its own process over UDP multicast (a unique
// port per test):
//  - `trocar demo` runs the report scenario on lab_arm with the default servo model and its
//    summary.json meets the bounds (approach 0.5 mm / 0.5 deg, max |x_c| < 0.5 mm per run,
//    no joint beyond its limits, clearance above the monitor's stop threshold, no safety stop);
//  - without --lcm-url it runs on a bus of its own, so two demos at once both meet them, and a
//    system on the default URL never hears it;
//  - an incision walked onto the moving arm (within the monitor's motion bounds) latches a stop,
//    the controller holds and the arm stands still, and a clear is refused while the arm is still
//    inside the ring.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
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
#include "trocar/kinematics.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kApproachPositionTol = 0.5e-3;  // the bound [m]
constexpr double kApproachAxisTol = 0.5 * kDeg;  // the bound [rad]
constexpr double kRcmTol = 0.5e-3;               // the bound on every run's max |x_c| [m]
constexpr double kMonitorClearanceStop = 0.002;  // trocar-distance-monitor's default stop threshold [m]
constexpr double kIncisionStep = 0.09;        // incision centre step, under the monitor's 0.1 m jump bound [m]
constexpr double kIncisionStepPeriod = 0.12;  // between steps: refills that bound at 1 m/s [s]

const std::string kSource = TROCAR_SOURCE_DIR;

std::string log_path(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::string(TROCAR_TEST_LOG_DIR) + "/system_" + info->name() + "_" + what + ".log";
}

//! The bounds on a report-scenario summary.json of the default servo model.
void expect_report_bounds(const nlohmann::json& summary) {
  EXPECT_EQ(summary["arm"], "lab_arm");
  EXPECT_EQ(summary["arm_backend"], "sim");
  EXPECT_EQ(summary["outcome"], "done") << summary["detail"];
  const nlohmann::json& approach = summary["approach"];
  ASSERT_TRUE(approach.is_object());
  EXPECT_LT(approach["position_error_m"].get<double>(), kApproachPositionTol);
  EXPECT_LT(approach["rotation_error_rad"].get<double>(), kApproachAxisTol);
  EXPECT_GT(approach["min_clearance_m"].get<double>(), kMonitorClearanceStop);
  ASSERT_EQ(summary["runs"].size(), 4u);
  for (const nlohmann::json& run : summary["runs"]) {
    SCOPED_TRACE(run["v_u"].dump());
    EXPECT_LT(run["max_rcm_error_m"].get<double>(), kRcmTol);
    EXPECT_GT(run["min_clearance_m"].get<double>(), kMonitorClearanceStop);
    EXPECT_GT(run["min_joint_margin_rad"].get<double>(), 0.0);
    EXPECT_EQ(run["safety_stops"].get<int>(), 0);
    EXPECT_GT(run["samples"].get<int>(), 100);
    // 1 cm/s for 3 s: the tool goes 3 cm deeper (servo lag and timing leave a few mm).
    EXPECT_NEAR(run["depth_end_m"].get<double>() - run["depth_start_m"].get<double>(), 0.03, 0.005);
  }
  for (const nlohmann::json& step : summary["steps"]) {
    SCOPED_TRACE(step["kind"].get<std::string>() + " " + std::to_string(step["index"].get<int>()));
    EXPECT_EQ(step["result"], "done");
    EXPECT_GT(step["min_clearance_m"].get<double>(), kMonitorClearanceStop);
    EXPECT_GT(step["min_joint_margin_rad"].get<double>(), 0.0);
  }
  EXPECT_EQ(summary["safety_stops"].get<int>(), 0);
  EXPECT_EQ(summary["max_joint_limit_excess_rad"].get<double>(), 0.0);
}

nlohmann::json read_summary(const fs::path& out) {
  std::ifstream file(out / "summary.json");
  if (!file) return nullptr;
  return nlohmann::json::parse(file);
}

// Without --lcm-url the demo runs on a bus of its own: another system on the default URL (here
// $LCM_DEFAULT_URL, which `trocar up` would use) never hears it, and it never hears that system.
TEST(SystemDemo, RunsOnABusOfItsOwnNotOnTheDefaultUrlWhereAnotherSystemRuns) {
  const std::string default_url = udpm_url(unique_port());
  lcm::LCM other(default_url);
  ASSERT_TRUE(other.good());
  std::vector<std::string> heard;  // heartbeats on the default URL that are not the stand-in's
  struct Listener {
    std::vector<std::string>* heard;
    void on(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
      if (msg->pid != 4242) heard->push_back(msg->service + " (pid " + std::to_string(msg->pid) + ")");
    }
  } listener{&heard};
  other.subscribe("TROCAR_HEARTBEAT", &Listener::on, &listener);
  TestWriter other_writer(other);  // a key holder: the demo's services would accept it, if they heard it
  const fs::path out = fs::path(TROCAR_TEST_LOG_DIR) / "system_demo_own_bus_out";
  fs::remove_all(out);
  ChildProcess demo(TROCAR_EXE,
                    {"demo", "--out", out.string(), "--no-record", "--no-plots", "--scenario",
                     kSource + "/config/scenarios/report.yaml"},
                    log_path("demo_own_bus"), {"LCM_DEFAULT_URL=" + default_url});
  // "Another system" on the default URL: a controller's heartbeat, as `trocar up` would have.
  heartbeat_t hb{};
  hb.service = "rcm_controller";
  hb.pid = 4242;
  hb.state = "running";
  hb.period = 0.5;
  const double deadline = monotonic_s() + 120.0;
  double next = 0.0;
  while (demo.running() && monotonic_s() < deadline && demo.log().find("planner running") == std::string::npos) {
    if (monotonic_s() >= next) {
      hb.utime = wall_utime();
      ++hb.seq;
      other_writer.publish("TROCAR_HEARTBEAT", hb);
      next = monotonic_s() + 0.2;
    }
    other.handleTimeout(20);
  }
  for (int i = 0; i < 50; ++i) other.handleTimeout(20);  // its heartbeats keep coming for 1 s more
  const std::string log = demo.log();
  const ExitStatus exit = demo.stop(SIGINT, 30.0);
  std::cout << log;
  EXPECT_NE(log.find("planner running"), std::string::npos) << "every service started beside the other system";
  EXPECT_EQ(log.find("LCM " + default_url), std::string::npos) << "the demo used the default URL";
  EXPECT_NE(log.find("(a bus of its own)"), std::string::npos);
  EXPECT_TRUE(heard.empty()) << "the demo's services were heard on the default URL: " << heard.front();
  EXPECT_TRUE(exit.exited) << "the demo stops on SIGINT";
}

// Two demos started at once, each on its own bus, both finish with their normal figures.
// Two demos of the report scenario on the default arm and servo model at once: each meets the
// report's bounds (the demo as the README starts it: the first one also plots and records; a
// demo alone adds nothing these two do not check, and costs CI 35 s).
TEST(SystemDemo, TwoDemosStartedAtOnceBothFinishWithTheirNormalFigures) {
  const std::string default_url = "LCM_DEFAULT_URL=" + udpm_url(unique_port());  // one "default" for both
  std::vector<fs::path> outs;
  std::vector<std::unique_ptr<ChildProcess>> demos;
  for (const char* name : {"first", "second"}) {
    outs.push_back(fs::path(TROCAR_TEST_LOG_DIR) / (std::string("system_demo_two_") + name));
    fs::remove_all(outs.back());
    std::vector<std::string> args = {"demo", "--out", outs.back().string(), "--scenario",
                                     kSource + "/config/scenarios/report.yaml"};
    if (demos.size() == 1) args.push_back("--no-plots");
    demos.push_back(std::make_unique<ChildProcess>(TROCAR_EXE, args, log_path(std::string("demo_") + name),
                                                   std::vector<std::string>{default_url}));
  }
  for (std::size_t i = 0; i < demos.size(); ++i) {
    SCOPED_TRACE(outs[i].string());
    const ExitStatus exit = demos[i]->wait(540.0);
    std::cout << demos[i]->log();
    ASSERT_TRUE(exit.exited) << "demo did not finish";
    EXPECT_EQ(exit.code, 0);
    const nlohmann::json summary = read_summary(outs[i]);
    ASSERT_FALSE(summary.is_null()) << "no summary.json";
    expect_report_bounds(summary);
    ASSERT_TRUE(summary["log"].is_string());
    const fs::path recording = summary["log"].get<std::string>();
    ASSERT_TRUE(fs::exists(recording)) << recording;
    EXPECT_GT(fs::file_size(recording), 100'000u) << "the recording holds every channel of a minute-long run";
  }
  EXPECT_TRUE(fs::exists(outs[0] / "plots")) << "the first demo plots: " << outs[0];
}

// Issue 5: the same scenario with trocar-bridge driving the real firmware ELF in simavr instead of
// trocar-arm-sim. The joint state is what the firmware reports applying (whole microseconds, 50 Hz),
// so the bound on |x_c| is the pulse quantum's, looser than arm_sim's.
TEST(SystemDemo, ReportScenarioRunsOnTheSimulatedFirmwareThroughTheBridge) {
#ifndef TROCAR_HAVE_FIRMWARE_SIM
  GTEST_SKIP() << "firmware, simavr harness or trocar-bridge not built (gcc-avr, simavr: scripts/setup.sh)";
#endif
  const fs::path out = fs::path(TROCAR_TEST_LOG_DIR) / "system_demo_firmware_out";
  fs::remove_all(out);
  ChildProcess demo(TROCAR_EXE,
                    {"demo", "--arm-backend", "firmware-sim", "--lcm-url", udpm_url(unique_port()), "--out",
                     out.string(), "--no-plots", "--scenario", kSource + "/config/scenarios/report.yaml"},
                    log_path("demo_firmware"));
  const ExitStatus exit = demo.wait(540.0);
  std::cout << demo.log();
  ASSERT_TRUE(exit.exited) << "demo did not finish";
  EXPECT_EQ(exit.code, 0);
  std::ifstream file(out / "summary.json");
  ASSERT_TRUE(file) << "no summary.json in " << out;
  const nlohmann::json summary = nlohmann::json::parse(file);
  EXPECT_EQ(summary["outcome"], "done") << summary["detail"];
  EXPECT_EQ(summary["arm_backend"], "firmware-sim");
  EXPECT_LT(summary["approach"]["position_error_m"].get<double>(), 1e-3);
  ASSERT_EQ(summary["runs"].size(), 4u);
  for (const nlohmann::json& run : summary["runs"]) {
    SCOPED_TRACE(run["v_u"].dump());
    EXPECT_LT(run["max_rcm_error_m"].get<double>(), 1e-3);
    EXPECT_GT(run["min_clearance_m"].get<double>(), kMonitorClearanceStop);
    EXPECT_GT(run["min_joint_margin_rad"].get<double>(), 0.0);
    EXPECT_EQ(run["safety_stops"].get<int>(), 0);
    EXPECT_NEAR(run["depth_end_m"].get<double>() - run["depth_start_m"].get<double>(), 0.03, 0.005);
  }
  EXPECT_EQ(summary["max_joint_limit_excess_rad"].get<double>(), 0.0);
}

// The arm follows a slow plan when an incision is published whose ring passes through its forearm.
class IncisionOntoTheArm : public BusTest {
 protected:
  void SetUp() override {
    ASSERT_NO_FATAL_FAILURE(BusTest::SetUp());
    lcm_->subscribe("TROCAR_JOINT_STATE", &IncisionOntoTheArm::on_state, this);
    lcm_->subscribe("TROCAR_JOINT_COMMAND", &IncisionOntoTheArm::on_command, this);
    lcm_->subscribe("TROCAR_RCM_STATUS", &IncisionOntoTheArm::on_status, this);
    lcm_->subscribe("TROCAR_SAFETY", &IncisionOntoTheArm::on_safety, this);
    lcm_->subscribe("TROCAR_HEARTBEAT", &IncisionOntoTheArm::on_heartbeat, this);
  }
  void TearDown() override {
    if (HasFailure()) print_logs({sim_.get(), monitor_.get(), controller_.get()});
  }

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const joint_state_t* msg) {
    state_ = *msg;
    ++states_;
    motion_.feed(msg->positions);
  }
  void on_command(const lcm::ReceiveBuffer*, const std::string&, const joint_command_t* msg) {
    command_ = *msg;
    ++commands_;
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const rcm_status_t* msg) { status_ = *msg; }
  void on_safety(const lcm::ReceiveBuffer*, const std::string&, const safety_t* msg) {
    safety_ = *msg;
    ++safeties_;
  }
  void on_heartbeat(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
    if (msg->state.rfind("running", 0) == 0) running_.push_back(msg->service);
  }
  bool is_running(const std::string& service) const {
    return std::find(running_.begin(), running_.end(), service) != running_.end();
  }

  std::unique_ptr<ChildProcess> sim_, monitor_, controller_;
  joint_state_t state_{};
  joint_command_t command_{};
  rcm_status_t status_{};
  safety_t safety_{};
  std::vector<std::string> running_;
  int64_t states_ = 0, commands_ = 0, safeties_ = 0;
  MotionWatch motion_;  // the arm after the stop
};

TEST_F(IncisionOntoTheArm, LatchesAStopTheControllerHoldsAndTheArmStandsStill) {
  const std::string arm_path = kSource + "/config/arms/lab_arm.yaml";
  const std::string scenario = kSource + "/config/scenarios/report.yaml";
  const std::string start = "5,75,20,45,-30,45";  // the report's start [deg], clear of the scenario's ring
  sim_ = std::make_unique<ChildProcess>(
      TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_, "--arm", arm_path, "--initial-deg", start},
      log_path("arm_sim"));
  ASSERT_TRUE(pump_until([this] { return is_running("arm_sim"); }, 10.0));
  monitor_ = std::make_unique<ChildProcess>(
      // The ring is walked onto the arm within 0.4 s: the bounds on the incision's motion widest.
      TROCAR_DISTANCE_MONITOR_EXE,
      std::vector<std::string>{"--lcm-url", url_, "--arm", arm_path, "--scenario", scenario, "--max-incision-jump",
                               "0.1", "--max-incision-speed", "1"},
      log_path("monitor"));
  ASSERT_TRUE(pump_until([this] { return is_running("distance_monitor"); }, 10.0));
  controller_ = std::make_unique<ChildProcess>(
      TROCAR_RCM_CONTROLLER_EXE, std::vector<std::string>{"--lcm-url", url_, "--arm", arm_path, "--scenario", scenario},
      log_path("controller"));
  ASSERT_TRUE(pump_until([this] { return is_running("rcm_controller") && commands_ > 0; }, 10.0));
  ASSERT_TRUE(pump_until([this] { return safeties_ > 0 && safety_.state != safety_t::STATE_STOP; }, 5.0))
      << "safety before the test: " << safety_.reason;

  // A slow plan: joint 1 turns 30 deg in 6 s (5 deg/s, well inside lab_arm's 60 deg/s).
  const std::vector<double> q0 = state_.positions;
  const int dof = static_cast<int>(q0.size());
  const plan_t plan = joint1_turn_plan(q0, state_.seq, "slow turn", 30.0 * kDeg, 6.0, 5.0 * kDeg);
  publish("TROCAR_PLAN", plan);
  pump_for(0.2);
  controller_request_t track = track_request(plan, "system_test");
  publish("TROCAR_CONTROLLER_REQUEST", track);
  ASSERT_TRUE(pump_until([this] { return status_.mode == rcm_status_t::MODE_TRACK; }, 3.0)) << "TRACK not entered";
  ASSERT_TRUE(pump_until([this, &q0] { return std::abs(state_.positions[0] - q0[0]) > 5.0 * kDeg; }, 5.0))
      << "the arm does not follow the plan";

  // The scenario's ring (a live incision keeps its size and turns slowly, so its frame stays) is
  // put around the forearm (link 3) at the arm's current pose: its circle passes through the middle
  // of the link's axis, so the clearance is negative.
  const Kinematics kin(load_arm_model(arm_path));
  JointVector q(dof);
  for (int i = 0; i < dof; ++i) q[i] = state_.positions[static_cast<std::size_t>(i)];
  ArmFrames frames;
  ASSERT_EQ(kin.forward(q, frames), Status::kOk);
  ArmCapsules capsules;
  kin.capsules(frames, capsules);
  const Capsule* forearm = nullptr;
  for (int k = 0; k < capsules.count; ++k) {
    const Capsule& c = capsules.items[static_cast<std::size_t>(k)];
    if ((c.p1 - c.p0).norm() > 0.04 && (forearm == nullptr || c.link < forearm->link)) {
      if (c.link >= 3) forearm = &c;
    }
  }
  ASSERT_NE(forearm, nullptr);
  const Eigen::Vector3d mid = 0.5 * (forearm->p0 + forearm->p1);
  const IncisionSpec configured = load_scenario(scenario).incision;
  const double radius = configured.radius;
  const Eigen::Matrix3d rotation = configured.rotation;
  const Eigen::Vector3d centre = mid - radius * rotation.col(0);  // the circle passes through mid
  // The monitor bounds the incision's motion (max_incision_jump at once, max_incision_speed over
  // receive time): the ring is walked from the scenario's incision in steps inside those bounds.
  const Eigen::Vector3d from = configured.center;
  const int steps = std::max(1, static_cast<int>(std::ceil((centre - from).norm() / kIncisionStep)));
  incision_t incision{};
  for (int k = 1; k <= steps; ++k) {
    const double f = static_cast<double>(k) / steps;
    const Eigen::Vector3d c = from + (centre - from) * f;
    incision.utime = wall_utime();
    incision.seq = k;
    for (int i = 0; i < 3; ++i) {
      incision.centre[i] = c[i];
      for (int j = 0; j < 3; ++j) incision.rotation[3 * i + j] = rotation(i, j);
    }
    incision.radius = radius;
    incision.tube_radius = configured.tube_radius;
    publish("TROCAR_INCISION", incision);
    if (k < steps) pump_for(kIncisionStepPeriod);
  }

  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_STOP && safety_.latched; }, 3.0))
      << "no stop; safety: " << safety_.reason;
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE) << safety_.reason;
  ASSERT_TRUE(pump_until([this] { return command_.mode == joint_command_t::MODE_HOLD; }, 1.0));
  EXPECT_TRUE(pump_until([this] { return status_.mode == rcm_status_t::MODE_HOLD; }, 1.0));
  pump_for(0.5);  // the servo lag settles (time constant 0.02 s)

  motion_.start(state_.positions);
  const int64_t states_before = states_;
  pump_for(2.0);
  motion_.on = false;
  EXPECT_GT(states_ - states_before, 10);
  EXPECT_LT(motion_.largest, 1e-9) << "the arm moved after the stop";
  EXPECT_GT(std::abs(state_.positions[0] - q0[0]), 5.0 * kDeg);
  EXPECT_LT(std::abs(state_.positions[0] - q0[0]), 30.0 * kDeg - 1e-3) << "the plan went on to its end";

  // A clear (naming this monitor and its latch) is refused while the arm is still inside the
  // ring: the stop stays latched.
  safety_command_t clear = clear_request(safety_, 1, "system_test");
  clear.reason = "try to clear while the ring is around the forearm";
  publish("TROCAR_SAFETY_COMMAND", clear);
  pump_for(0.5);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, -1) << "no clear accepted";
  // And a TRACK request is refused: the mode stays HOLD.
  track.utime = wall_utime();
  track.seq = 2;
  publish("TROCAR_CONTROLLER_REQUEST", track);
  pump_for(0.5);
  EXPECT_EQ(status_.mode, rcm_status_t::MODE_HOLD);
  EXPECT_TRUE(sim_->running() && monitor_->running() && controller_->running());
  for (auto* p : {controller_.get(), monitor_.get(), sim_.get()}) {
    const ExitStatus exit = p->stop(SIGTERM, 2.0);
    EXPECT_TRUE(exit.exited && exit.code == 0) << p->log_path();
  }
}

}  // namespace
}  // namespace trocar::integration
