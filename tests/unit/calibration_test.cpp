// Calibration mapping joint angle <-> pulse, its YAML loader and the lab_arm file.
#include "calibration.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>

#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"

namespace trocar::bridge {
namespace {

constexpr double kTol = 1e-9;
constexpr double kDeg = std::numbers::pi / 180.0;

const std::string kLabArm = std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml";

std::string six(const std::string& joint) {
  std::string out = "arm: test\njoints:\n";
  for (int i = 0; i < 6; ++i) out += "  - " + joint + "\n";
  return out;
}

const std::string kJoint = "{zero_us: 1500, direction: 1, us_per_rad: 500, min_us: 1000, max_us: 2000}";

void expect_error(const std::string& yaml, const std::string& part) {
  try {
    parse_calibration(yaml, "test.yaml");
    FAIL() << "accepted: " << yaml;
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("test.yaml"), std::string::npos) << e.what();
  }
}

TEST(Calibration, MapsAnglesToRoundedPulsesAndBack) {
  const Calibration c = parse_calibration(six(kJoint), "test.yaml");
  const double q[6] = {0.0, 0.1, -0.1, 0.2001, 1.0, -1.0};
  Pulses p{};
  ASSERT_EQ(c.to_pulses(q, p), MapStatus::kOk);
  const Pulses expected = {1500, 1550, 1450, 1600, 2000, 1000};
  EXPECT_EQ(p, expected);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(c.to_angle(i, 1550.0), 0.1, kTol);
}

TEST(Calibration, ReversedDirectionMirrorsThePulse) {
  const Calibration c =
      parse_calibration(six("{zero_us: 1500, direction: -1, us_per_deg: 5, min_us: 1000, max_us: 2000}"), "t");
  const double q[6] = {10 * kDeg, 0, 0, 0, 0, 0};
  Pulses p{};
  ASSERT_EQ(c.to_pulses(q, p), MapStatus::kOk);
  EXPECT_EQ(p[0], 1450);
  EXPECT_NEAR(c.to_angle(0, 1450.0), 10 * kDeg, kTol);
}

TEST(Calibration, PulseOutsideTheLimitsIsRejectedNeverClamped) {
  const Calibration c = parse_calibration(six(kJoint), "test.yaml");
  const double q[6] = {0, 0, 0, 1.002, 0, 0};  // 2001 us
  Pulses p{};
  p.fill(7);
  int bad = -1;
  double pulse = 0.0;
  EXPECT_EQ(c.to_pulses(q, p, &bad, &pulse), MapStatus::kOutOfRange);
  EXPECT_EQ(bad, 3);
  EXPECT_NEAR(pulse, 2001.0, 1e-6);
  const double nan_q[6] = {0, NAN, 0, 0, 0, 0};
  EXPECT_EQ(c.to_pulses(nan_q, p, &bad), MapStatus::kNonFinite);
  EXPECT_EQ(bad, 1);
}

TEST(Calibration, LoaderNamesFileFieldValueAndExpectation) {
  expect_error(six("{zero_us: 1500, direction: 2, us_per_rad: 500, min_us: 1000, max_us: 2000}"),
               "joints[0].direction: 2: expected 1 or -1");
  expect_error(six("{zero_us: 1500, direction: 1, us_per_rad: 500, min_us: 400, max_us: 2000}"),
               "joints[0].min_us: 400: expected >= 500");
  expect_error(six("{zero_us: 1500, direction: 1, us_per_rad: 500, min_us: 1000, max_us: 2600}"), "max_us: 2600");
  expect_error(six("{zero_us: 1500, direction: 1, us_per_rad: 500, min_us: 2000, max_us: 1000}"),
               "expected < max_us");
  expect_error(six("{zero_us: 1500, direction: 1, us_per_rad: -5, min_us: 1000, max_us: 2000}"), "us_per_rad: -5");
  expect_error(six("{zero_us: 1500, direction: 1, us_per_rad: 500, us_per_deg: 5, min_us: 1000, max_us: 2000}"),
               "exactly one of us_per_rad");
  expect_error(six("{zero_us: 1500, direction: 1, us_per_rad: 500, min_us: 1000, max_us: 2000, offset: 3}"),
               "joints[0].offset: unknown key");
  expect_error(six("{zero_us: 1500, direction: 1, us_per_rad: 500, max_us: 2000}"), "joints[0].min_us: missing");
  expect_error(six("{zero_us: abc, direction: 1, us_per_rad: 500, min_us: 1000, max_us: 2000}"),
               "'abc' is not a number");
  expect_error(six(kJoint) + "extra: 1\n", "extra: unknown key");
  expect_error("arm: x\njoints:\n  - " + kJoint + "\n", "1 entries: expected 6");
}

TEST(Calibration, LabArmFileCoversEveryJointLimitInsideTheFirmwareHardLimits) {
  const Calibration c = load_calibration(kLabArm);
  const ArmModel arm = load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");
  EXPECT_EQ(c.arm, arm.name);
  for (const double* bound : {&arm.joints[0].q_min, &arm.joints[0].q_max}) (void)bound;
  double lo[6], hi[6];
  for (int i = 0; i < 6; ++i) {
    lo[i] = arm.joints[static_cast<std::size_t>(i)].q_min;
    hi[i] = arm.joints[static_cast<std::size_t>(i)].q_max;
  }
  Pulses p{};
  EXPECT_EQ(c.to_pulses(lo, p), MapStatus::kOk);
  EXPECT_EQ(c.to_pulses(hi, p), MapStatus::kOk);
  const wire::ConfigBody fw = c.firmware_config(wire::default_config());
  EXPECT_TRUE(wire::validate_config(fw));
}

TEST(Calibration, FormatThenParseGivesTheSameNumbers) {
  Calibration c = load_calibration(kLabArm);
  c.joints[2].zero_us = 1987.5;
  const Calibration back = parse_calibration(format_calibration(c, "round trip"), "formatted");
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(back.joints[i].zero_us, c.joints[i].zero_us, 1e-6);
    EXPECT_EQ(back.joints[i].direction, c.joints[i].direction);
    EXPECT_NEAR(back.joints[i].us_per_rad, c.joints[i].us_per_rad, 1e-6);
    EXPECT_EQ(back.joints[i].min_us, c.joints[i].min_us);
    EXPECT_EQ(back.joints[i].max_us, c.joints[i].max_us);
  }
}

}  // namespace
}  // namespace trocar::bridge
