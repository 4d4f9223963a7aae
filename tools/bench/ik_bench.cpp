// Section ik: joint-limited pose IK on random reachable poses, trocar PoseIk against KDL
// ChainIkSolverPos_NR_JL (restarting up to the same time limit, and plain), every answer judged by
// trocar's forward kinematics with one tolerance.

#include <chrono>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "kdl_chain.hpp"
#include "kdl_ik.hpp"
#include "sections.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/pose_ik.hpp"

namespace trocar::bench {
namespace {

constexpr std::uint64_t kPoseSeed = 0x1C0FFEE;
constexpr std::uint64_t kKdlRestartSeed = 0x4B444C;
constexpr double kTimeLimit = 5e-3;    // [s]
constexpr double kPositionTol = 1e-5;  // [m]
constexpr double kRotationTol = 1e-5;  // [rad]
constexpr double kGoalSuccess = 0.999;
constexpr double kGoalMeanUs = 200.0;
//! Per-run iteration cap of the "large maxiter" restarting KDL variant; at 14-19 µs per NR_JL
//! iteration on this machine it never restarts inside 5 ms, so it is a single time-limited run.
constexpr unsigned kLargeMaxIter = 1000;
// protocol.description in the JSON.
constexpr const char* kDescription =
    "targets: trocar FK tool-tip poses of joint vectors uniform inside the limits (fixed seed); every "
    "solver is seeded from the mid-range; a query succeeds when trocar's FK of the returned q is "
    "within 1e-5 m and 1e-5 rad (rotation angle) of the target and q is inside the limits; the "
    "solvers run one after the other on each pose; each query is timed with steady_clock, failures "
    "at the time they took (wall clock; the thread's CPU time is reported beside it). "
    "trocar_pose_ik: PoseIk::solve() with time_limit 5 ms. kdl_nr_jl_restarts: "
    "ChainIkSolverPos_NR_JL (ChainFkSolverPos_recursive, ChainIkSolverVel_pinv with KDL defaults) "
    "with maxiter kdl_restart_max_iter per run, first from the mid-range, then from random joint "
    "vectors inside the limits until KDL reports convergence or 5 ms have passed; the velocity "
    "solver refuses to step after 5 ms, which ends a run in progress. kdl_nr_jl_restarts_large: "
    "the same with maxiter kdl_restart_large_max_iter per run. kdl_nr_jl_plain: one NR_JL run, "
    "maxiter 100 (KDL's default), no time limit. KDL's eps is per twist component, so "
    "eps = 1e-5/sqrt(3) makes its own convergence imply our norm tolerances";

// What one solver did on the whole pose set.
struct Tally {
  std::vector<double> us;          // time of every query [µs]
  std::vector<double> success_us;  // time of the successful ones [µs]
  std::vector<double> failure_us;  // time of the failed ones [µs]
  std::vector<double> cpu_us;      // thread CPU time of every query [µs]
  std::size_t successes = 0;
  std::size_t self_reported = 0;      // the solver said it converged
  std::size_t self_report_wrong = 0;  // ... but our check disagrees
  double work = 0.0;                  // iterations (trocar) or NR_JL runs (KDL), summed

  void add(double elapsed_us, double cpu, bool success, bool claimed, double work_units) {
    us.push_back(elapsed_us);
    cpu_us.push_back(cpu);
    (success ? success_us : failure_us).push_back(elapsed_us);
    successes += success ? 1 : 0;
    self_reported += claimed ? 1 : 0;
    self_report_wrong += (claimed && !success) ? 1 : 0;
    work += work_units;
  }
};

// What a solver returned: the joint vector, whether it claims success, and its work count.
struct Answer {
  JointVector q;
  bool claimed = false;
  double work = 0.0;
};

struct Solver {
  std::string key;        // JSON key
  std::string label;      // table label
  std::string work_name;  // what Answer::work counts
  std::function<Answer(const Pose&, const KDL::Frame&)> solve;
};

// Our judgement of an answer: trocar FK of q within both tolerances of the target, q inside the limits.
bool accept(const Kinematics& kin, const Pose& target, const JointVector& q) {
  Pose pose;
  if (kin.tool_pose(q, pose) != Status::kOk) return false;
  if (!kin.model().within_limits(q)) return false;
  return (pose.translation() - target.translation()).norm() <= kPositionTol &&
         rotation_angle(pose.linear(), target.linear()) <= kRotationTol;
}

nlohmann::json tally_json(const Tally& t, std::size_t poses, const std::string& work_name) {
  const Stats all = summarize(t.us);
  return {{"successes", t.successes},
          {"success_rate", static_cast<double>(t.successes) / static_cast<double>(poses)},
          {"failures", poses - t.successes},
          {"time_us", to_json(all)},
          {"success_time_us", to_json(summarize(t.success_us))},
          {"failure_time_us", to_json(summarize(t.failure_us))},
          {"thread_cpu_time_us", to_json(summarize(t.cpu_us))},
          {"solver_reported_success", t.self_reported},
          {"solver_reported_success_rejected_by_check", t.self_report_wrong},
          {"mean_" + work_name, t.work / static_cast<double>(poses)}};
}

Row tally_row(const std::string& label, const Tally& t, std::size_t poses) {
  const Stats s = summarize(t.us);
  const double rate = 100.0 * static_cast<double>(t.successes) / static_cast<double>(poses);
  return {label,         fmt(rate, 2), std::to_string(poses - t.successes), fmt(s.mean),
          fmt(s.median), fmt(s.p99),   fmt(summarize(t.cpu_us).mean)};
}

}  // namespace

SectionResult run_ik(const Options& options) {
  SectionResult result = new_section(
      "ik", "pose IK on random reachable poses, seeded from mid-range (times in µs, failures included)",
      {"arm / solver", "success %", "failed", "mean µs", "median µs", "p99 µs", "CPU mean µs"});
  const auto poses = static_cast<std::size_t>(options.poses);
  const double kdl_eps = kPositionTol / std::sqrt(3.0);
  result.json["protocol"] = {
      {"poses", poses},
      {"pose_seed", kPoseSeed},
      {"seed_configuration", "mid-range of every joint"},
      {"time_limit_s", kTimeLimit},
      {"position_tolerance_m", kPositionTol},
      {"rotation_tolerance_rad", kRotationTol},
      {"kdl_eps", kdl_eps},
      {"kdl_restart_max_iter", options.kdl_restart_max_iter},
      {"kdl_restart_large_max_iter", kLargeMaxIter},
      {"description", kDescription}};

  for (const std::string arm : {"panda", "iiwa14", "lab_arm"}) {
    const ArmModel model = load_arm(options, arm);
    const Kinematics kin(model);
    PoseIkOptions ik_options;
    ik_options.time_limit = kTimeLimit;
    ik_options.position_tolerance = kPositionTol;
    ik_options.rotation_tolerance = kRotationTol;
    const PoseIk trocar_ik(model, ik_options);
    KdlIk kdl_ik(model, kdl_eps, options.kdl_restart_max_iter);
    KdlIk kdl_ik_large(model, kdl_eps, kLargeMaxIter);
    const JointVector seed = model.mid_range();
    const auto limit = std::chrono::nanoseconds(static_cast<long long>(kTimeLimit * 1e9));
    Rng restart_rng(kKdlRestartSeed);
    Rng restart_large_rng(kKdlRestartSeed);

    std::vector<Solver> solvers = {
        {"trocar_pose_ik", "trocar PoseIk", "iterations",
         [&](const Pose& target, const KDL::Frame&) {
           PoseIkResult r;
           trocar_ik.solve(target, seed, r);
           return Answer{r.q, r.ok, static_cast<double>(r.iterations)};
         }},
        {"kdl_nr_jl_restarts", "KDL NR_JL restarts, maxiter " + std::to_string(options.kdl_restart_max_iter) + ", 5 ms",
         "runs",
         [&](const Pose&, const KDL::Frame& target) {
           const KdlIkResult r = kdl_ik.solve_with_restarts(target, seed, limit, restart_rng);
           return Answer{r.q, r.code >= 0, static_cast<double>(r.runs)};
         }},
        {"kdl_nr_jl_restarts_large", "KDL NR_JL restarts, maxiter " + std::to_string(kLargeMaxIter) + ", 5 ms", "runs",
         [&](const Pose&, const KDL::Frame& target) {
           const KdlIkResult r = kdl_ik_large.solve_with_restarts(target, seed, limit, restart_large_rng);
           return Answer{r.q, r.code >= 0, static_cast<double>(r.runs)};
         }},
        {"kdl_nr_jl_plain", "KDL NR_JL plain, maxiter 100, no limit", "runs",
         [&](const Pose&, const KDL::Frame& target) {
           const KdlIkResult r = kdl_ik.solve_plain(target, seed);
           return Answer{r.q, r.code >= 0, 1.0};
         }},
    };
    std::vector<Tally> tallies(solvers.size());

    Rng pose_rng(kPoseSeed);
    for (std::size_t i = 0; i < poses; ++i) {
      Pose target;
      kin.tool_pose(random_joints(model, pose_rng), target);
      const KDL::Frame kdl_target = to_kdl(target);
      for (std::size_t k = 0; k < solvers.size(); ++k) {
        // The CPU clock is read outside the wall-clock pair so that its cost stays out of the figure.
        const double cpu_start = thread_cpu_ns();
        const auto start = Clock::now();
        const Answer answer = solvers[k].solve(target, kdl_target);
        const auto stop = Clock::now();
        const double cpu_us = (thread_cpu_ns() - cpu_start) * 1e-3;
        tallies[k].add(elapsed_ns(start, stop) * 1e-3, cpu_us, accept(kin, target, answer.q), answer.claimed,
                       answer.work);
      }
    }

    const Tally& trocar = tallies.front();
    const double trocar_rate = static_cast<double>(trocar.successes) / static_cast<double>(poses);
    const double trocar_mean = summarize(trocar.us).mean;
    const bool goal_arm = arm != "lab_arm";
    const bool goal_met = trocar_rate >= kGoalSuccess && trocar_mean <= kGoalMeanUs;
    nlohmann::json arm_json = {{"dof", model.dof()}};
    for (std::size_t k = 0; k < solvers.size(); ++k) {
      arm_json[solvers[k].key] = tally_json(tallies[k], poses, solvers[k].work_name);
      Row row = tally_row((k == 0 ? arm + "  " : "  ") + solvers[k].label, tallies[k], poses);
      row.push_back(k == 0 && goal_arm ? (goal_met ? "goal met" : "goal MISSED") : "");
      result.rows.push_back(row);
      if (k == 0) continue;
      const double ratio = summarize(tallies[k].us).mean / trocar_mean;
      arm_json["ratio_mean_time_" + solvers[k].key + "_over_trocar"] = ratio;
      result.json["ratios"][arm + ".mean_time." + solvers[k].key + "_over_trocar"] = ratio;
    }
    if (goal_arm) {
      arm_json["goal"] = "trocar success >= 99.9 % and mean <= 200 us";
      arm_json["goal_met"] = goal_met;
    }
    result.json["arms"][arm] = arm_json;
  }
  result.header.push_back("goal ≥ 99.9 %, ≤ 200 µs");
  result.notes.push_back(std::to_string(poses) +
                         " poses per arm; success = trocar FK of the answer within 1e-5 m "
                         "and 1e-5 rad, inside the limits; goal applies to panda and iiwa14");
  result.notes.push_back(
      "KDL restarts: NR_JL from mid-range, then random restarts, cut at 5 ms wall; plain: one "
      "NR_JL run with KDL's default maxiter 100 and no time limit");
  return result;
}

}  // namespace trocar::bench
