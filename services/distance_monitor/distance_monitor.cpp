#include "distance_monitor.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include "trocar/error.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/service/rate_loop.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

//! Clearance reported for a link that has no capsule (zero length): far, but finite [m].
constexpr double kNoCapsuleClearance = 1e9;
//! A controller heartbeat missing for this many of its periods means the controller is lost [-].
constexpr double kHeartbeatPeriods = 3.0;
//! An incision older than this when it arrives is a replay or a stuck writer, not the ring now:
//! rejected (stale) so the ring in use stays [s].
constexpr double kIncisionMaxAge = 1.0;
//! A controller heartbeat older than this when it arrives is no evidence that it is alive now [s].
constexpr double kHeartbeatMaxAge = 1.0;
//! An operator command older than this when it arrives is a replay or a stuck sender: a clear
//! from the past must not release a stop latched since [s].
constexpr double kSafetyCommandMaxAge = 1.0;
//! Reason of the WARN published while no incision is known.
constexpr const char* kNoIncisionReason = "no incision known: clearance not evaluated (waiting for ";

std::string num(double value) {
  std::ostringstream out;
  out.precision(6);
  out << value;
  return out.str();
}

int64_t to_us(double seconds) { return static_cast<int64_t>(std::llround(seconds * 1e6)); }

[[noreturn]] void config_fail(const std::string& field, double value, const std::string& expected) {
  throw ConfigError("distance_monitor: " + field + " = " + num(value) + ": expected " + expected);
}

void check_positive(const char* field, double value, double max) {
  if (!std::isfinite(value) || value <= 0.0 || value > max) {
    config_fail(field, value, "a finite value in (0, " + num(max) + "]");
  }
}

const char* state_name(int8_t state) {
  switch (state) {
    case safety_t::STATE_OK:
      return "ok";
    case safety_t::STATE_WARN:
      return "warn";
    case safety_t::STATE_STOP:
      return "stop";
    default:
      return "unknown";
  }
}

const char* cause_name(int8_t cause) {
  switch (cause) {
    case safety_t::CAUSE_NONE:
      return "none";
    case safety_t::CAUSE_CLEARANCE:
      return "clearance";
    case safety_t::CAUSE_JOINT_LIMIT:
      return "joint_limit";
    case safety_t::CAUSE_STALE_INPUT:
      return "stale_input";
    case safety_t::CAUSE_OPERATOR:
      return "operator";
    case safety_t::CAUSE_INTERNAL:
      return "internal";
    default:
      return "unknown";
  }
}

Ring ring_from(const IncisionSpec& spec) {
  return make_ring(spec.center, spec.rotation, spec.radius, spec.tube_radius);
}

}  // namespace

void DistanceMonitorConfig::validate() const {
  if (!std::isfinite(clearance_stop) || std::abs(clearance_stop) > 1.0) {
    config_fail("clearance_stop", clearance_stop, "a finite value in [-1, 1] m");
  }
  if (!std::isfinite(clearance_warn) || clearance_warn < clearance_stop || clearance_warn > 1.0) {
    config_fail("clearance_warn", clearance_warn,
                "a finite value in [clearance_stop = " + num(clearance_stop) + ", 1] m");
  }
  if (!std::isfinite(joint_limit_tolerance) || joint_limit_tolerance < 0.0 || joint_limit_tolerance > 0.5) {
    config_fail("joint_limit_tolerance", joint_limit_tolerance, "a finite value in [0, 0.5] rad");
  }
  check_positive("stale_timeout", stale_timeout, 60.0);
  check_positive("command_stale_timeout", command_stale_timeout, 60.0);
  check_positive("safety_rate", safety_rate, 1000.0);
  check_positive("loop_rate", loop_rate, 10000.0);
  if (incision) {
    try {
      (void)ring_from(*incision);
    } catch (const Error& e) {
      throw ConfigError(std::string("distance_monitor: incision: ") + e.what());
    }
  }
  for (const std::string* channel : {&state_channel, &command_channel, &incision_channel, &safety_command_channel,
                                     &heartbeat_channel, &clearance_channel, &safety_channel}) {
    if (channel->empty()) {
      throw ConfigError("distance_monitor: a channel name is empty: expected a name");
    }
  }
}

void DistanceMonitorConfig::apply_prefix(const service::ServiceOptions& options) {
  const std::pair<std::string*, const char*> channels[] = {
      {&state_channel, "TROCAR_JOINT_STATE"},   {&command_channel, "TROCAR_JOINT_COMMAND"},
      {&incision_channel, "TROCAR_INCISION"},   {&safety_command_channel, "TROCAR_SAFETY_COMMAND"},
      {&heartbeat_channel, "TROCAR_HEARTBEAT"}, {&clearance_channel, "TROCAR_CLEARANCE"},
      {&safety_channel, "TROCAR_SAFETY"}};
  for (const auto& [channel, base] : channels) {
    if (channel->empty()) *channel = options.channel(base);
  }
}

namespace {

const DistanceMonitorConfig& validated(const DistanceMonitorConfig& config, const ArmModel& arm) {
  arm.validate();
  config.validate();
  return config;
}

}  // namespace

DistanceMonitor::DistanceMonitor(ArmModel arm, DistanceMonitorConfig config, const service::ServiceOptions& options,
                                 const service::Clock& clock)
    : clock_(clock),
      arm_(std::move(arm)),
      config_(validated(config, arm_)),
      kin_(arm_),
      node_(options.lcm_url, clock),
      heartbeat_(node_, config_.heartbeat_channel, kDistanceMonitorService, options.heartbeat_rate, clock),
      // max_age 0 = no age check: a replay's utimes are as old as the recording.
      state_gate_(config_.replay ? 0 : to_us(config_.stale_timeout)),
      command_gate_(config_.replay ? 0 : to_us(config_.command_stale_timeout)),
      incision_gate_(config_.replay ? 0 : to_us(kIncisionMaxAge)),
      safety_command_gate_(to_us(kSafetyCommandMaxAge)),  // an operator's command is live, replay or not
      controller_hb_gate_(config_.replay ? 0 : to_us(kHeartbeatMaxAge)),
      start_time_(clock.now()),
      safety_period_us_(to_us(1.0 / config_.safety_rate)) {
  if (config_.incision) ring_ = ring_from(*config_.incision);
  const int dof = arm_.dof();
  q_ = JointVector::Zero(dof);
  terms_ = JointVector::Zero(dof);
  clearance_msg_.num_links = dof + 1;
  clearance_msg_.link_clearances.assign(static_cast<std::size_t>(dof + 1), kNoCapsuleClearance);
  clearance_msg_.num_joints = dof;
  clearance_msg_.joint_limit_terms.assign(static_cast<std::size_t>(dof), 0.0);
  safety_.source = kDistanceMonitorService;
  latched_reason_.reserve(256);

  node_.subscribe<joint_state_t>(
      config_.state_channel, [this](const joint_state_t& msg, const service::MessageInfo&) { return on_state(msg); });
  node_.subscribe<incision_t>(config_.incision_channel,
                              [this](const incision_t& msg, const service::MessageInfo&) { return on_incision(msg); });
  node_.subscribe<safety_command_t>(
      config_.safety_command_channel,
      [this](const safety_command_t& msg, const service::MessageInfo&) { return on_safety_command(msg); });
  node_.subscribe<joint_command_t>(config_.command_channel,
                                   [this](const joint_command_t& msg, const service::MessageInfo&) {
                                     // Only liveness matters here; the limits are the arm's business (tolerance is
                                     // generous).
                                     service::Verdict v = service::check_joint_command(msg, arm_, 0.1);
                                     if (v.ok()) v = command_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
                                     if (v.ok()) last_command_time_ = clock_.now();
                                     return v;
                                   });
  node_.subscribe<heartbeat_t>(config_.heartbeat_channel, [this](const heartbeat_t& msg, const service::MessageInfo&) {
    return on_heartbeat(msg);
  });

  spdlog::info(
      "arm {} ({} joints) on {}: {} -> {}, {}; clearance stop {} m, warn {} m, joint limit "
      "tolerance {} rad, stale timeout {} s, command stale timeout {} s",
      arm_.name, dof, node_.url(), config_.state_channel, config_.clearance_channel, config_.safety_channel,
      config_.clearance_stop, config_.clearance_warn, config_.joint_limit_tolerance, config_.stale_timeout,
      config_.command_stale_timeout);
  if (config_.replay) {
    spdlog::warn("replay mode: input ages are not checked; this monitor must not guard a live arm");
  }
  if (ring_) {
    spdlog::info("ring centre ({:.4f}, {:.4f}, {:.4f}) m, radius {} m, tube {} m", ring_->center.x(), ring_->center.y(),
                 ring_->center.z(), ring_->radius, ring_->tube_radius);
  } else {
    spdlog::info("no incision yet: waiting for {}", config_.incision_channel);
  }
  // Publish the initial verdict so readers do not wait a period.
  update(true);
}

service::Verdict DistanceMonitor::on_state(const joint_state_t& msg) {
  service::Verdict v = service::check_joint_state(msg, arm_);
  if (v.ok()) v = state_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  last_state_time_ = clock_.now();
  evaluate(msg);
  update(false);
  return v;
}

service::Verdict DistanceMonitor::on_heartbeat(const heartbeat_t& msg) {
  // Every service writes this channel; only the controller's heartbeats are evidence of anything.
  if (msg.service != config_.controller_service) return service::Verdict::accept();
  service::Verdict v = service::check_finite("period", msg.period, "s");
  if (!v.ok()) return v;
  if (msg.period <= 0.0 || msg.period > 60.0) {
    return service::Verdict::reject(service::Reject::kOutOfRange, "heartbeat period %g s of %s: expected (0, 60] s",
                                    msg.period, msg.service.c_str());
  }
  // A replayed or delayed heartbeat must not keep a dead controller alive.
  v = controller_hb_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  last_controller_hb_ = clock_.now();
  controller_hb_period_ = msg.period;
  return v;
}

service::Verdict DistanceMonitor::on_incision(const incision_t& msg) {
  service::Verdict v = service::check_incision(msg);
  if (!v.ok()) return v;
  Ring ring;
  try {
    Eigen::Matrix3d rotation;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) rotation(i, j) = msg.rotation[static_cast<std::size_t>(3 * i + j)];
    }
    ring =
        make_ring(Eigen::Vector3d(msg.centre[0], msg.centre[1], msg.centre[2]), rotation, msg.radius, msg.tube_radius);
  } catch (const std::exception& e) {
    // make_ring is the authority on what a ring is; check_incision applies the same bounds, and
    // this keeps any future disagreement a counted rejection (before the gate, so the ring in use
    // and the latch stay) instead of an exception.
    return service::Verdict::reject(service::Reject::kOutOfRange, "%s", e.what());
  }
  v = incision_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  if (!ring_) {
    spdlog::info("incision from {}: centre ({:.4f}, {:.4f}, {:.4f}) m, radius {} m", config_.incision_channel,
                 ring.center.x(), ring.center.y(), ring.center.z(), ring.radius);
  }
  ring_ = ring;
  return v;
}

service::Verdict DistanceMonitor::on_safety_command(const safety_command_t& msg) {
  service::Verdict v = service::check_safety_command(msg);
  if (v.ok()) v = safety_command_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  if (msg.request == safety_command_t::REQUEST_STOP) {
    spdlog::warn("operator stop from '{}': {}", msg.who, msg.reason);
    latch(safety_t::CAUSE_OPERATOR,
          "operator stop by " + msg.who + (msg.reason.empty() ? std::string() : ": " + msg.reason));
    update(true);
    return v;
  }
  // REQUEST_CLEAR
  if (!latched_) {
    spdlog::info("clear from '{}': no stop latched", msg.who);
    return v;
  }
  const Condition now = current_condition();
  if (now.state == safety_t::STATE_STOP) {
    ++clears_refused_;
    spdlog::warn("clear from '{}' refused: {} (refused clears: {})", msg.who, now.reason, clears_refused_);
    return v;
  }
  spdlog::info("clear from '{}' accepted ({}); was: {}", msg.who, msg.reason, latched_reason_);
  latched_ = false;
  latched_cause_ = safety_t::CAUSE_NONE;
  latched_reason_.clear();
  latched_utime_ = 0;
  update(true);
  return v;
}

void DistanceMonitor::evaluate(const joint_state_t& msg) {
  const int dof = arm_.dof();
  for (int i = 0; i < dof; ++i) q_[i] = msg.positions[static_cast<std::size_t>(i)];
  ++states_;

  clearance_msg_.utime = msg.utime;
  clearance_msg_.joint_state_seq = msg.seq;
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

  // Reset in place: the reason keeps its capacity, so a repeated verdict does not allocate.
  state_condition_.state = safety_t::STATE_OK;
  state_condition_.cause = safety_t::CAUSE_NONE;
  state_condition_.reason.clear();
  // Joint limits first: a joint outside its range is a stop whatever the clearance.
  if (worst_margin < -config_.joint_limit_tolerance) {
    const JointModel& joint = arm_.joints[static_cast<std::size_t>(worst_joint)];
    state_condition_.state = safety_t::STATE_STOP;
    state_condition_.cause = safety_t::CAUSE_JOINT_LIMIT;
    state_condition_.reason = "joint " + std::to_string(worst_joint + 1) + " at " + num(q_[worst_joint]) + " rad is " +
                              num(-worst_margin) + " rad outside its limits [" + num(joint.q_min) + ", " +
                              num(joint.q_max) + "] rad (tolerance " + num(config_.joint_limit_tolerance) + " rad)";
  }

  if (!ring_) {
    // Nothing to measure against: the clearance bound is unknown, so the verdict must not be OK.
    // A WARN (not a STOP): the controller and the planner act on STOP only, and a missing
    // incision is a missing input (like the joint state before the first one), not a failure.
    if (state_condition_.state == safety_t::STATE_OK) {
      state_condition_.state = safety_t::STATE_WARN;
      state_condition_.cause = safety_t::CAUSE_STALE_INPUT;
      state_condition_.reason = kNoIncisionReason;
      state_condition_.reason += config_.incision_channel;
      state_condition_.reason += ')';
    }
    return;
  }
  if (kin_.forward(q_, frames_) != Status::kOk) {
    state_condition_.state = safety_t::STATE_STOP;
    state_condition_.cause = safety_t::CAUSE_INTERNAL;
    state_condition_.reason = "forward kinematics failed";
    return;
  }
  kin_.capsules(frames_, capsules_);
  if (arm_clearance(capsules_, *ring_, arm_clearance_) != Status::kOk || !std::isfinite(arm_clearance_.clearance)) {
    state_condition_.state = safety_t::STATE_STOP;
    state_condition_.cause = safety_t::CAUSE_INTERNAL;
    state_condition_.reason = "clearance computation failed";
    return;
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
  node_.publish(config_.clearance_channel, clearance_msg_);

  if (state_condition_.state == safety_t::STATE_STOP) return;
  const double c = arm_clearance_.clearance;
  if (c >= config_.clearance_warn) return;  // the common case: no text to build
  const std::string link = arm_clearance_.link == dof + 1
                               ? std::string("the tool (link ") + std::to_string(dof + 1) + ")"
                               : "link " + std::to_string(arm_clearance_.link);
  if (c < config_.clearance_stop) {
    state_condition_.state = safety_t::STATE_STOP;
    state_condition_.cause = safety_t::CAUSE_CLEARANCE;
    state_condition_.reason =
        "clearance " + num(c) + " m of " + link + " below stop threshold " + num(config_.clearance_stop) + " m";
  } else if (c < config_.clearance_warn) {
    state_condition_.state = safety_t::STATE_WARN;
    state_condition_.cause = safety_t::CAUSE_CLEARANCE;
    state_condition_.reason =
        "clearance " + num(c) + " m of " + link + " below warn threshold " + num(config_.clearance_warn) + " m";
  }
}

DistanceMonitor::Condition DistanceMonitor::current_condition() const {
  const int64_t now = clock_.now();
  Condition c;
  const int64_t stale_us = to_us(config_.stale_timeout);
  const int64_t since = last_state_time_ < 0 ? now - start_time_ : now - last_state_time_;
  if (since > stale_us) {
    c.state = safety_t::STATE_STOP;
    c.cause = safety_t::CAUSE_STALE_INPUT;
    c.reason = (last_state_time_ < 0 ? "no joint state received for " : "joint state stale: none for ") +
               num(static_cast<double>(since) * 1e-6) + " s (timeout " + num(config_.stale_timeout) + " s)";
    return c;
  }
  if (last_command_time_ >= 0) {
    const int64_t silent = now - last_command_time_;
    if (silent > to_us(config_.command_stale_timeout)) {
      c.state = safety_t::STATE_STOP;
      c.cause = safety_t::CAUSE_STALE_INPUT;
      c.reason = "controller lost: no joint command for " + num(static_cast<double>(silent) * 1e-6) + " s (timeout " +
                 num(config_.command_stale_timeout) + " s)";
      return c;
    }
  }
  if (last_controller_hb_ >= 0) {
    const int64_t silent = now - last_controller_hb_;
    if (silent > to_us(kHeartbeatPeriods * controller_hb_period_)) {
      c.state = safety_t::STATE_STOP;
      c.cause = safety_t::CAUSE_STALE_INPUT;
      c.reason = "controller lost: no " + config_.controller_service + " heartbeat for " +
                 num(static_cast<double>(silent) * 1e-6) + " s (3 periods of " + num(controller_hb_period_) + " s)";
      return c;
    }
  }
  if (last_state_time_ < 0) {
    // Before the first joint state there is nothing to vouch for: not OK, but not yet stale.
    c.state = safety_t::STATE_WARN;
    c.cause = safety_t::CAUSE_STALE_INPUT;
    c.reason = "waiting for joint state on " + config_.state_channel;
    return c;
  }
  return state_condition_;
}

void DistanceMonitor::latch(int8_t cause, const std::string& reason) {
  if (latched_) {
    if (cause != latched_cause_) spdlog::warn("also (stop already latched): {}", reason);
    return;
  }
  latched_ = true;
  latched_cause_ = cause;
  latched_reason_ = reason;
  latched_utime_ = clock_.wall_utime();
  spdlog::error("STOP latched ({}): {}", cause_name(cause), reason);
}

void DistanceMonitor::update(bool force_publish) {
  const Condition now = current_condition();
  if (now.state == safety_t::STATE_STOP) latch(now.cause, now.reason);
  const int8_t state = latched_ ? safety_t::STATE_STOP : now.state;
  const int8_t cause = latched_ ? latched_cause_ : now.cause;
  const bool changed =
      !safety_published_ || state != safety_.state || cause != safety_.cause || latched_ != safety_.latched;
  if (changed && !latched_ && state != safety_.state) {
    if (state == safety_t::STATE_WARN)
      spdlog::warn("WARN: {}", now.reason);
    else if (state == safety_t::STATE_OK)
      spdlog::info("OK");
  }
  safety_.state = state;
  safety_.cause = cause;
  safety_.latched = latched_;
  safety_.latched_utime = latched_ ? latched_utime_ : 0;
  safety_.reason = latched_ ? latched_reason_ : now.reason;
  const bool due = clock_.now() - last_safety_publish_ >= safety_period_us_;
  if (force_publish || changed || due) publish_safety();
}

void DistanceMonitor::publish_safety() {
  safety_.utime = clock_.wall_utime();
  safety_.seq = safety_seq_++;
  node_.publish(config_.safety_channel, safety_);
  last_safety_publish_ = clock_.now();
  safety_published_ = true;
}

void DistanceMonitor::tick() {
  update(false);
  heartbeat_.tick([this] { return status(); });
}

std::string DistanceMonitor::status() const {
  std::string out = "running; safety=";
  out += state_name(safety_.state);
  out += " cause=";
  out += cause_name(safety_.cause);
  out += " states=" + std::to_string(states_);
  out += " clears_refused=" + std::to_string(clears_refused_);
  out += ' ';
  out += node_.rejection_summary();
  return out;
}

int DistanceMonitor::run() {
  heartbeat_.publish("starting");
  service::RateLoop loop(config_.loop_rate);
  while (!service::stop_requested()) {
    loop.wait(&node_);
    if (service::stop_requested()) break;
    tick();
  }
  spdlog::info("stopping (signal {}) after {} joint states; {}", service::stop_signal(), states_,
               node_.rejection_summary());
  heartbeat_.publish("stopping; " + node_.rejection_summary());
  return 0;
}

}  // namespace trocar
