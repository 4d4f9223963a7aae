#include "trocar/service/arm_announcement.hpp"

#include <string>

#include "trocar/error.hpp"
#include "trocar/service/validation.hpp"

namespace trocar::service {

arm_model_t arm_model_message(const ArmModel& model) {
  if (model.dof() < 1 || model.dof() > arm_model_t::MAX_JOINTS) {
    throw ConfigError("arm_model_message: " + model.name + " has " + std::to_string(model.dof()) +
                      " joints: expected 1.." + std::to_string(arm_model_t::MAX_JOINTS));
  }
  arm_model_t msg{};
  msg.name = model.name;
  msg.convention =
      model.convention == DhConvention::kStandard ? arm_model_t::CONVENTION_STANDARD : arm_model_t::CONVENTION_MODIFIED;
  const Eigen::Matrix4d base = model.base.matrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) msg.base[4 * r + c] = base(r, c);
  }
  msg.num_joints = model.dof();
  for (std::size_t i = 0; i < model.joints.size(); ++i) {
    const JointModel& j = model.joints[i];
    msg.a[i] = j.a;
    msg.alpha[i] = j.alpha;
    msg.d[i] = j.d;
    msg.theta_offset[i] = j.theta_offset;
    msg.q_min[i] = j.q_min;
    msg.q_max[i] = j.q_max;
    msg.link_radius[i] = j.link_radius;
  }
  msg.tool_length = model.tool_length;
  msg.tool_radius = model.tool_radius;
  msg.tool_handle = model.tool_handle;
  return msg;
}

ArmModel arm_model_from_message(const arm_model_t& msg) {
  const Verdict v = check_arm_model(msg);
  if (!v.ok()) throw ConfigError(std::string("TROCAR_ARM_MODEL: ") + v.what());
  ArmModel model;
  model.name = msg.name;
  model.source = "TROCAR_ARM_MODEL";
  model.convention =
      msg.convention == arm_model_t::CONVENTION_STANDARD ? DhConvention::kStandard : DhConvention::kModified;
  Eigen::Matrix4d base;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) base(r, c) = msg.base[4 * r + c];
  }
  model.base.matrix() = base;
  for (int i = 0; i < msg.num_joints; ++i) {
    JointModel j;
    j.a = msg.a[i];
    j.alpha = msg.alpha[i];
    j.d = msg.d[i];
    j.theta_offset = msg.theta_offset[i];
    j.q_min = msg.q_min[i];
    j.q_max = msg.q_max[i];
    j.link_radius = msg.link_radius[i];
    model.joints.push_back(j);
  }
  model.tool_length = msg.tool_length;
  model.tool_radius = msg.tool_radius;
  model.tool_handle = msg.tool_handle;
  model.validate();
  return model;
}

}  // namespace trocar::service
