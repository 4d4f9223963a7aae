// Section arm_clearance: whole-arm clearance to the incision ring (capsules of a configuration, then
// arm_clearance over all of them), the distance monitor's per-state cost.

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "sections.hpp"
#include "trocar/clearance.hpp"
#include "trocar/kinematics.hpp"

namespace trocar::bench {
namespace {

constexpr std::uint64_t kSeed = 0xC1EA4A;
constexpr double kRingRadius = 0.045;  // [m]
constexpr double kTubeRadius = 0.005;  // [m]
constexpr double kGoalNs = 1000.0;
// protocol.description in the JSON.
constexpr const char* kDescription =
    "random q inside the limits; for each a ring (r 4.5 cm, tube 5 mm) 0-5 cm beyond the tool tip, "
    "up to 1 cm off the tool axis, its axis within 20 deg of the tool axis; timed: "
    "Kinematics::capsules() from precomputed frames + arm_clearance(); '+forward' also includes "
    "Kinematics::forward(); each sample is a batch of distinct inputs divided by the batch";

// A ring near the tool, as during the approach: centre 0-5 cm beyond the tip along the tool axis and
// up to 1 cm off it, ring axis within 20 deg of the tool axis.
Ring ring_near_tool(const Pose& tool, Rng& rng) {
  const Eigen::Vector3d axis = tool.linear().col(2);
  const Eigen::Vector3d center = tool.translation() + rng.uniform(0.0, 0.05) * axis + random_in_ball(rng, 0.01);
  const Eigen::Vector3d tilted =
      (axis + std::tan(rng.uniform(0.0, 20.0 * std::numbers::pi / 180.0)) * random_unit_vector(rng)).normalized();
  Eigen::Vector3d n = tilted.unitOrthogonal();
  Eigen::Matrix3d rotation;
  rotation << n, tilted.cross(n), tilted;
  return make_ring(center, rotation, kRingRadius, kTubeRadius);
}

}  // namespace

SectionResult run_arm_clearance(const Options& options) {
  SectionResult result = new_section(
      "arm_clearance", "whole-arm clearance to the ring per call (capsules + arm_clearance), median ns",
      {"arm", "capsules", "median ns", "p99 ns", "ns/capsule", "+forward ns", "goal ≤ 1000 ns"});
  const std::size_t inputs = 1000;
  const std::size_t samples = options.quick ? 200 : 4000;
  result.json["protocol"] = timing_protocol(
      inputs, kBatch, samples,
      {{"ring_radius_m", kRingRadius}, {"tube_radius_m", kTubeRadius}, {"description", kDescription}});

  // iiwa14 is the arm the goal names; its DH table has three zero-length links, so it yields 5
  // capsules. panda's modified-DH offsets give 7, the count the goal was set for.
  for (const std::string arm : {"iiwa14", "panda"}) {
    const Kinematics kin(load_arm(options, arm));
    Rng rng(kSeed);
    std::vector<ArmFrames> frames(inputs);
    std::vector<JointVector> qs(inputs);
    std::vector<Ring> rings(inputs);
    for (std::size_t i = 0; i < inputs; ++i) {
      qs[i] = random_joints(kin.model(), rng);
      kin.forward(qs[i], frames[i]);
      rings[i] = ring_near_tool(frames[i].tool(), rng);
    }
    ArmCapsules capsules;
    ArmClearance clearance;
    std::size_t failures = 0;
    auto call = [&](std::size_t i) {
      kin.capsules(frames[i], capsules);
      if (arm_clearance(capsules, rings[i], clearance) != Status::kOk) ++failures;
      keep(clearance);
    };
    ArmFrames scratch;
    auto call_with_forward = [&](std::size_t i) {
      kin.forward(qs[i], scratch);
      kin.capsules(scratch, capsules);
      if (arm_clearance(capsules, rings[i], clearance) != Status::kOk) ++failures;
      keep(clearance);
    };
    std::vector<double> ns;
    std::vector<double> ns_forward;
    for (std::size_t r = 0; r < kRounds; ++r) {
      const auto a = time_per_call(inputs, kBatch, samples / kRounds, call);
      const auto b = time_per_call(inputs, kBatch, samples / kRounds, call_with_forward);
      ns.insert(ns.end(), a.begin(), a.end());
      ns_forward.insert(ns_forward.end(), b.begin(), b.end());
    }
    kin.capsules(frames[0], capsules);
    const int capsule_count = capsules.count;
    double min_clearance = 1e9;
    std::size_t penetrating = 0;
    for (std::size_t i = 0; i < inputs; ++i) {
      kin.capsules(frames[i], capsules);
      arm_clearance(capsules, rings[i], clearance);
      min_clearance = std::min(min_clearance, clearance.clearance);
      penetrating += clearance.clearance < 0.0 ? 1 : 0;
    }
    const Stats s = summarize(ns);
    const Stats f = summarize(ns_forward);
    if (failures > 0) result.ok = false;
    result.json["arms"][arm] = {{"capsules", capsule_count},
                                {"ns", to_json(s)},
                                {"ns_per_capsule", s.median / capsule_count},
                                {"with_forward_ns", to_json(f)},
                                {"goal", "median <= 1000 ns"},
                                {"goal_met", s.median <= kGoalNs},
                                {"non_ok_status", failures},
                                {"inputs_penetrating_torus", penetrating},
                                {"min_clearance_m", min_clearance}};
    result.rows.push_back({arm, std::to_string(capsule_count), fmt(s.median), fmt(s.p99), fmt(s.median / capsule_count),
                           fmt(f.median), s.median <= kGoalNs ? "met" : "MISSED"});
  }
  result.notes.push_back("iiwa14's DH rows 2, 4, 6 have a = d = 0, so it has 5 capsules; panda has 7");
  return result;
}

}  // namespace trocar::bench
