#include "force_sensor.hpp"

#include <array>
#include <cmath>
#include <string>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"
#include "trocar/netft/tool_load.hpp"

namespace trocar {
namespace {

constexpr const char* kComponent = "arm_sim force sensor";

}  // namespace

void ForceSensorConfig::validate() const {
  config::check_range(kComponent, "tool_mass", tool_mass, 0.0, 20.0, "kg");
  for (int i = 0; i < 3; ++i) {
    if (tool_com) {
      config::check_range(kComponent, "tool_com[" + std::to_string(i) + "]", (*tool_com)[i], -2.0, 2.0, "m");
    }
    config::check_range(kComponent, "gravity[" + std::to_string(i) + "]", gravity[i], -20.0, 20.0, "m/s^2");
  }
  config::check_positive(kComponent, "hand_timeout", hand_timeout, 10.0, "s");
}

Wrench weight_wrench(const Eigen::Matrix3d& r_t, double mass, const Eigen::Vector3d& com,
                     const Eigen::Vector3d& gravity) {
  // The same load model trocar-ft-sensor removes and `trocar ft calibrate` fits (netft/tool_load).
  netft::ToolLoad load;
  load.mass = mass;
  load.center_of_mass = com;
  load.gravity = gravity;
  const std::array<double, 6> w = netft::tool_weight(load, r_t);
  Wrench out;
  out.force = Eigen::Vector3d(w[0], w[1], w[2]);
  out.torque = Eigen::Vector3d(w[3], w[4], w[5]);
  return out;
}

Wrench wall_wrench(const Eigen::Matrix3d& r_t, const Eigen::Vector3d& lateral_force, double depth, double tool_handle) {
  Wrench w;
  w.force = r_t.transpose() * lateral_force;
  const Eigen::Vector3d lever(0.0, 0.0, tool_handle - depth);  // h to the wall point, sensor frame
  w.torque = lever.cross(w.force);
  return w;
}

Wrench to_sensor_frame(int8_t frame, const Eigen::Vector3d& point, const Wrench& wrench, const Pose& tool,
                       double tool_handle) {
  Wrench w;
  if (frame == wrench_t::FRAME_TOOL) {
    const Eigen::Vector3d handle(0.0, 0.0, -tool_handle);  // h relative to the tip, tool axes
    w.force = wrench.force;
    w.torque = wrench.torque + (point - handle).cross(wrench.force);
    return w;
  }
  const Eigen::Matrix3d& r_t = tool.linear();
  const Eigen::Vector3d handle = tool.translation() - tool_handle * r_t.col(2);
  w.force = r_t.transpose() * wrench.force;
  w.torque = r_t.transpose() * (wrench.torque + (point - handle).cross(wrench.force));
  return w;
}

namespace {

const ForceSensorConfig& validated(const ForceSensorConfig& config, double tool_handle) {
  config.validate();
  if (!std::isfinite(tool_handle) || tool_handle < 0.0) {
    throw ConfigError("arm_sim force sensor: tool_handle = " + config::format(tool_handle) +
                      ": expected a finite value >= 0 m (the arm model's tool.handle)");
  }
  return config;
}

}  // namespace

ForceSensorModel::ForceSensorModel(ForceSensorConfig config, double tool_handle)
    : config_(validated(config, tool_handle)),
      tool_handle_(tool_handle),
      com_(config_.tool_com.value_or(Eigen::Vector3d(0.0, 0.0, 0.5 * tool_handle))),
      hand_timeout_us_(config::to_us(config_.hand_timeout)) {}

service::Verdict ForceSensorModel::on_hand(const wrench_t& msg, int64_t now) {
  service::Verdict v = service::check_wrench(msg);
  if (v.ok()) v = gate_.admit(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  has_hand_ = true;
  hand_frame_ = msg.frame;
  hand_point_ = Eigen::Vector3d(msg.point[0], msg.point[1], msg.point[2]);
  hand_input_.force = Eigen::Vector3d(msg.force[0], msg.force[1], msg.force[2]);
  hand_input_.torque = Eigen::Vector3d(msg.torque[0], msg.torque[1], msg.torque[2]);
  hand_time_ = now;
  return v;
}

const Wrench& ForceSensorModel::measure(const Pose& tool, const TissueState& tissue, int64_t now) {
  hand_stale_ = !has_hand_ || now - hand_time_ > hand_timeout_us_;
  hand_ = hand_stale_ ? Wrench{} : to_sensor_frame(hand_frame_, hand_point_, hand_input_, tool, tool_handle_);
  wall_ = tissue.in_contact ? wall_wrench(tool.linear(), tissue.lateral_force, tissue.insertion_depth, tool_handle_)
                            : Wrench{};
  weight_ = weight_wrench(tool.linear(), config_.tool_mass, com_, config_.gravity);
  total_ = hand_;
  total_ += wall_;
  total_ += weight_;
  return total_;
}

}  // namespace trocar
