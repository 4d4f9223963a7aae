#include "bench_util.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <numeric>
#include <sstream>
#include <utility>

#include <time.h>

namespace trocar::bench {

double thread_cpu_ns() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e9 * static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_nsec);
}

Stats summarize(std::vector<double> samples) {
  Stats stats;
  stats.count = samples.size();
  if (samples.empty()) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    stats.mean = stats.median = stats.p99 = stats.min = stats.max = nan;
    return stats;
  }
  std::sort(samples.begin(), samples.end());
  const std::size_t n = samples.size();
  stats.mean = std::accumulate(samples.begin(), samples.end(), 0.0) / static_cast<double>(n);
  stats.median = n % 2 == 1 ? samples[n / 2] : 0.5 * (samples[n / 2 - 1] + samples[n / 2]);
  // Nearest-rank percentile: the smallest sample with at least 99 % of the samples at or below it.
  const auto rank = static_cast<std::size_t>(std::ceil(0.99 * static_cast<double>(n)));
  stats.p99 = samples[std::max<std::size_t>(rank, 1) - 1];
  stats.min = samples.front();
  stats.max = samples.back();
  return stats;
}

nlohmann::json to_json(const Stats& stats) {
  return {{"count", stats.count}, {"mean", stats.mean}, {"median", stats.median},
          {"p99", stats.p99},     {"min", stats.min},   {"max", stats.max}};
}

double clock_overhead_ns() {
  constexpr int kSamples = 10001;
  std::vector<double> samples;
  samples.reserve(kSamples);
  for (int i = 0; i < kSamples; ++i) {
    const auto start = Clock::now();
    const auto stop = Clock::now();
    samples.push_back(elapsed_ns(start, stop));
  }
  return summarize(std::move(samples)).median;
}

std::uint64_t Rng::next() {
  state_ += 0x9E3779B97F4A7C15ULL;
  std::uint64_t z = state_;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

double Rng::uniform() {
  // The top 53 bits fill a double's mantissa exactly.
  return static_cast<double>(next() >> 11) * 0x1.0p-53;
}

Eigen::Vector3d random_in_ball(Rng& rng, double radius) {
  // Rejection from the cube: uniform in the ball, and identical on every platform.
  while (true) {
    const Eigen::Vector3d p(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
    if (p.squaredNorm() <= 1.0) return radius * p;
  }
}

Eigen::Vector3d random_unit_vector(Rng& rng) {
  while (true) {
    const Eigen::Vector3d p = random_in_ball(rng, 1.0);
    const double n2 = p.squaredNorm();
    if (n2 > 1e-4) return p / std::sqrt(n2);
  }
}

JointVector random_joints(const ArmModel& model, Rng& rng) {
  JointVector q(model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    const JointModel& joint = model.joints[static_cast<std::size_t>(i)];
    q[i] = rng.uniform(joint.q_min, joint.q_max);
  }
  return q;
}

ArmModel load_arm(const Options& options, const std::string& name) {
  return load_arm_model(options.config_dir + "/config/arms/" + name + ".yaml");
}

double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  // atan2 of the sine and cosine parts of R = aᵀb keeps full precision at small angles, where acos
  // of the trace would lose half the digits.
  const Eigen::Matrix3d r = a.transpose() * b;
  const Eigen::Vector3d skew(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  return std::atan2(0.5 * skew.norm(), 0.5 * (r.trace() - 1.0));
}

std::string fmt(double value, int digits) {
  if (!std::isfinite(value)) return "-";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", digits, value);
  return buffer;
}

std::string fmt_sci(double value) {
  if (!std::isfinite(value)) return "-";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.1e", value);
  return buffer;
}

std::string fmt_ratio(double value) {
  if (!std::isfinite(value)) return "-";
  return fmt(value, value >= 100.0 ? 0 : 1) + "x";
}

namespace {

// Display width of UTF-8 text: counts code points, not bytes (the tables use ≥, ≤, µ, ×).
std::size_t display_width(const std::string& text) {
  std::size_t width = 0;
  for (const char c : text) {
    if ((static_cast<unsigned char>(c) & 0xC0U) != 0x80U) ++width;
  }
  return width;
}

}  // namespace

SectionResult new_section(std::string name, std::string title, Row header) {
  SectionResult result;
  result.name = std::move(name);
  result.title = std::move(title);
  result.header = std::move(header);
  return result;
}

nlohmann::json timing_protocol(std::size_t inputs, std::size_t batch, std::size_t samples,
                               const nlohmann::json& more) {
  nlohmann::json protocol = {{"inputs", inputs}, {"batch", batch}, {"samples", samples}};
  protocol.update(more);
  return protocol;
}

void print_table(const SectionResult& result) {
  std::cout << "\n== " << result.name << ": " << result.title << (result.ok ? "" : "  [ABORTED]") << "\n";
  std::vector<std::size_t> widths(result.header.size(), 0);
  auto widen = [&](const Row& row) {
    if (row.size() > widths.size()) widths.resize(row.size(), 0);
    for (std::size_t i = 0; i < row.size(); ++i) widths[i] = std::max(widths[i], display_width(row[i]));
  };
  widen(result.header);
  for (const Row& row : result.rows) widen(row);
  auto print_row = [&](const Row& row) {
    std::ostringstream line;
    for (std::size_t i = 0; i < row.size(); ++i) {
      const std::size_t pad = widths[i] - display_width(row[i]);
      // First column left-aligned (labels), the others right-aligned (numbers).
      if (i == 0) {
        line << row[i] << std::string(pad, ' ');
      } else {
        line << "  " << std::string(pad, ' ') << row[i];
      }
    }
    std::cout << line.str() << "\n";
  };
  if (!result.header.empty()) {
    print_row(result.header);
    std::size_t total = 0;
    for (std::size_t i = 0; i < widths.size(); ++i) total += widths[i] + (i == 0 ? 0 : 2);
    std::cout << std::string(total, '-') << "\n";
  }
  for (const Row& row : result.rows) print_row(row);
  for (const std::string& note : result.notes) std::cout << "  " << note << "\n";
}

}  // namespace trocar::bench
