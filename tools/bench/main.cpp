// trocar-bench: trocar's hot paths measured side by side with Orocos KDL and the report's method.
// flags → validate → run the chosen sections → print a table (default) or one JSON object (--json).

#include <sys/resource.h>
#include <CLI/CLI.hpp>

#include <chrono>
#include <ctime>
#include <functional>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include "bench_main.hpp"
#include "sections.hpp"
#include "trocar/error.hpp"

namespace {

using trocar::bench::load_average;
using trocar::bench::Options;
using trocar::bench::SectionResult;

struct Section {
  std::string name;
  std::function<SectionResult(const Options&)> run;
};

std::vector<Section> all_sections() {
  std::vector<Section> sections = {{"fk_jacobian", trocar::bench::run_fk_jacobian}};
#ifdef TROCAR_BENCH_HAS_DISTANCE
  sections.push_back({"segment_circle", trocar::bench::run_segment_circle});
  sections.push_back({"arm_clearance", trocar::bench::run_arm_clearance});
#endif
#ifdef TROCAR_BENCH_HAS_IK
  sections.push_back({"ik", trocar::bench::run_ik});
#endif
#ifdef TROCAR_BENCH_HAS_RCM
  sections.push_back({"rcm_step", trocar::bench::run_rcm_step});
#endif
  return sections;
}

// Sections the program knows about, whether or not this build could compile them.
std::vector<std::string> known_sections() {
  return {"fk_jacobian", "segment_circle", "arm_clearance", "ik", "rcm_step"};
}

std::string utc_now() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buffer;
}

// CPU time this process has used, user + system [s].
double process_cpu_seconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) { return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec); };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

int run(const Options& options, bool json, const std::string& only) {
  const std::vector<Section> sections = all_sections();
  nlohmann::json out = {{"tool", "trocar-bench"},
                        {"started_utc", utc_now()},
                        {"settings",
                         {{"poses", options.poses},
                          {"quick", options.quick},
                          {"kdl_restart_max_iter", options.kdl_restart_max_iter},
                          {"only", only.empty() ? nlohmann::json(nullptr) : nlohmann::json(only)},
                          {"config_dir", options.config_dir}}},
                        {"machine",
                         {{"hardware_concurrency", std::thread::hardware_concurrency()},
                          {"compiler", __VERSION__},
                          {"clock", "std::chrono::steady_clock"},
                          {"clock_overhead_ns", trocar::bench::clock_overhead_ns()},
                          {"load_average_at_start", load_average()}}},
                        {"sections", nlohmann::json::object()},
                        {"ratios", nlohmann::json::object()},
                        {"unavailable_sections", nlohmann::json::array()}};
  for (const std::string& name : known_sections()) {
    bool built = false;
    for (const Section& s : sections) built = built || s.name == name;
    if (!built) out["unavailable_sections"].push_back(name);
  }
  if (!only.empty()) {
    bool found = false;
    for (const Section& s : sections) found = found || s.name == only;
    if (!found) {
      std::cerr << "trocar-bench: section '" << only
                << "' is not in this build (its library did not build); available:";
      for (const Section& s : sections) std::cerr << " " << s.name;
      std::cerr << "\n";
      return 2;
    }
  }
  if (!json) {
    std::cout << "trocar-bench  (" << std::thread::hardware_concurrency() << " hardware threads, "
              << (options.quick ? "quick counts" : "full counts") << ", load average " << load_average().dump()
              << "; times are wall-clock)\n";
  }
  bool all_ok = true;
  for (const Section& section : sections) {
    if (!only.empty() && section.name != only) continue;
    const double cpu_before = process_cpu_seconds();
    const auto wall_before = trocar::bench::Clock::now();
    const SectionResult result = section.run(options);
    const double wall = trocar::bench::elapsed_ns(wall_before, trocar::bench::Clock::now()) * 1e-9;
    const double cpu = process_cpu_seconds() - cpu_before;
    all_ok = all_ok && result.ok;
    nlohmann::json section_json = result.json;
    section_json["ok"] = result.ok;
    // The benchmark is single-threaded: a CPU share well under 1 means the scheduler gave the core
    // to other work during the section, and the wall-clock figures include that.
    section_json["run"] = {{"wall_s", wall}, {"cpu_s", cpu}, {"cpu_share", cpu / wall}};
    if (section_json.contains("ratios")) {
      for (const auto& [key, value] : section_json["ratios"].items()) out["ratios"][result.name + "." + key] = value;
    }
    out["sections"][result.name] = section_json;
    if (!json) {
      trocar::bench::print_table(result);
      std::cout << "  (" << trocar::bench::fmt(wall, 1) << " s wall, CPU share " << trocar::bench::fmt(cpu / wall, 2)
                << ")\n";
    }
  }
  out["machine"]["load_average_at_end"] = load_average();
  if (json) {
    std::cout << out.dump(2) << "\n";
  } else if (!out["unavailable_sections"].empty()) {
    std::cout << "\nnot in this build: " << out["unavailable_sections"].dump() << "\n";
  }
  return all_ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  return trocar::bench::guarded_main("trocar-bench", [&] {
    CLI::App app{
        "trocar-bench: trocar's kinematics, distance, IK and RCM step against Orocos KDL and the "
        "report's method"};
    Options options;
    options.config_dir = TROCAR_SOURCE_DIR;
    bool json = false;
    std::string only;
    app.add_flag("--json", json, "print one JSON object with every figure and ratio instead of tables");
    CLI::Option* poses = app.add_option("--poses", options.poses, "IK poses per arm (default 10000, 200 with --quick)")
                             ->check(CLI::PositiveNumber);
    app.add_flag("--quick", options.quick, "small counts for a smoke run (seconds, not minutes)");
    app.add_option("--only", only, "run one section")->check(CLI::IsMember(known_sections()));
    app.add_option("--kdl-restart-maxiter", options.kdl_restart_max_iter,
                   "iteration cap of each run of KDL NR_JL in the restarting IK variant (default 30)")
        ->check(CLI::PositiveNumber);
    app.add_option("--config-dir", options.config_dir, "directory holding config/arms/")->check(CLI::ExistingDirectory);
    CLI11_PARSE(app, argc, argv);
    if (options.quick && poses->count() == 0) options.poses = 200;
    return run(options, json, only);
  });
}
