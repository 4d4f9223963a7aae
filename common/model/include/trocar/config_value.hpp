#pragma once

// The one reader of trocar's configuration files (the YAML document, its keys, its numbers) and the
// one range check of config values, so every file and every service words its errors the same way:
//   "<component>: <source>: <field>: '<text>' is not a number (expected e.g. 1.5, pi/2, -pi/4)"
//   "<component>: <source>: <field>: unknown key (expected one of: a, b, c)"
//   "<component>: <field> = <value>: expected a finite value in [lo, hi] <unit>"

#include <cstdint>
#include <string>
#include <vector>

namespace YAML {
class Node;
}  // namespace YAML

namespace trocar::config {

//! `value` with 10 significant digits, as config errors print it.
std::string format(double value);

//! Throws the ConfigError "<component>: <source>: <field>: <what>" (source may be empty).
[[noreturn]] void fail(const std::string& component, const std::string& source, const std::string& field,
                       const std::string& what);

//! The YAML document `text` (from `source`, a path or a name for messages); its top level must be a
//! map, described by `expected` ("a map with arm and joints").
//! @throw trocar::ConfigError when it is not valid YAML (naming line and column) or not a map.
YAML::Node parse_yaml_map(const std::string& text, const std::string& component, const std::string& source,
                          const std::string& expected);

//! As parse_yaml_map(), from the file `path`.
//! @throw trocar::ConfigError also when the file cannot be read.
YAML::Node load_yaml_map(const std::string& path, const std::string& component, const std::string& expected);

//! @throw trocar::ConfigError "<component>: <source>: <prefix><key>: unknown key (expected one of:
//! <allowed>)" for the first key of `map` that is not in `allowed`.
void reject_unknown_keys(const YAML::Node& map, const std::vector<std::string>& allowed, const std::string& component,
                         const std::string& source, const std::string& prefix = "");

//! A finite number from a YAML scalar: a decimal number, or pi, ±pi/x, ±pi*x (tables as printed).
//! @throw trocar::ConfigError naming component, source, field and the text when it is missing,
//! not a scalar, not a number or not finite.
double yaml_number(const YAML::Node& node, const std::string& component, const std::string& source,
                   const std::string& field);

//! A list of numbers (or one scalar when `allow_scalar`), each times `scale`; `expected` = 0
//! accepts any length. Items are named field[i] in errors.
//! @throw trocar::ConfigError as yaml_number(), or for a wrong length or a non-list.
std::vector<double> yaml_numbers(const YAML::Node& node, const std::string& component, const std::string& source,
                                 const std::string& field, std::size_t expected = 0, double scale = 1.0,
                                 bool allow_scalar = false);

//! @throw trocar::ConfigError "<component>: <field> = <value>: expected a finite value in [lo, hi]
//! <unit>" unless lo <= value <= hi.
void check_range(const std::string& component, const std::string& field, double value, double lo, double hi,
                 const std::string& unit);

//! @throw trocar::ConfigError "... expected a finite value in (0, max] <unit>" unless 0 < value <= max.
void check_positive(const std::string& component, const std::string& field, double value, double max,
                    const std::string& unit);

//! Seconds to whole microseconds, rounded [us].
int64_t to_us(double seconds);

}  // namespace trocar::config
