#include "trocar/approach_planner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <utility>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"
#include "trocar/rcm_rollout.hpp"

namespace trocar {
namespace {

constexpr const char* kComponent = "approach_planner";
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDuplicatePose = 1.0 * std::numbers::pi / 180.0;  // stand-offs closer than this are one [rad]
constexpr double kFarStandoffFactor = 2.5;  // the "retract" via point sits this many stand-offs out [-]

PoseIkOptions ik_options(const ApproachSettings& settings) {
  settings.validate();
  PoseIkOptions options;
  options.time_limit = settings.ik_time_limit;
  options.position_tolerance = settings.ik_tolerance;
  options.rotation_tolerance = settings.ik_tolerance;
  return options;
}

JointVector clamp_to_limits(const ArmModel& model, const JointVector& q) {
  JointVector out = q;
  for (int i = 0; i < model.dof(); ++i) {
    const JointModel& joint = model.joints[static_cast<std::size_t>(i)];
    out[i] = std::clamp(out[i], joint.q_min, joint.q_max);
  }
  return out;
}

// Speed profile along a piece of length `length` in "seconds at full speed": cosine ramps of `ramp`
// seconds to speed 1 (shorter and lower when the piece is too short for a cruise).
struct Profile {
  double length = 0.0;  // [s at full speed]
  double peak = 0.0;    // peak speed [-]
  double ramp = 0.0;    // ramp duration [s]
  double total = 0.0;   // duration [s]

  Profile(double l, double ramp_time) : length(l) {
    if (l <= 0.0) return;
    if (ramp_time <= 0.0) {
      peak = 1.0;
      total = l;
    } else if (l >= ramp_time) {
      peak = 1.0;
      ramp = ramp_time;
      total = l + ramp_time;
    } else {
      peak = std::sqrt(l / ramp_time);
      ramp = peak * ramp_time;
      total = 2.0 * ramp;
    }
  }
  // Distance covered after ramping up for t ∈ [0, ramp].
  double up(double t) const { return 0.5 * peak * (t - ramp / std::numbers::pi * std::sin(std::numbers::pi * t / ramp)); }
  double up_rate(double t) const { return 0.5 * peak * (1.0 - std::cos(std::numbers::pi * t / ramp)); }
  double at(double t) const {
    if (t <= 0.0) return 0.0;
    if (t >= total) return length;
    if (ramp <= 0.0) return t;
    if (t < ramp) return up(t);
    if (t > total - ramp) return length - up(total - t);
    return 0.5 * peak * ramp + peak * (t - ramp);
  }
  double rate(double t) const {
    if (t <= 0.0 || t >= total) return 0.0;
    if (ramp <= 0.0) return 1.0;
    if (t < ramp) return up_rate(t);
    if (t > total - ramp) return up_rate(total - t);
    return peak;
  }
};

}  // namespace

void ApproachSettings::validate() const {
  config::check_range(kComponent, "standoff", standoff, 0.0, 1.0, "m");
  config::check_range(kComponent, "clearance_margin", clearance_margin, -1.0, 1.0, "m");
  config::check_range(kComponent, "random_seeds", random_seeds, 0, 10000, "");
  config::check_range(kComponent, "ik_time_limit", ik_time_limit, 1e-4, 60.0, "s");
  config::check_range(kComponent, "ik_tolerance", ik_tolerance, 1e-14, 1e-2, "m / rad");
  config::check_range(kComponent, "advance_samples", advance_samples, 1, 100000, "");
  config::check_range(kComponent, "max_advance_step", max_advance_step, 1e-6, 3.2, "rad");
  config::check_range(kComponent, "path_step", path_step, 1e-5, 1.0, "rad");
  config::check_range(kComponent, "velocity_fraction", velocity_fraction, 1e-3, 1.0, "(fraction of max_velocity)");
  config::check_range(kComponent, "ramp_time", ramp_time, 0.0, 60.0, "s");
  config::check_range(kComponent, "max_points", max_points, 8, 100000, "");
  config::check_range(kComponent, "min_point_spacing", min_point_spacing, 1e-4, 10.0, "s");
  config::check_range(kComponent, "rollout_rate", rollout_rate, 1.0, 10000.0, "Hz");
}

struct ApproachPlanner::Candidate {
  JointVector standoff;
  std::vector<JointVector> advance;  // samples after the stand-off, the goal last
  double score = -kInf;
};

ApproachPlanner::ApproachPlanner(Kinematics kinematics, const Ring& ring, ApproachSettings settings)
    : kin_(std::move(kinematics)),
      ring_(make_ring(ring.center, ring.rotation, ring.radius, ring.tube_radius)),
      settings_(settings),
      ik_(kin_, ik_options(settings_)),
      law_(kin_.model()) {
  for (int i = 0; i < kin_.dof(); ++i) {
    const double v = kin_.model().joints[static_cast<std::size_t>(i)].max_velocity;
    if (!(v > 0.0)) {
      throw ConfigError("approach_planner: joint " + std::to_string(i + 1) + " max_velocity = " + config::format(v) + " in " +
                        kin_.model().source + ": expected > 0 rad/s (the plan is timed with it)");
    }
  }
}

ApproachPlanner ApproachPlanner::for_scenario(Kinematics kinematics, const Scenario& scenario,
                                              ApproachSettings settings) {
  settings.standoff = scenario.standoff;
  settings.clearance_margin = scenario.clearance_margin;
  return ApproachPlanner(std::move(kinematics), make_ring(scenario.incision), settings);
}

double ApproachPlanner::clearance(const JointVector& q) const {
  ArmFrames frames;
  if (kin_.forward(q, frames) != Status::kOk) return -kInf;
  ArmCapsules capsules;
  kin_.capsules(frames, capsules);
  ArmClearance out;
  if (arm_clearance(capsules, ring_, out) != Status::kOk) return -kInf;
  return out.clearance;
}

double ApproachPlanner::segment_clearance(const JointVector& a, const JointVector& b) const {
  const double span = (b - a).cwiseAbs().maxCoeff();
  const int n = std::max(1, static_cast<int>(std::ceil(span / settings_.path_step)));
  double least = kInf;
  for (int k = 0; k <= n; ++k) {
    const double s = static_cast<double>(k) / n;
    least = std::min(least, clearance((1.0 - s) * a + s * b));
  }
  return least;
}

double ApproachPlanner::run_margin(const JointVector& q_start, const RunSpec& run) const {
  RcmRollout rollout(kin_, law_, RolloutSettings{settings_.rollout_rate, Integrator::kRk4});
  double least = kInf;
  rollout.run(q_start, ring_.center, run, [&](const RcmRollout& r) {
    least = std::min(least, min_joint_margin(kin_.model(), r.q()));
    return least >= 0.0;  // a run that leaves the limits scores its excess; the rest does not matter
  });
  return least;
}

bool ApproachPlanner::advance(JointVector& q, PoseIkResult& last, std::vector<JointVector>* samples) const {
  const Eigen::Vector3d axis = ring_.rotation.col(2);
  const int n = settings_.advance_samples;
  for (int k = 1; k <= n; ++k) {
    const double depth = -settings_.standoff * (1.0 - static_cast<double>(k) / n);
    ik_.solve_axis(AxisTarget{ring_.center + depth * axis, axis}, q, last);
    if (!last.ok) return false;
    // A restart may land on another branch: the advance must be continuous in joint space.
    if ((last.q - q).cwiseAbs().maxCoeff() > settings_.max_advance_step) return false;
    if (clearance(last.q) < settings_.clearance_margin) return false;
    q = last.q;
    if (samples) samples->push_back(q);
  }
  return true;
}

JointTrajectory ApproachPlanner::time_parameterise(const std::vector<std::vector<JointVector>>& pieces) const {
  const ArmModel& model = kin_.model();
  const int dof = kin_.dof();
  JointVector speed(dof);  // allowed speed of every joint [rad/s]
  for (int j = 0; j < dof; ++j) {
    speed[j] = settings_.velocity_fraction * model.joints[static_cast<std::size_t>(j)].max_velocity;
  }
  struct Timed {
    const std::vector<JointVector>* path;
    std::vector<double> cumulative;  // length at each vertex [s at full speed]
    Profile profile;
  };
  std::vector<Timed> timed;
  double total = 0.0;
  for (const auto& piece : pieces) {
    if (piece.size() < 2) continue;
    std::vector<double> cumulative = {0.0};
    for (std::size_t k = 1; k < piece.size(); ++k) {
      cumulative.push_back(cumulative.back() + (piece[k] - piece[k - 1]).cwiseAbs().cwiseQuotient(speed).maxCoeff());
    }
    if (cumulative.back() <= 1e-12) continue;
    Profile profile(cumulative.back(), settings_.ramp_time);
    total += profile.total;
    timed.push_back(Timed{&piece, std::move(cumulative), profile});
  }
  JointTrajectory out;
  JointVector first = pieces.empty() || pieces.front().empty() ? JointVector::Zero(dof) : pieces.front().front();
  out.time.push_back(0.0);
  out.position.push_back(timed.empty() ? first : timed.front().path->front());
  out.velocity.push_back(JointVector::Zero(dof));
  if (timed.empty()) {  // nothing to move: a still plan, so that TRACK still has two points
    JointVector last = first;
    if (!pieces.empty() && !pieces.back().empty()) last = pieces.back().back();
    out.time.push_back(std::max(settings_.min_point_spacing, 0.1));
    out.position.push_back(last);
    out.velocity.push_back(JointVector::Zero(dof));
    return out;
  }
  const auto count = static_cast<double>(timed.size());
  const double dt = std::max(settings_.min_point_spacing, total / (settings_.max_points - 1 - count));
  double offset = 0.0;
  for (const Timed& t : timed) {
    const int n = std::max(1, static_cast<int>(std::ceil(t.profile.total / dt - 1e-9)));
    const std::vector<JointVector>& path = *t.path;
    for (int k = 1; k <= n; ++k) {
      const double local = k == n ? t.profile.total : t.profile.total * k / n;
      const double u = t.profile.at(local);
      const auto it = std::upper_bound(t.cumulative.begin(), t.cumulative.end(), u);
      std::size_t seg = static_cast<std::size_t>(std::max<std::ptrdiff_t>(1, it - t.cumulative.begin()));
      seg = std::min(seg, path.size() - 1);
      const double len = t.cumulative[seg] - t.cumulative[seg - 1];
      const double s = len > 0.0 ? std::clamp((u - t.cumulative[seg - 1]) / len, 0.0, 1.0) : 1.0;
      const JointVector delta = path[seg] - path[seg - 1];
      out.time.push_back(offset + local);
      out.position.push_back(k == n ? path.back() : JointVector(path[seg - 1] + s * delta));
      out.velocity.push_back(k == n || len <= 0.0 ? JointVector::Zero(dof)
                                                  : JointVector(delta * (t.profile.rate(local) / len)));
    }
    offset += t.profile.total;
  }
  return out;
}

bool ApproachPlanner::finish(ApproachPlan& plan) const {
  plan.trajectory = time_parameterise(plan.pieces);
  const JointTrajectory& t = plan.trajectory;
  plan.min_clearance = kInf;
  plan.min_joint_margin = kInf;
  for (int k = 0; k < t.size(); ++k) {
    plan.min_joint_margin = std::min(plan.min_joint_margin, min_joint_margin(kin_.model(), t.position[static_cast<std::size_t>(k)]));
    if (k > 0) {
      // What the controller follows: straight lines between the points.
      plan.min_clearance = std::min(plan.min_clearance, segment_clearance(t.position[static_cast<std::size_t>(k) - 1],
                                                                          t.position[static_cast<std::size_t>(k)]));
    }
  }
  if (t.size() == 1) plan.min_clearance = clearance(t.position.front());
  Pose tip;
  kin_.tool_pose(plan.goal, tip);
  plan.position_error = (tip.translation() - ring_.center).norm();
  plan.rotation_error = std::acos(std::clamp(tip.linear().col(2).dot(ring_.rotation.col(2)), -1.0, 1.0));
  if (plan.min_clearance < settings_.clearance_margin) {
    plan.failure = "the timed plan's clearance " + config::format(plan.min_clearance) + " m is below the margin " +
                   config::format(settings_.clearance_margin) + " m";
    return false;
  }
  if (t.size() > settings_.max_points) {
    plan.failure = "the timed plan has " + std::to_string(t.size()) + " points: expected at most " +
                   std::to_string(settings_.max_points);
    return false;
  }
  plan.ok = true;
  return true;
}

ApproachPlan ApproachPlanner::plan(const JointVector& start_in, const std::vector<RunSpec>& runs) const {
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [t0] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  const ArmModel& model = kin_.model();
  const Eigen::Vector3d axis = ring_.rotation.col(2);
  ApproachPlan plan;
  if (start_in.size() != kin_.dof() || !start_in.allFinite()) {
    plan.failure = "start has " + std::to_string(start_in.size()) + " joint values (or a non-finite one): expected " +
                   std::to_string(kin_.dof()) + " finite angles";
    return plan;
  }
  const JointVector start = clamp_to_limits(model, start_in);
  plan.start = start;

  // 1. Approach poses (stand-off + advance) from several IK seeds, clear of the ring by the margin.
  std::vector<JointVector> seeds = {start, model.mid_range()};
  std::mt19937 rng(settings_.random_seed);
  for (int k = 0; k < settings_.random_seeds; ++k) {
    JointVector seed(kin_.dof());
    for (int i = 0; i < kin_.dof(); ++i) {
      const JointModel& joint = model.joints[static_cast<std::size_t>(i)];
      seed[i] = std::uniform_real_distribution<double>(joint.q_min, joint.q_max)(rng);
    }
    seeds.push_back(seed);
  }
  std::vector<Candidate> candidates;
  PoseIkResult step;
  for (const JointVector& seed : seeds) {
    ik_.solve_axis(AxisTarget{ring_.center - settings_.standoff * axis, axis}, seed, step);
    if (!step.ok || clearance(step.q) < settings_.clearance_margin) continue;
    const JointVector standoff = step.q;
    const bool seen = std::any_of(candidates.begin(), candidates.end(), [&](const Candidate& c) {
      return (c.standoff - standoff).cwiseAbs().maxCoeff() < kDuplicatePose;
    });
    if (seen) continue;
    Candidate c;
    c.standoff = standoff;
    JointVector q = standoff;
    if (!advance(q, step, &c.advance)) continue;
    c.score = min_joint_margin(model, standoff);
    for (const JointVector& a : c.advance) c.score = std::min(c.score, min_joint_margin(model, a));
    for (const RunSpec& run : runs) c.score = std::min(c.score, run_margin(q, run));
    candidates.push_back(std::move(c));
  }
  plan.candidates = static_cast<int>(candidates.size());
  if (candidates.empty()) {
    ik_.solve_axis(AxisTarget{ring_.center, axis}, start, step);
    plan.goal = step.q;
    plan.position_error = step.position_error;
    plan.rotation_error = step.rotation_error;
    plan.failure = "no approach pose: from " + std::to_string(seeds.size()) +
                   " IK seeds none puts the tool on the ring axis at the stand-off (" + config::format(settings_.standoff) +
                   " m) and advances it to the ring centre inside the joint limits with clearance >= " +
                   config::format(settings_.clearance_margin) + " m; best residual at the ring centre: position " +
                   config::format(step.position_error) + " m, axis " + config::format(step.rotation_error) + " rad";
    plan.planning_time = elapsed();
    return plan;
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& a, const Candidate& b) { return a.score > b.score; });

  const double start_clearance = clearance(start);
  if (start_clearance < settings_.clearance_margin) {
    plan.failure = "the start configuration's clearance " + config::format(start_clearance) + " m is below the margin " +
                   config::format(settings_.clearance_margin) + " m: no path from it can keep the margin";
    plan.planning_time = elapsed();
    return plan;
  }

  // 2. A route start → stand-off whose every sample keeps the margin: direct, else through via points.
  const double margin = settings_.clearance_margin;
  auto route_clear = [&](const std::vector<JointVector>& points) {
    for (std::size_t k = 1; k < points.size(); ++k) {
      if (segment_clearance(points[k - 1], points[k]) < margin) return false;
    }
    return true;
  };
  const Candidate* chosen = nullptr;
  std::vector<JointVector> route;
  for (const Candidate& c : candidates) {
    if (route_clear({start, c.standoff})) {
      chosen = &c;
      route = {start, c.standoff};
      plan.route = "direct";
      break;
    }
  }
  int tried = static_cast<int>(candidates.size());
  for (std::size_t i = 0; !chosen && i < candidates.size(); ++i) {
    const Candidate& c = candidates[i];
    std::vector<std::pair<std::string, std::vector<JointVector>>> options;
    const JointVector mid = model.mid_range();
    options.push_back({"via the mid-range", {start, mid, c.standoff}});
    options.push_back({"via a raised start (halfway to the mid-range)", {start, JointVector(0.5 * (start + mid)), c.standoff}});
    ik_.solve_axis(AxisTarget{ring_.center - kFarStandoffFactor * settings_.standoff * axis, axis}, c.standoff, step);
    if (step.ok && clearance(step.q) >= margin) {
      options.push_back({"via a far stand-off", {start, step.q, c.standoff}});
      options.push_back({"via the mid-range and a far stand-off", {start, mid, step.q, c.standoff}});
    }
    for (std::size_t j = 0; j < candidates.size(); ++j) {
      if (j != i) options.push_back({"via the stand-off of approach pose " + std::to_string(j), {start, candidates[j].standoff, c.standoff}});
    }
    for (const auto& [name, points] : options) {
      ++tried;
      if (route_clear(points)) {
        chosen = &c;
        route = points;
        plan.route = name;
        break;
      }
    }
  }
  if (!chosen) {
    plan.failure = "no collision-free route: " + std::to_string(tried) + " direct and via-point joint paths to " +
                   std::to_string(candidates.size()) + " stand-off poses all come closer than " + config::format(margin) +
                   " m to the ring";
    plan.planning_time = elapsed();
    return plan;
  }

  // 3. Pieces (a stop at every via point and at the stand-off), then the advance.
  for (std::size_t k = 1; k < route.size(); ++k) plan.pieces.push_back({route[k - 1], route[k]});
  std::vector<JointVector> advance_piece = {chosen->standoff};
  advance_piece.insert(advance_piece.end(), chosen->advance.begin(), chosen->advance.end());
  plan.pieces.push_back(std::move(advance_piece));
  plan.standoff = chosen->standoff;
  plan.goal = chosen->advance.back();
  plan.score = chosen->score;
  plan.standoff_clearance = clearance(chosen->standoff);
  finish(plan);
  plan.planning_time = elapsed();
  return plan;
}

ApproachPlan ApproachPlanner::plan_move(const JointVector& start_in, const JointVector& goal) const {
  const auto t0 = std::chrono::steady_clock::now();
  ApproachPlan plan;
  if (start_in.size() != kin_.dof() || goal.size() != kin_.dof() || !start_in.allFinite() || !goal.allFinite()) {
    plan.failure = "start or goal does not have " + std::to_string(kin_.dof()) + " finite joint angles";
    return plan;
  }
  plan.start = clamp_to_limits(kin_.model(), start_in);
  plan.standoff = plan.goal = clamp_to_limits(kin_.model(), goal);
  plan.route = "direct";
  const double least = segment_clearance(plan.start, plan.goal);
  if (least < settings_.clearance_margin) {
    plan.failure = "the straight joint move comes within " + config::format(least) + " m of the ring: expected >= " +
                   config::format(settings_.clearance_margin) + " m";
    plan.min_clearance = least;
    return plan;
  }
  plan.pieces.push_back({plan.start, plan.goal});
  finish(plan);
  plan.planning_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return plan;
}

}  // namespace trocar
