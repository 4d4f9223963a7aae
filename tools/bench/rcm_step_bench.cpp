// Section rcm_step: the controller's per-cycle cost, joint state in → forward + jacobian +
// RcmLaw::step → joint velocity out.

#include <string>
#include <vector>

#include "sections.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/rcm_law.hpp"

namespace trocar::bench {
namespace {

constexpr std::uint64_t kSeed = 0x2C3F00D;
constexpr double kGoalNs = 5000.0;
constexpr std::size_t kInputs = 1000;
// protocol.description in the JSON.
constexpr const char* kDescription =
    "random q inside the limits; incision 2-8 cm behind the tip on the tool axis, up to 2 mm off it, "
    "moving up to 5 mm/s; v_u = [0.01 m/s, up to +-0.1 rad/s x3]; default RcmOptions; each step: "
    "Kinematics::forward, Kinematics::jacobian, RcmLaw::step; 'median'/'p99'/'max' time every "
    "step on its own (includes one clock reading pair, clock_overhead_ns), 'batched median' "
    "divides batches of 100 steps";

struct StepInput {
  JointVector q;
  RcmInput rcm;
};

// A configuration inside the limits with the incision 2-8 cm behind the tool tip on the tool axis,
// pushed up to 2 mm off it (an RCM error to correct), moving up to 5 mm/s (breathing), and the
// report's kind of operator motion: insertion at 1 cm/s plus rates up to 0.1 rad/s.
StepInput make_input(const Kinematics& kin, Rng& rng) {
  StepInput in;
  in.q = random_joints(kin.model(), rng);
  Pose tool;
  kin.tool_pose(in.q, tool);
  const Eigen::Vector3d axis = tool.linear().col(2);
  Eigen::Vector3d off = random_in_ball(rng, 0.002);
  off -= off.dot(axis) * axis;
  in.rcm.incision_point = tool.translation() - rng.uniform(0.02, 0.08) * axis + off;
  in.rcm.incision_velocity = random_in_ball(rng, 0.005);
  in.rcm.tool_motion = Eigen::Vector4d(0.01, rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1));
  in.rcm.joint_positions = in.q;
  return in;
}

}  // namespace

SectionResult run_rcm_step(const Options& options) {
  SectionResult result =
      new_section("rcm_step", "one RCM control step (forward + jacobian + RcmLaw::step), ns per step",
                  {"arm", "dof", "median ns", "p99 ns", "max ns", "batched median ns", "goal ≤ 5000 ns"});
  const std::size_t single_samples = options.quick ? 10000 : 200000;
  const std::size_t batched_samples = options.quick ? 200 : 2000;
  const double overhead = clock_overhead_ns();
  result.json["protocol"] = {{"inputs", kInputs},
                             {"single_samples", single_samples},
                             {"batched_samples", batched_samples},
                             {"batch", kBatch},
                             {"clock_overhead_ns", overhead},
                             {"description", kDescription}};

  for (const std::string arm : {"lab_arm", "iiwa14"}) {
    const ArmModel model = load_arm(options, arm);
    const Kinematics kin(model);
    const RcmLaw law(model);
    Rng rng(kSeed);
    std::vector<StepInput> inputs;
    for (std::size_t i = 0; i < kInputs; ++i) inputs.push_back(make_input(kin, rng));

    ArmFrames frames;
    Jacobian jacobian;
    RcmOutput output;
    std::size_t counts[5] = {0, 0, 0, 0, 0};
    auto step = [&](std::size_t i) {
      kin.forward(inputs[i].q, frames);
      kin.jacobian(frames, jacobian);
      law.step(frames, jacobian, inputs[i].rcm, output);
      keep(output);
    };
    const Stats single = summarize(time_per_call(kInputs, 1, single_samples, step));
    const Stats batched = summarize(time_per_call(kInputs, kBatch, batched_samples, step));
    for (std::size_t i = 0; i < kInputs; ++i) {
      step(i);
      ++counts[static_cast<int>(output.status)];
    }
    const bool goal_met = single.median <= kGoalNs && single.p99 <= kGoalNs;
    result.json["arms"][arm] = {{"dof", model.dof()},
                                {"step_ns", to_json(single)},
                                {"batched_step_ns", to_json(batched)},
                                {"status_counts",
                                 {{"ok", counts[static_cast<int>(Status::kOk)]},
                                  {"singular", counts[static_cast<int>(Status::kSingular)]},
                                  {"limit_reached", counts[static_cast<int>(Status::kLimitReached)]},
                                  {"invalid_input", counts[static_cast<int>(Status::kInvalidInput)]}}},
                                {"goal", "median and p99 <= 5000 ns"},
                                {"goal_met", goal_met}};
    result.rows.push_back({arm, std::to_string(model.dof()), fmt(single.median), fmt(single.p99), fmt(single.max),
                           fmt(batched.median), goal_met ? "met" : "MISSED"});
    if (counts[static_cast<int>(Status::kInvalidInput)] > 0) {
      result.ok = false;
      result.notes.push_back(arm + ": RcmLaw::step returned kInvalidInput on generated inputs");
    }
  }
  result.notes.push_back("single-step times include one steady_clock pair (" + fmt(overhead) +
                         " ns); max is one sample on a shared machine");
  return result;
}

}  // namespace trocar::bench
