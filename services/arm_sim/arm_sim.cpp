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
  for (const std::string* channel :
       {&command_channel, &state_channel, &heartbeat_channel, &safety_channel, &safety_command_channel}) {
    if (channel->empty()) throw ConfigError("arm_sim: a channel name is empty: expected a name");
  }
}

void load_arm_sim_config(const std::string& path, ArmSimConfig& config) {
  const YAML::Node root = config::load_yaml_map(path, "arm_sim", "a map of settings");
  config::reject_unknown_keys(root,
                              {"units", "publish_rate", "time_constant", "rate_limit", "quantum", "command_timeout",
                               "limit_tolerance", "initial", "description"},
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
}

void apply_arm_sim_flags(const ArmSimFlags& flags, ArmSimConfig& config) {
  if (flags.publish_rate) config.publish_rate = *flags.publish_rate;
  if (flags.time_constant) config.time_constant = *flags.time_constant;
  if (!flags.rate_limit_deg_s.empty()) {
    config.rate_limit.clear();
    for (double r : flags.rate_limit_deg_s) config.rate_limit.push_back(r * kDegToRad);
  }
  if (flags.quantum_deg) config.quantum = *flags.quantum_deg * kDegToRad;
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
      timeout_us_(static_cast<int64_t>(std::llround(config_.command_timeout * 1e6))) {
  if (config_.initial.empty()) {
    q_ = arm_.mid_range();
  } else {
    q_.resize(dof_);
    for (int i = 0; i < dof_; ++i) q_[i] = config_.initial[static_cast<std::size_t>(i)];
  }
  v_ = JointVector::Zero(dof_);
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
  }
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
    advance_joint(q_[i], v_[i], target_[i], rate_limit_[i], config_.time_constant, dt);
  }
}

void ArmSim::step(int64_t now) {
  if (now <= time_) return;
  if (motion_ == ArmMotion::kTracking && now > last_command_time_ + timeout_us_) {
    // Move exactly until the stream went stale, then hold where the arm is.
    const int64_t stale_at = last_command_time_ + timeout_us_;
    if (stale_at > time_) {
      integrate(static_cast<double>(stale_at - time_) * 1e-6);
      time_ = stale_at;
    }
    target_ = q_;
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
    msg.positions[static_cast<std::size_t>(i)] = q_[i];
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
                 clock) {
  state_msg_ = sim_.make_state_message();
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
    if (f.channel != sim_.config().command_channel) return;  // only who commands the arm matters here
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
      "servo model: time constant {} s, quantum {:.6g} rad ({:.4g} deg), command timeout {} s, "
      "rate limits [{}] rad/s",
      c.time_constant, c.quantum, c.quantum / kDegToRad, c.command_timeout, limits);
}

void ArmSimNode::tick() {
  sim_.step(clock_.now());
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
  sim_.fill_state(state_msg_, clock_.wall_utime());
  node_.publish(sim_.config().state_channel, state_msg_);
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
