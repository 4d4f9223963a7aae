// The one reader of numbers in config files and the one range check.

#include "trocar/config_value.hpp"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <numbers>
#include <string>

#include "trocar/error.hpp"

namespace trocar::config {
namespace {

std::string error_of(auto&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(ConfigValue, ReadsDecimalsAndPiExpressions) {
  EXPECT_DOUBLE_EQ(yaml_number(YAML::Load("1.5"), "c", "f.yaml", "x"), 1.5);
  EXPECT_DOUBLE_EQ(yaml_number(YAML::Load("-pi/2"), "c", "f.yaml", "x"), -std::numbers::pi / 2);
  EXPECT_DOUBLE_EQ(yaml_number(YAML::Load("pi*2"), "c", "f.yaml", "x"), 2 * std::numbers::pi);
  EXPECT_DOUBLE_EQ(yaml_number(YAML::Load("pi"), "c", "f.yaml", "x"), std::numbers::pi);
}

TEST(ConfigValue, RejectsTextTrailingCharactersAndInfinityNamingEverything) {
  EXPECT_EQ(error_of([] { yaml_number(YAML::Load("12cm"), "arm_sim", "a.yaml", "quantum"); }),
            "arm_sim: a.yaml: quantum: '12cm' is not a number (expected e.g. 1.5, pi/2, -pi/4)");
  EXPECT_NE(error_of([] { yaml_number(YAML::Load("pi/x"), "c", "s", "f"); }).find("'pi/x' is not a number"),
            std::string::npos);
  EXPECT_NE(error_of([] { yaml_number(YAML::Load("1e999"), "c", "s", "f"); }).find("not finite"), std::string::npos);
  EXPECT_NE(error_of([] { yaml_number(YAML::Node(), "c", "s", "f"); }).find("f: missing"), std::string::npos);
  EXPECT_NE(error_of([] { yaml_number(YAML::Load("[1, 2]"), "c", "s", "f"); }).find("a list is not a number"),
            std::string::npos);
}

TEST(ConfigValue, ListsNameTheItemAndCheckTheLength) {
  const auto v = yaml_numbers(YAML::Load("[1, 2, 3]"), "c", "s", "q", 3, 2.0);
  ASSERT_EQ(v.size(), 3u);
  EXPECT_DOUBLE_EQ(v[2], 6.0);
  EXPECT_NE(error_of([] { yaml_numbers(YAML::Load("[1, x]"), "c", "s", "q"); }).find("q[1]: 'x'"),
            std::string::npos);
  EXPECT_NE(error_of([] { yaml_numbers(YAML::Load("[1, 2]"), "c", "s", "q", 3); }).find("a list of 3 numbers"),
            std::string::npos);
  EXPECT_EQ(yaml_numbers(YAML::Load("4"), "c", "s", "q", 0, 1.0, true).size(), 1u);
}

TEST(ConfigValue, RangeChecksNameComponentFieldValueAndRange) {
  EXPECT_NO_THROW(check_range("rcm_controller", "rate", 500, 1, 1000, "Hz"));
  EXPECT_EQ(error_of([] { check_range("rcm_controller", "rate", 2000, 1, 1000, "Hz"); }),
            "rcm_controller: rate = 2000: expected a finite value in [1, 1000] Hz");
  EXPECT_NE(error_of([] { check_positive("m", "timeout", 0.0, 10, "s"); }).find("timeout = 0: expected a finite value in (0, 10] s"),
            std::string::npos);
  EXPECT_NE(error_of([] { check_range("m", "x", std::nan(""), 0, 1, ""); }).find("x = nan"), std::string::npos);
}

TEST(ConfigValue, SecondsRoundToMicroseconds) {
  EXPECT_EQ(to_us(0.2), 200'000);
  EXPECT_EQ(to_us(1.0000004), 1'000'000);
}

}  // namespace
}  // namespace trocar::config
