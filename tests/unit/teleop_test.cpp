// TeleopKeys: the key map and the release of a component when its key stops repeating.
#include "teleop.hpp"

#include <gtest/gtest.h>

#include <array>
#include <limits>

#include "trocar/error.hpp"

namespace trocar {
namespace {

constexpr double kSpeed = 0.005;   // [m/s]
constexpr double kRate = 0.1;      // [rad/s]
constexpr double kRelease = 0.7;   // [s]

TEST(TeleopKeys, EachAxisKeySetsItsComponentWithItsSign) {
  TeleopKeys keys(kSpeed, kRate, kRelease);
  EXPECT_EQ(keys.on_key('w', 0.0), TeleopAction::kMotion);
  EXPECT_EQ(keys.v_u(0.0), (std::array<double, 4>{kSpeed, 0, 0, 0}));
  keys.on_key('s', 0.0);
  EXPECT_EQ(keys.v_u(0.0)[0], -kSpeed);
  keys.on_key('i', 0.0);
  keys.on_key('l', 0.0);
  keys.on_key('U', 0.0);  // upper case works too
  EXPECT_EQ(keys.v_u(0.0), (std::array<double, 4>{-kSpeed, kRate, -kRate, kRate}));
  keys.on_key('k', 0.0);
  keys.on_key('j', 0.0);
  keys.on_key('o', 0.0);
  EXPECT_EQ(keys.v_u(0.0), (std::array<double, 4>{-kSpeed, -kRate, kRate, -kRate}));
}

TEST(TeleopKeys, ComponentsReleaseOneByOneWhenTheirKeysStopRepeating) {
  TeleopKeys keys(kSpeed, kRate, kRelease);
  keys.on_key('w', 0.0);
  keys.on_key('i', 0.5);
  EXPECT_TRUE(keys.active(0.6));
  EXPECT_EQ(keys.v_u(0.9), (std::array<double, 4>{0, kRate, 0, 0})) << "w released, i still repeating";
  EXPECT_FALSE(keys.active(1.3));
  keys.on_key('w', 2.0);  // autorepeat keeps it alive
  keys.on_key('w', 2.6);
  EXPECT_EQ(keys.v_u(3.2)[0], kSpeed);
}

TEST(TeleopKeys, SpaceAndQuitStopAtOnceAndOtherKeysAreCommands) {
  TeleopKeys keys(kSpeed, kRate, kRelease);
  keys.on_key('w', 0.0);
  EXPECT_EQ(keys.on_key(' ', 0.1), TeleopAction::kStop);
  EXPECT_FALSE(keys.active(0.1));
  keys.on_key('w', 0.2);
  EXPECT_EQ(keys.on_key('q', 0.3), TeleopAction::kQuit);
  EXPECT_FALSE(keys.active(0.3));
  EXPECT_EQ(keys.on_key('r', 0.4), TeleopAction::kRequestRcm);
  EXPECT_EQ(keys.on_key('h', 0.4), TeleopAction::kRequestHold);
  EXPECT_EQ(keys.on_key('?', 0.4), TeleopAction::kHelp);
  EXPECT_EQ(keys.on_key('x', 0.4), TeleopAction::kNone);
  EXPECT_FALSE(keys.active(0.4));
  EXPECT_NE(TeleopKeys::help().find("space stop"), std::string::npos);
}

TEST(TeleopKeys, NonPositiveMagnitudesAreRefusedByFlag) {
  try {
    TeleopKeys keys(-1.0, kRate, kRelease);
    FAIL() << "negative speed accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("--speed -1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(TeleopKeys(kSpeed, 0.0, kRelease), InvalidArgument);
  EXPECT_THROW(TeleopKeys(kSpeed, kRate, std::numeric_limits<double>::infinity()), InvalidArgument);
}

}  // namespace
}  // namespace trocar
