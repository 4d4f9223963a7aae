#include "trocar/config_value.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <numbers>
#include <sstream>

#include "trocar/error.hpp"

namespace trocar::config {
namespace {

constexpr const char* kExpectedNumber = " is not a number (expected e.g. 1.5, pi/2, -pi/4)";

// strtod rather than stod: an overflow ("1e999") becomes inf and is reported as not finite.
bool parse_decimal(const std::string& text, double& out) {
  if (text.empty() || std::isspace(static_cast<unsigned char>(text[0]))) return false;
  char* end = nullptr;
  out = std::strtod(text.c_str(), &end);
  return end == text.c_str() + text.size();
}

// "pi", "pi/x", "pi*x" after an optional sign; false when `body` does not start with pi.
bool parse_pi(const std::string& body, double& out, bool& malformed) {
  malformed = false;
  if (body.rfind("pi", 0) != 0) return false;
  const std::string rest = body.substr(2);
  out = std::numbers::pi;
  if (rest.empty()) return true;
  double factor = 0.0;
  if ((rest[0] != '/' && rest[0] != '*') || !parse_decimal(rest.substr(1), factor)) {
    malformed = true;
    return true;
  }
  out = rest[0] == '/' ? out / factor : out * factor;
  return true;
}

}  // namespace

std::string format(double value) {
  std::ostringstream out;
  out.precision(10);
  out << value;
  return out.str();
}

void fail(const std::string& component, const std::string& source, const std::string& field,
          const std::string& what) {
  throw ConfigError(component + ": " + (source.empty() ? "" : source + ": ") + field + ": " + what);
}

YAML::Node parse_yaml_map(const std::string& text, const std::string& component, const std::string& source,
                          const std::string& expected) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(component + ": " + source + ": not valid YAML at line " + std::to_string(e.mark.line + 1) +
                      ", column " + std::to_string(e.mark.column + 1) + ": " + e.msg);
  }
  if (!root.IsMap()) fail(component, source, "(top level)", "expected " + expected);
  return root;
}

YAML::Node load_yaml_map(const std::string& path, const std::string& component, const std::string& expected) {
  std::ifstream file(path);
  if (!file) throw ConfigError(component + ": " + path + ": cannot open file (expected a readable YAML file)");
  return parse_yaml_map(std::string(std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>()),
                        component, path, expected);
}

void reject_unknown_keys(const YAML::Node& map, const std::vector<std::string>& allowed, const std::string& component,
                         const std::string& source, const std::string& prefix) {
  for (const auto& entry : map) {
    const auto key = entry.first.as<std::string>();
    if (std::find(allowed.begin(), allowed.end(), key) != allowed.end()) continue;
    std::string expected;
    for (const std::string& name : allowed) expected += (expected.empty() ? "" : ", ") + name;
    fail(component, source, prefix + key, "unknown key (expected one of: " + expected + ")");
  }
}

double yaml_number(const YAML::Node& node, const std::string& component, const std::string& source,
                   const std::string& field) {
  if (!node.IsDefined() || node.IsNull()) fail(component, source, field, "missing (expected a number)");
  if (!node.IsScalar()) fail(component, source, field, std::string(node.IsSequence() ? "a list" : "a map") + kExpectedNumber);
  const std::string& text = node.Scalar();
  std::string compact;
  for (char c : text) {
    if (c != ' ') compact += c;
  }
  double sign = 1.0;
  std::string body = compact;
  if (!body.empty() && (body[0] == '-' || body[0] == '+')) {
    sign = body[0] == '-' ? -1.0 : 1.0;
    body = body.substr(1);
  }
  double value = 0.0;
  bool malformed = false;
  if (parse_pi(body, value, malformed)) {
    if (malformed) fail(component, source, field, "'" + text + "'" + kExpectedNumber);
    value *= sign;
  } else if (!parse_decimal(compact, value)) {
    fail(component, source, field, "'" + text + "'" + kExpectedNumber);
  }
  if (!std::isfinite(value)) fail(component, source, field, "'" + text + "' is not finite");
  return value;
}

std::vector<double> yaml_numbers(const YAML::Node& node, const std::string& component, const std::string& source,
                                 const std::string& field, std::size_t expected, double scale, bool allow_scalar) {
  std::vector<double> out;
  if (allow_scalar && node.IsDefined() && node.IsScalar()) {
    out.push_back(scale * yaml_number(node, component, source, field));
    return out;
  }
  if (!node.IsDefined() || !node.IsSequence() || (expected != 0 && node.size() != expected)) {
    fail(component, source, field,
         expected != 0 ? "expected a list of " + std::to_string(expected) + " numbers"
                       : (allow_scalar ? "expected a number or a list of numbers" : "expected a list of numbers"));
  }
  for (std::size_t i = 0; i < node.size(); ++i) {
    out.push_back(scale * yaml_number(node[i], component, source, field + "[" + std::to_string(i) + "]"));
  }
  return out;
}

void check_range(const std::string& component, const std::string& field, double value, double lo, double hi,
                 const std::string& unit) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    throw ConfigError(component + ": " + field + " = " + format(value) + ": expected a finite value in [" +
                      format(lo) + ", " + format(hi) + "]" + (unit.empty() ? "" : " " + unit));
  }
}

void check_positive(const std::string& component, const std::string& field, double value, double max,
                    const std::string& unit) {
  if (!std::isfinite(value) || value <= 0.0 || value > max) {
    throw ConfigError(component + ": " + field + " = " + format(value) + ": expected a finite value in (0, " +
                      format(max) + "]" + (unit.empty() ? "" : " " + unit));
  }
}

int64_t to_us(double seconds) { return static_cast<int64_t>(std::llround(seconds * 1e6)); }

}  // namespace trocar::config
