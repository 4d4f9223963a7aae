#include <algorithm>
#include <limits>

#include "trocar/kinematics.hpp"

namespace trocar {

namespace {

// Mid-range q̄_i and range q_iM − q_im of a joint [rad].
struct JointRange {
  double mid;
  double range;
};

JointRange range_of(const ArmModel& model, int i) {
  const auto& joint = model.joints[static_cast<std::size_t>(i)];
  return {0.5 * (joint.q_min + joint.q_max), joint.q_max - joint.q_min};
}

}  // namespace

void joint_limit_terms(const ArmModel& model, const JointVector& q, JointVector& terms) {
  terms.resize(model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    const JointRange r = range_of(model, i);
    const double normalised = (q[i] - r.mid) / r.range;
    terms[i] = normalised * normalised;
  }
}

double joint_limit_metric(const ArmModel& model, const JointVector& q) {
  JointVector terms;
  joint_limit_terms(model, q, terms);
  return terms.sum();
}

void joint_limit_gradient(const ArmModel& model, const JointVector& q, JointVector& gradient) {
  gradient.resize(model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    const JointRange r = range_of(model, i);
    gradient[i] = 2.0 * (q[i] - r.mid) / (r.range * r.range);
  }
}

double min_joint_margin(const ArmModel& model, const JointVector& q) {
  double margin = std::numeric_limits<double>::infinity();
  for (int i = 0; i < model.dof(); ++i) {
    const auto& joint = model.joints[static_cast<std::size_t>(i)];
    margin = std::min({margin, q[i] - joint.q_min, joint.q_max - q[i]});
  }
  return margin;
}

}  // namespace trocar
