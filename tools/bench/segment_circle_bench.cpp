// Section segment_circle: trocar's exact segment–circle distance against the report's method
// (NLopt L-BFGS from the single start (s, t) = (0, π)) on the same random segments near rings.

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "sections.hpp"
#include "trocar/report_distance.hpp"
#include "trocar/segment_circle.hpp"

namespace trocar::bench {
namespace {

constexpr std::uint64_t kSeed = 0x5E6C1C;
constexpr double kRingRadius = 0.045;  // the report's incision ring [m]
//! The report method "misses" when its distance exceeds the exact one by more than this [m].
constexpr double kMissTol = 1e-6;
//! The exact method is suspect if the report's local minimum is below it by more than this [m].
constexpr double kExactSlack = 1e-9;
constexpr double kGoalRatio = 100.0;
constexpr std::size_t kExactBatch = 100;
constexpr std::size_t kReportBatch = 10;

struct Case {
  Eigen::Vector3d p0, p1;
  Circle circle;
  bool threading;  // segment crosses the ring plane inside 1.5 r
};

// Half the cases: a segment of link-like length (2–30 cm) starting anywhere within 3 r of the
// centre, in any direction. The other half thread the ring: they cross its plane within 1.5 r of
// the centre, tilted up to 60° from the axis, which is where two local minima are common.
Case make_case(Rng& rng, bool threading) {
  Case c;
  c.threading = threading;
  c.circle.center = Eigen::Vector3d(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2));
  c.circle.normal = random_unit_vector(rng);
  c.circle.radius = kRingRadius;
  if (!threading) {
    c.p0 = c.circle.center + random_in_ball(rng, 3.0 * kRingRadius);
    c.p1 = c.p0 + rng.uniform(0.02, 0.30) * random_unit_vector(rng);
    return c;
  }
  Eigen::Vector3d u;
  Eigen::Vector3d v;
  circle_basis(c.circle.normal, u, v);
  const double rho = rng.uniform(0.0, 1.5 * kRingRadius);
  const double phi = rng.uniform(0.0, 2.0 * std::numbers::pi);
  const Eigen::Vector3d crossing = c.circle.center + rho * (std::cos(phi) * u + std::sin(phi) * v);
  const double tilt = rng.uniform(0.0, std::numbers::pi / 3.0);
  const double heading = rng.uniform(0.0, 2.0 * std::numbers::pi);
  const Eigen::Vector3d direction =
      std::cos(tilt) * c.circle.normal + std::sin(tilt) * (std::cos(heading) * u + std::sin(heading) * v);
  c.p0 = crossing - rng.uniform(0.0, 0.15) * direction;
  c.p1 = crossing + rng.uniform(0.0, 0.15) * direction;
  return c;
}

}  // namespace

SectionResult run_segment_circle(const Options& options) {
  SectionResult result = new_section("segment_circle", "segment–circle distance per call, exact vs report's NLopt L-BFGS",
                                     {"method", "median ns", "mean ns", "p99 ns", "report/exact", "goal ≥ 100x"});
  const std::size_t count = options.quick ? 10000 : 100000;

  Rng rng(kSeed);
  std::vector<Case> cases;
  cases.reserve(count);
  for (std::size_t i = 0; i < count; ++i) cases.push_back(make_case(rng, i % 2 == 1));

  std::vector<SegmentCircleResult> exact(count);
  std::vector<SegmentCircleResult> report(count);
  std::vector<Status> exact_status(count, Status::kOk);
  std::vector<Status> report_status(count, Status::kOk);
  auto exact_call = [&](std::size_t i) {
    exact_status[i] = segment_circle_distance(cases[i].p0, cases[i].p1, cases[i].circle, exact[i]);
    keep(exact[i]);
  };
  auto report_call = [&](std::size_t i) {
    report_status[i] = report_segment_circle_distance(cases[i].p0, cases[i].p1, cases[i].circle, report[i]);
    keep(report[i]);
  };
  // Round r times both methods on its own tenth of the inputs, so the timing covers every input
  // once per method (plus a warm-up on the first inputs of each round).
  std::vector<double> exact_ns;
  std::vector<double> report_ns;
  const std::size_t per_round = count / kRounds;
  for (std::size_t r = 0; r < kRounds; ++r) {
    const std::size_t offset = r * per_round;
    const auto a =
        time_per_call(per_round, kExactBatch, per_round / kExactBatch, [&](std::size_t i) { exact_call(offset + i); });
    const auto b = time_per_call(per_round, kReportBatch, per_round / kReportBatch,
                                 [&](std::size_t i) { report_call(offset + i); });
    exact_ns.insert(exact_ns.end(), a.begin(), a.end());
    report_ns.insert(report_ns.end(), b.begin(), b.end());
  }
  // Evaluate once more in order, outside the timing, for the comparison of the two results.
  for (std::size_t i = 0; i < count; ++i) {
    exact_call(i);
    report_call(i);
  }

  std::size_t misses = 0;
  std::size_t threading_misses = 0;
  std::size_t threading_count = 0;
  std::size_t exact_worse = 0;
  std::size_t exact_failed = 0;
  std::size_t report_failed = 0;
  double worst_miss = 0.0;
  for (std::size_t i = 0; i < count; ++i) {
    threading_count += cases[i].threading ? 1 : 0;
    if (exact_status[i] != Status::kOk) ++exact_failed;
    if (report_status[i] != Status::kOk) ++report_failed;
    const double excess = report[i].distance - exact[i].distance;
    if (excess > kMissTol) {
      ++misses;
      threading_misses += cases[i].threading ? 1 : 0;
      worst_miss = std::max(worst_miss, excess);
    }
    if (excess < -kExactSlack) ++exact_worse;
  }
  const Stats e = summarize(exact_ns);
  const Stats p = summarize(report_ns);
  const double ratio = p.median / e.median;
  const double miss_percent = 100.0 * static_cast<double>(misses) / static_cast<double>(count);
  result.ok = exact_failed == 0;

  result.json["protocol"] = {
      {"segments", count},
      {"seed", kSeed},
      {"ring_radius_m", kRingRadius},
      {"exact_batch", kExactBatch},
      {"report_batch", kReportBatch},
      {"rounds", kRounds},
      {"miss_tolerance_m", kMissTol},
      {"description",
       "rings of radius 4.5 cm, random centre in a 40 cm cube and random axis; half the segments start "
       "within 3 r of the centre with a random direction and a length of 2-30 cm, half cross the ring "
       "plane within 1.5 r of the centre tilted up to 60 deg from the axis (+-15 cm each side); each "
       "timing sample is a batch of consecutive distinct segments divided by the batch; exact and "
       "report alternate in rounds; a miss is report distance > exact + 1e-6 m"}};
  result.json["exact_ns"] = to_json(e);
  result.json["report_ns"] = to_json(p);
  result.json["ratio_report_over_exact"] = ratio;
  result.json["ratio_mean_report_over_exact"] = p.mean / e.mean;
  result.json["goal"] = "report/exact >= 100";
  result.json["goal_met"] = ratio >= kGoalRatio;
  result.json["report_misses"] = {{"count", misses},
                                  {"percent", miss_percent},
                                  {"threading_count", threading_misses},
                                  {"threading_cases", threading_count},
                                  {"other_count", misses - threading_misses},
                                  {"other_cases", count - threading_count},
                                  {"worst_excess_m", worst_miss}};
  result.json["exact_above_report_by_1e-9"] = exact_worse;
  result.json["status_failures"] = {{"exact", exact_failed}, {"report", report_failed}};
  result.json["ratios"]["report_over_exact"] = ratio;
  result.json["ratios"]["mean_report_over_exact"] = p.mean / e.mean;

  result.rows.push_back({"exact segment_circle_distance", fmt(e.median), fmt(e.mean), fmt(e.p99), "", ""});
  result.rows.push_back({"report_segment_circle_distance", fmt(p.median), fmt(p.mean), fmt(p.p99), fmt_ratio(ratio),
                         ratio >= kGoalRatio ? "met" : "MISSED"});
  result.notes.push_back(std::to_string(count) +
                         " segments near 4.5 cm rings; report method > exact + 1e-6 m: " + std::to_string(misses) +
                         " (" + fmt(miss_percent, 2) + " %; " + std::to_string(threading_misses) +
                         " of them threading the ring), worst by " + fmt(worst_miss * 1000.0, 2) + " mm");
  result.notes.push_back("exact above report by > 1e-9 m (should be 0): " + std::to_string(exact_worse) +
                         "; non-ok status: exact " + std::to_string(exact_failed) + ", report " +
                         std::to_string(report_failed));
  return result;
}

}  // namespace trocar::bench
