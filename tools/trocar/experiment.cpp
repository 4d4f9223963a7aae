#include "experiment.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <ostream>

#include "trocar/approach_planner.hpp"
#include "trocar/clearance.hpp"
#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/rcm_rollout.hpp"
#include "trocar/run_figures.hpp"
#include "trocar/scenario.hpp"

namespace trocar {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The demo's figures of the shared approach plan (common/planning), which the planner process runs too.
ApproachSummary summarise(const ApproachPlan& plan) {
  ApproachSummary summary;
  summary.reachable = plan.ok;
  summary.failure = plan.failure;
  summary.route = plan.route;
  summary.position_error = plan.position_error;
  summary.rotation_error = plan.rotation_error;
  summary.min_clearance = plan.ok ? plan.min_clearance : kInf;
  summary.duration = plan.trajectory.duration();
  summary.points = plan.trajectory.size();
  summary.q.assign(plan.goal.data(), plan.goal.data() + plan.goal.size());
  return summary;
}

// The approach as a summary.json step: the figures at every plan point; the clearance is the plan's,
// which is sampled along the straight segments between the points too.
StepFigures approach_step(const Kinematics& kin, const Ring& ring, const ApproachPlan& plan) {
  StepFigures step;
  step.index = 0;
  step.kind = "approach";
  ArmFrames frames;
  SampleFigures sample;
  for (const JointVector& q : plan.trajectory.position) {
    if (kin.forward(q, frames) != Status::kOk) continue;
    evaluate_sample(kin, ring, q, frames, sample);
    step.add(sample);
  }
  if (plan.ok) step.min_clearance = std::min(step.min_clearance, plan.min_clearance);
  step.duration = plan.trajectory.duration();
  step.position_error = plan.position_error;
  step.rotation_error = plan.rotation_error;
  step.result = plan.ok ? "done" : "failed: " + plan.failure;
  return step;
}

// One v_u run from the approach pose, as a `move` step of the scenario run.
StepFigures run_rcm(const Kinematics& kin, const RcmLaw& law, const Ring& ring, const JointVector& q_start,
                    const RunSpec& spec, const ExperimentOptions& options) {
  StepFigures run;
  run.kind = "move";
  run.v_u = spec.v_u;
  RcmRollout rollout(kin, law, RolloutSettings{options.control_rate, Integrator::kRk4});
  SampleFigures sample;
  const Status status = rollout.run(q_start, ring.center, spec, [&](const RcmRollout& r) {
    evaluate_sample(kin, ring, r.q(), r.frames(), sample);
    run.add(sample);
    run.duration = r.time();
    // The report immobilises the arm when a constraint is violated; so does the demo.
    const bool too_close = sample.clearance < options.safety_clearance;
    if (!too_close && sample.joint_margin >= 0.0) return true;
    ++run.safety_stops;
    run.result = too_close ? "stopped: clearance below threshold" : "stopped: joint limit";
    return false;
  });
  if (status == Status::kInvalidInput) run.result = "failed: the RCM law could not be evaluated";
  if (run.result == "running") run.result = "done";
  return run;
}

// The scenario's outcome and totals from its steps, as the system demo reports them.
void add_totals(DemoSummary& demo, const ApproachPlan& plan) {
  for (const StepFigures& s : demo.steps) {
    demo.joint_states += s.samples;
    demo.safety_stops += s.safety_stops;
    if (s.samples > 0) demo.max_joint_limit_excess = std::max(demo.max_joint_limit_excess, -s.min_joint_margin);
    if (demo.detail.empty() && s.result != "done")
      demo.detail = s.kind + " step " + std::to_string(s.index + 1) + ": " + s.result;
  }
  if (!plan.ok) {
    demo.outcome = "failed";
  } else if (!demo.detail.empty()) {
    demo.outcome = "aborted";
  } else {
    demo.outcome = "done";
    demo.detail = "approach and " + std::to_string(demo.steps.size() - 1) + " runs";
  }
}

}  // namespace

ExperimentSummary run_experiment(const ExperimentOptions& options) {
  const Scenario scenario = load_scenario(options.scenario);
  ExperimentSummary summary;
  DemoSummary& demo = summary.demo;
  demo.arm_path = options.arm_override.empty() ? scenario.arm_path : options.arm_override;
  demo.arm_backend = "kinematic";
  demo.scenario = scenario.name;
  const Kinematics kin(load_arm_model(demo.arm_path));
  demo.arm = kin.model().name;
  if (scenario.start.size() != kin.dof()) {
    throw ConfigError("demo: " + scenario.source + ": start has " + std::to_string(scenario.start.size()) +
                      " joint angles but arm " + demo.arm + " has " + std::to_string(kin.dof()) + " joints");
  }
  const RcmLaw law(kin.model());
  const ApproachPlanner planner = ApproachPlanner::for_scenario(kin, scenario);
  // The runs score the candidate approach poses (their joint margins), as in trocar-planner.
  const ApproachPlan plan = planner.plan(scenario.start, scenario.runs);
  summary.approach = summarise(plan);
  demo.steps.push_back(approach_step(kin, planner.ring(), plan));
  for (std::size_t k = 0; plan.ok && k < scenario.runs.size(); ++k) {
    StepFigures run = run_rcm(kin, law, planner.ring(), plan.goal, scenario.runs[k], options);
    run.index = static_cast<int>(demo.steps.size());
    run.run_index = static_cast<int>(k);
    demo.steps.push_back(std::move(run));
  }
  add_totals(demo, plan);
  return summary;
}

int run_experiment(const ExperimentOptions& options, std::ostream& out) {
  const ExperimentSummary summary = run_experiment(options);
  const DemoSummary& demo = summary.demo;
  out << "trocar demo: scenario " << options.scenario << "\n  arm " << demo.arm << " (" << demo.arm_path
      << "); kinematic simulation of the RCM law at " << options.control_rate << " Hz\n\n";
  const ApproachSummary& a = summary.approach;
  out << std::scientific << std::setprecision(2);
  out << "approach: " << (a.reachable ? "reached" : "NOT REACHABLE") << "  position error " << a.position_error
      << " m  axis error " << a.rotation_error << " rad  min clearance ";
  if (std::isfinite(a.min_clearance))
    out << a.min_clearance << " m\n";
  else
    out << "n/a (no path)\n";
  if (a.reachable) {
    out << "  route " << a.route << ", " << a.points << " plan points over " << std::fixed << std::setprecision(2)
        << a.duration << " s\n"
        << std::scientific << std::setprecision(2);
    print_run_table(demo.steps, out);
  } else {
    if (!a.failure.empty()) out << "  " << a.failure << "\n";
    out << "  the arm cannot put the tool tip at the ring centre along the ring axis inside its joint limits;\n"
           "  best residual shown above. No RCM runs were made.\n";
  }
  std::filesystem::create_directories(options.out_dir);
  const std::string path = (std::filesystem::path(options.out_dir) / "summary.json").string();
  write_summary(demo, path);
  out << "\nsummary: " << path << "\n";
  return 0;
}

}  // namespace trocar
