// The real trocar-distance-monitor and trocar-arm-sim over UDP multicast (a unique port per test):
// clearance on every joint state, an incision walked onto the arm latches a STOP, a clear after it
// walked away releases it and is named in the next verdict, an incision that jumps is rejected
// and stops; garbage (unsigned, and signed by a key holder) is counted; a killed
// trocar-rcm-controller is reported lost (STOP) until one is back and a clear arrives; clean exit
// on SIGTERM. What the test publishes is signed with the system key (TestWriter); a clear names
// the monitor and the latch of the last verdict heard.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <lcm/lcm-cpp.hpp>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/clearance.hpp"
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
constexpr double kTubeRadius = 0.001;  // [m]
// The first test lets the incision move at 1 m/s and 0.1 m at once; it walks the ring 0.02 m per
// 50 ms (0.4 m/s), so that late or bunched datagrams stay within the bound.
constexpr double kWalkStep = 0.02;    // [m]
constexpr double kWalkPeriod = 0.05;  // [s]
constexpr double kAway = 0.15;        // distance of the ring from where it touches link 4 [m]

class DistanceMonitorProcess : public testing::Test {
 protected:
  void SetUp() override {
    arm_ = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
    url_ = udpm_url(unique_port());
    lcm_ = std::make_unique<lcm::LCM>(url_);
    ASSERT_TRUE(lcm_->good()) << url_;
    writer_ = std::make_unique<TestWriter>(*lcm_);
    lcm_->subscribe("TROCAR_JOINT_STATE", &DistanceMonitorProcess::on_state, this);
    lcm_->subscribe("TROCAR_CLEARANCE", &DistanceMonitorProcess::on_clearance, this);
    lcm_->subscribe("TROCAR_SAFETY", &DistanceMonitorProcess::on_safety, this);
    lcm_->subscribe("TROCAR_HEARTBEAT", &DistanceMonitorProcess::on_heartbeat, this);
    lcm_->subscribe("TROCAR_JOINT_COMMAND", &DistanceMonitorProcess::on_command, this);
    sim_ = std::make_unique<ChildProcess>(TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_},
                                          log_path("arm_sim"));
    ASSERT_TRUE(pump_until([this] { return states_ > 0; }, kStartTimeout)) << "no joint state";
  }

  //! Starts the monitor on url_ with `flags` besides --lcm-url.
  void start_monitor(std::vector<std::string> flags = {}) {
    flags.insert(flags.begin(), {"--lcm-url", url_});
    monitor_ = std::make_unique<ChildProcess>(TROCAR_DISTANCE_MONITOR_EXE, flags, log_path("distance_monitor"));
  }

  void TearDown() override {
    if (monitor_ && HasFailure()) std::cerr << "--- monitor log ---\n" << monitor_->log();
  }

  bool pump_until(const std::function<bool()>& pred, double timeout_s) {
    const double deadline = monotonic_s() + timeout_s;
    while (monotonic_s() < deadline) {
      lcm_->handleTimeout(5);
      if (playing_arm_) play_arm();
      if (pred()) return true;
      if (monitor_ && !monitor_->running()) return false;
    }
    return pred();
  }

  //! The test as the arm (trocar-arm-sim stopped): the last state heard, again every 10 ms, signed.
  void play_arm() {
    const double now = monotonic_s();
    if (now - last_played_ < 0.01) return;
    last_played_ = now;
    joint_state_t msg = arm_state_;
    msg.utime = wall_utime();
    msg.seq = ++arm_seq_;
    EXPECT_TRUE(writer_->publish("TROCAR_JOINT_STATE", msg));
  }

  //! The ring (axis along z) whose core circle passes through `point`, moved by `offset`.
  static Ring ring_through(const Eigen::Vector3d& point, const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
    return make_ring(point - kRingRadius * Eigen::Vector3d::UnitX() + offset, Eigen::Matrix3d::Identity(), kRingRadius,
                     kTubeRadius);
  }

  void publish_incision(const Ring& ring) {
    incision_t msg{};
    msg.utime = wall_utime();
    msg.seq = incision_seq_++;
    for (int i = 0; i < 3; ++i) {
      msg.centre[i] = ring.center[i];
      for (int j = 0; j < 3; ++j) msg.rotation[3 * i + j] = ring.rotation(i, j);
    }
    msg.radius = ring.radius;
    msg.tube_radius = ring.tube_radius;
    EXPECT_TRUE(writer_->publish("TROCAR_INCISION", msg));
  }

  //! Moves the ring from `from` to `to` in steps of kWalkStep every kWalkPeriod.
  void walk_incision(const Ring& from, const Ring& to) {
    const Eigen::Vector3d delta = to.center - from.center;
    const int steps = std::max(1, static_cast<int>(std::ceil(delta.norm() / kWalkStep)));
    Ring ring = from;
    for (int k = 1; k <= steps; ++k) {
      ring.center = from.center + delta * (static_cast<double>(k) / steps);
      publish_incision(ring);
      pump_until([] { return false; }, kWalkPeriod);
    }
  }

  //! Capsules of the arm at its current joint state.
  ArmCapsules capsules() {
    const Kinematics kin(arm_);
    JointVector q(arm_.dof());
    for (int i = 0; i < arm_.dof(); ++i) q[i] = state_.positions[static_cast<std::size_t>(i)];
    ArmFrames frames;
    EXPECT_EQ(kin.forward(q, frames), Status::kOk);
    ArmCapsules out;
    kin.capsules(frames, out);
    return out;
  }

  //! Of the six axis directions, the offset of kAway that takes the ring through `point` farthest
  //! from the arm.
  Eigen::Vector3d away_offset(const Eigen::Vector3d& point) {
    const ArmCapsules arm = capsules();
    Eigen::Vector3d best = Eigen::Vector3d::Zero();
    double best_clearance = -INFINITY;
    for (int axis = 0; axis < 3; ++axis) {
      for (double sign : {-1.0, 1.0}) {
        const Eigen::Vector3d offset = sign * kAway * Eigen::Vector3d::Unit(axis);
        ArmClearance c;
        if (arm_clearance(arm, ring_through(point, offset), c) == Status::kOk && c.clearance > best_clearance) {
          best_clearance = c.clearance;
          best = offset;
        }
      }
    }
    EXPECT_GT(best_clearance, 0.01) << "no direction takes the ring clear of the arm";
    return best;
  }

  //! A request; a clear names the monitor and latch of the last verdict (as `trocar safety clear`).
  void publish_safety_command(int8_t request) {
    safety_command_t msg = clear_request(safety_, command_seq_++, "distance_monitor_integration_test");
    msg.request = request;
    EXPECT_TRUE(writer_->publish("TROCAR_SAFETY_COMMAND", msg));
  }

  //! Middle of link 4's first capsule at the arm's current joint state.
  Eigen::Vector3d link_point() {
    const ArmCapsules arm = capsules();
    for (int k = 0; k < arm.count; ++k) {
      const Capsule& c = arm.items[static_cast<std::size_t>(k)];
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
  std::unique_ptr<TestWriter> writer_;  // incisions, operator requests and (play_arm) joint states
  std::unique_ptr<ChildProcess> sim_;
  std::unique_ptr<ChildProcess> monitor_;
  bool playing_arm_ = false;
  joint_state_t arm_state_{};
  int64_t arm_seq_ = 0;
  double last_played_ = 0.0;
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

TEST_F(DistanceMonitorProcess, IncisionWalkedOntoTheArmLatchesAStopThatAClearReleasesOnceWalkedAway) {
  // No configured ring: the first incision_t is taken wherever it is, later ones within the bounds.
  start_monitor({"--scenario", "", "--max-incision-speed", "1", "--max-incision-jump", "0.1"});
  ASSERT_TRUE(pump_until([this] { return safeties_ > 0; }, kStartTimeout)) << "no safety_t";
  EXPECT_EQ(clearances_, 0);  // nothing to measure against yet
  const Eigen::Vector3d point = link_point();
  const Ring on_link = ring_through(point);
  const Ring away = ring_through(point, away_offset(point));
  publish_incision(away);
  ASSERT_TRUE(pump_until([this] { return clearances_ > 10; }, kStartTimeout)) << "no clearance_t";
  EXPECT_EQ(clearance_.num_links, 7);
  EXPECT_EQ(clearance_.num_joints, 6);
  EXPECT_GT(clearance_.min_clearance, 0.01);

  // Start from a known OK: any start-up latch cleared, the clear named in the verdict.
  publish_safety_command(safety_command_t::REQUEST_CLEAR);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_OK; }, 2.0))
      << "state " << int(safety_.state) << ": " << safety_.reason;
  EXPECT_EQ(safety_.clear_seq, command_seq_ - 1);

  walk_incision(away, on_link);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_STOP; }, 2.0));
  EXPECT_TRUE(safety_.latched);
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_CLEARANCE) << safety_.reason;
  EXPECT_NE(safety_.reason.find("below stop threshold"), std::string::npos) << safety_.reason;
  ASSERT_TRUE(pump_until([this] { return clearance_.min_clearance < 0.0; }, 2.0)) << clearance_.min_clearance;

  // Walked away: still latched until the clear.
  walk_incision(on_link, away);
  ASSERT_TRUE(pump_until([this] { return clearance_.min_clearance > 0.01; }, 2.0));
  pump_until([] { return false; }, 0.2);
  EXPECT_EQ(safety_.state, safety_t::STATE_STOP);
  EXPECT_TRUE(safety_.latched);
  EXPECT_NE(heartbeat_.find("incisions_bounded=0"), std::string::npos) << heartbeat_;

  publish_safety_command(safety_command_t::REQUEST_CLEAR);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_OK; }, 2.0)) << safety_.reason;
  EXPECT_FALSE(safety_.latched);
  EXPECT_EQ(safety_.clear_seq, command_seq_ - 1);
  EXPECT_EQ(safety_.clear_writer, writer_->id());

  // Garbage on an input is counted, not fatal: from a key holder, and from anyone else.
  const std::vector<uint8_t> garbage = {0xde, 0xad, 0xbe, 0xef, 1, 2, 3, 4, 5};
  EXPECT_TRUE(writer_->publish_bytes("TROCAR_INCISION", with_tail(garbage)));
  lcm_->publish("TROCAR_INCISION", garbage.data(), static_cast<unsigned>(garbage.size()));
  EXPECT_TRUE(pump_until(
      [this] {
        return heartbeat_.find("TROCAR_INCISION.undecodable=1") != std::string::npos &&
               heartbeat_.find("TROCAR_INCISION.unsigned=1") != std::string::npos;
      },
      3.0))
      << heartbeat_;
  EXPECT_EQ(safety_.state, safety_t::STATE_OK);

  // Onto the arm in one jump (0.15 m > 0.1 m): not followed, counted, and a STOP of its own.
  publish_incision(on_link);
  ASSERT_TRUE(pump_until([this] { return safety_.state == safety_t::STATE_STOP; }, 2.0));
  EXPECT_EQ(safety_.cause, safety_t::CAUSE_INCISION) << safety_.reason;
  EXPECT_TRUE(pump_until(
      [this] {
        return heartbeat_.find("incisions_bounded=1") != std::string::npos &&
               heartbeat_.find("TROCAR_INCISION.out_of_range=1") != std::string::npos;
      },
      3.0))
      << heartbeat_;
  EXPECT_GT(clearance_.min_clearance, 0.01);  // still measured against the ring in use

  const ExitStatus exit = monitor_->stop(SIGTERM, kStopTimeout);
  EXPECT_FALSE(exit.timed_out);
  EXPECT_TRUE(exit.exited);
  EXPECT_EQ(exit.code, 0);
}

TEST_F(DistanceMonitorProcess, BadInputOnEveryChannelIsCountedAndDoesNotCrashIt) {
  // The test is the arm (a key holder's malformed joint states are judged by their content only
  // from the channel's one writer): trocar-arm-sim is stopped and its last state is repeated.
  arm_state_ = state_;
  ASSERT_EQ(sim_->stop(SIGTERM, kStopTimeout).code, 0);
  playing_arm_ = true;
  start_monitor();
  ASSERT_TRUE(pump_until([this] { return clearances_ > 10; }, kStartTimeout)) << "no clearance_t";
  joint_state_t nan_state = arm_state_;
  nan_state.utime = wall_utime();
  nan_state.seq = ++arm_seq_;
  nan_state.positions[2] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(writer_->publish("TROCAR_JOINT_STATE", nan_state));
  joint_state_t short_state = arm_state_;
  short_state.utime = wall_utime();
  short_state.seq = ++arm_seq_;
  short_state.num_joints = 5;
  short_state.names.pop_back();
  short_state.positions.pop_back();
  short_state.velocities.pop_back();
  EXPECT_TRUE(writer_->publish("TROCAR_JOINT_STATE", short_state));
  const std::vector<uint8_t> garbage = {0xde, 0xad, 0xbe, 0xef, 1, 2, 3, 4, 5};
  for (const char* channel :
       {"TROCAR_JOINT_STATE", "TROCAR_INCISION", "TROCAR_SAFETY_COMMAND", "TROCAR_JOINT_COMMAND", "TROCAR_HEARTBEAT"}) {
    EXPECT_TRUE(writer_->publish_bytes(channel, with_tail(garbage)));
    lcm_->publish(channel, garbage.data(), static_cast<unsigned>(garbage.size()));
    pump_until([] { return false; }, 0.005);
  }
  EXPECT_TRUE(pump_until(
      [this] {
        for (const std::string channel :
             {"TROCAR_JOINT_STATE", "TROCAR_INCISION", "TROCAR_SAFETY_COMMAND", "TROCAR_JOINT_COMMAND", "TROCAR_HEARTBEAT"}) {
          if (heartbeat_.find(channel + ".undecodable=1") == std::string::npos ||
              heartbeat_.find(channel + ".unsigned=1") == std::string::npos) {
            return false;
          }
        }
        return heartbeat_.find("TROCAR_JOINT_STATE.non_finite=1") != std::string::npos &&
               heartbeat_.find("TROCAR_JOINT_STATE.size_mismatch=1") != std::string::npos;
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
  start_monitor();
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
