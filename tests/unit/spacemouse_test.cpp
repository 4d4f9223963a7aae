// SpaceMouseMapper and its config: axes to v_u (deadband, scale, sign, clamp), the hold and RCM
// buttons, re-arming at rest, the timeout, and config/teleop/spacemouse.yaml's validation.
#include "spacemouse.hpp"

#include <gtest/gtest.h>

#include <array>
#include <string>

#include "trocar/error.hpp"

namespace trocar {
namespace {

//! A config with easy numbers: full scale 300 counts, deadband 0 or 30, no decay unless asked.
SpaceMouseConfig test_config() {
  SpaceMouseConfig c;
  c.full_scale = 300.0;
  c.components[0] = {2, -1.0, 30.0, 0.009};  // insertion on z, inverted [m/s]
  c.components[1] = {5, 1.0, 0.0, 0.3};      // about a_t on rz [rad/s]
  c.components[2] = {3, 1.0, 0.0, 0.3};      // about o_t on rx
  c.components[3] = {4, -1.0, 0.0, 0.3};     // about n_t on ry
  c.max_insertion_speed = 0.01;
  c.max_angular_rate = 0.2;
  c.hold_button = 0;
  c.rcm_button = 1;
  c.timeout_us = 100'000;
  c.decay_us = 0;
  return c;
}

const std::string kValidYaml =
    "full_scale: 300\n"
    "insertion: {axis: z, sign: -1, deadband: 30, scale: 0.009}\n"
    "about_a: {axis: rz, sign: 1, deadband: 0, scale: 0.3}\n"
    "about_o: {axis: 3, sign: 1, deadband: 0, scale: 0.3}\n"
    "about_n: {axis: ry, sign: -1, deadband: 0, scale: 0.3}\n"
    "max_insertion_speed: 0.01\nmax_angular_rate: 0.2\nhold_button: 0\nrcm_button: 1\n"
    "timeout: 0.1\ndecay: 0\n";

//! A mapper that has seen the cap at rest at t = 0.
SpaceMouseMapper armed(const SpaceMouseConfig& config) {
  SpaceMouseMapper mapper(config);
  mapper.on_motion({}, 0);
  return mapper;
}

std::string config_error(const std::string& yaml) {
  try {
    parse_spacemouse_config(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return at == std::string::npos ? text : text.replace(at, from.size(), to);
}

TEST(SpaceMouseMapper, EachComponentFollowsItsAxisWithSignScaleAndDeadband) {
  SpaceMouseMapper mapper = armed(test_config());
  // z = -165: 135 counts past the deadband of 30, of 270 to full scale: half of 0.009, sign -1 -> +.
  mapper.on_motion({0, 0, -165, 150, -150, 30}, 1000);
  const std::array<double, 4> v = mapper.v_u(1000);
  EXPECT_NEAR(v[0], 0.0045, 1e-15);
  EXPECT_NEAR(v[1], 0.03, 1e-15);  // rz 30 of 300 x 0.3
  EXPECT_NEAR(v[2], 0.15, 1e-15);  // rx
  EXPECT_NEAR(v[3], 0.15, 1e-15);  // ry -150 with sign -1
  // Inside the deadband: 0; just past it: a small value, not a step to the deadband's fraction.
  mapper.on_motion({0, 0, 30, 0, 0, 0}, 2000);
  EXPECT_EQ(mapper.v_u(2000)[0], 0.0);
  mapper.on_motion({0, 0, 33, 0, 0, 0}, 3000);
  EXPECT_NEAR(mapper.v_u(3000)[0], -0.009 * 3.0 / 270.0, 1e-15);
  // Unmapped axes (x, y) move nothing.
  mapper.on_motion({300, -300, 0, 0, 0, 0}, 4000);
  EXPECT_EQ(mapper.v_u(4000), (std::array<double, 4>{}));
}

TEST(SpaceMouseMapper, ClampsToTheConfiguredLimitsBeyondFullScale) {
  SpaceMouseMapper mapper = armed(test_config());
  mapper.on_motion({0, 0, -2000, 2000, 0, -300}, 1000);
  const std::array<double, 4> v = mapper.v_u(1000);
  EXPECT_EQ(v[0], 0.009);  // full scale, under the 0.01 m/s clamp
  EXPECT_EQ(v[1], -0.2);   // 0.3 rad/s at full scale, clamped to 0.2
  EXPECT_EQ(v[2], 0.2);
}

TEST(SpaceMouseMapper, MotionDecaysToZeroWhenNoEventArrivesForTheTimeout) {
  SpaceMouseConfig config = test_config();
  config.decay_us = 100'000;
  SpaceMouseMapper mapper = armed(config);
  mapper.on_motion({0, 0, 0, 150, 0, 0}, 1'000'000);
  EXPECT_NEAR(mapper.v_u(1'100'000)[2], 0.15, 1e-15) << "held for the timeout";
  EXPECT_NEAR(mapper.v_u(1'150'000)[2], 0.075, 1e-15) << "half way through the decay";
  EXPECT_EQ(mapper.v_u(1'200'000)[2], 0.0);
  EXPECT_FALSE(mapper.active(1'200'000));
  EXPECT_TRUE(mapper.active(1'199'000));
  mapper.on_motion({0, 0, 0, 150, 0, 0}, 2'000'000);  // a new event: moving again
  EXPECT_TRUE(mapper.active(2'000'000));
}

TEST(SpaceMouseMapper, StaysStillUntilTheCapWasSeenAtRest) {
  SpaceMouseMapper mapper(test_config());
  EXPECT_FALSE(mapper.armed());
  mapper.on_motion({0, 0, -300, 0, 0, 0}, 1000);  // teleop started while the cap was pushed
  EXPECT_FALSE(mapper.active(1000));
  mapper.on_motion({0, 0, 20, 0, 0, 0}, 2000);  // inside the deadband: at rest
  EXPECT_TRUE(mapper.armed());
  mapper.on_motion({0, 0, -300, 0, 0, 0}, 3000);
  EXPECT_EQ(mapper.v_u(3000)[0], 0.009);
  mapper.reset();  // the daemon went away
  EXPECT_FALSE(mapper.active(3000));
  mapper.on_motion({0, 0, -300, 0, 0, 0}, 4000);
  EXPECT_FALSE(mapper.active(4000)) << "a cap still pushed after a reconnect moves nothing";
}

TEST(SpaceMouseMapper, HoldButtonRequestsHoldAndZeroesMotionRcmButtonRequestsRcm) {
  SpaceMouseMapper mapper = armed(test_config());
  mapper.on_motion({0, 0, 0, 300, 0, 0}, 1000);
  ASSERT_TRUE(mapper.active(1000));
  EXPECT_EQ(mapper.on_button(1, true), SpaceMouseAction::kRequestRcm);
  EXPECT_TRUE(mapper.active(1000)) << "RCM does not stop the motion";
  EXPECT_EQ(mapper.on_button(1, false), SpaceMouseAction::kNone) << "releases ask nothing";
  EXPECT_EQ(mapper.on_button(7, true), SpaceMouseAction::kNone);
  EXPECT_EQ(mapper.on_button(0, true), SpaceMouseAction::kRequestHold);
  EXPECT_FALSE(mapper.active(1000));
  EXPECT_FALSE(mapper.armed());
}

TEST(SpaceMouseConfig, ParsesTheFileAndTheShippedConfigIsValid) {
  const SpaceMouseConfig c = parse_spacemouse_config(kValidYaml, "test.yaml");
  EXPECT_EQ(c.components[0].axis, 2);
  EXPECT_EQ(c.components[0].sign, -1.0);
  EXPECT_EQ(c.components[1].axis, 5);
  EXPECT_EQ(c.components[2].axis, 3);
  EXPECT_EQ(c.components[3].scale, 0.3);
  EXPECT_EQ(c.timeout_us, 100'000);
  EXPECT_EQ(c.decay_us, 0);
  const SpaceMouseConfig shipped = load_spacemouse_config(TROCAR_SOURCE_DIR "/config/teleop/spacemouse.yaml");
  EXPECT_LE(shipped.max_insertion_speed, kControllerMaxInsertionSpeed);
  EXPECT_GT(shipped.timeout_us, 0);
}

TEST(SpaceMouseConfig, BadFieldsAreNamedWithTheirValueAndWhatWasExpected) {
  struct Case {
    std::string from, to, expected;
  };
  const Case cases[] = {
      {"deadband: 30", "deadband: 300", "test.yaml: insertion.deadband = 300: expected a finite value in [0, 299]"},
      {"axis: rz", "axis: w", "about_a.axis: 'w': expected one of x, y, z, rx, ry, rz"},
      {"axis: 3", "axis: rz", "about_o.axis = rz: expected an axis no other component uses (about_a uses it)"},
      {"sign: -1, deadband: 30", "sign: 2, deadband: 30", "insertion.sign = 2: expected 1 or -1"},
      {"scale: 0.009", "scale: -1", "insertion.scale = -1: expected a finite value in (0, 100]"},
      {"max_insertion_speed: 0.01", "max_insertion_speed: 0.1",
       "max_insertion_speed = 0.1: expected a finite value in (0, 0.05] m/s (the rcm_controller rejects"},
      {"max_angular_rate: 0.2", "max_angular_rate: 2", "max_angular_rate = 2: expected a finite value in (0, 1]"},
      {"rcm_button: 1", "rcm_button: 0", "rcm_button = 0: expected a button other than hold_button"},
      {"hold_button: 0", "hold_button: 1.5", "hold_button: 1.5: expected a whole number in [0, 31]"},
      {"timeout: 0.1", "timeout: 0", "timeout = 0: expected a finite value in (0, 5] s"},
      {"decay: 0", "decay: -1", "decay = -1: expected a finite value in [0, 5] s"},
      {"full_scale: 300", "full_scale: big", "full_scale: 'big' is not a number"},
      {"decay: 0", "decay: 0\nextra: 1", "extra: unknown key"},
      {"timeout: 0.1\n", "", "timeout: missing"},
  };
  for (const Case& c : cases) {
    const std::string message = config_error(replaced(kValidYaml, c.from, c.to));
    EXPECT_NE(message.find(c.expected), std::string::npos) << c.to << " gave: " << message;
    EXPECT_EQ(message.rfind("spacemouse: ", 0), 0U) << message;
  }
  SpaceMouseConfig config = test_config();
  config.components[2].axis = 6;
  EXPECT_THROW(SpaceMouseMapper{config}, ConfigError);
}

}  // namespace
}  // namespace trocar
