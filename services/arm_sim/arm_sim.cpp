#include "arm_sim.hpp"

#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"
#include "trocar/service/rate_loop.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

std::string num(double value) { return config::format(value); }

[[noreturn]] void config_fail(const std::string& field, double value, const std::string& expected) {
  throw ConfigError("arm_sim: " + field + " = " + num(value) + ": expected " + expected);
}

// --- YAML ------------------------------------------------------------------------------------

[[noreturn]] void yaml_fail(const std::string& path, const std::string& field,
                            const std::string& what) {
  config::fail("arm_sim", path, field, what);
}

double yaml_number(const YAML::Node& node, const std::string& path, const std::string& field) {
  return config::yaml_number(node, "arm_sim", path, field);
}

std::vector<double> yaml_numbers(const YAML::Node& node, const std::string& path,
                                 const std::string& field, double scale) {
  return config::yaml_numbers(node, "arm_sim", path, field, 0, scale, true);
}

// --- dynamics ----------------------------------------------------------------------------------

// Exact solution over dt of q' = clamp((target - q) / tau, -vmax, vmax) for a constant target:
// at full speed until |error| = vmax * tau, then an exponential approach (tau = 0: pure rate
// limit).
void advance_joint(double& q, double& v, double target, double vmax, double tau, double dt) {
  double error = target - q;
  const double sign = error < 0.0 ? -1.0 : 1.0;
  double magnitude = std::abs(error);
  if (tau <= 0.0) {
    const double reach = vmax * dt;
    if (magnitude <= reach) {
      q = target;
      v = 0.0;
    } else {
      q += sign * reach;
      v = sign * vmax;
    }
    return;
  }
  const double band = vmax * tau;  // errors beyond this saturate the speed
  if (magnitude > band) {
    const double saturated_time = (magnitude - band) / vmax;
    if (dt <= saturated_time) {
      q += sign * vmax * dt;
      v = sign * vmax;
      return;
    }
    dt -= saturated_time;
    magnitude = band;
  }
  error = sign * magnitude * std::exp(-dt / tau);
  q = target - error;
  v = error / tau;
}

// As advance_joint() with the command's feed-forward velocity vff (|vff| <= vmax): the target r
// ramps at vff and q' = clamp(vff + (r - q) / tau, -vmax, vmax). With e = r - q, inside the band
// -tau (vmax + vff) <= e <= tau (vmax - vff) e decays as exp(-t / tau); outside it q moves at full
// speed and e closes linearly until it enters the band.
void advance_joint_ff_segment(double& q, double& v, double& r, double vff, double vmax, double tau, double dt) {
  double e = r - q;
  if (tau <= 0.0) {
    if (e == 0.0) {
      r += vff * dt;
      q = r;
      v = vff;
      return;
    }
    const double sign = e < 0.0 ? -1.0 : 1.0;
    const double closing = vmax - sign * vff;  // >= 0
    if (closing <= 0.0 || dt * closing < std::abs(e)) {
      q += sign * vmax * dt;
      r += vff * dt;
      v = sign * vmax;
      return;
    }
    r += vff * dt;
    q = r;
    v = vff;
    return;
  }
  const double band_hi = tau * (vmax - vff);
  const double band_lo = -tau * (vmax + vff);
  if (e > band_hi || e < band_lo) {
    const double sign = e > band_hi ? 1.0 : -1.0;
    const double closing = vmax - sign * vff;  // >= 0
    const double excess = sign > 0.0 ? e - band_hi : band_lo - e;
    if (closing <= 0.0 || dt * closing <= excess) {
      q += sign * vmax * dt;
      r += vff * dt;
      v = sign * vmax;
      return;
    }
    const double saturated_time = excess / closing;
    q += sign * vmax * saturated_time;
    r += vff * saturated_time;
    dt -= saturated_time;
    e = sign > 0.0 ? band_hi : band_lo;
  }
  e *= std::exp(-dt / tau);
  r += vff * dt;
  q = r - e;
  v = vff + e / tau;
}

// The ramp of the target stops at the joint limit: up to there with vff, then a still target.
void advance_joint_ff(double& q, double& v, double& r, double& vff, double vmax, double tau, double dt, double lo,
                      double hi) {
  const double limit = vff > 0.0 ? hi : lo;
  const double to_limit = (limit - r) / vff;
  if (to_limit < dt) {
    if (to_limit > 0.0) {
      advance_joint_ff_segment(q, v, r, vff, vmax, tau, to_limit);
      dt -= to_limit;
    }
    r = limit;
    vff = 0.0;
    advance_joint(q, v, r, vmax, tau, dt);
    return;
  }
  advance_joint_ff_segment(q, v, r, vff, vmax, tau, dt);
}

}  // namespace

// --- configuration -------------------------------------------------------------------------------

void ArmSimConfig::validate(const ArmModel& arm) const {
  const auto dof = static_cast<std::size_t>(arm.dof());
  if (!std::isfinite(publish_rate) || publish_rate <= 0.0 || publish_rate > 10000.0) {
    config_fail("publish_rate", publish_rate, "a finite value in (0, 10000] Hz");
  }
  if (!std::isfinite(time_constant) || time_constant < 0.0 || time_constant > 10.0) {
    config_fail("time_constant", time_constant, "a finite value in [0, 10] s");
  }
  if (!rate_limit.empty() && rate_limit.size() != 1 && rate_limit.size() != dof) {
    config_fail("rate_limit count", static_cast<double>(rate_limit.size()),
                "1 or " + std::to_string(dof) + " values (arm dof of " + arm.name + ")");
  }
  for (std::size_t i = 0; i < rate_limit.size(); ++i) {
    if (!std::isfinite(rate_limit[i]) || rate_limit[i] <= 0.0) {
      config_fail("rate_limit[" + std::to_string(i) + "]", rate_limit[i],
                  "a finite value > 0 rad/s");
    }
  }
  if (rate_limit.empty()) {
    for (std::size_t i = 0; i < dof; ++i) {
      if (!(arm.joints[i].max_velocity > 0.0)) {
        config_fail("arm " + arm.name + " joint " + std::to_string(i + 1) + " max_velocity",
                    arm.joints[i].max_velocity, "> 0 rad/s when no rate_limit is configured");
      }
    }
  }
  if (!std::isfinite(quantum) || quantum < 0.0 || quantum > 0.2) {
    config_fail("quantum", quantum, "a finite value in [0, 0.2] rad (0 = off)");
  }
  // Longer than command_timeout is harmless: the stale hold ends the ramp too.
  if (!std::isfinite(feedforward_horizon) || feedforward_horizon <= 0.0 || feedforward_horizon > 1.0) {
    config_fail("feedforward_horizon", feedforward_horizon, "a finite value in (0, 1] s");
  }
  if (!std::isfinite(encoder_resolution) || encoder_resolution < 0.0 || encoder_resolution > 0.2) {
    config_fail("encoder_resolution", encoder_resolution, "a finite value in [0, 0.2] rad (0 = off)");
  }
  tissue.validate();
  sensor.validate();
  if (incision && !incision->allFinite()) {
    throw ConfigError("arm_sim: incision centre is not finite: expected a point [m]");
  }
  if (netft_port < 0 || netft_port > 65535) {
    config_fail("netft_port", netft_port, "a UDP port in [1, 65535], 0 = no simulated F/T sensor");
  }
  if (!std::isfinite(netft_rate) || netft_rate <= 0.0 || netft_rate > 7000.0) {
    config_fail("netft_rate", netft_rate, "a finite value in (0, 7000] Hz (the Net F/T's top rate)");
  }
  if (!(netft_counts_per_force > 0.0) || !(netft_counts_per_torque > 0.0) || !std::isfinite(netft_counts_per_force) ||
      !std::isfinite(netft_counts_per_torque)) {
    config_fail("netft_counts_per_force/torque", std::min(netft_counts_per_force, netft_counts_per_torque),
                "finite values > 0");
  }
  if (!(netft_noise_force >= 0.0) || !(netft_noise_torque >= 0.0) || !std::isfinite(netft_noise_force) ||
      !std::isfinite(netft_noise_torque)) {
    config_fail("netft_noise_force/torque", std::min(netft_noise_force, netft_noise_torque), "finite values >= 0");
  }
  if (!std::isfinite(command_timeout) || command_timeout <= 0.0 || command_timeout > 60.0) {
    config_fail("command_timeout", command_timeout, "a finite value in (0, 60] s");
  }
  if (!std::isfinite(limit_tolerance) || limit_tolerance < 0.0 || limit_tolerance > 0.1) {
    config_fail("limit_tolerance", limit_tolerance, "a finite value in [0, 0.1] rad");
  }
  if (!initial.empty()) {
    if (initial.size() != dof) {
      config_fail("initial count", static_cast<double>(initial.size()),
                  std::to_string(dof) + " values (arm dof of " + arm.name + ")");
    }
    for (std::size_t i = 0; i < dof; ++i) {
      const JointModel& joint = arm.joints[i];
      if (!std::isfinite(initial[i]) || initial[i] < joint.q_min || initial[i] > joint.q_max) {
        config_fail("initial[" + std::to_string(i) + "]", initial[i],
                    "a value inside joint " + std::to_string(i + 1) + " limits [" +
                        num(joint.q_min) + ", " + num(joint.q_max) + "] rad");
      }
    }
  }
  for (const std::string* channel : {&command_channel, &state_channel, &heartbeat_channel, &safety_channel,
                                     &safety_command_channel, &incision_channel, &hand_channel, &tissue_channel}) {
    if (channel->empty()) throw ConfigError("arm_sim: a channel name is empty: expected a name");
  }
}

void load_arm_sim_config(const std::string& path, ArmSimConfig& config) {
  const YAML::Node root = config::load_yaml_map(path, "arm_sim", "a map of settings");
  config::reject_unknown_keys(root,
                              {"units", "publish_rate", "time_constant", "rate_limit", "quantum", "command_timeout",
                               "limit_tolerance", "initial", "description", "encoder_resolution",
                               "velocity_feedforward", "feedforward_horizon", "tissue", "tool_load",
                               "hand_timeout", "netft"},
                              "arm_sim", path);
  double angle = 1.0;
  if (const YAML::Node units = root["units"]) {
    if (!units.IsMap()) yaml_fail(path, "units", "expected {angle: rad|deg}");
    for (const auto& entry : units) {
      const auto key = entry.first.as<std::string>();
      if (key != "angle") yaml_fail(path, "units." + key, "unknown key (expected angle)");
      const std::string text = entry.second.as<std::string>();
      if (text == "deg")
        angle = kDegToRad;
      else if (text != "rad")
        yaml_fail(path, "units.angle", "'" + text + "' (expected rad or deg)");
    }
  }
  if (root["publish_rate"])
    config.publish_rate = yaml_number(root["publish_rate"], path, "publish_rate");
  if (root["time_constant"])
    config.time_constant = yaml_number(root["time_constant"], path, "time_constant");
  if (root["rate_limit"])
    config.rate_limit = yaml_numbers(root["rate_limit"], path, "rate_limit", angle);
  if (root["quantum"]) config.quantum = angle * yaml_number(root["quantum"], path, "quantum");
  if (root["command_timeout"]) {
    config.command_timeout = yaml_number(root["command_timeout"], path, "command_timeout");
  }
  if (root["limit_tolerance"]) {
    config.limit_tolerance = angle * yaml_number(root["limit_tolerance"], path, "limit_tolerance");
  }
  if (root["initial"]) {
    if (!root["initial"].IsSequence()) yaml_fail(path, "initial", "expected a list of angles");
    config.initial = yaml_numbers(root["initial"], path, "initial", angle);
  }
  if (root["encoder_resolution"]) {
    config.encoder_resolution = angle * yaml_number(root["encoder_resolution"], path, "encoder_resolution");
  }
  if (const YAML::Node ff = root["velocity_feedforward"]) {
    if (!ff.IsScalar() || (ff.as<std::string>() != "true" && ff.as<std::string>() != "false")) {
      yaml_fail(path, "velocity_feedforward", "expected true or false");
    }
    config.velocity_feedforward = ff.as<std::string>() == "true";
  }
  if (root["feedforward_horizon"]) {
    config.feedforward_horizon = yaml_number(root["feedforward_horizon"], path, "feedforward_horizon");
  }
  if (root["hand_timeout"]) config.sensor.hand_timeout = yaml_number(root["hand_timeout"], path, "hand_timeout");
  // Nested maps: {key: number, ...} with the keys allowed; lengths in m, masses in kg.
  const auto section = [&](const char* name, const std::vector<std::string>& keys) {
    const YAML::Node node = root[name];
    if (node && !node.IsMap()) yaml_fail(path, name, "expected a map");
    if (node) config::reject_unknown_keys(node, keys, "arm_sim", path, std::string(name) + ".");
    return node;
  };
  const auto number = [&](const YAML::Node& node, const char* section_name, const char* key, double& out) {
    if (node && node[key]) out = yaml_number(node[key], path, std::string(section_name) + "." + key);
  };
  if (const YAML::Node t = section("tissue", {"stiffness", "damping", "max_extrapolation", "entry_radius", "incision"})) {
    number(t, "tissue", "stiffness", config.tissue.stiffness);
    number(t, "tissue", "damping", config.tissue.damping);
    number(t, "tissue", "max_extrapolation", config.tissue.max_extrapolation);
    number(t, "tissue", "entry_radius", config.tissue.entry_radius);
    if (t["incision"]) {
      const std::vector<double> c = config::yaml_numbers(t["incision"], "arm_sim", path, "tissue.incision", 3);
      config.incision = Eigen::Vector3d(c[0], c[1], c[2]);
    }
  }
  if (const YAML::Node l = section("tool_load", {"mass", "com", "gravity"})) {
    number(l, "tool_load", "mass", config.sensor.tool_mass);
    if (l["com"]) {
      const std::vector<double> c = config::yaml_numbers(l["com"], "arm_sim", path, "tool_load.com", 3);
      config.sensor.tool_com = Eigen::Vector3d(c[0], c[1], c[2]);
    }
    if (l["gravity"]) {
      const std::vector<double> g = config::yaml_numbers(l["gravity"], "arm_sim", path, "tool_load.gravity", 3);
      config.sensor.gravity = Eigen::Vector3d(g[0], g[1], g[2]);
    }
  }
  if (const YAML::Node n = section("netft", {"port", "rate", "counts_per_force", "counts_per_torque", "noise_force",
                                             "noise_torque"})) {
    if (n["port"]) {
      const double port = yaml_number(n["port"], path, "netft.port");
      if (port != std::floor(port) || port < 0.0 || port > 65535.0) {
        yaml_fail(path, "netft.port", num(port) + " (expected a UDP port, 0 = no sensor)");
      }
      config.netft_port = static_cast<int>(port);
    }
    number(n, "netft", "rate", config.netft_rate);
    number(n, "netft", "counts_per_force", config.netft_counts_per_force);
    number(n, "netft", "counts_per_torque", config.netft_counts_per_torque);
    number(n, "netft", "noise_force", config.netft_noise_force);
    number(n, "netft", "noise_torque", config.netft_noise_torque);
  }
}

void apply_arm_sim_flags(const ArmSimFlags& flags, ArmSimConfig& config) {
  if (flags.publish_rate) config.publish_rate = *flags.publish_rate;
  if (flags.time_constant) config.time_constant = *flags.time_constant;
  if (!flags.rate_limit_deg_s.empty()) {
    config.rate_limit.clear();
    for (double r : flags.rate_limit_deg_s) config.rate_limit.push_back(r * kDegToRad);
  }
  if (flags.quantum_deg) config.quantum = *flags.quantum_deg * kDegToRad;
  if (flags.encoder_resolution_deg) config.encoder_resolution = *flags.encoder_resolution_deg * kDegToRad;
  if (flags.velocity_feedforward) config.velocity_feedforward = *flags.velocity_feedforward;
  if (flags.tissue_stiffness) config.tissue.stiffness = *flags.tissue_stiffness;
  if (flags.tissue_damping) config.tissue.damping = *flags.tissue_damping;
  if (flags.tool_mass) config.sensor.tool_mass = *flags.tool_mass;
  if (!flags.tool_com.empty()) {
    if (flags.tool_com.size() != 3) {
      throw ConfigError("arm_sim: --tool-com has " + std::to_string(flags.tool_com.size()) +
                        " values: expected 3 (x,y,z in the sensor frame, m)");
    }
    config.sensor.tool_com = Eigen::Vector3d(flags.tool_com[0], flags.tool_com[1], flags.tool_com[2]);
  }
  if (flags.hand_timeout) config.sensor.hand_timeout = *flags.hand_timeout;
  if (flags.netft_port) config.netft_port = *flags.netft_port;
  if (flags.netft_rate) config.netft_rate = *flags.netft_rate;
  if (flags.command_timeout) config.command_timeout = *flags.command_timeout;
  if (flags.limit_tolerance_deg) config.limit_tolerance = *flags.limit_tolerance_deg * kDegToRad;
  if (!flags.initial_deg.empty() && !flags.initial_rad.empty()) {
    throw ConfigError("arm_sim: --initial-deg and --initial-rad both given: expected at most one");
  }
  if (!flags.initial_deg.empty()) {
    config.initial.clear();
    for (double q : flags.initial_deg) config.initial.push_back(q * kDegToRad);
  }
  if (!flags.initial_rad.empty()) config.initial = flags.initial_rad;
}

const char* to_string(ArmMotion motion) {
  static constexpr const char* kNames[] = {"idle", "tracking", "holding"};  // enum order
  return name_in(kNames, motion);
}

// --- ArmSim --------------------------------------------------------------------------------------

namespace {

const ArmSimConfig& validated(const ArmSimConfig& config, const ArmModel& arm) {
  arm.validate();
  config.validate(arm);
  return config;
}

}  // namespace

ArmSim::ArmSim(ArmModel arm, ArmSimConfig config, int64_t start)
    : arm_(std::move(arm)),
      config_(validated(config, arm_)),
      dof_(arm_.dof()),
      time_(start),
      timeout_us_(static_cast<int64_t>(std::llround(config_.command_timeout * 1e6))),
      horizon_us_(config::to_us(config_.feedforward_horizon)) {
  if (config_.initial.empty()) {
    q_ = arm_.mid_range();
  } else {
    q_.resize(dof_);
    for (int i = 0; i < dof_; ++i) q_[i] = config_.initial[static_cast<std::size_t>(i)];
  }
  v_ = JointVector::Zero(dof_);
  v_ff_ = JointVector::Zero(dof_);
  target_ = q_;
  rate_limit_.resize(dof_);
  for (int i = 0; i < dof_; ++i) {
    const auto index = static_cast<std::size_t>(i);
    if (config_.rate_limit.empty())
      rate_limit_[i] = arm_.joints[index].max_velocity;
    else
      rate_limit_[i] = config_.rate_limit[config_.rate_limit.size() == 1 ? 0 : index];
  }
}

double ArmSim::quantise(double q, double quantum) {
  if (!(quantum > 0.0)) return q;
  return std::nearbyint(q / quantum) * quantum;
}

int64_t ArmSim::commands_rejected() const {
  int64_t total = 0;
  for (int64_t n : rejected_) total += n;
  return total;
}

service::Verdict ArmSim::on_command(const joint_command_t& msg, int64_t now, int64_t /*now_wall*/) {
  service::Verdict verdict = service::check_joint_command(msg, arm_, config_.limit_tolerance);
  if (verdict.ok() && latch_.latched()) {
    verdict = service::Verdict::reject(service::Reject::kWrongMode,
                                       "held after a writer fault (%.100s): released by an operator's clear the "
                                       "monitor accepts",
                                       latch_.reason());
  }
  if (verdict.ok()) verdict = gate_.admit(msg.auth.writer, msg.seq);
  if (!verdict.ok()) {
    ++rejected_[static_cast<std::size_t>(verdict.reason)];
    return verdict;
  }
  step(now);  // the old target applies up to now
  for (int i = 0; i < dof_; ++i) {
    const JointModel& joint = arm_.joints[static_cast<std::size_t>(i)];
    const double q = quantise(msg.positions[static_cast<std::size_t>(i)], config_.quantum);
    target_[i] = std::clamp(q, joint.q_min, joint.q_max);
    v_ff_[i] = config_.velocity_feedforward
                   ? std::clamp(msg.velocities[static_cast<std::size_t>(i)], -rate_limit_[i], rate_limit_[i])
                   : 0.0;
  }
  ramp_active_ = config_.velocity_feedforward;
  last_command_time_ = std::max(now, time_);
  motion_ = ArmMotion::kTracking;
  command_seq_ = msg.seq;
  command_writer_ = msg.auth.writer;
  ++accepted_;
  return verdict;
}

void ArmSim::on_writer_fault(const char* what, int64_t now) {
  step(now);
  if (latch_.latch(safety_t::CAUSE_WRITER, what, now) == service::LatchEvent::kLatched) {
    // Hold where the arm is now, as a servo whose input was cut.
    target_ = q_;
    v_ff_.setZero();
    v_.setZero();
    motion_ = ArmMotion::kHolding;
  }
}

service::Verdict ArmSim::on_safety(const safety_t& msg, int64_t now) {
  if (!latch_.latched()) return service::Verdict::accept();
  service::Verdict v = service::check_safety(msg);
  if (!v.ok()) return v;
  latch_.follower_verdict(msg, msg.auth.writer, now);
  return v;
}

service::Verdict ArmSim::on_safety_command(const safety_command_t& msg, int64_t now) {
  const service::Verdict v = safety_command_gate_.admit(msg, msg.auth.writer, now);
  if (!v.ok()) return v;
  if (latch_.latched() && msg.request == safety_command_t::REQUEST_CLEAR) {
    latch_.follower_command(msg, msg.auth.writer, now);
  }
  return v;
}

void ArmSim::integrate(double dt) {
  if (dt <= 0.0) return;
  for (int i = 0; i < dof_; ++i) {
    if (v_ff_[i] == 0.0) {
      advance_joint(q_[i], v_[i], target_[i], rate_limit_[i], config_.time_constant, dt);
    } else {
      const JointModel& joint = arm_.joints[static_cast<std::size_t>(i)];
      advance_joint_ff(q_[i], v_[i], target_[i], v_ff_[i], rate_limit_[i], config_.time_constant, dt, joint.q_min,
                       joint.q_max);
    }
  }
}

void ArmSim::step(int64_t now) {
  if (now <= time_) return;
  const int64_t ramp_end = last_command_time_ + horizon_us_;
  if (ramp_active_ && now > ramp_end) {
    // The command is this old: its velocity no longer applies, the target stays where it ramped to.
    if (ramp_end > time_) {
      integrate(static_cast<double>(ramp_end - time_) * 1e-6);
      time_ = ramp_end;
    }
    v_ff_.setZero();
    ramp_active_ = false;
  }
  if (motion_ == ArmMotion::kTracking && now > last_command_time_ + timeout_us_) {
    // Move exactly until the stream went stale, then hold where the arm is.
    const int64_t stale_at = last_command_time_ + timeout_us_;
    if (stale_at > time_) {
      integrate(static_cast<double>(stale_at - time_) * 1e-6);
      time_ = stale_at;
    }
    target_ = q_;
    v_ff_.setZero();
    v_.setZero();
    motion_ = ArmMotion::kHolding;
    ++stale_holds_;
  }
  integrate(static_cast<double>(now - time_) * 1e-6);
  time_ = now;
}

joint_state_t ArmSim::make_state_message() const {
  joint_state_t msg{};
  msg.num_joints = dof_;
  msg.command_seq = -1;
  msg.command_writer = 0;
  msg.names.resize(static_cast<std::size_t>(dof_));
  for (int i = 0; i < dof_; ++i)
    msg.names[static_cast<std::size_t>(i)] = "joint" + std::to_string(i + 1);
  msg.positions.assign(static_cast<std::size_t>(dof_), 0.0);
  msg.velocities.assign(static_cast<std::size_t>(dof_), 0.0);
  return msg;
}

void ArmSim::fill_state(joint_state_t& msg, int64_t wall_utime) {
  msg.utime = wall_utime;
  msg.seq = state_seq_++;
  msg.command_seq = command_seq_;
  msg.command_writer = command_writer_;
  msg.num_joints = dof_;
  for (int i = 0; i < dof_ && static_cast<std::size_t>(i) < msg.positions.size(); ++i) {
    msg.positions[static_cast<std::size_t>(i)] = measured_position(i);
    msg.velocities[static_cast<std::size_t>(i)] = v_[i];
  }
}

// --- ArmSimNode ----------------------------------------------------------------------------------

ArmSimNode::ArmSimNode(ArmModel arm, ArmSimConfig config, const service::ServiceOptions& options,
                       const service::Clock& clock)
    : clock_(clock),
      sim_(std::move(arm), std::move(config), clock.now()),
      node_(options.lcm_url, clock, options.key_file),
      heartbeat_(node_, sim_.config().heartbeat_channel, kArmSimService, options.heartbeat_rate,
                 clock),
      kinematics_(sim_.arm()),
      tissue_(sim_.config().tissue),
      sensor_(sim_.config().sensor, sim_.arm().tool_handle) {
  state_msg_ = sim_.make_state_message();
  arm_model_msg_ = service::arm_model_message(sim_.arm());
  const ArmSimConfig& cfg = sim_.config();
  if (cfg.incision) tissue_.set_incision(*cfg.incision, clock.now());
  if (cfg.netft_port != 0) {
    netft::SimulatedNetFtConfig ft;
    ft.port = static_cast<uint16_t>(cfg.netft_port);
    ft.rate = cfg.netft_rate;
    ft.counts_per_force = cfg.netft_counts_per_force;
    ft.counts_per_torque = cfg.netft_counts_per_torque;
    ft.noise_force = cfg.netft_noise_force;
    ft.noise_torque = cfg.netft_noise_torque;
    netft_ = std::make_unique<netft::SimulatedNetFt>(ft);
  }
  node_.subscribe<incision_t>(cfg.incision_channel, [this](const incision_t& msg, const service::MessageInfo&) {
    return tissue_.on_incision(msg, clock_.now());
  });
  node_.subscribe<wrench_t>(cfg.hand_channel, [this](const wrench_t& msg, const service::MessageInfo&) {
    return sensor_.on_hand(msg, clock_.now());
  });
  node_.subscribe<joint_command_t>(sim_.config().command_channel,
                                   [this](const joint_command_t& msg, const service::MessageInfo&) {
                                     return sim_.on_command(msg, clock_.now(), clock_.wall_utime());
                                   });
  node_.subscribe<safety_t>(sim_.config().safety_channel, [this](const safety_t& msg, const service::MessageInfo&) {
    const bool held = sim_.writer_held();
    const service::Verdict v = sim_.on_safety(msg, clock_.now());
    if (held && !sim_.writer_held()) spdlog::info("writer hold released: the monitor accepted an operator's clear");
    return v;
  });
  node_.subscribe<safety_command_t>(sim_.config().safety_command_channel,
                                    [this](const safety_command_t& msg, const service::MessageInfo&) {
                                      return sim_.on_safety_command(msg, clock_.now());
                                    });
  node_.on_writer_fault([this](const service::WriterFault& f) {
    // Who commands the arm, and who pushes its tool (the simulated hand: trocar log check counts a
    // change of its writer as a latch in the arm, as for the command writer).
    if (f.channel != sim_.config().command_channel && f.channel != sim_.config().hand_channel) return;
    const bool held = sim_.writer_held();
    sim_.on_writer_fault(f.describe().c_str(), clock_.now());
    if (!held) spdlog::error("{}: holding until an operator's clear the monitor accepts", f.describe());
  });
  // One operator's clear accepts a restarted process on all its channels.
  node_.watch_heartbeats(sim_.config().heartbeat_channel);
  node_.watch_latch(sim_.latch());
  const ArmSimConfig& c = sim_.config();
  std::string limits;
  for (int i = 0; i < sim_.arm().dof(); ++i) {
    limits += (i == 0 ? "" : ", ") + num(sim_.rate_limits()[i]);
  }
  spdlog::info("arm {} ({} joints) on {}: commands {} -> state {} at {} Hz, heartbeat {} at {} Hz",
               sim_.arm().name, sim_.arm().dof(), node_.url(), c.command_channel, c.state_channel,
               c.publish_rate, c.heartbeat_channel, options.heartbeat_rate);
  spdlog::info(
      "servo model: time constant {} s, quantum {:.6g} rad ({:.4g} deg), encoder resolution {:.6g} rad, "
      "velocity feed-forward {}, command timeout {} s, rate limits [{}] rad/s",
      c.time_constant, c.quantum, c.quantum / kDegToRad, c.encoder_resolution, c.velocity_feedforward ? "on" : "off",
      c.command_timeout, limits);
  spdlog::info("tissue: k_w {} N/m, c_w {} N s/m on {} (incision {}), {} out; tool load {} kg at ({}, {}, {}) m, "
               "hand {} (timeout {} s)",
               c.tissue.stiffness, c.tissue.damping, c.incision_channel, c.incision ? "from the scenario" : "none yet",
               c.tissue_channel, c.sensor.tool_mass, sensor_.tool_com().x(), sensor_.tool_com().y(),
               sensor_.tool_com().z(), c.hand_channel, c.sensor.hand_timeout);
  if (netft_) {
    spdlog::info("simulated Net F/T on 127.0.0.1:{} at {} Hz ({} counts/N, {} counts/N m)", netft_->port(),
                 c.netft_rate, c.netft_counts_per_force, c.netft_counts_per_torque);
  }
}

void ArmSimNode::tick() {
  const int64_t now = clock_.now();
  sim_.step(now);
  if (sim_.motion() != logged_motion_) {
    if (sim_.motion() == ArmMotion::kHolding) {
      spdlog::warn("no valid command on {} for {} s: holding the current position",
                   sim_.config().command_channel, sim_.config().command_timeout);
    } else if (sim_.motion() == ArmMotion::kTracking) {
      spdlog::info("tracking commands on {} (seq {})", sim_.config().command_channel,
                   sim_.command_seq());
    }
    logged_motion_ = sim_.motion();
  }
  const int64_t wall = clock_.wall_utime();
  sim_.fill_state(state_msg_, wall);
  node_.publish(sim_.config().state_channel, state_msg_);
  // The wall and the sensor see the true tool pose, not the encoders' reading of it.
  Pose tool = Pose::Identity();
  if (kinematics_.tool_pose(sim_.positions(), tool) == Status::kOk) {
    const TissueState& wall_state = tissue_.update(tool, now);
    tissue_.fill(tissue_msg_, wall);
    node_.publish(sim_.config().tissue_channel, tissue_msg_);
    if (wall_state.in_contact != logged_contact_) {
      spdlog::info("tool {} the incision wall (depth {:.4g} m)", wall_state.in_contact ? "through" : "out of",
                   wall_state.insertion_depth);
      logged_contact_ = wall_state.in_contact;
    }
    if (netft_) netft_->set_wrench(sensor_.measure(tool, wall_state, now).array());
  }
  if (now >= next_arm_model_) {
    arm_model_msg_.utime = wall;
    ++arm_model_msg_.seq;
    node_.publish(sim_.config().arm_model_channel, arm_model_msg_);
    next_arm_model_ = now + static_cast<int64_t>(service::kArmModelPeriod * 1e6);
  }
  heartbeat_.tick([this] { return status(); });
}

std::string ArmSimNode::status() const {
  std::string out = "running; motion=";
  out += to_string(sim_.motion());
  out += " commands=" + std::to_string(sim_.commands_accepted());
  out += " command_seq=" + std::to_string(sim_.command_seq());
  out += " overruns=" + std::to_string(overruns_);
  out += ' ';
  out += node_.rejection_summary();
  return out;
}

int ArmSimNode::run() {
  heartbeat_.publish("starting");
  service::RateLoop loop(sim_.config().publish_rate);
  while (!service::stop_requested()) {
    loop.wait(&node_);
    if (service::stop_requested()) break;
    overruns_ = loop.overruns();
    tick();
  }
  const int signal_number = service::stop_signal();
  spdlog::info("stopping (signal {}) after {} ticks, {} overruns, {} skipped; {}", signal_number,
               loop.ticks(), loop.overruns(), loop.skipped(), node_.rejection_summary());
  heartbeat_.publish("stopping; " + node_.rejection_summary());
  return 0;
}

}  // namespace trocar
