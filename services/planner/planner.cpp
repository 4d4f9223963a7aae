#include "planner.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <utility>

#include "trocar/error.hpp"
#include "trocar/service/rate_loop.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

using service::Reject;
using service::Verdict;

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
// The joint-space move back to the approach pose starts only with the tool this close to the
// incision point: a few servo quanta of depth, and the controller's default RCM entry tolerance.
constexpr double kReturnDepthTolerance = 2e-3;  // [m]
constexpr double kReturnRcmTolerance = 1e-3;    // [m]
constexpr double kDepthReached = 1e-5;  // an insert whose target is this close is already done [m]

std::string num(double value) {
  std::ostringstream out;
  out.precision(6);
  out << value;
  return out.str();
}

void check_range(const char* field, double value, double lo, double hi, const char* unit) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    throw ConfigError(std::string("planner: ") + field + " = " + num(value) + ": expected a finite value in [" +
                      num(lo) + ", " + num(hi) + "] " + unit);
  }
}

int64_t to_us(double seconds) { return static_cast<int64_t>(std::llround(seconds * 1e6)); }
double to_s(int64_t us) { return static_cast<double>(us) * 1e-6; }

const PlannerConfig& validated(const PlannerConfig& config) {
  config.validate();
  return config;
}

ApproachSettings settings_for(const PlannerConfig& config, const Scenario& scenario) {
  ApproachSettings settings = config.approach;
  settings.standoff = scenario.standoff;
  settings.clearance_margin = scenario.clearance_margin;
  return settings;
}

Ring ring_of(const IncisionSpec& incision) {
  return make_ring(incision.center, incision.rotation, incision.radius, incision.tube_radius);
}

const ArmModel& checked_arm(const ArmModel& arm, const Scenario& scenario) {
  arm.validate();
  if (scenario.steps.empty()) throw ConfigError("planner: scenario " + scenario.source + " has no steps");
  return arm;
}

bool is_rcm_motion(StepKind kind) { return kind != StepKind::kApproach; }

}  // namespace

const char* to_string(ScenarioState state) {
  switch (state) {
    case ScenarioState::kWaiting:
      return "waiting";
    case ScenarioState::kRunning:
      return "running";
    case ScenarioState::kDone:
      return "done";
    case ScenarioState::kFailed:
      return "failed";
    case ScenarioState::kAborted:
      return "aborted";
  }
  return "unknown";
}

void PlannerConfig::apply_prefix(const service::ServiceOptions& options) {
  for (std::string* channel : {&state_channel, &status_channel, &safety_channel, &heartbeat_channel, &incision_channel,
                               &plan_channel, &request_channel, &tool_motion_channel, &scenario_channel}) {
    *channel = options.channel(*channel);
  }
}

void PlannerConfig::validate() const {
  check_range("rate", rate, 10.0, 500.0, "Hz");
  check_range("status_rate", status_rate, 0.1, rate, "Hz (at most the loop rate)");
  check_range("state_timeout", state_timeout, 1e-3, 10.0, "s");
  check_range("lost_timeout", lost_timeout, state_timeout, 60.0, "s (at least state_timeout)");
  check_range("request_timeout", request_timeout, 0.05, 60.0, "s");
  check_range("settle_timeout", settle_timeout, 0.1, 600.0, "s");
  check_range("settle_tolerance", settle_tolerance, 1e-6, 0.2, "rad");
  check_range("still_velocity", still_velocity, 1e-6, 1.0, "rad/s");
  check_range("start_timeout", start_timeout, 0.0, 86400.0, "s (0 = wait forever)");
  check_range("insert_timeout_factor", insert_timeout_factor, 1.0, 100.0, "");
  approach.validate();
  for (const std::string* channel : {&state_channel, &status_channel, &safety_channel, &heartbeat_channel,
                                     &incision_channel, &plan_channel, &request_channel, &tool_motion_channel,
                                     &scenario_channel, &controller_service, &monitor_service}) {
    if (channel->empty()) throw ConfigError("planner: a channel or service name is empty: expected a name");
  }
}

Planner::Planner(ArmModel arm, Scenario scenario, PlannerConfig config, const service::ServiceOptions& options,
                 const service::Clock& clock)
    : clock_(clock),
      arm_(std::move(arm)),
      kin_(checked_arm(arm_, scenario)),
      scenario_(std::move(scenario)),
      config_(validated(config)),
      planner_(kin_, ring_of(scenario_.incision), settings_for(config_, scenario_)),
      node_(options.lcm_url, clock),
      heartbeat_(node_, config_.heartbeat_channel, kPlannerService, options.heartbeat_rate, clock),
      dof_(arm_.dof()),
      state_gate_(to_us(config_.state_timeout)),
      status_gate_(to_us(config_.lost_timeout)),
      safety_gate_(0) {
  q_meas_ = JointVector::Zero(dof_);
  qd_meas_ = JointVector::Zero(dof_);
  const IncisionSpec& inc = scenario_.incision;
  incision_msg_.radius = inc.radius;
  incision_msg_.tube_radius = inc.tube_radius;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) incision_msg_.rotation[3 * i + j] = inc.rotation(i, j);
  }
  scenario_msg_.scenario = scenario_.name;
  scenario_msg_.num_steps = static_cast<int32_t>(scenario_.steps.size());
  plan_msg_.num_joints = dof_;
  waiting_since_ = clock_.now();
  next_incision_ = waiting_since_;
  next_status_ = waiting_since_;

  node_.subscribe<joint_state_t>(config_.state_channel,
                                 [this](const joint_state_t& m, const service::MessageInfo&) { return on_state(m); });
  node_.subscribe<rcm_status_t>(config_.status_channel,
                                [this](const rcm_status_t& m, const service::MessageInfo&) { return on_status(m); });
  node_.subscribe<safety_t>(config_.safety_channel,
                            [this](const safety_t& m, const service::MessageInfo&) { return on_safety(m); });
  node_.subscribe<heartbeat_t>(config_.heartbeat_channel,
                               [this](const heartbeat_t& m, const service::MessageInfo&) { return on_heartbeat(m); });
  spdlog::info("scenario '{}' ({}, {} steps{}), arm {} ({} joints) on {}; incision {}", scenario_.name,
               scenario_.source, scenario_.steps.size(), scenario_.steps_from_file ? "" : ", default steps", arm_.name,
               dof_, node_.url(), inc.motion.moving() ? "moving from the first RCM step" : "still");
}

// --- inputs --------------------------------------------------------------------------------------

Verdict Planner::on_state(const joint_state_t& msg) {
  Verdict v = service::check_joint_state(msg, arm_);
  if (v.ok()) {
    v = service::check_joint_limits("positions", msg.positions.data(), msg.positions.size(), arm_,
                                    2.0 / kRadToDeg);
  }
  if (v.ok()) v = state_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  for (int i = 0; i < dof_; ++i) {
    q_meas_[i] = msg.positions[static_cast<std::size_t>(i)];
    qd_meas_[i] = msg.velocities[static_cast<std::size_t>(i)];
  }
  state_seq_ = msg.seq;
  state_time_ = clock_.now();
  has_state_ = true;
  return v;
}

Verdict Planner::on_status(const rcm_status_t& msg) {
  Verdict v;
  if (msg.mode < rcm_status_t::MODE_HOLD || msg.mode > rcm_status_t::MODE_RCM) {
    v = Verdict::reject(Reject::kOutOfRange, "mode %d: expected MODE_HOLD..MODE_RCM (0..2)", msg.mode);
  }
  if (v.ok()) v = service::check_finite("incision_point", msg.incision_point, 3, "m");
  if (v.ok() && msg.joint_state_seq >= 0) {  // with a joint state the RCM figures must be numbers
    v = service::check_finite("x_c_norm", msg.x_c_norm, "m");
    if (v.ok()) v = service::check_finite("insertion_depth", msg.insertion_depth, "m");
  }
  if (v.ok()) v = status_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  rcm_status_ = msg;
  has_status_ = true;
  status_time_ = clock_.now();
  return v;
}

Verdict Planner::on_safety(const safety_t& msg) {
  Verdict v = service::check_safety(msg);
  if (v.ok()) v = safety_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  safety_ = msg;
  has_safety_ = true;
  return v;
}

Verdict Planner::on_heartbeat(const heartbeat_t& msg) {
  HeartbeatSeen* seen = msg.service == config_.controller_service ? &controller_
                        : msg.service == config_.monitor_service  ? &monitor_
                                                                  : nullptr;
  if (!seen) return Verdict::accept();  // other services (and this one): not used
  if (!std::isfinite(msg.period) || msg.period <= 0.0 || msg.period > 60.0) {
    return Verdict::reject(Reject::kOutOfRange, "heartbeat period %g s of %s: expected (0, 60] s", msg.period,
                           msg.service.c_str());
  }
  Verdict v = seen->gate.admit(msg.utime, msg.seq, clock_.wall_utime());
  if (!v.ok()) return v;
  seen->seen = true;
  seen->time = clock_.now();
  seen->period = msg.period;
  seen->state = msg.state;
  return v;
}

// --- helpers -------------------------------------------------------------------------------------

bool Planner::state_fresh(int64_t now, double timeout) const {
  return has_state_ && now - state_time_ <= to_us(timeout);
}

bool Planner::alive(const HeartbeatSeen& hb, int64_t now) const {
  return hb.seen && now - hb.time <= to_us(3.0 * hb.period);
}

std::string Planner::waiting_for(int64_t now) const {
  if (!state_fresh(now, config_.state_timeout)) return "a fresh joint state on " + config_.state_channel;
  if (!has_status_ || now - status_time_ > to_us(config_.lost_timeout)) return "an rcm_status_t on " + config_.status_channel;
  if (!alive(controller_, now)) return "a " + config_.controller_service + " heartbeat";
  if (controller_.state.rfind("running", 0) != 0) {
    return config_.controller_service + " running (its heartbeat says '" + controller_.state.substr(0, 40) + "')";
  }
  if (alive(monitor_, now)) {
    if (!has_safety_) return "a safety verdict on " + config_.safety_channel;
    if (safety_.state == safety_t::STATE_STOP) return "the safety stop to clear (" + safety_.reason + ")";
  }
  return {};
}

bool Planner::settled(const JointVector& goal) const {
  if (!state_fresh(clock_.now(), config_.state_timeout) || goal.size() != dof_) return false;
  return (q_meas_ - goal).cwiseAbs().maxCoeff() <= config_.settle_tolerance &&
         qd_meas_.cwiseAbs().maxCoeff() <= config_.still_velocity;
}

bool Planner::send_plan(const ApproachPlan& plan, const char* name) {
  const JointTrajectory& t = plan.trajectory;
  const auto n = static_cast<std::size_t>(t.size());
  const auto nj = static_cast<std::size_t>(dof_);
  plan_msg_.utime = clock_.wall_utime();
  plan_msg_.seq = plan_seq_++;
  plan_msg_.name = name;
  plan_msg_.joint_state_seq = state_seq_;
  plan_msg_.num_points = static_cast<int32_t>(n);
  plan_msg_.num_joints = dof_;
  plan_msg_.num_values = static_cast<int32_t>(n * nj);
  plan_msg_.time_from_start.assign(t.time.begin(), t.time.end());
  plan_msg_.positions.resize(n * nj);
  plan_msg_.velocities.resize(n * nj);
  for (std::size_t k = 0; k < n; ++k) {
    for (std::size_t j = 0; j < nj; ++j) {
      plan_msg_.positions[k * nj + j] = t.position[k][static_cast<int>(j)];
      plan_msg_.velocities[k * nj + j] = t.velocity[k][static_cast<int>(j)];
    }
  }
  // What the controller will check, checked here first so a bad plan is a clear failure.
  const Verdict v = service::check_plan(plan_msg_, arm_, 1e-9);
  if (!v.ok()) {
    fail(std::string("internal: the ") + name + " plan is not valid: " + v.what());
    return false;
  }
  node_.publish(config_.plan_channel, plan_msg_);
  plan_duration_ = t.duration();
  track_goal_ = t.position.back();
  return true;
}

void Planner::request(int8_t mode, int64_t plan_seq) {
  controller_request_t msg{};
  msg.utime = clock_.wall_utime();
  msg.seq = request_seq_++;
  msg.mode = mode;
  msg.plan_seq = plan_seq;
  msg.time_scale = 1.0;
  msg.rcm_gain = 0.0;
  msg.who = kPlannerService;
  request_wall_ = msg.utime;
  phase_start_ = clock_.now();
  node_.publish(config_.request_channel, msg);
}

void Planner::publish_motion(const Eigen::Vector4d& v_u) {
  motion_msg_.utime = clock_.wall_utime();
  motion_msg_.seq = motion_seq_++;
  motion_msg_.insertion_speed = v_u[0];
  for (int i = 0; i < 3; ++i) motion_msg_.angular_velocity[i] = v_u[i + 1];
  node_.publish(config_.tool_motion_channel, motion_msg_);
}

void Planner::publish_incision(int64_t now) {
  const IncisionMotion& motion = scenario_.incision.motion;
  if (!incision_moving_ && now < next_incision_) return;
  next_incision_ = now + 1'000'000;  // still: 1 Hz; moving: every tick
  const double t = to_s(now - incision_t0_);
  const Eigen::Vector3d centre = scenario_.incision.center + (incision_moving_ ? motion.offset(t) : Eigen::Vector3d::Zero());
  const Eigen::Vector3d velocity = incision_moving_ ? motion.velocity(t) : Eigen::Vector3d::Zero();
  incision_msg_.utime = clock_.wall_utime();
  incision_msg_.seq = incision_seq_++;
  for (int i = 0; i < 3; ++i) {
    incision_msg_.centre[i] = centre[i];
    incision_msg_.linear_velocity[i] = velocity[i];
    incision_msg_.angular_velocity[i] = 0.0;
  }
  node_.publish(config_.incision_channel, incision_msg_);
}

void Planner::publish_scenario_status(int64_t now) {
  scenario_status_t& s = scenario_msg_;
  s.utime = clock_.wall_utime();
  s.seq = scenario_seq_++;
  s.state = static_cast<int8_t>(state_);
  s.step_index = step_index_;
  const ScenarioStep* step = step_index_ >= 0 ? &scenario_.steps[static_cast<std::size_t>(step_index_)] : nullptr;
  // scenario_status_t names a `run: K` step "move" with run_index K; a return belongs to the run it undoes.
  s.step_kind = !step ? "" : step->kind == StepKind::kRun ? "move" : to_string(step->kind);
  s.run_index = !step ? -1 : step->kind == StepKind::kReturn ? return_run_index_ : step->run_index;
  for (int i = 0; i < 4; ++i) s.v_u[i] = motion_v_u_[i];
  s.step_elapsed = step ? to_s(now - step_start_) : 0.0;
  s.step_duration = step && (step->kind == StepKind::kRun || step->kind == StepKind::kMove || step->kind == StepKind::kHold)
                        ? step->duration
                        : -1.0;
  switch (state_) {
    case ScenarioState::kWaiting:
      s.detail = "waiting for " + waiting_reason_;
      break;
    case ScenarioState::kRunning:
      s.detail = "action " + std::to_string(action_index_ + 1) + " of " + std::to_string(actions_.size());
      break;
    default:
      s.detail = detail_;
  }
  next_status_ = now + to_us(1.0 / config_.status_rate);
  node_.publish(config_.scenario_channel, s);
}

// --- scenario ------------------------------------------------------------------------------------

void Planner::start_step(int index, int64_t now) {
  step_index_ = index;
  step_start_ = now;
  state_ = ScenarioState::kRunning;
  const ScenarioStep& step = scenario_.steps[static_cast<std::size_t>(index)];
  actions_.clear();
  action_index_ = 0;
  action_started_ = false;
  motion_v_u_.setZero();
  if (step.kind == StepKind::kRun) last_run_index_ = step.run_index;
  if (step.kind == StepKind::kReturn) return_run_index_ = last_run_index_;
  if (step.kind == StepKind::kApproach) last_run_index_ = -1;
  switch (step.kind) {
    case StepKind::kApproach:
      actions_.push_back({ActionKind::kApproachTrack});
      actions_.push_back({ActionKind::kRequestRcm});
      break;
    case StepKind::kInsert: {
      Action a;
      a.duration = -1.0;
      a.depth = step.depth;
      a.v_u = Eigen::Vector4d(step.speed, 0, 0, 0);
      actions_.push_back(a);
      break;
    }
    case StepKind::kRun:
    case StepKind::kMove: {
      Action a;
      a.v_u = step.v_u;
      a.duration = step.duration;
      actions_.push_back(a);
      break;
    }
    case StepKind::kHold: {
      Action a;
      a.duration = step.duration;
      a.record = false;
      actions_.push_back(a);
      break;
    }
    case StepKind::kReturn:
      for (auto it = since_pose_.rbegin(); it != since_pose_.rend(); ++it) {
        Action a;
        a.v_u = -it->first;
        a.duration = it->second;
        a.record = false;
        actions_.push_back(a);
      }
      // With a moving incision the approach pose no longer has the tool on the incision: the retrace
      // under RCM is the return (see README).
      if (!scenario_.incision.motion.moving()) {
        actions_.push_back({ActionKind::kRequestHold});
        actions_.push_back({ActionKind::kPoseTrack});
        actions_.push_back({ActionKind::kRequestRcm});
      }
      break;
  }
  if (is_rcm_motion(step.kind) && in_rcm_ && scenario_.incision.motion.moving() && !incision_moving_) {
    incision_moving_ = true;  // the breathing starts with the first RCM step, from the still centre
    incision_t0_ = now;
    spdlog::info("incision motion starts: {} m at {} Hz", scenario_.incision.motion.amplitude,
                 scenario_.incision.motion.frequency);
    publish_incision(now);  // t = 0: the still centre, with the velocity the controller feeds forward
  }
  spdlog::info("step {}/{}: {}{}", index + 1, scenario_.steps.size(), to_string(step.kind),
               step.kind == StepKind::kRun ? " " + std::to_string(step.run_index) : std::string());
  publish_scenario_status(now);
}

void Planner::end_step(int64_t now) {
  const ScenarioStep& step = scenario_.steps[static_cast<std::size_t>(step_index_)];
  if (step.kind == StepKind::kReturn) {
    since_pose_.clear();
    last_run_index_ = -1;
  }
  motion_v_u_.setZero();
  detail_ = "step done";
  publish_scenario_status(now);
  spdlog::info("step {}/{} {} done in {:.2f} s", step_index_ + 1, scenario_.steps.size(), to_string(step.kind),
               to_s(now - step_start_));
  if (step_index_ + 1 < static_cast<int>(scenario_.steps.size())) {
    start_step(step_index_ + 1, now);
  } else {
    finish(ScenarioState::kDone, "all " + std::to_string(scenario_.steps.size()) + " steps done");
  }
}

void Planner::finish(ScenarioState state, const std::string& why) {
  const bool was_active = state_ == ScenarioState::kRunning;
  state_ = state;
  detail_ = why;
  if (state != ScenarioState::kDone && was_active) {
    if (in_rcm_) publish_motion(Eigen::Vector4d::Zero());
    request(controller_request_t::MODE_HOLD, -1);  // stop where the arm is
  }
  motion_v_u_.setZero();
  if (state == ScenarioState::kDone) {
    spdlog::info("scenario '{}' done: {}", scenario_.name, why);
  } else {
    spdlog::error("scenario '{}' {} at step {}: {}", scenario_.name, to_string(state), step_index_ + 1, why);
  }
  publish_scenario_status(clock_.now());
}

void Planner::fail(const std::string& why) {
  if (state_ == ScenarioState::kWaiting || state_ == ScenarioState::kRunning) finish(ScenarioState::kFailed, why);
}

void Planner::abort(const std::string& reason) {
  if (state_ == ScenarioState::kWaiting || state_ == ScenarioState::kRunning) finish(ScenarioState::kAborted, reason);
}

void Planner::start_action(int64_t now) {
  action_started_ = true;
  action_start_ = now;
  phase_start_ = now;
  action_phase_ = 0;
  Action& a = actions_[action_index_];
  switch (a.kind) {
    case ActionKind::kApproachTrack:
    case ActionKind::kPoseTrack: {
      const bool approach = a.kind == ActionKind::kApproachTrack;
      if (!approach) {
        // The retrace is open loop (the controller may have slowed v_u near a limit): a joint-space
        // move with the tool still in the incision would drag it sideways. Move only when the tool
        // is back at the incision point, on its axis.
        const double depth = has_status_ ? rcm_status_.insertion_depth : std::nan("");
        const double x_c = has_status_ ? rcm_status_.x_c_norm : std::nan("");
        if (!(std::abs(depth) <= kReturnDepthTolerance && x_c <= kReturnRcmTolerance)) {
          fail("return: after the retrace the tool is at depth " + num(depth) + " m with |x_c| " + num(x_c) +
               " m; a joint-space move back needs |depth| <= " + num(kReturnDepthTolerance) + " m and |x_c| <= " +
               num(kReturnRcmTolerance) + " m");
          return;
        }
      }
      const ApproachPlan plan =
          approach ? planner_.plan(q_meas_, scenario_.runs) : planner_.plan_move(q_meas_, approach_pose_);
      if (!plan.ok) {
        fail(std::string(approach ? "approach: " : "return: ") + plan.failure);
        return;
      }
      if (approach) {
        last_plan_ = plan;
        approach_pose_ = plan.goal;
        spdlog::info(
            "approach plan: route {}, {} points over {:.2f} s, min clearance {:.4f} m, goal error {:.2e} m / {:.2e} "
            "rad, planned in {:.2f} s",
            plan.route, plan.trajectory.size(), plan.trajectory.duration(), plan.min_clearance, plan.position_error,
            plan.rotation_error, plan.planning_time);
      }
      if (!send_plan(plan, approach ? "approach" : "return")) return;
      request(controller_request_t::MODE_TRACK, plan_msg_.seq);
      action_phase_ = 1;
      break;
    }
    case ActionKind::kRequestRcm:
      request(controller_request_t::MODE_RCM, -1);
      break;
    case ActionKind::kRequestHold:
      request(controller_request_t::MODE_HOLD, -1);
      break;
    case ActionKind::kMotion:
      if (a.duration < 0.0) {  // insert: direction and time-out from the measured depth
        const double depth = has_status_ ? rcm_status_.insertion_depth : std::nan("");
        if (!std::isfinite(depth)) {
          fail("insert: no insertion depth known (no rcm_status_t with a joint state)");
          return;
        }
        const double speed = std::abs(a.v_u[0]);
        a.v_u[0] = a.depth >= depth ? speed : -speed;
        a.duration = -(config_.insert_timeout_factor * std::abs(a.depth - depth) / speed + 5.0);  // -timeout
        if (std::abs(a.depth - depth) < kDepthReached) a.v_u[0] = 0.0;
      }
      motion_v_u_ = a.v_u;
      break;
  }
}

void Planner::step_action(int64_t now) {
  if (action_index_ >= actions_.size()) {
    end_step(now);
    return;
  }
  if (!action_started_) {
    start_action(now);
    if (state_ != ScenarioState::kRunning) return;
  }
  Action& a = actions_[action_index_];
  // Statuses computed after the last request show whether the controller took it.
  const bool status_new = has_status_ && rcm_status_.utime >= request_wall_;
  const double in_phase = to_s(now - phase_start_);
  bool done = false;
  switch (a.kind) {
    case ActionKind::kApproachTrack:
    case ActionKind::kPoseTrack:
      if (action_phase_ == 1) {
        if (status_new && rcm_status_.mode == rcm_status_t::MODE_TRACK) {
          action_phase_ = 2;
        } else if (in_phase > config_.request_timeout) {
          fail(std::string(a.kind == ActionKind::kApproachTrack ? "approach" : "return") +
               ": the controller did not enter TRACK within " + num(config_.request_timeout) +
               " s (refused: see refused= in its heartbeat; plan start more than 2 deg from its joint state?)");
          return;
        }
      } else if (status_new && rcm_status_.mode != rcm_status_t::MODE_TRACK) {
        fail("the controller left TRACK (mode " + std::to_string(rcm_status_.mode) + ") before the plan's end");
        return;
      } else if (in_phase >= plan_duration_ && settled(track_goal_)) {
        done = true;
      } else if (in_phase > plan_duration_ + config_.settle_timeout) {
        fail("the arm did not settle at the plan's end within " + num(config_.settle_timeout) +
             " s: largest joint error " + num((q_meas_ - track_goal_).cwiseAbs().maxCoeff() * kRadToDeg) +
             " deg, largest speed " + num(qd_meas_.cwiseAbs().maxCoeff() * kRadToDeg) + " deg/s");
        return;
      }
      break;
    case ActionKind::kRequestRcm:
      if (status_new && rcm_status_.mode == rcm_status_t::MODE_RCM) {
        done = true;
        in_rcm_ = true;
        since_pose_.clear();
      } else if (in_phase > config_.request_timeout) {
        fail("the controller did not enter RCM within " + num(config_.request_timeout) + " s: |x_c| = " +
             num(rcm_status_.x_c_norm) + " m at the measured state (the controller's entry tolerance is 1 mm by default)");
        return;
      }
      break;
    case ActionKind::kRequestHold:
      if (status_new && rcm_status_.mode == rcm_status_t::MODE_HOLD && settled(q_meas_)) {
        done = true;
        in_rcm_ = false;
      } else if (in_phase > config_.request_timeout + config_.settle_timeout) {
        fail("the controller did not hold still within " + num(config_.request_timeout + config_.settle_timeout) + " s");
        return;
      }
      break;
    case ActionKind::kMotion: {
      if (in_rcm_ && status_new && rcm_status_.mode != rcm_status_t::MODE_RCM) {
        fail("the controller left RCM (mode " + std::to_string(rcm_status_.mode) + ") during an RCM motion");
        return;
      }
      const double elapsed = to_s(now - action_start_);
      if (a.duration >= 0.0) {
        done = elapsed >= a.duration;
      } else {
        const double depth = rcm_status_.insertion_depth;
        const bool deeper = a.v_u[0] >= 0.0;
        done = a.v_u[0] == 0.0 || (std::isfinite(depth) && (deeper ? depth >= a.depth : depth <= a.depth));
        if (!done && elapsed > -a.duration) {
          fail("insert: depth " + num(depth) + " m did not reach " + num(a.depth) + " m within " + num(-a.duration) +
               " s");
          return;
        }
      }
      if (done) {
        publish_motion(Eigen::Vector4d::Zero());
        if (a.record && in_rcm_) since_pose_.emplace_back(a.v_u, elapsed);
        motion_v_u_.setZero();
      } else {
        publish_motion(a.v_u);
      }
      break;
    }
  }
  if (done) {
    ++action_index_;
    action_started_ = false;
    if (action_index_ >= actions_.size()) end_step(now);
  }
}

void Planner::tick() {
  const int64_t now = clock_.now();
  publish_incision(now);
  switch (state_) {
    case ScenarioState::kWaiting: {
      waiting_reason_ = waiting_for(now);
      if (waiting_reason_.empty()) {
        spdlog::info("ready: joint state, {} running{}", config_.controller_service,
                     alive(monitor_, now) ? ", safety ok" : " (no safety monitor seen)");
        start_step(0, now);
      } else if (config_.start_timeout > 0.0 && now - waiting_since_ > to_us(config_.start_timeout)) {
        fail("not ready after " + num(config_.start_timeout) + " s: waiting for " + waiting_reason_);
      }
      break;
    }
    case ScenarioState::kRunning:
      if (has_safety_ && safety_.state == safety_t::STATE_STOP) {
        abort("safety stop from '" + safety_.source + "': " + safety_.reason);
      } else if (!state_fresh(now, config_.lost_timeout)) {
        fail("no joint state on " + config_.state_channel + " for " + num(config_.lost_timeout) + " s");
      } else if (now - status_time_ > to_us(config_.lost_timeout)) {
        fail("no rcm_status_t on " + config_.status_channel + " for " + num(config_.lost_timeout) + " s");
      } else if (!alive(controller_, now)) {
        fail(config_.controller_service + " heartbeat lost");
      } else {
        step_action(now);
      }
      break;
    default:
      break;
  }
  if (now >= next_status_) publish_scenario_status(now);
  heartbeat_.tick([this] { return status(); });
}

std::string Planner::status() const {
  std::string out = "running; step=" + std::to_string(step_index_);
  if (step_index_ >= 0) out += std::string(" kind=") + to_string(scenario_.steps[static_cast<std::size_t>(step_index_)].kind);
  out += std::string(" state=") + to_string(state_) + " ";
  out += node_.rejection_summary();
  return out;
}

int Planner::run() {
  heartbeat_.publish("starting");
  service::RateLoop loop(config_.rate);
  const auto terminal = [this] {
    return state_ == ScenarioState::kDone || state_ == ScenarioState::kFailed || state_ == ScenarioState::kAborted;
  };
  while (!service::stop_requested()) {
    loop.wait(&node_);
    if (service::stop_requested()) break;
    // After a long tick (planning can take a second on a loaded machine) the deadline has passed
    // and wait() returns at once: read what arrived meanwhile, so that the planner's own busy time
    // does not look like a lost joint state or controller.
    node_.handle_pending();
    tick();
    if (config_.exit_when_done && terminal()) break;
  }
  if (service::stop_requested()) abort("shutdown (signal " + std::to_string(service::stop_signal()) + ")");
  spdlog::info("stopping: scenario {} ({}); {}", to_string(state_), detail_, node_.rejection_summary());
  heartbeat_.publish("stopping; " + node_.rejection_summary());
  if (!config_.exit_when_done) return 0;
  return state_ == ScenarioState::kDone ? 0 : 1;
}

}  // namespace trocar
