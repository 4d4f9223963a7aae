#include "experiment.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>

#include "trocar/approach_planner.hpp"
#include "trocar/clearance.hpp"
#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/scenario.hpp"

namespace trocar {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

ApproachSettings approach_settings(const Scenario& scenario) {
  ApproachSettings settings;
  settings.standoff = scenario.standoff;
  settings.clearance_margin = scenario.clearance_margin;
  return settings;
}

// The demo's figures of the shared approach plan (common/planning), which the planner process runs too.
ApproachSummary summarise(const ApproachPlanner& planner, const ApproachPlan& plan) {
  ApproachSummary summary;
  summary.reachable = plan.ok;
  summary.failure = plan.failure;
  summary.route = plan.route;
  summary.position_error = plan.position_error;
  summary.rotation_error = plan.rotation_error;
  summary.min_clearance = plan.ok ? plan.min_clearance : kInf;
  summary.standoff_clearance = plan.ok ? planner.clearance(plan.standoff) : 0.0;
  summary.duration = plan.trajectory.duration();
  summary.points = plan.trajectory.size();
  summary.q.assign(plan.goal.data(), plan.goal.data() + plan.goal.size());
  return summary;
}

RunSummary run_rcm(const Kinematics& kin, const ApproachPlanner& planner, const RcmLaw& law, const Ring& ring,
                   const JointVector& q_start, const RunSpec& spec, const ExperimentOptions& options) {
  RunSummary run;
  run.v_u = spec.v_u;
  run.min_clearance = kInf;
  run.min_joint_margin = kInf;
  const double dt = 1.0 / options.control_rate;
  const int steps = static_cast<int>(std::lround(spec.duration / dt));
  RcmInput input;
  input.incision_point = ring.center;
  input.tool_motion = spec.v_u;
  ArmFrames frames;
  Jacobian jac;
  RcmOutput output;

  // q̇ = f(q) with f the RCM law, integrated with classical RK4 so that the figures show the law, not
  // the integrator.
  auto rate = [&](const JointVector& q, JointVector& qdot) {
    kin.forward(q, frames);
    kin.jacobian(frames, jac);
    input.joint_positions = q;
    law.step(frames, jac, input, output);
    qdot = output.joint_velocity;
    return output.task_scale;
  };
  JointVector q = q_start;
  JointVector k1, k2, k3, k4;
  double sum_sq = 0.0;
  int samples = 0;
  for (int i = 0; i <= steps; ++i) {
    kin.forward(q, frames);
    const RcmState state = compute_rcm_state(frames, ring.center);
    const double clearance = planner.clearance(q);
    const double margin = min_joint_margin(kin.model(), q);
    if (i == 0) run.depth_start = state.depth;
    run.depth_end = state.depth;
    run.max_rcm_error = std::max(run.max_rcm_error, state.x_c_norm);
    sum_sq += state.x_c_norm * state.x_c_norm;
    ++samples;
    run.min_clearance = std::min(run.min_clearance, clearance);
    run.min_joint_margin = std::min(run.min_joint_margin, margin);
    run.duration = i * dt;
    // The report immobilises the arm when a constraint is violated; so does the demo.
    if (clearance < options.safety_clearance || margin < 0.0) {
      run.safety_stops = 1;
      run.stop_reason = clearance < options.safety_clearance ? "clearance below threshold" : "joint limit";
      break;
    }
    if (i == steps) break;
    run.min_task_scale = std::min(run.min_task_scale, rate(q, k1));
    rate(q + 0.5 * dt * k1, k2);
    rate(q + 0.5 * dt * k2, k3);
    rate(q + dt * k3, k4);
    q += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
  run.rms_rcm_error = std::sqrt(sum_sq / std::max(1, samples));
  return run;
}

nlohmann::json to_json(const ExperimentSummary& summary, const std::string& log) {
  nlohmann::json runs = nlohmann::json::array();
  for (const RunSummary& r : summary.runs) {
    runs.push_back({{"v_u", {r.v_u[0], r.v_u[1], r.v_u[2], r.v_u[3]}},
                    {"duration_s", r.duration},
                    {"max_rcm_error_m", r.max_rcm_error},
                    {"rms_rcm_error_m", r.rms_rcm_error},
                    {"min_clearance_m", r.min_clearance},
                    {"depth_start_m", r.depth_start},
                    {"depth_end_m", r.depth_end},
                    {"min_joint_margin_rad", r.min_joint_margin},
                    {"min_v_u_scale", r.min_task_scale},
                    {"safety_stops", r.safety_stops},
                    {"stop_reason", r.stop_reason}});
  }
  return {{"arm", summary.arm},
          {"arm_path", summary.arm_path},
          {"approach",
           {{"reachable", summary.approach.reachable},
            {"position_error_m", summary.approach.position_error},
            {"rotation_error_rad", summary.approach.rotation_error},
            {"min_clearance_m", summary.approach.min_clearance},
            {"route", summary.approach.route},
            {"plan_duration_s", summary.approach.duration},
            {"plan_points", summary.approach.points},
            {"failure", summary.approach.failure},
            {"q_rad", summary.approach.q}}},
          {"runs", runs},
          {"log", log.empty() ? nlohmann::json(nullptr) : nlohmann::json(log)}};
}

}  // namespace

ExperimentSummary run_experiment(const ExperimentOptions& options) {
  const Scenario scenario = load_scenario(options.scenario);
  ExperimentSummary summary;
  summary.arm_path = options.arm_override.empty() ? scenario.arm_path : options.arm_override;
  const Kinematics kin(load_arm_model(summary.arm_path));
  summary.arm = kin.model().name;
  if (scenario.start.size() != kin.dof()) {
    throw ConfigError("demo: " + scenario.source + ": start has " + std::to_string(scenario.start.size()) +
                      " joint angles but arm " + summary.arm + " has " + std::to_string(kin.dof()) + " joints");
  }
  const Ring ring = make_ring(scenario.incision.center, scenario.incision.rotation, scenario.incision.radius,
                              scenario.incision.tube_radius);
  const RcmLaw law(kin.model());
  const ApproachPlanner planner(kin, ring, approach_settings(scenario));
  // The runs score the candidate approach poses (their joint margins), as in trocar-planner.
  const ApproachPlan plan = planner.plan(scenario.start, scenario.runs);
  summary.approach = summarise(planner, plan);
  if (!plan.ok) return summary;
  for (const RunSpec& spec : scenario.runs) summary.runs.push_back(run_rcm(kin, planner, law, ring, plan.goal, spec, options));
  return summary;
}

int run_experiment(const ExperimentOptions& options, std::ostream& out) {
  const ExperimentSummary summary = run_experiment(options);
  out << "trocar demo: scenario " << options.scenario << "\n  arm " << summary.arm << " (" << summary.arm_path
      << "); kinematic simulation of the RCM law at " << options.control_rate << " Hz\n\n";
  const ApproachSummary& a = summary.approach;
  out << std::scientific << std::setprecision(2);
  out << "approach: " << (a.reachable ? "reached" : "NOT REACHABLE") << "  position error " << a.position_error
      << " m  axis error " << a.rotation_error << " rad  min clearance ";
  if (std::isfinite(a.min_clearance)) out << a.min_clearance << " m\n"; else out << "n/a (no path)\n";
  if (a.reachable) {
    out << "  route " << a.route << ", " << a.points << " plan points over " << std::fixed << std::setprecision(2)
        << a.duration << " s\n" << std::scientific << std::setprecision(2);
  } else if (!a.failure.empty()) {
    out << "  " << a.failure << "\n";
  }
  // Rounding noise would print as "-0.0000".
  auto shown = [](double x) { return std::abs(x) < 5e-9 ? 0.0 : x; };
  if (!a.reachable) {
    out << "  the arm cannot put the tool tip at the ring centre along the ring axis inside its joint limits;\n"
           "  best residual shown above. No RCM runs were made.\n";
  } else {
    out << "\n  v_u [m/s, rad/s x3]          max|x_c| m  rms|x_c| m  clearance m  depth start→end m     "
           "joint margin rad  stops\n";
    for (const RunSummary& r : summary.runs) {
      out << "  [" << std::fixed << std::setprecision(3) << r.v_u[0] << ", " << r.v_u[1] << ", " << r.v_u[2] << ", "
          << r.v_u[3] << "]  " << std::scientific << std::setprecision(2) << r.max_rcm_error << "    "
          << r.rms_rcm_error << "    " << r.min_clearance << "     " << std::fixed << std::setprecision(4)
          << shown(r.depth_start) << " → " << shown(r.depth_end) << "     " << std::setprecision(3) << r.min_joint_margin
          << "            " << r.safety_stops << (r.stop_reason.empty() ? "" : "  (" + r.stop_reason + ")") << "\n";
    }
  }
  std::filesystem::create_directories(options.out_dir);
  const std::string path = (std::filesystem::path(options.out_dir) / "summary.json").string();
  std::ofstream file(path);
  if (!file) throw Error("demo: cannot write " + path);
  file << to_json(summary, "").dump(2) << '\n';
  out << "\nsummary: " << path << "\n";
  return 0;
}

}  // namespace trocar
