// The incision check shared by the monitor and the controller: shape, announced velocity, and the
// centre's motion over receive time (a walk of small steps is caught), and the drift bound.

#include "trocar/service/incision_guard.hpp"

#include <gtest/gtest.h>

#include <string>

#include "trocar/error.hpp"

namespace trocar::service {
namespace {

constexpr int64_t kMs = 1000;

incision_t ring_at(double x, int64_t seq = 0) {
  incision_t msg{};
  msg.utime = 1'700'000'000'000'000;  // the same utime for every message: the guard must not care
  msg.seq = seq;
  msg.centre[0] = x;
  msg.centre[1] = -0.10653;
  msg.centre[2] = 0.15187;
  const double r[9] = {0, 0, 1, 0, 1, 0, -1, 0, 0};
  for (int i = 0; i < 9; ++i) msg.rotation[i] = r[i];
  msg.radius = 0.045;
  msg.tube_radius = 0.005;
  return msg;
}

TEST(IncisionGuard, TwentyStepsOf4p9MillimetresAtOnceAreNotAllAccepted) {
  IncisionGuard guard;  // max_jump 5 mm, 0.05 m/s
  guard.reset(Eigen::Vector3d(0.1444, -0.10653, 0.15187), 0);
  double applied = 0.1444;
  int accepted = 0;
  for (int i = 1; i <= 20; ++i) {
    const incision_t msg = ring_at(0.1444 + 0.0049 * i, i);
    const int64_t now = 1000 * kMs + i * 10;  // 10 us apart: a burst
    if (guard.check(msg, now).ok()) {
      guard.accept(msg, now);
      applied = msg.centre[0];
      ++accepted;
    }
  }
  EXPECT_LE(accepted, 1);
  EXPECT_LE(applied - 0.1444, 0.005 + 1e-9) << "the walk moved the incision by " << applied - 0.1444 << " m";
}

TEST(IncisionGuard, WalkOfSmallStepsIsBoundedBySpeedTimesReceiveTime) {
  IncisionGuard guard;
  guard.reset(Eigen::Vector3d(0.0, -0.10653, 0.15187), 0);
  double applied = 0.0;
  for (int i = 1; i <= 200; ++i) {
    const incision_t msg = ring_at(0.0001 * i, i);  // 0.1 mm per ms: twice max_incision_speed
    const int64_t now = i * kMs;                    // 200 ms in all
    if (guard.check(msg, now).ok()) {
      guard.accept(msg, now);
      applied = msg.centre[0];
    }
  }
  // The walk asks for 20 mm; at most 5 mm + 0.05 m/s x 0.2 s = 15 mm may pass. It follows until
  // the burst allowance is spent (10 mm at 100 ms), then falls behind for good.
  EXPECT_LE(applied, 0.015 + 1e-9);
  EXPECT_NEAR(applied, 0.010, 2e-4);
}

TEST(IncisionGuard, BreathingAtFiftyHertzIsAccepted) {
  IncisionGuard guard;
  guard.reset(Eigen::Vector3d(0.0, -0.10653, 0.15187), 0);
  for (int i = 1; i <= 500; ++i) {  // 5 mm amplitude at 0.25 Hz, 10 s
    const double t = i * 0.02;
    incision_t msg = ring_at(0.005 * std::sin(2 * 3.141592653589793 * 0.25 * t), i);
    msg.linear_velocity[0] = 0.005 * 2 * 3.141592653589793 * 0.25 * std::cos(2 * 3.141592653589793 * 0.25 * t);
    const int64_t now = i * 20 * kMs;
    const Verdict v = guard.check(msg, now);
    ASSERT_TRUE(v.ok()) << "sample " << i << ": " << v.what();
    guard.accept(msg, now);
  }
}

TEST(IncisionGuard, DriftFromTheAnchorIsBounded) {
  IncisionLimits limits;
  limits.max_drift = 0.01;
  IncisionGuard guard(limits);
  guard.reset(Eigen::Vector3d(0.0, -0.10653, 0.15187), 0);
  guard.anchor(Eigen::Vector3d(0.0, -0.10653, 0.15187));
  int64_t now = 0;
  double x = 0.0;
  for (int i = 1; i <= 50; ++i) {  // 1 mm every 100 ms: 10 mm/s, well inside the speed bound
    now += 100 * kMs;
    const incision_t msg = ring_at(x + 0.001, i);
    const Verdict v = guard.check(msg, now);
    if (!v.ok()) {
      EXPECT_EQ(v.reason, Reject::kOutOfRange);
      EXPECT_NE(std::string(v.what()).find("max_incision_drift"), std::string::npos) << v.what();
      break;
    }
    guard.accept(msg, now);
    x += 0.001;
  }
  EXPECT_NEAR(x, 0.01, 1e-9);
  EXPECT_NEAR(guard.drift(), 0.01, 1e-9);
  guard.release_anchor();
  EXPECT_TRUE(guard.check(ring_at(x + 0.001), now + 100 * kMs).ok());
}

TEST(IncisionGuard, AnnouncedVelocityAboveTheBoundIsRejectedNamingIt) {
  IncisionGuard guard;
  incision_t msg = ring_at(0.0);
  msg.linear_velocity[2] = 0.2;
  const Verdict v = guard.check(msg, 0);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_NE(std::string(v.what()).find("max_incision_speed"), std::string::npos) << v.what();
}

TEST(IncisionGuard, ShapeIsCheckedByCheckIncision) {
  IncisionGuard guard;
  incision_t msg = ring_at(0.0);
  msg.tube_radius = msg.radius;
  const Verdict v = guard.check(msg, 0);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_NE(std::string(v.what()).find("tube_radius"), std::string::npos) << v.what();
}

TEST(IncisionGuard, FirstIncisionWithoutAnyResetIsBoundedByShapeAndSpeedOnly) {
  IncisionGuard guard;
  EXPECT_TRUE(guard.check(ring_at(1.0), 0).ok());
}

TEST(IncisionGuard, RingSizeOfALiveIncisionDoesNotChange) {
  IncisionGuard guard;
  guard.reset(ring_at(0.0), 0);
  incision_t wider = ring_at(0.0, 1);
  wider.radius = 0.30;  // same centre: a ring that no longer touches the link it was near
  const Verdict v = guard.check(wider, 1 * kMs);
  EXPECT_EQ(v.reason, Reject::kOutOfRange);
  EXPECT_NE(std::string(v.what()).find("keeps its size"), std::string::npos) << v.what();
  incision_t thinner = ring_at(0.0, 2);
  thinner.tube_radius = 0.0;
  EXPECT_FALSE(guard.check(thinner, 2 * kMs).ok());
}

TEST(IncisionGuard, SizeIsBoundedFromTheFirstAcceptedIncisionAfterACentreOnlyReset) {
  IncisionGuard guard;
  guard.reset(Eigen::Vector3d(0.0, -0.10653, 0.15187), 0);
  const incision_t first = ring_at(0.0, 1);
  ASSERT_TRUE(guard.check(first, kMs).ok());
  guard.accept(first, kMs);
  incision_t wider = ring_at(0.0, 2);
  wider.radius = 0.05;
  EXPECT_FALSE(guard.check(wider, 2 * kMs).ok());
}

TEST(IncisionGuard, RingFrameTurnIsBoundedOverReceiveTimeLikeTheCentre) {
  IncisionGuard guard;  // 0.05 rad at once + 1 rad/s
  guard.reset(ring_at(0.0), 0);
  double applied = 0.0;
  for (int i = 1; i <= 100; ++i) {  // 0.01 rad per ms about the ring's x axis: 10 rad/s asked
    const double a = 0.01 * i;
    incision_t msg = ring_at(0.0, i);
    const Eigen::Matrix3d r0 = (Eigen::Matrix3d() << 0, 0, 1, 0, 1, 0, -1, 0, 0).finished();
    const Eigen::Matrix3d r = r0 * Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).toRotationMatrix();
    for (int k = 0; k < 9; ++k) msg.rotation[k] = r(k / 3, k % 3);
    const int64_t now = i * kMs;
    if (guard.check(msg, now).ok()) {
      guard.accept(msg, now);
      applied = a;
    }
  }
  EXPECT_LE(applied, 0.05 + 1.0 * 0.1 + 1e-9) << "the frame turned " << applied << " rad in 0.1 s";
  EXPECT_GT(applied, 0.04);
}

TEST(IncisionLimits, ValidateNamesTheField) {
  IncisionLimits limits;
  limits.max_jump = -1.0;
  try {
    limits.validate("rcm_controller");
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("rcm_controller: max_incision_jump = -1"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace trocar::service
