#pragma once

// What the integration tests that talk to running services over LCM share: handling the test's
// own LCM instance until a condition holds, a fixture that owns one on a unique URL, and the plan
// and TRACK request that set the arm moving. Header-only: each test links LCM through
// trocar::lcmtypes already.

#include <gtest/gtest.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <string>
#include <vector>

#include "process.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/plan_t.hpp"

namespace trocar::integration {

//! Handles messages on `lcm` until `pred` holds (true) or `timeout_s` [s] passed (pred's last value).
inline bool pump_until(lcm::LCM& lcm, const std::function<bool()>& pred, double timeout_s) {
  const double deadline = monotonic_s() + timeout_s;
  while (monotonic_s() < deadline) {
    lcm.handleTimeout(5);
    if (pred()) return true;
  }
  return pred();
}

//! Handles messages on `lcm` for `seconds` [s].
inline void pump_for(lcm::LCM& lcm, double seconds) {
  const double deadline = monotonic_s() + seconds;
  while (monotonic_s() < deadline) lcm.handleTimeout(5);
}

//! A test on a bus of its own: a unique udpm URL and the test's LCM instance on it. A fixture's
//! SetUp calls ASSERT_NO_FATAL_FAILURE(BusTest::SetUp()) before it subscribes.
class BusTest : public testing::Test {
 protected:
  void SetUp() override {
    url_ = udpm_url(unique_port());
    lcm_ = std::make_unique<lcm::LCM>(url_);
    ASSERT_TRUE(lcm_->good()) << url_;
  }

  bool pump_until(const std::function<bool()>& pred, double timeout_s) {
    return integration::pump_until(*lcm_, pred, timeout_s);
  }
  void pump_for(double seconds) { integration::pump_for(*lcm_, seconds); }

  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
};

//! A two-point plan from `q0` (measured in joint state `joint_state_seq`) that turns joint 1 by
//! `angle` [rad] in `duration` [s], the other joints still; joint 1's velocity at both points is
//! `speed` [rad/s] (0: from rest to rest).
inline plan_t joint1_turn_plan(const std::vector<double>& q0, int64_t joint_state_seq, const std::string& name,
                               double angle, double duration, double speed) {
  const int dof = static_cast<int>(q0.size());
  plan_t plan{};
  plan.utime = wall_utime();
  plan.seq = 1;
  plan.name = name;
  plan.joint_state_seq = joint_state_seq;
  plan.num_points = 2;
  plan.num_joints = dof;
  plan.time_from_start = {0.0, duration};
  plan.num_values = 2 * dof;
  for (int k = 0; k < 2; ++k) {
    for (std::size_t i = 0; i < q0.size(); ++i) {
      plan.positions.push_back(q0[i] + (i == 0 && k == 1 ? angle : 0.0));
      plan.velocities.push_back(i == 0 ? speed : 0.0);
    }
  }
  return plan;
}

//! The request to follow `plan` at its own pace (time scale 1), from `who`.
inline controller_request_t track_request(const plan_t& plan, const std::string& who) {
  controller_request_t track{};
  track.utime = wall_utime();
  track.seq = 1;
  track.mode = controller_request_t::MODE_TRACK;
  track.plan_seq = plan.seq;
  track.time_scale = 1.0;
  track.who = who;
  return track;
}

}  // namespace trocar::integration
