#pragma once

// Timing, statistics, seeded sampling and the result container shared by every trocar-bench section.

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "trocar/arm_model.hpp"
#include "trocar/types.hpp"

namespace trocar::bench {

//! Settings every section reads; filled from the command line.
struct Options {
  std::string config_dir;  //!< directory holding config/arms/
  int poses = 10000;       //!< number of IK poses per arm (main sets 200 for --quick unless given)
  bool quick = false;      //!< small counts for a smoke run
  //! Iteration cap of each NR_JL run in KDL's restarting IK variant; 30 gave KDL its highest
  //! success rate within 5 ms in a scan of 12-1000 on this machine (docs/benchmarks.md).
  unsigned kdl_restart_max_iter = 30;
};

//! Keeps the compiler from discarding a value the timed code computed: the empty asm statement
//! claims to read the object's memory (and any other memory), so the value must really exist.
template <class T>
inline void keep(const T& value) {
  asm volatile("" : : "g"(&value) : "memory");
}

using Clock = std::chrono::steady_clock;

//! Calls per timed batch of time_per_call(): large enough that the clock's cost (~20 ns) is under
//! 1 % of a batch.
inline constexpr std::size_t kBatch = 100;
//! Rounds that alternate the variants a section compares, so a noisy moment on the shared machine
//! hits each of them.
inline constexpr std::size_t kRounds = 10;

//! Nanoseconds elapsed between two clock readings.
inline double elapsed_ns(Clock::time_point start, Clock::time_point stop) {
  return std::chrono::duration<double, std::nano>(stop - start).count();
}

//! CPU time this thread has used [ns] (CLOCK_THREAD_CPUTIME_ID): unlike the wall clock, it does
//! not advance while the scheduler runs other work on the core.
double thread_cpu_ns();

//! Summary of a set of timings or other samples.
struct Stats {
  std::size_t count = 0;
  double mean = 0.0;
  double median = 0.0;
  double p99 = 0.0;
  double min = 0.0;
  double max = 0.0;
};

//! Mean, median, 99th percentile (nearest rank), min and max of `samples` (copied, then sorted).
Stats summarize(std::vector<double> samples);

//! JSON object with every field of `stats`.
nlohmann::json to_json(const Stats& stats);

//! Time of one call [ns] measured `samples` times: each sample runs `batch` consecutive calls on
//! consecutive inputs (call(i) with i cycling through 0..inputs-1) and is divided by `batch`, so the
//! clock's own cost is spread over the batch. A warm-up pass over the first inputs (at most 1000)
//! comes first.
template <class Call>
std::vector<double> time_per_call(std::size_t inputs, std::size_t batch, std::size_t samples, Call&& call) {
  for (std::size_t i = 0; i < std::min<std::size_t>(inputs, 1000); ++i) call(i);
  std::vector<double> out;
  out.reserve(samples);
  std::size_t next = 0;
  for (std::size_t s = 0; s < samples; ++s) {
    const auto start = Clock::now();
    for (std::size_t b = 0; b < batch; ++b) {
      call(next);
      if (++next == inputs) next = 0;
    }
    const auto stop = Clock::now();
    out.push_back(elapsed_ns(start, stop) / static_cast<double>(batch));
  }
  return out;
}

//! Cost of one pair of steady_clock readings [ns] (median): the floor under single-call timings.
double clock_overhead_ns();

//! Deterministic uniform generator (splitmix64): the same stream with every standard library, so
//! a run's inputs can be reproduced anywhere from the seed.
class Rng {
 public:
  //! Starts the stream at `seed`.
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  //! Next 64 random bits.
  std::uint64_t next();
  //! Uniform in [0, 1).
  double uniform();
  //! Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }

 private:
  std::uint64_t state_;
};

//! Point uniformly inside the ball of `radius` around the origin [m].
Eigen::Vector3d random_in_ball(Rng& rng, double radius);
//! Direction uniformly on the unit sphere.
Eigen::Vector3d random_unit_vector(Rng& rng);

//! Joint vector uniformly inside the model's limits [rad].
JointVector random_joints(const ArmModel& model, Rng& rng);

//! Loads config/arms/<name>.yaml under the options' config directory.
//! @throw ConfigError if the file cannot be used.
ArmModel load_arm(const Options& options, const std::string& name);

//! Rotation angle between two orientations [rad], robust near 0 and π.
double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

//! Fixed-width number for the table: `digits` after the point.
std::string fmt(double value, int digits = 1);
//! Scientific notation for the table, e.g. "2.2e-16".
std::string fmt_sci(double value);
//! Ratio for the table, e.g. "12.3x"; "-" when not finite.
std::string fmt_ratio(double value);

//! One printed line of a section's table.
using Row = std::vector<std::string>;

//! What one section measured: the JSON object (every figure) and the rows of its printed table.
struct SectionResult {
  std::string name;                                //!< section key, e.g. "fk_jacobian"
  std::string title;                               //!< one-line heading for the table
  bool ok = true;                                  //!< false when the section aborted (e.g. verification failed)
  nlohmann::json json = nlohmann::json::object();  //!< every figure and ratio of the section
  Row header;                                      //!< table column names
  std::vector<Row> rows;                           //!< table body
  std::vector<std::string> notes;                  //!< lines printed under the table (protocol, failures)
};

//! A section's result before any figure: its key, table heading and column names.
SectionResult new_section(std::string name, std::string title, Row header);

//! The protocol entries of a section timed with time_per_call(): inputs, batch and samples, then `more`.
nlohmann::json timing_protocol(std::size_t inputs, std::size_t batch, std::size_t samples,
                               const nlohmann::json& more);

//! Prints a section's table with aligned columns.
void print_table(const SectionResult& result);

}  // namespace trocar::bench
