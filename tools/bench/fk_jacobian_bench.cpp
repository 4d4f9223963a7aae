// Section fk_jacobian: trocar Kinematics::forward() + jacobian() against Orocos KDL's recursive FK
// and Jacobian solvers on the same chains, after checking that both compute the same thing.

#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "kdl_chain.hpp"
#include "sections.hpp"
#include "trocar/kinematics.hpp"

namespace trocar::bench {
namespace {

constexpr std::uint64_t kSeed = 0x7F3A11;
//! Largest accepted disagreement between trocar and KDL (pose [m] and rotation entries, Jacobian).
constexpr double kAgreementTol = 1e-9;
constexpr double kGoalRatio = 5.0;
// protocol.description in the JSON.
constexpr const char* kDescription =
    "same chain in both (KDL built from the ArmModel DH rows + tool segment); first both are "
    "evaluated on random q inside the limits and compared (tool position, rotation entries, "
    "Jacobian entries); then each sample times a batch of calls on distinct random q and divides by "
    "the batch; trocar and KDL alternate in rounds; the figure is the median over samples";

struct Deviation {
  double position = 0.0;  // [m]
  double rotation = 0.0;  // largest rotation-matrix entry difference
  double jacobian = 0.0;  // largest entry difference [m/rad or 1]
};

Deviation compare(const Kinematics& kin, KDL::ChainFkSolverPos_recursive& fk, KDL::ChainJntToJacSolver& jac_solver,
                  const JointVector& q) {
  ArmFrames frames;
  Jacobian jacobian;
  kin.forward(q, frames);
  kin.jacobian(frames, jacobian);
  const KDL::JntArray qk = to_kdl(q);
  KDL::Frame frame;
  KDL::Jacobian jac(qk.rows());
  fk.JntToCart(qk, frame);
  jac_solver.JntToJac(qk, jac);
  const Pose kdl_pose = from_kdl(frame);
  Deviation d;
  d.position = (kdl_pose.translation() - frames.tool().translation()).norm();
  d.rotation = (kdl_pose.linear() - frames.tool().linear()).cwiseAbs().maxCoeff();
  d.jacobian = (jac.data - jacobian).cwiseAbs().maxCoeff();
  return d;
}

}  // namespace

SectionResult run_fk_jacobian(const Options& options) {
  SectionResult result =
      new_section("fk_jacobian", "tool pose + Jacobian per call, trocar vs KDL (median ns)",
                  {"arm", "dof", "max |dev| pose", "max |dev| J", "trocar ns", "KDL ns", "KDL/trocar", "goal ≥ 5x"});
  const std::size_t verify_count = options.quick ? 100 : 10000;
  const std::size_t inputs = 1000;
  const std::size_t samples = options.quick ? 200 : 4000;
  result.json["protocol"] = timing_protocol(inputs, kBatch, samples,
                                            {{"verify_samples", verify_count},
                                             {"agreement_tolerance", kAgreementTol},
                                             {"rounds", kRounds},
                                             {"description", kDescription}});

  for (const std::string arm : {"lab_arm", "iiwa14", "panda"}) {
    const ArmModel model = load_arm(options, arm);
    const Kinematics kin(model);
    const KDL::Chain chain = make_kdl_chain(model);
    KDL::ChainFkSolverPos_recursive fk(chain);
    KDL::ChainJntToJacSolver jac_solver(chain);

    Rng rng(kSeed);
    Deviation worst;
    for (std::size_t i = 0; i < verify_count; ++i) {
      const Deviation d = compare(kin, fk, jac_solver, random_joints(model, rng));
      worst.position = std::max(worst.position, d.position);
      worst.rotation = std::max(worst.rotation, d.rotation);
      worst.jacobian = std::max(worst.jacobian, d.jacobian);
    }
    const double pose_dev = std::max(worst.position, worst.rotation);
    const bool agree = pose_dev <= kAgreementTol && worst.jacobian <= kAgreementTol;
    nlohmann::json arm_json = {{"dof", model.dof()},
                               {"convention", model.convention == DhConvention::kStandard ? "standard" : "modified"},
                               {"verify",
                                {{"samples", verify_count},
                                 {"max_position_deviation_m", worst.position},
                                 {"max_rotation_entry_deviation", worst.rotation},
                                 {"max_jacobian_entry_deviation", worst.jacobian},
                                 {"passed", agree}}}};
    if (!agree) {
      result.ok = false;
      result.rows.push_back(
          {arm, std::to_string(model.dof()), fmt_sci(pose_dev), fmt_sci(worst.jacobian), "-", "-", "-", "aborted"});
      result.notes.push_back(arm + ": trocar and KDL disagree by more than 1e-9; timing skipped");
      result.json["arms"][arm] = arm_json;
      continue;
    }

    std::vector<JointVector> qs;
    std::vector<KDL::JntArray> qks;
    for (std::size_t i = 0; i < inputs; ++i) {
      qs.push_back(random_joints(model, rng));
      qks.push_back(to_kdl(qs.back()));
    }
    ArmFrames frames;
    Jacobian jacobian;
    KDL::Frame frame;
    KDL::Jacobian jac(chain.getNrOfJoints());
    auto trocar_call = [&](std::size_t i) {
      kin.forward(qs[i], frames);
      kin.jacobian(frames, jacobian);
      keep(frames);
      keep(jacobian);
    };
    auto kdl_call = [&](std::size_t i) {
      fk.JntToCart(qks[i], frame);
      jac_solver.JntToJac(qks[i], jac);
      keep(frame);
      keep(jac);
    };
    // Breakdown: the pose alone (trocar fills every frame, KDL's JntToCart only the tip).
    auto trocar_pose_call = [&](std::size_t i) {
      kin.forward(qs[i], frames);
      keep(frames);
    };
    auto kdl_pose_call = [&](std::size_t i) {
      fk.JntToCart(qks[i], frame);
      keep(frame);
    };
    std::vector<double> trocar_ns;
    std::vector<double> kdl_ns;
    std::vector<double> trocar_pose_ns;
    std::vector<double> kdl_pose_ns;
    auto append = [&](std::vector<double>& to, auto&& call) {
      const auto samples_now = time_per_call(inputs, kBatch, samples / kRounds, call);
      to.insert(to.end(), samples_now.begin(), samples_now.end());
    };
    for (std::size_t r = 0; r < kRounds; ++r) {
      append(trocar_ns, trocar_call);
      append(kdl_ns, kdl_call);
      append(trocar_pose_ns, trocar_pose_call);
      append(kdl_pose_ns, kdl_pose_call);
    }
    const Stats t = summarize(trocar_ns);
    const Stats k = summarize(kdl_ns);
    const Stats tp = summarize(trocar_pose_ns);
    const Stats kp = summarize(kdl_pose_ns);
    const double ratio = k.median / t.median;
    const double pose_ratio = kp.median / tp.median;
    arm_json["trocar_ns"] = to_json(t);
    arm_json["kdl_ns"] = to_json(k);
    arm_json["ratio_kdl_over_trocar"] = ratio;
    arm_json["goal"] = "KDL/trocar >= 5";
    arm_json["goal_met"] = ratio >= kGoalRatio;
    arm_json["pose_only"] = {
        {"trocar_forward_ns", to_json(tp)}, {"kdl_jnt_to_cart_ns", to_json(kp)}, {"ratio_kdl_over_trocar", pose_ratio}};
    result.json["arms"][arm] = arm_json;
    result.json["ratios"][arm + ".kdl_over_trocar"] = ratio;
    result.json["ratios"][arm + ".pose_only.kdl_over_trocar"] = pose_ratio;
    result.rows.push_back({arm, std::to_string(model.dof()), fmt_sci(pose_dev), fmt_sci(worst.jacobian), fmt(t.median),
                           fmt(k.median), fmt_ratio(ratio), ratio >= kGoalRatio ? "met" : "MISSED"});
    result.rows.push_back({"  pose only", "", "", "", fmt(tp.median), fmt(kp.median), fmt_ratio(pose_ratio), ""});
  }
  result.notes.push_back("max |dev|: largest trocar−KDL difference over " + std::to_string(verify_count) +
                         " random q (position [m] / rotation entries; Jacobian entries); abort above 1e-9");
  return result;
}

}  // namespace trocar::bench
