#pragma once

// What the benchmark programs (trocar-bench, trocar-latency-bench) share around their figures: how
// busy the shared machine was, and main()'s handling of errors. Header-only, so each program
// links only what it measures.

#include <exception>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "trocar/error.hpp"

namespace trocar::bench {

//! The 1-, 5- and 15-minute load averages from /proc/loadavg, null when unreadable.
inline nlohmann::json load_average() {
  std::ifstream file("/proc/loadavg");
  double one = 0.0;
  double five = 0.0;
  double fifteen = 0.0;
  if (!(file >> one >> five >> fifteen)) return nullptr;
  return {one, five, fifteen};
}

//! Runs `body` (returning the exit code) as the body of main(): a trocar::Error is printed after
//! `program` and exits 2, any other exception exits 3.
template <typename Body>
int guarded_main(const char* program, Body&& body) {
  try {
    return body();
  } catch (const trocar::Error& e) {
    std::cerr << program << ": " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << program << ": unexpected error: " << e.what() << "\n";
  } catch (...) {
    std::cerr << program << ": unexpected error\n";
  }
  return 3;
}

}  // namespace trocar::bench
