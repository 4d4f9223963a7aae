#include "rcm_controller.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include "trocar/error.hpp"
#include "trocar/service/rate_loop.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

// Largest RCM gain × control period the integrating command loop accepts [-].
constexpr double kMaxGainPerTick = 0.25;

using service::Reject;
using service::Verdict;

std::string num(double value) {
  std::ostringstream out;
  out.precision(10);
  out << value;
  return out.str();
}

void check_range(const char* field, double value, double lo, double hi, const char* unit) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    throw ConfigError(std::string("rcm_controller: ") + field + " = " + num(value) + ": expected a finite value in [" +
                      num(lo) + ", " + num(hi) + "] " + unit);
  }
}

int64_t to_us(double seconds) { return static_cast<int64_t>(std::llround(seconds * 1e6)); }

RcmOptions law_options(double gain) {
  RcmOptions options;
  options.gain = gain;
  return options;
}

const RcmControllerConfig& validated(const RcmControllerConfig& config) {
  config.validate();
  return config;
}

}  // namespace

const char* to_string(ControlTrigger trigger) {
  switch (trigger) {
    case ControlTrigger::kRate:
      return "rate";
    case ControlTrigger::kState:
      return "state";
  }
  return "unknown";
}

const char* to_string(ControllerMode mode) {
  switch (mode) {
    case ControllerMode::kHold:
      return "hold";
    case ControllerMode::kTrack:
      return "track";
    case ControllerMode::kRcm:
      return "rcm";
  }
  return "unknown";
}

void RcmControllerConfig::apply_prefix(const service::ServiceOptions& options) {
  for (std::string* channel : {&state_channel, &command_channel, &incision_channel, &tool_motion_channel, &plan_channel,
                               &request_channel, &safety_channel, &safety_command_channel, &status_channel,
                               &heartbeat_channel}) {
    *channel = options.channel(*channel);
  }
}

void RcmControllerConfig::validate() const {
  check_range("rate", rate, 1.0, 1000.0, "Hz");
  check_range("status_rate", status_rate, 0.1, rate, "Hz (at most the control rate)");
  check_range("state_timeout", state_timeout, 1e-3, 10.0, "s");
  check_range("tool_motion_timeout", tool_motion_timeout, 1e-3, 10.0, "s");
  check_range("rcm_entry_tolerance", rcm_entry_tolerance, 0.0, 0.05, "m");
  check_range("limit_band", limit_band, 0.0, 1.0, "rad");
  check_range("state_limit_tolerance", state_limit_tolerance, 0.0, 0.5, "rad");
  check_range("plan_limit_tolerance", plan_limit_tolerance, 0.0, 0.1, "rad");
  check_range("plan_start_tolerance", plan_start_tolerance, 0.0, 3.2, "rad");
  check_range("max_insertion_speed", max_insertion_speed, 0.0, 1.0, "m/s");
  check_range("max_angular_rate", max_angular_rate, 0.0, 10.0, "rad/s");
  check_range("rcm_gain", rcm_gain, 1e-3, 1000.0, "1/s");
  check_range("plan_speed_tolerance", plan_speed_tolerance, 0.0, 0.5, "(relative)");
  check_range("safety_timeout", safety_timeout, 1e-3, 10.0, "s");
  check_range("max_incision_speed", max_incision_speed, 0.0, 1.0, "m/s");
  check_range("max_incision_angular_rate", max_incision_angular_rate, 0.0, 10.0, "rad/s");
  check_range("incision_timeout", incision_timeout, 1e-3, 10.0, "s");
  check_range("max_incision_jump", max_incision_jump, 0.0, 0.1, "m");
  check_range("max_tracking_error", max_tracking_error, 1e-4, 1.0, "rad");
  check_range("tracking_timeout", tracking_timeout, 1e-3, 10.0, "s");
  if (safety_source.empty()) {
    throw ConfigError(
        "rcm_controller: safety_source is empty: expected the safety_t.source to obey, e.g. "
        "\"distance_monitor\"");
  }
  if (trigger != ControlTrigger::kRate && trigger != ControlTrigger::kState) {
    throw ConfigError("rcm_controller: trigger " + std::to_string(static_cast<int>(trigger)) +
                      ": expected rate or state");
  }
  // q_cmd += q̇ dt multiplies the RCM error by (1 − K dt) per tick: K dt must stay below 1 (no overshoot),
  // with dt up to a few periods after a late tick; 0.25 leaves room for four.
  if (rcm_gain / rate > kMaxGainPerTick) {
    throw ConfigError("rcm_controller: rcm_gain " + std::to_string(rcm_gain) + " 1/s at rate " + std::to_string(rate) +
                      " Hz gives K*dt = " + std::to_string(rcm_gain / rate) + ": expected at most " +
                      std::to_string(kMaxGainPerTick) + " (raise --rate or lower --rcm-gain)");
  }
  for (const std::string* channel :
       {&state_channel, &command_channel, &incision_channel, &tool_motion_channel, &plan_channel, &request_channel,
        &safety_channel, &safety_command_channel, &status_channel, &heartbeat_channel}) {
    if (channel->empty()) throw ConfigError("rcm_controller: a channel name is empty: expected a name");
  }
}

RcmController::RcmController(ArmModel arm, const IncisionSpec& incision, RcmControllerConfig config,
                             const service::ServiceOptions& options, const service::Clock& clock)
    : clock_(clock),
      arm_(std::move(arm)),
      kin_(arm_),
      config_(validated(config)),
      law_(arm_, law_options(config_.rcm_gain)),
      node_(options.lcm_url, clock),
      heartbeat_(node_, config_.heartbeat_channel, kRcmControllerService, options.heartbeat_rate, clock),
      dof_(arm_.dof()),
      state_gate_(to_us(config_.state_timeout)),
      incision_gate_(1'000'000),  // a replayed or delayed pose older than 1 s is stale, as in the monitor
      tool_gate_(to_us(config_.tool_motion_timeout)),
      plan_gate_(1'000'000),
      request_gate_(1'000'000),
      safety_gate_(1'000'000),  // an old STATE_OK replayed at start-up must not enable motion
      incision_point_(incision.center),
      status_period_us_(to_us(1.0 / config_.status_rate)),
      period_ns_(static_cast<int64_t>(std::llround(1e9 / config_.rate))) {
  if (!incision.center.allFinite()) {
    throw ConfigError("rcm_controller: incision centre is not finite: expected a point [m]");
  }
  q_meas_ = JointVector::Zero(dof_);
  q_cmd_ = JointVector::Zero(dof_);
  qd_cmd_ = JointVector::Zero(dof_);
  hold_ = JointVector::Zero(dof_);
  rcm_input_.joint_positions = JointVector::Zero(dof_);
  rcm_output_.joint_velocity = JointVector::Zero(dof_);
  command_msg_.num_joints = dof_;
  command_msg_.positions.assign(static_cast<std::size_t>(dof_), 0.0);
  command_msg_.velocities.assign(static_cast<std::size_t>(dof_), 0.0);
  last_tick_ = clock_.now();
  next_status_ = last_tick_;

  node_.subscribe<joint_state_t>(config_.state_channel,
                                 [this](const joint_state_t& m, const service::MessageInfo&) { return on_state(m); });
  node_.subscribe<incision_t>(config_.incision_channel,
                              [this](const incision_t& m, const service::MessageInfo&) { return on_incision(m); });
  node_.subscribe<tool_motion_t>(
      config_.tool_motion_channel,
      [this](const tool_motion_t& m, const service::MessageInfo&) { return on_tool_motion(m); });
  node_.subscribe<plan_t>(config_.plan_channel,
                          [this](const plan_t& m, const service::MessageInfo&) { return on_plan(m); });
  node_.subscribe<controller_request_t>(
      config_.request_channel,
      [this](const controller_request_t& m, const service::MessageInfo&) { return on_request(m); });
  node_.subscribe<safety_t>(config_.safety_channel,
                            [this](const safety_t& m, const service::MessageInfo&) { return on_safety(m); });
  node_.subscribe<safety_command_t>(
      config_.safety_command_channel,
      [this](const safety_command_t& m, const service::MessageInfo&) { return on_safety_command(m); });
  spdlog::info("arm {} ({} joints) on {}: state {} -> command {} ({} trigger, {} Hz), status {} at {} Hz; mode hold",
               arm_.name, dof_, node_.url(), config_.state_channel, config_.command_channel, to_string(config_.trigger),
               config_.rate, config_.status_channel, config_.status_rate);
  if (config_.require_safety) {
    spdlog::info("safety required: TRACK/RCM only with a safety_t from '{}' on {} within the last {} s",
                 config_.safety_source, config_.safety_channel, config_.safety_timeout);
  } else {
    spdlog::warn(
        "safety NOT required (--require-safety=false): TRACK/RCM run without any safety_t; only a STOP "
        "from '{}' on {} holds the arm. For bench setups without a distance monitor only.",
        config_.safety_source, config_.safety_channel);
  }
}

// --- inputs --------------------------------------------------------------------------------------

Verdict RcmController::on_state(const joint_state_t& msg) {
  const int64_t start_ns = config_.trigger == ControlTrigger::kState ? service::monotonic_ns() : 0;
  Verdict v = service::check_joint_state(msg, arm_);
  if (v.ok()) {
    v = service::check_joint_limits("positions", msg.positions.data(), msg.positions.size(), arm_,
                                    config_.state_limit_tolerance);
  }
  if (v.ok()) v = state_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  for (int i = 0; i < dof_; ++i) q_meas_[i] = msg.positions[static_cast<std::size_t>(i)];
  state_seq_ = msg.seq;
  state_time_ = clock_.now();
  has_state_ = true;
  if (!commanding_) {
    // First joint state since start-up: HOLD where the arm is.
    commanding_ = true;
    enter_hold(q_meas_, "first joint state");
  }
  if (config_.trigger == ControlTrigger::kState) {
    // The step runs now, inside the dispatch, so the command answers this state (source_seq).
    last_triggered_ = state_time_;
    triggered_once_ = true;
    timed_tick(start_ns, true);
  }
  return v;
}

Verdict RcmController::check_incision_jump(const incision_t& msg, const Eigen::Vector3d& centre,
                                           const Eigen::Vector3d& velocity) const {
  // Where the incision in use should be by now, moved by the mean of its velocity and the new one
  // over the time between the two poses. The interval is capped at incision_timeout: beyond it the
  // controller no longer trusts the old velocity, so it cannot explain more motion either.
  double dt = 0.0;
  if (incision_seq_ >= 0) {
    dt = std::clamp(static_cast<double>(msg.utime - incision_utime_) * 1e-6, 0.0, config_.incision_timeout);
  }
  const Eigen::Vector3d predicted = incision_point_ + 0.5 * (incision_velocity_ + velocity) * dt;
  const double jump = (centre - predicted).norm();
  if (jump > config_.max_incision_jump) {
    return Verdict::reject(Reject::kOutOfRange,
                           "incision seq %lld: centre %.4g m from the incision in use (after %.3g s at its velocity): "
                           "expected <= max_incision_jump %.4g m while in RCM",
                           static_cast<long long>(msg.seq), jump, dt, config_.max_incision_jump);
  }
  return Verdict::accept();
}

Verdict RcmController::on_incision(const incision_t& msg) {
  Verdict v = service::check_incision(msg);
  const Eigen::Vector3d centre(msg.centre[0], msg.centre[1], msg.centre[2]);
  const Eigen::Vector3d velocity(msg.linear_velocity[0], msg.linear_velocity[1], msg.linear_velocity[2]);
  if (v.ok() && velocity.norm() > config_.max_incision_speed) {
    v = Verdict::reject(Reject::kOutOfRange, "linear_velocity |(%g, %g, %g)| = %g m/s: expected <= %g m/s", velocity[0],
                        velocity[1], velocity[2], velocity.norm(), config_.max_incision_speed);
  }
  if (v.ok()) {
    const Eigen::Vector3d w(msg.angular_velocity[0], msg.angular_velocity[1], msg.angular_velocity[2]);
    if (w.norm() > config_.max_incision_angular_rate) {
      v = Verdict::reject(Reject::kOutOfRange, "angular_velocity |(%g, %g, %g)| = %g rad/s: expected <= %g rad/s", w[0],
                          w[1], w[2], w.norm(), config_.max_incision_angular_rate);
    }
  }
  // Checked, not admitted yet: a rejected jump must not advance the gate past the incision in use.
  if (v.ok()) v = incision_gate_.check(msg.utime, msg.seq, clock_.wall_utime());
  if (v.ok() && mode_ == ControllerMode::kRcm) {
    v = check_incision_jump(msg, centre, velocity);
    if (!v.ok()) {
      // The jump is not applied, but pivoting on about a point that is no longer the incision is
      // worse than stopping: hold, so that the next poses are accepted and a new approach can start.
      spdlog::error("{}: holding; re-approach the new incision", v.what());
      enter_hold(state_fresh(clock_.now()) ? q_meas_ : q_cmd_, "incision jumped");
      return v;
    }
  }
  if (!v.ok()) return v;
  incision_gate_.accept(msg.utime, msg.seq);
  incision_point_ = centre;
  incision_velocity_ = velocity;
  incision_seq_ = msg.seq;
  incision_utime_ = msg.utime;
  incision_time_ = clock_.now();
  return v;
}

Verdict RcmController::on_tool_motion(const tool_motion_t& msg) {
  Verdict v = service::check_tool_motion(msg);
  if (v.ok() && std::abs(msg.insertion_speed) > config_.max_insertion_speed) {
    v = Verdict::reject(Reject::kOutOfRange, "insertion_speed %g m/s: expected |v| <= %g m/s", msg.insertion_speed,
                        config_.max_insertion_speed);
  }
  for (int i = 0; i < 3 && v.ok(); ++i) {
    if (std::abs(msg.angular_velocity[i]) > config_.max_angular_rate) {
      v = Verdict::reject(Reject::kOutOfRange, "angular_velocity[%d] %g rad/s: expected |w| <= %g rad/s", i,
                          msg.angular_velocity[i], config_.max_angular_rate);
    }
  }
  if (v.ok()) v = tool_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  tool_motion_ =
      Eigen::Vector4d(msg.insertion_speed, msg.angular_velocity[0], msg.angular_velocity[1], msg.angular_velocity[2]);
  tool_seq_ = msg.seq;
  tool_time_ = clock_.now();
  return v;
}

Verdict RcmController::on_plan(const plan_t& msg) {
  Verdict v = service::check_plan(msg, arm_, config_.plan_limit_tolerance);
  if (v.ok()) v = plan_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  plan_ = msg;  // allocates only when a larger plan arrives; not applied until a TRACK request
  has_plan_ = true;
  return v;
}

Verdict RcmController::on_request(const controller_request_t& msg) {
  Verdict v = service::check_controller_request(msg);
  if (v.ok()) v = request_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  const auto requested = static_cast<ControllerMode>(msg.mode);
  const int64_t now = clock_.now();
  auto refuse_verdict = [this, &msg](const Verdict& why) {
    ++refused_;
    spdlog::warn("refused {} request from '{}' (seq {}): {}", to_string(static_cast<ControllerMode>(msg.mode)), msg.who,
                 msg.seq, why.what());
    return why;
  };
  auto refuse = [&refuse_verdict, &msg](const char* why, Reject reason = Reject::kWrongMode) {
    return refuse_verdict(Verdict::reject(reason, "mode %d request refused: %s", msg.mode, why));
  };
  if (requested == ControllerMode::kHold) {
    enter_hold(state_fresh(now) ? q_meas_ : q_cmd_, "requested");
    return v;
  }
  if (const char* why = safety_refusal(now); why != nullptr) return refuse(why);
  if (!commanding_ || !state_fresh(now)) return refuse("no fresh joint state");
  if (requested == ControllerMode::kTrack) {
    // <= 0 means 1 (controller_request_t); anything else must be a slow-down within reason.
    const double scale = msg.time_scale > 0.0 ? msg.time_scale : 1.0;
    if (scale < 1.0 || scale > kMaxTimeScale) {
      return refuse_verdict(Verdict::reject(Reject::kOutOfRange,
                                            "mode %d request refused: time_scale %g: expected <= 0 (= 1) or in "
                                            "[1, %g]",
                                            msg.mode, msg.time_scale, kMaxTimeScale));
    }
    if (!has_plan_) return refuse("no valid plan received");
    if (msg.plan_seq >= 0 && msg.plan_seq != plan_.seq) return refuse("plan_seq is not the latest plan");
    double error = 0.0;
    for (int i = 0; i < dof_; ++i) {
      error = std::max(error, std::abs(plan_.positions[static_cast<std::size_t>(i)] - q_meas_[i]));
    }
    if (error > config_.plan_start_tolerance) return refuse("plan does not start at the current joint state");
    if (Verdict speed = check_plan_speed(plan_, arm_, scale, config_.plan_speed_tolerance); !speed.ok()) {
      return refuse_verdict(speed);
    }
    track_plan_ = plan_;
    track_start_ = now;
    track_scale_ = scale;
    mode_ = ControllerMode::kTrack;
    spdlog::info("mode track: plan '{}' seq {} ({} points, {} s x {})", track_plan_.name, track_plan_.seq,
                 track_plan_.num_points, track_plan_.time_from_start.back(), track_scale_);
    return v;
  }
  // RCM
  update_measured_rcm();
  if (!(measured_rcm_.x_c_norm < config_.rcm_entry_tolerance)) {
    return refuse("RCM error at the current state is above rcm_entry_tolerance");
  }
  const double gain = msg.rcm_gain > 0.0 ? msg.rcm_gain : config_.rcm_gain;
  if (gain > 1000.0) return refuse("rcm_gain above 1000 1/s", Reject::kOutOfRange);
  if (gain / config_.rate > kMaxGainPerTick) {
    return refuse("rcm_gain times the control period above 0.25 (the discrete loop would overshoot)",
                  Reject::kOutOfRange);
  }
  if (gain != law_.options().gain) law_ = RcmLaw(arm_, law_options(gain));
  mode_ = ControllerMode::kRcm;
  spdlog::info("mode rcm: |x_c| {:.3g} m, gain {} 1/s, from '{}'", measured_rcm_.x_c_norm, gain, msg.who);
  return v;
}

Verdict check_plan_speed(const plan_t& plan, const ArmModel& arm, double time_scale, double tolerance) {
  const auto nj = static_cast<std::size_t>(std::min<int64_t>(plan.num_joints, arm.dof()));
  for (std::size_t k = 0; k + 1 < static_cast<std::size_t>(plan.num_points); ++k) {
    const double span = (plan.time_from_start[k + 1] - plan.time_from_start[k]) * time_scale;
    for (std::size_t j = 0; j < nj; ++j) {
      const double speed = std::abs(plan.positions[(k + 1) * nj + j] - plan.positions[k * nj + j]) / span;
      const double limit = arm.joints[j].max_velocity;
      if (!(speed <= limit * (1.0 + tolerance))) {
        return Verdict::reject(Reject::kOutOfRange,
                               "TRACK refused: plan '%.24s' segment %zu (points %zu-%zu) joint %zu: speed %.4g rad/s "
                               "at time_scale %g exceeds max_velocity %.4g rad/s (+%g%%)",
                               plan.name.c_str(), k, k, k + 1, j + 1, speed, time_scale, limit, 100.0 * tolerance);
      }
    }
  }
  return Verdict::accept();
}

Verdict RcmController::on_safety(const safety_t& msg) {
  Verdict v = service::check_safety(msg);
  // Before the gate: another writer's seq/utime must not block the monitor's messages.
  if (v.ok() && msg.source != config_.safety_source) {
    v = Verdict::reject(Reject::kOutOfRange, "source '%.40s': expected '%.40s' (safety_source)", msg.source.c_str(),
                        config_.safety_source.c_str());
  }
  if (v.ok()) v = safety_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  has_safety_ = true;
  safety_time_ = clock_.now();
  safety_state_ = msg.state;
  safety_cause_ = msg.cause;
  if (msg.state == safety_t::STATE_STOP) {
    if (!stop_active_) {  // on the transition only: repeated STOPs must not re-anchor the hold
      spdlog::warn("safety stop from '{}': {}; holding", msg.source, msg.reason);
      stop_utime_ = clock_.wall_utime();
      unreleased_ok_logged_ = false;
      // A stale measurement would be a step back to where the arm was; hold where it was commanded.
      enter_hold(state_fresh(clock_.now()) ? q_meas_ : q_cmd_, "safety stop");
    }
    stop_active_ = true;
  } else if (msg.state == safety_t::STATE_OK && stop_active_) {
    // A stop is latched until an operator clears it. The monitor latches too, but a monitor that
    // was restarted starts unlatched: its OK alone must not release the stop.
    if (last_clear_utime_ >= stop_utime_) {
      stop_active_ = false;
      spdlog::info("safety OK after a clear request: mode requests accepted");
    } else if (!unreleased_ok_logged_) {
      unreleased_ok_logged_ = true;
      spdlog::warn("safety OK from '{}' but no REQUEST_CLEAR on {} since the stop (a restarted monitor?): still "
                   "stopped until `trocar safety clear`",
                   msg.source, config_.safety_command_channel);
    }
  }
  return v;
}

Verdict RcmController::on_safety_command(const safety_command_t& msg) {
  Verdict v = service::check_safety_command(msg);
  if (v.ok()) v = safety_command_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  if (msg.request == safety_command_t::REQUEST_CLEAR) {
    last_clear_utime_ = msg.utime;
    if (stop_active_) spdlog::info("clear request from '{}': released at the monitor's next OK", msg.who);
  }
  return v;
}

// --- control -------------------------------------------------------------------------------------

bool RcmController::state_fresh(int64_t now) const {
  return has_state_ && now - state_time_ <= to_us(config_.state_timeout);
}

bool RcmController::safety_fresh(int64_t now) const {
  return has_safety_ && now - safety_time_ <= to_us(config_.safety_timeout);
}

const char* RcmController::safety_refusal(int64_t now) const {
  if (stop_active_) return "safety stop active (no STATE_OK since)";
  if (!config_.require_safety) return nullptr;
  if (!has_safety_) return "no safety_t from the safety source received yet (require_safety)";
  if (!safety_fresh(now)) return "no safety_t from the safety source within safety_timeout (require_safety)";
  // A WARN for missing input means the monitor is not evaluating the clearance (no incision or no
  // joint state known to it): it could not stop the arm, so do not start moving it.
  if (safety_state_ == safety_t::STATE_WARN && safety_cause_ == safety_t::CAUSE_STALE_INPUT) {
    return "the monitor is not evaluating the clearance (safety WARN, stale input)";
  }
  return nullptr;
}

bool RcmController::safety_allows_motion(int64_t now) const { return safety_refusal(now) == nullptr; }

void RcmController::enter_hold(const JointVector& q, const char* why) {
  if (mode_ != ControllerMode::kHold) spdlog::info("mode hold ({})", why);
  mode_ = ControllerMode::kHold;
  hold_ = q;
  for (int i = 0; i < dof_; ++i) {
    const JointModel& joint = arm_.joints[static_cast<std::size_t>(i)];
    hold_[i] = std::clamp(hold_[i], joint.q_min, joint.q_max);
  }
  q_cmd_ = hold_;
  qd_cmd_.setZero();
}

void RcmController::step_track(int64_t now) {
  const plan_t& p = track_plan_;
  const double t = static_cast<double>(now - track_start_) * 1e-6 / track_scale_;
  const auto n = static_cast<std::size_t>(p.num_points);
  const auto nj = static_cast<std::size_t>(dof_);
  std::size_t k = 0;
  while (k + 1 < n && p.time_from_start[k + 1] <= t) ++k;
  if (k + 1 >= n) {  // past the end: hold the last point
    for (std::size_t j = 0; j < nj; ++j) q_cmd_[static_cast<int>(j)] = p.positions[k * nj + j];
    qd_cmd_.setZero();
    return;
  }
  const double t0 = p.time_from_start[k];
  const double span = p.time_from_start[k + 1] - t0;
  const double s = std::clamp((t - t0) / span, 0.0, 1.0);
  for (std::size_t j = 0; j < nj; ++j) {
    const double a = p.positions[k * nj + j];
    const double b = p.positions[(k + 1) * nj + j];
    q_cmd_[static_cast<int>(j)] = a + s * (b - a);
    qd_cmd_[static_cast<int>(j)] = (b - a) / (span * track_scale_);
  }
}

void RcmController::limit_velocity(JointVector& qd, double dt) const {
  // One factor for every joint keeps the direction of q̇, hence A q̇ ∝ ẋ_c,d: the RCM error still
  // decays while the arm slows down in the band and stops at a limit.
  double scale = 1.0;
  for (int i = 0; i < dof_; ++i) {
    const JointModel& joint = arm_.joints[static_cast<std::size_t>(i)];
    if (qd[i] == 0.0) continue;
    const double room = qd[i] > 0.0 ? joint.q_max - q_cmd_[i] : q_cmd_[i] - joint.q_min;
    if (room <= 0.0) {
      scale = 0.0;
      break;
    }
    if (config_.limit_band > 0.0 && room < config_.limit_band) {
      scale = std::min(scale, room / config_.limit_band);
    }
    scale = std::min(scale, room / (std::abs(qd[i]) * dt));  // never step past the limit
  }
  qd *= scale;
}

void RcmController::step_rcm(int64_t now, double dt) {
  kin_.forward(q_cmd_, frames_);
  kin_.jacobian(frames_, jac_);
  rcm_input_.incision_point = incision_point_;
  rcm_input_.incision_velocity = incision_velocity_;
  // The pose of a still incision (1 Hz) stays valid; only its velocity expires.
  const bool incision_moving = incision_seq_ >= 0 && now - incision_time_ <= to_us(config_.incision_timeout);
  if (!incision_moving) rcm_input_.incision_velocity.setZero();
  const bool tool_fresh = tool_seq_ >= 0 && now - tool_time_ <= to_us(config_.tool_motion_timeout);
  rcm_input_.tool_motion = tool_fresh ? tool_motion_ : Eigen::Vector4d::Zero();
  rcm_input_.joint_positions = q_cmd_;
  if (law_.step(frames_, jac_, rcm_input_, rcm_output_) == Status::kInvalidInput) {
    enter_hold(q_cmd_, "RCM law rejected its input");
    return;
  }
  qd_cmd_ = rcm_output_.joint_velocity;
  limit_velocity(qd_cmd_, dt);
  q_cmd_ += qd_cmd_ * dt;
  for (int i = 0; i < dof_; ++i) {
    const JointModel& joint = arm_.joints[static_cast<std::size_t>(i)];
    q_cmd_[i] = std::clamp(q_cmd_[i], joint.q_min, joint.q_max);
  }
}

void RcmController::update_measured_rcm() {
  if (!has_state_) return;
  kin_.forward(q_meas_, frames_);
  measured_rcm_ = compute_rcm_state(frames_, incision_point_);
  measured_tip_ = frames_.tool().translation();
}

void RcmController::tick() {
  const int64_t now = clock_.now();
  const int64_t wall = clock_.wall_utime();
  const double dt = std::clamp(static_cast<double>(now - last_tick_) * 1e-6, 0.0, 4.0 / config_.rate);
  last_tick_ = now;
  ++cycles_;
  if (commanding_ && mode_ != ControllerMode::kHold && !state_fresh(now)) {
    spdlog::warn("no valid joint state on {} for {} s: holding the last commanded position", config_.state_channel,
                 config_.state_timeout);
    enter_hold(q_cmd_, "joint state stale");
  }
  if (config_.require_safety) {
    const bool live = safety_fresh(now);
    if (live != safety_live_) {
      if (live) {
        spdlog::info("safety_t from '{}' on {}: TRACK/RCM requests allowed", config_.safety_source,
                     config_.safety_channel);
      } else if (has_safety_) {
        spdlog::warn("no safety_t from '{}' on {} for {} s: holding, TRACK/RCM refused", config_.safety_source,
                     config_.safety_channel, config_.safety_timeout);
      }
      safety_live_ = live;
    }
    if (!live && mode_ != ControllerMode::kHold) {
      // As on a STOP: hold where the arm is (where it was commanded when the state is stale).
      enter_hold(state_fresh(now) ? q_meas_ : q_cmd_, "safety channel silent");
    }
  }
  check_tracking(now);
  switch (mode_) {
    case ControllerMode::kHold:
      q_cmd_ = hold_;
      qd_cmd_.setZero();
      break;
    case ControllerMode::kTrack:
      step_track(now);
      break;
    case ControllerMode::kRcm:
      step_rcm(now, dt);
      break;
  }
  if (commanding_) publish_command(wall);
  if (now >= next_status_) {
    next_status_ = now + status_period_us_;
    update_measured_rcm();
    publish_status(wall);
  }
  heartbeat_.tick([this] { return status(); });
}

void RcmController::check_tracking(int64_t now) {
  // The commanded state runs ahead of an arm that stalls (a blocked joint, a bridge that drops
  // commands): when it catches up it would sweep the tool sideways through the incision.
  if (mode_ == ControllerMode::kHold || !state_fresh(now)) {
    tracking_since_ = -1;
    return;
  }
  int worst = 0;
  const double error = (q_cmd_ - q_meas_).cwiseAbs().maxCoeff(&worst);
  if (error <= config_.max_tracking_error) {
    tracking_since_ = -1;
    return;
  }
  if (tracking_since_ < 0) tracking_since_ = now;
  if (now - tracking_since_ < to_us(config_.tracking_timeout)) return;
  ++tracking_faults_;
  spdlog::error("arm not following: joint {} is {:.3g} rad from its command (bound {:.3g} rad) for {:.3g} s; holding "
                "where it is",
                worst + 1, error, config_.max_tracking_error, static_cast<double>(now - tracking_since_) * 1e-6);
  tracking_since_ = -1;
  enter_hold(q_meas_, "arm not following");
}

void RcmController::publish_command(int64_t wall) {
  command_msg_.utime = wall;
  command_msg_.seq = command_seq_++;
  command_msg_.mode = static_cast<int8_t>(mode_);
  command_msg_.source_seq = state_seq_;
  for (int i = 0; i < dof_; ++i) {
    command_msg_.positions[static_cast<std::size_t>(i)] = q_cmd_[i];
    command_msg_.velocities[static_cast<std::size_t>(i)] = qd_cmd_[i];
  }
  node_.publish(config_.command_channel, command_msg_);
}

int64_t RcmController::rejected(Reject reason) const {
  int64_t total = 0;
  for (const std::string* channel : {&config_.state_channel, &config_.incision_channel, &config_.tool_motion_channel,
                                     &config_.plan_channel, &config_.request_channel, &config_.safety_channel,
                                     &config_.safety_command_channel}) {
    total += node_.rejected(*channel, reason);
  }
  return total;
}

void RcmController::publish_status(int64_t wall) {
  rcm_status_t& s = status_msg_;
  s.utime = wall;
  s.seq = status_seq_++;
  s.mode = static_cast<int8_t>(mode_);
  // A required safety channel that is silent is reported as the stop it is treated as.
  s.safety_state =
      config_.require_safety && !safety_fresh(clock_.now()) && !stop_active_ ? safety_t::STATE_STOP : safety_state_;
  const bool known = has_state_;
  const double nan = std::nan("");
  s.x_c[0] = known ? measured_rcm_.x_c[0] : nan;
  s.x_c[1] = known ? measured_rcm_.x_c[1] : nan;
  s.x_c_norm = known ? measured_rcm_.x_c_norm : nan;
  s.insertion_depth = known ? measured_rcm_.depth : nan;
  for (int i = 0; i < 3; ++i) {
    s.tip_position[i] = known ? measured_tip_[i] : nan;
    s.incision_point[i] = incision_point_[i];
  }
  s.joint_state_seq = state_seq_;
  s.incision_seq = incision_seq_;
  s.tool_motion_seq = tool_seq_;
  s.rejected_non_finite = rejected(Reject::kNonFinite);
  s.rejected_size_mismatch = rejected(Reject::kSizeMismatch);
  s.rejected_out_of_range = rejected(Reject::kOutOfRange);
  s.rejected_out_of_order = rejected(Reject::kOutOfOrder);
  s.rejected_stale = rejected(Reject::kStale);
  s.rejected_wrong_mode = rejected(Reject::kWrongMode);
  node_.publish(config_.status_channel, s);
}

std::string RcmController::status() const {
  std::string out = "running; mode=";
  out += to_string(mode_);
  out += " safety=";
  if (stop_active_) {
    out += "stop";
  } else if (config_.require_safety && !safety_fresh(clock_.now())) {
    out += "missing";
  } else {
    out += safety_state_ == safety_t::STATE_OK ? "ok" : safety_state_ == safety_t::STATE_WARN ? "warn" : "stop";
  }
  out += " trigger=";
  out += to_string(config_.trigger);
  out += " cycles=" + std::to_string(cycles_);
  out += " commands=" + std::to_string(command_seq_);
  out += " state_seq=" + std::to_string(state_seq_);
  out += " refused=" + std::to_string(refused_);
  out += " tracking_faults=" + std::to_string(tracking_faults_);
  out += " overruns=" + std::to_string(overruns_);
  out += " slow_steps=" + std::to_string(slow_steps_);
  out += " cycle_max_us=" + std::to_string(cycle_max_ns_ / 1000);
  out += " wake_late_max_us=" + std::to_string(wake_late_max_ns_ / 1000);
  out += ' ';
  out += node_.rejection_summary();
  return out;
}

void RcmController::timed_tick(int64_t start_ns, bool count_overrun) {
  tick();
  const int64_t took = service::monotonic_ns() - start_ns;
  cycle_max_ns_ = std::max(cycle_max_ns_, took);
  if (took > period_ns_) {
    ++slow_steps_;
    if (count_overrun) ++overruns_;
  }
}

void RcmController::on_deadline() {
  const int64_t start_ns = service::monotonic_ns();
  if (config_.trigger == ControlTrigger::kState && triggered_once_ &&
      clock_.now() - last_triggered_ < 2 * period_ns_ / 1000) {
    return;  // states are driving the steps
  }
  // Watchdog steps (state trigger) are not overruns: their deadline is the loop's, counted there.
  timed_tick(start_ns, false);
}

int RcmController::run() {
  heartbeat_.publish("starting");
  service::RateLoop loop(config_.rate);
  while (!service::stop_requested()) {
    loop.wait(&node_);  // with the state trigger, steps run in here as states arrive
    if (service::stop_requested()) break;
    // Rate trigger: an overrun is a deadline missed, i.e. the previous step (compute + publish)
    // plus the message handling and wake-up did not fit in one period.
    if (config_.trigger == ControlTrigger::kRate) overruns_ = loop.overruns();
    // How late the loop woke up for this deadline (scheduling, not our work); wait() has already
    // moved deadline_ns() one period on.
    wake_late_max_ns_ = std::max(wake_late_max_ns_, service::monotonic_ns() - (loop.deadline_ns() - period_ns_));
    on_deadline();
  }
  spdlog::info(
      "stopping (signal {}) after {} cycles ({} loop ticks), {} overruns ({} trigger), {} loop deadlines "
      "missed, {} skipped; {}",
      service::stop_signal(), cycles_, loop.ticks(), overruns_, to_string(config_.trigger), loop.overruns(),
      loop.skipped(), node_.rejection_summary());
  heartbeat_.publish("stopping; " + node_.rejection_summary());
  return 0;
}

}  // namespace trocar
