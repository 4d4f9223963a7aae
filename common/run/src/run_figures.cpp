#include "trocar/run_figures.hpp"

#include <algorithm>
#include <cmath>

namespace trocar {

void evaluate_sample(const Kinematics& kinematics, const Ring& ring, const JointVector& q, const ArmFrames& frames,
                     SampleFigures& out) {
  out.rcm = compute_rcm_state(frames, ring.center);
  ArmCapsules capsules;
  kinematics.capsules(frames, capsules);
  ArmClearance clearance;
  if (arm_clearance(capsules, ring, clearance) == Status::kOk) {
    out.clearance = clearance.clearance;
    out.clearance_link = clearance.link;
  } else {
    out.clearance = -std::numeric_limits<double>::infinity();
    out.clearance_link = -1;
  }
  out.joint_margin = min_joint_margin(kinematics.model(), q);
  const Pose& tool = frames.tool();
  out.position_error = (tool.translation() - ring.center).norm();
  out.rotation_error = std::acos(std::clamp(tool.linear().col(2).dot(ring.rotation.col(2)), -1.0, 1.0));
}

void RunFigures::add(const SampleFigures& sample) {
  add(sample.rcm, sample.clearance, sample.joint_margin);
  position_error = sample.position_error;
  rotation_error = sample.rotation_error;
}

void RunFigures::add(const RcmState& rcm, double clearance, double joint_margin) {
  if (samples == 0) depth_start = rcm.depth;
  ++samples;
  depth_end = rcm.depth;
  max_rcm_error = std::max(max_rcm_error, rcm.x_c_norm);
  sum_sq_rcm_error_ += rcm.x_c_norm * rcm.x_c_norm;
  rms_rcm_error = std::sqrt(sum_sq_rcm_error_ / static_cast<double>(samples));
  if (std::isfinite(clearance)) {
    min_clearance = std::min(min_clearance, clearance);
  } else {
    ++clearance_failures;
  }
  min_joint_margin = std::min(min_joint_margin, joint_margin);
}

}  // namespace trocar
