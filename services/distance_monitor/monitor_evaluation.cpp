// MonitorCore's measurement of one pose: joint limits, the clearance of every link to the ring
// and whether the tool is inserted (which bounds the incision's drift).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "monitor_core.hpp"
#include "trocar/rcm_law.hpp"

namespace trocar {

bool MonitorCore::evaluate(const joint_state_t& msg) {
  for (int i = 0; i < arm_.dof(); ++i) q_[i] = msg.positions[static_cast<std::size_t>(i)];
  ++states_;
  clearance_msg_.utime = msg.utime;
  clearance_msg_.joint_state_seq = msg.seq;
  return evaluate_pose();
}

bool MonitorCore::evaluate_pose() {
  const int dof = arm_.dof();
  pose_evaluated_ = false;
  joint_limit_terms(arm_, q_, terms_);
  clearance_msg_.joint_limit_metric = joint_limit_metric(arm_, q_);
  for (int i = 0; i < dof; ++i) clearance_msg_.joint_limit_terms[static_cast<std::size_t>(i)] = terms_[i];
  clearance_msg_.min_joint_margin = min_joint_margin(arm_, q_);
  int worst_joint = 0;
  double worst_margin = std::numeric_limits<double>::infinity();
  for (int i = 0; i < dof; ++i) {
    const JointModel& joint = arm_.joints[static_cast<std::size_t>(i)];
    const double margin = std::min(q_[i] - joint.q_min, joint.q_max - q_[i]);
    if (margin < worst_margin) {
      worst_margin = margin;
      worst_joint = i;
    }
  }
  clearance_msg_.min_margin_joint = worst_joint;

  state_condition_.state = safety_t::STATE_OK;
  state_condition_.cause = safety_t::CAUSE_NONE;
  state_condition_.reason[0] = '\0';
  // Joint limits first: a joint outside its range is a stop whatever the clearance.
  if (worst_margin < -config_.joint_limit_tolerance) {
    const JointModel& joint = arm_.joints[static_cast<std::size_t>(worst_joint)];
    state_condition_.set(safety_t::STATE_STOP, safety_t::CAUSE_JOINT_LIMIT,
                         "joint %d at %.6g rad is %.6g rad outside its limits [%.6g, %.6g] rad (tolerance %.6g rad)",
                         worst_joint + 1, q_[worst_joint], -worst_margin, joint.q_min, joint.q_max,
                         config_.joint_limit_tolerance);
  }

  if (!ring_) {
    // Nothing to measure against: the clearance bound is unknown, so the verdict must not be OK.
    // A WARN (not a STOP): a missing incision is a missing input (like the joint state before the
    // first one), not a failure; the followers refuse motion on it (WARN with STALE_INPUT).
    if (state_condition_.state == safety_t::STATE_OK) {
      state_condition_.set(safety_t::STATE_WARN, safety_t::CAUSE_STALE_INPUT,
                           "no incision known: clearance not evaluated (waiting for %.80s)",
                           config_.incision_channel.c_str());
    }
    return false;
  }
  if (kin_.forward(q_, frames_) != Status::kOk) {
    state_condition_.set(safety_t::STATE_STOP, safety_t::CAUSE_INTERNAL, "forward kinematics failed");
    return false;
  }
  kin_.capsules(frames_, capsules_);
  if (arm_clearance(capsules_, *ring_, arm_clearance_) != Status::kOk || !std::isfinite(arm_clearance_.clearance)) {
    state_condition_.set(safety_t::STATE_STOP, safety_t::CAUSE_INTERNAL, "clearance computation failed");
    return false;
  }
  std::fill(clearance_msg_.link_clearances.begin(), clearance_msg_.link_clearances.end(), kNoCapsuleClearance);
  for (int k = 0; k < arm_clearance_.count; ++k) {
    const int link = capsules_.items[static_cast<std::size_t>(k)].link;
    if (link < 1 || link > dof + 1) continue;
    double& slot = clearance_msg_.link_clearances[static_cast<std::size_t>(link - 1)];
    slot = std::min(slot, arm_clearance_.per_capsule[static_cast<std::size_t>(k)]);
  }
  clearance_msg_.seq = clearance_seq_++;
  clearance_msg_.min_clearance = arm_clearance_.clearance;
  clearance_msg_.min_link = arm_clearance_.link - 1;
  for (int j = 0; j < 3; ++j) {
    clearance_msg_.arm_point[j] = arm_clearance_.arm_point[j];
    clearance_msg_.ring_point[j] = arm_clearance_.ring_point[j];
  }
  pose_evaluated_ = true;
  track_insertion();

  if (state_condition_.state == safety_t::STATE_STOP) return true;
  const double c = arm_clearance_.clearance;
  if (c >= config_.clearance_warn) return true;  // the common case: no text to build
  char link[32];
  if (arm_clearance_.link == dof + 1) {
    std::snprintf(link, sizeof link, "the tool (link %d)", dof + 1);
  } else {
    std::snprintf(link, sizeof link, "link %d", arm_clearance_.link);
  }
  if (c < config_.clearance_stop) {
    state_condition_.set(safety_t::STATE_STOP, safety_t::CAUSE_CLEARANCE,
                         "clearance %.6g m of %s below stop threshold %.6g m", c, link, config_.clearance_stop);
  } else {
    state_condition_.set(safety_t::STATE_WARN, safety_t::CAUSE_CLEARANCE,
                         "clearance %.6g m of %s below warn threshold %.6g m", c, link, config_.clearance_warn);
  }
  return true;
}

namespace {

//! A point this far from the tool axis is off it [m].
constexpr double kOffAxis = 1e-6;

//! Length of the straight piece of the arm that ends at the tip along the tool axis: the tool,
//! and the link pieces before it that continue its axis (lab_arm's tool is its last link, d6) [m].
double straight_tool_length(const ArmFrames& frames) {
  const Eigen::Vector3d tip = frames.tool().translation();
  const Eigen::Vector3d axis = frames.tool().linear().col(2);
  double length = 0.0;
  // True while `p` is on the axis and no nearer the tip than the points before it.
  const auto extends = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d r = tip - p;
    const double along = axis.dot(r);
    if ((r - along * axis).norm() > kOffAxis || along < length - kOffAxis) return false;
    length = std::max(length, along);
    return true;
  };
  // Back from the tip: frames[n], then each link's corner and start (Kinematics::capsules).
  if (!extends(frames.frames[static_cast<std::size_t>(frames.dof)].translation())) return length;
  for (int i = frames.dof; i >= 1; --i) {
    if (!extends(frames.link_corner[static_cast<std::size_t>(i)])) break;
    if (!extends(frames.frames[static_cast<std::size_t>(i - 1)].translation())) break;
  }
  return length;
}

}  // namespace

void MonitorCore::track_insertion() {
  // Inserted about `point`: the tip is past it along the tool axis, by less than the straight
  // tool's length (beyond, the point is behind the tool: the arm, not the tool, is at the ring,
  // which is the clearance's business), and the axis passes inside the ring.
  const double length = straight_tool_length(frames_);
  const auto inserted_at = [this, length](const Eigen::Vector3d& point) {
    const RcmState s = compute_rcm_state(frames_, point);
    return s.depth > config_.insertion_tolerance && s.depth < length && s.x_c_norm < ring_->radius;
  };
  if (!anchored_) {
    if (!inserted_at(ring_->center)) return;
    anchored_ = true;
    anchor_ = ring_->center;
    incision_guard_.anchor(anchor_);
    event(MonitorEventKind::kToolInserted, safety_t::CAUSE_NONE,
          "the incision centre is bounded to max_incision_drift %.4g m from (%.4f, %.4f, %.4f) m until the tool is "
          "out",
          config_.incision_limits.max_drift, anchor_.x(), anchor_.y(), anchor_.z());
    return;
  }
  // Out only when out of both the point where it went in and the ring in use: an incision that
  // walks along the tool axis moves the ring in use past the tip, but not the anchor.
  if (inserted_at(anchor_) || inserted_at(ring_->center)) return;
  anchored_ = false;
  incision_guard_.release_anchor();
  event(MonitorEventKind::kToolWithdrawn, safety_t::CAUSE_NONE,
        "the incision centre is %.4g m from where the tool went in; its drift is no longer bounded",
        (ring_->center - anchor_).norm());
}

}  // namespace trocar
