// The real trocar-distance-monitor and trocar-arm-sim over UDP multicast (a unique port per test):
// clearance on every joint state, an incision placed onto the arm latches a STOP, a clear after the
// incision moved away releases it; garbage is counted; a killed trocar-rcm-controller is reported
// lost (STOP) until one is back and a clear arrives; clean exit on SIGTERM.
#include <gtest/gtest.h>
#include <signal.h>

#include <functional>
#include <lcm/lcm-cpp.hpp>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "process.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"

namespace trocar::integration {
namespace {

constexpr double kStartTimeout = 5.0;  // process start + multicast join [s]
constexpr double kStopTimeout = 1.0;   // SIGTERM to exit [s]
constexpr double kRingRadius = 0.045;  // [m]

class DistanceMonitorProcess : public testing::Test {
 protected:
  void SetUp() override {
    arm_ = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
    url_ = udpm_url(unique_port());
    lcm_ = std::make_unique<lcm::LCM>(url_);
    ASSERT_TRUE(lcm_->good()) << url_;
    lcm_->subscribe("TROCAR_JOINT_STATE", &DistanceMonitorProcess::on_state, this);
    lcm_->subscribe("TROCAR_CLEARANCE", &DistanceMonitorProcess::on_clearance, this);
    lcm_->subscribe("TROCAR_SAFETY", &DistanceMonitorProcess::on_safety, this);
    lcm_->subscribe("TROCAR_HEARTBEAT", &DistanceMonitorProcess::on_heartbeat, this);
    lcm_->subscribe("TROCAR_JOINT_COMMAND", &DistanceMonitorProcess::on_command, this);
    const std::string log_dir =
        std::string(TROCAR_TEST_LOG_DIR) + "/" + testing::UnitTest::GetInstance()->current_test_info()->name();
    sim_ = std::make_unique<ChildProcess>(TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_},
                                          log_dir + ".arm_sim.log");
    ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout)) << "no joint state";
    monitor_ = std::make_unique<ChildProcess>(TROCAR_DISTANCE_MONITOR_EXE, std::vector<std::string>{"--lcm-url", url_},
                                              log_dir + ".distance_monitor.log");
  }

  void TearDown() override {
    if (monitor_ && HasFailure()) std::cerr << "--- monitor log ---\n" << monitor_->log();
  }

  bool pump_until(const std::function<bool()>& pred, double timeout_s) {
    const double deadline = monotonic_s() + timeout_s;
    while (monotonic_s() < deadline) {
      lcm_->handleTimeout(5);
      if (pred()) return true;
      if (monitor_ && !monitor_->running()) return false;
    }
    return pred();
  }

  //! Publishes an incision whose ring (axis along z) has its core circle through `point`, or
  //! 2 m away from it when `far`.
  void publish_incision(const Eigen::Vector3d& point, bool far) {
    incision_t msg{};
    msg.utime = wall_utime();
    msg.seq = incision_seq_++;
    Eigen::Vector3d centre = point - kRingRadius * Eigen::Vector3d::UnitX();
    if (far) centre += Eigen::Vector3d(2.0, 2.0, 2.0);
    for (int i = 0; i < 3; ++i) {
      msg.centre[i] = centre[i];
      msg.rotation[4 * i] = 1.0;  // identity
    }
    msg.radius = kRingRadius;
    msg.tube_radius = 0.001;
    lcm_->publish("TROCAR_INCISION", &msg);
  }

  void publish_safety_command(int8_t request) {
    safety_command_t msg{};
    msg.utime = wall_utime();
    msg.seq = command_seq_++;
    msg.request = request;
    msg.who = "distance_monitor_integration_test";
    msg.reason = "test";
    lcm_->publish("TROCAR_SAFETY_COMMAND", &msg);
  }

  //! Middle of link 4's first capsule at the arm's current joint state.
  Eigen::Vector3d link_point() {
    const Kinematics kin(arm_);
    JointVector q(arm_.dof());
    for (int i = 0; i < arm_.dof(); ++i) q[i] = state_.positions[static_cast<std::size_t>(i)];
    ArmFrames frames;
    EXPECT_EQ(kin.forward(q, frames), Status::kOk);
    ArmCapsules capsules;
    kin.capsules(frames, capsules);
    for (int k = 0; k < capsules.count; ++k) {
      const Capsule& c = capsules.items[static_cast<std::size_t>(k)];
      if (c.link == 4) return 0.5 * (c.p0 + c.p1);
    }
    ADD_FAILURE() << "link 4 has no capsule";
    return Eigen::Vector3d::Zero();
  }

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const joint_state_t* msg) {
    state_ = *msg;
    ++states_;
  }
  void on_clearance(const lcm::ReceiveBuffer*, const std::string&, const clearance_t* msg) {
    clearance_ = *msg;
    ++clearances_;
  }
  void on_safety(const lcm::ReceiveBuffer*, const std::string&, const safety_t* msg) {
    safety_ = *msg;
    ++safeties_;
  }
  void on_heartbeat(const lcm::ReceiveBuffer*, const std::string&, const heartbeat_t* msg) {
    if (msg->service == "distance_monitor") heartbeat_ = msg->state;
    if (msg->service == "rcm_controller") ++controller_heartbeats_;
  }
  void on_command(const lcm::ReceiveBuffer*, const std::string&, const joint_command_t*) { ++commands_; }

  //! Log file of this test for `what`.
  std::string log_path(const std::string& what) const {
    return std::string(TROCAR_TEST_LOG_DIR) + "/" + testing::UnitTest::GetInstance()->current_test_info()->name() +
           "." + what + ".log";
  }

  ArmModel arm_;
  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::unique_ptr<ChildProcess> sim_;
  std::unique_ptr<ChildProcess> monitor_;
  joint_state_t state_{};
  int states_ = 0;
  clearance_t clearance_{};
  int clearances_ = 0;
  safety_t safety_{};
  int safeties_ = 0;
  std::string heartbeat_;
  int controller_heartbeats_ = 0;
  int commands_ = 0;
  int64_t incision_seq_ = 0;
  int64_t command_seq_ = 0;
};

TEST_F(DistanceMonitorProcess, IncisionOnTheArmLatchesAStopThatAClearReleasesOnceMovedAway) {
  ASSERT_TRUE(pump_until([this] { return clearances_ > 10; }, kStartTimeout)) << "no clearance_t";
  EXPECT_EQ(clearance_.num_links, 7);
  EXPECT_EQ(clearance_.num_joints, 6);

  // Start from a known OK: the ring far away, and any start-up latch cleared.
  const Eigen::Vector3d point = link_point();
  publish_incision(point, /*far=*/true);
  pump_until([] { return false; }, 0.1);
  publish_safety_command(safety_command_t::REQUEST_CLEAR);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_OK; }, 2.0))
      << "state " << int(safety_.state) << ": " << safety_.reason;
  EXPECT_GT(clearance_.min_clearance, 1.0);

  publish_incision(point, /*far=*/false);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_STOP; }, 2.0));
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE);
  EXPECT_NE(safety_.reason.find("below stop threshold"), std::string::npos) << safety_.reason;
  EXPECT_LT(clearance_.min_clearance, 0.0);

  // Moved away: still latched until the clear.
  publish_incision(point, /*far=*/true);
  ASSERT_TRUE(pump_until([this] { return clearance_.min_clearance > 1.0; }, 2.0));
  pump_until([] { return false; }, 0.2);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);

  publish_safety_command(safety_command_t::REQUEST_CLEAR);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_OK; }, 2.0)) << safety_.reason;
  EXPECT_FALSE(safety_.latched);

  // Garbage on an input is counted, not fatal.
  const std::vector<uint8_t> garbage = {0xde, 0xad, 0xbe, 0xef, 1, 2, 3};
  lcm_->publish("TROCAR_INCISION", garbage.data(), static_cast<unsigned>(garbage.size()));
  EXPECT_TRUE(pump_until([this] { return heartbeat_.find("TROCAR_INCISION.undecodable=1") != std::string::npos; }, 3.0))
      << heartbeat_;
  EXPECT_EQ(safety_.state, safety_t::STATE_OK);

  const ExitStatus exit = monitor_->stop(SIGTERM, kStopTimeout);
  EXPECT_FALSE(exit.timed_out);
  EXPECT_TRUE(exit.exited);
  EXPECT_EQ(exit.code, 0);
}

TEST_F(DistanceMonitorProcess, BadInputOnEveryChannelIsCountedAndDoesNotCrashIt) {
  ASSERT_TRUE(pump_until([this] { return clearances_ > 10; }, kStartTimeout)) << "no clearance_t";
  joint_state_t nan_state = state_;
  nan_state.utime = wall_utime();
  nan_state.positions[2] = std::numeric_limits<double>::quiet_NaN();
  lcm_->publish("TROCAR_JOINT_STATE", &nan_state);
  joint_state_t short_state = state_;
  short_state.utime = wall_utime();
  short_state.num_joints = 5;
  short_state.names.pop_back();
  short_state.positions.pop_back();
  short_state.velocities.pop_back();
  lcm_->publish("TROCAR_JOINT_STATE", &short_state);
  const std::vector<uint8_t> garbage = {0xde, 0xad, 0xbe, 0xef, 1, 2, 3};
  for (const char* channel :
       {"TROCAR_JOINT_STATE", "TROCAR_INCISION", "TROCAR_SAFETY_COMMAND", "TROCAR_JOINT_COMMAND", "TROCAR_HEARTBEAT"}) {
    lcm_->publish(channel, garbage.data(), static_cast<unsigned>(garbage.size()));
    pump_until([] { return false; }, 0.005);
  }
  EXPECT_TRUE(pump_until(
      [this] {
        for (const char* part : {"TROCAR_JOINT_STATE.non_finite=1", "TROCAR_JOINT_STATE.size_mismatch=1",
                                 "TROCAR_JOINT_STATE.undecodable=1", "TROCAR_INCISION.undecodable=1",
                                 "TROCAR_SAFETY_COMMAND.undecodable=1", "TROCAR_JOINT_COMMAND.undecodable=1",
                                 "TROCAR_HEARTBEAT.undecodable=1"}) {
          if (heartbeat_.find(part) == std::string::npos) return false;
        }
        return true;
      },
      3.0))
      << heartbeat_;
  EXPECT_TRUE(monitor_->running());
  const int before = clearances_;
  pump_until([] { return false; }, 0.2);
  EXPECT_GT(clearances_, before + 10);  // still evaluating the arm's states
  const ExitStatus exit = monitor_->stop(SIGTERM, kStopTimeout);
  EXPECT_TRUE(exit.exited);
  EXPECT_EQ(exit.code, 0);
}

TEST_F(DistanceMonitorProcess, KilledControllerIsReportedLostUntilOneIsBackAndAClearArrives) {
  auto start_controller = [this](const std::string& tag) {
    return std::make_unique<ChildProcess>(TROCAR_RCM_CONTROLLER_EXE, std::vector<std::string>{"--lcm-url", url_},
                                          log_path("rcm_controller_" + tag));
  };
  auto controller = start_controller("first");
  ASSERT_TRUE(pump_until([&] { return commands_ > 10 && controller_heartbeats_ > 0; }, kStartTimeout))
      << "no joint commands / controller heartbeat\n"
      << controller->log();
  // Whatever start-up latched (a slow start can look like a stale input), clear it: from here on
  // the controller is known alive, so the verdict must be OK.
  ASSERT_TRUE(pump_until(
      [this] {
        if (safety_.state == safety_t::STATE_OK) return true;
        publish_safety_command(safety_command_t::REQUEST_CLEAR);
        pump_until([] { return false; }, 0.1);
        return safety_.state == safety_t::STATE_OK;
      },
      kStartTimeout))
      << "state " << int(safety_.state) << ": " << safety_.reason;

  const ExitStatus killed = controller->stop(SIGKILL, kStopTimeout);
  EXPECT_EQ(killed.signal, SIGKILL);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_STOP; }, 5.0)) << safety_.reason;
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_STALE_INPUT);
  EXPECT_NE(safety_.reason.find("controller lost"), std::string::npos) << safety_.reason;
  EXPECT_TRUE(pump_until([this] { return heartbeat_.find("safety=stop cause=stale_input") != std::string::npos; }, 3.0))
      << heartbeat_;

  // Still lost: a clear is refused and counted.
  publish_safety_command(safety_command_t::REQUEST_CLEAR);
  EXPECT_TRUE(pump_until([this] { return heartbeat_.find("clears_refused=1") != std::string::npos; }, 3.0))
      << heartbeat_;
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);

  // A controller is back: the latch stays until a clear, which is then accepted.
  const int commands_before = commands_;
  controller = start_controller("second");
  ASSERT_TRUE(pump_until([&] { return commands_ > commands_before + 10; }, kStartTimeout)) << controller->log();
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  ASSERT_TRUE(pump_until(
      [this] {
        publish_safety_command(safety_command_t::REQUEST_CLEAR);
        pump_until([] { return false; }, 0.1);
        return safety_.state == safety_t::STATE_OK;
      },
      kStartTimeout))
      << safety_.reason;
  EXPECT_FALSE(safety_.latched);

  const ExitStatus stopped = controller->stop(SIGTERM, kStopTimeout);
  EXPECT_TRUE(stopped.exited);
  EXPECT_EQ(stopped.code, 0);
  const ExitStatus exit = monitor_->stop(SIGTERM, kStopTimeout);
  EXPECT_TRUE(exit.exited);
  EXPECT_EQ(exit.code, 0);
}

}  // namespace
}  // namespace trocar::integration
