#include "scenario_runner.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <numbers>
#include <utility>

#include "trocar/config_value.hpp"
#include "trocar/error.hpp"
#include "trocar/service/safety_latch.hpp"

namespace trocar {
namespace {

using config::format;
using config::to_us;
using service::Reject;
using service::Verdict;
using steps::figure;

constexpr const char* kComponent = "planner";
constexpr double kStateLimitTolerance = 2.0 * std::numbers::pi / 180.0;  // joint states beyond a limit [rad]
constexpr int64_t kStillIncisionPeriod = 1'000'000;                      // a still incision is repeated at 1 Hz [us]

double to_s(int64_t us) { return static_cast<double>(us) * 1e-6; }

const ScenarioRunnerConfig& validated(const ScenarioRunnerConfig& config) {
  config.validate();
  return config;
}

ArmModel checked(ArmModel arm, const Scenario& scenario) {
  arm.validate();
  if (scenario.steps.empty()) throw ConfigError("planner: scenario " + scenario.source + " has no steps");
  return arm;
}

bool is_rcm_motion(StepKind kind) { return kind != StepKind::kApproach; }

}  // namespace

const char* to_string(ScenarioState state) {
  static constexpr const char* kNames[] = {"waiting", "running", "done", "failed", "aborted"};  // STATE_* order
  const auto i = static_cast<std::size_t>(state);
  return i < std::size(kNames) ? kNames[i] : "unknown";
}

void ScenarioRunnerConfig::validate() const {
  using config::check_range;
  check_range(kComponent, "rate", rate, 10.0, 500.0, "Hz");
  check_range(kComponent, "status_rate", status_rate, 0.1, rate, "Hz (at most the loop rate)");
  check_range(kComponent, "state_timeout", state_timeout, 1e-3, 10.0, "s");
  check_range(kComponent, "lost_timeout", lost_timeout, state_timeout, 60.0, "s (at least state_timeout)");
  check_range(kComponent, "request_timeout", request_timeout, 0.05, 60.0, "s");
  check_range(kComponent, "settle_timeout", settle_timeout, 0.1, 600.0, "s");
  check_range(kComponent, "settle_tolerance", settle_tolerance, 1e-6, 0.2, "rad");
  check_range(kComponent, "still_velocity", still_velocity, 1e-6, 1.0, "rad/s");
  check_range(kComponent, "start_timeout", start_timeout, 0.0, 86400.0, "s (0 = wait forever)");
  check_range(kComponent, "insert_timeout_factor", insert_timeout_factor, 1.0, 100.0, "");
  check_range(kComponent, "plan_timeout", plan_timeout, 0.1, 3600.0, "s");
  check_range(kComponent, "hand_rate", hand_rate, 10.0, 1000.0, "Hz");
  check_range(kComponent, "plan_start_tolerance", plan_start_tolerance, 1e-6, 0.0349, "rad (at most 2 deg)");
  if (controller_service.empty() || monitor_service.empty()) {
    throw ConfigError("planner: controller_service / monitor_service is empty: expected a heartbeat service name");
  }
}

ApproachPlanner make_approach_planner(const ArmModel& arm, const Scenario& scenario, ApproachSettings settings) {
  arm.validate();
  settings.standoff = scenario.standoff;
  settings.clearance_margin = scenario.clearance_margin;
  const IncisionSpec& inc = scenario.incision;
  return ApproachPlanner(Kinematics(arm), make_ring(inc.center, inc.rotation, inc.radius, inc.tube_radius), settings);
}

ApproachPlan plan_for(const ApproachPlanner& planner, const std::vector<RunSpec>& runs, const PlanRequest& request) {
  return request.kind == PlanKind::kApproach ? planner.plan(request.start, runs)
                                             : planner.plan_move(request.start, request.goal);
}

void RunnerOutput::clear() {
  messages.clear();
  plan_request.reset();
  notes.clear();
}

ScenarioRunner::ScenarioRunner(ArmModel arm, Scenario scenario, ScenarioRunnerConfig config, int64_t now)
    : arm_(checked(std::move(arm), scenario)),
      scenario_(std::move(scenario)),
      config_(validated(config)),
      dof_(arm_.dof()),
      waiting_since_(now),
      next_incision_(now),
      next_status_(now) {
  q_meas_ = JointVector::Zero(dof_);
  qd_meas_ = JointVector::Zero(dof_);
  const IncisionSpec& inc = scenario_.incision;
  incision_msg_.radius = inc.radius;
  incision_msg_.tube_radius = inc.tube_radius;
  for (int i = 0; i < 3; ++i) {
    incision_msg_.centre[i] = inc.center[i];
    for (int j = 0; j < 3; ++j) incision_msg_.rotation[3 * i + j] = inc.rotation(i, j);
  }
  // What the controller and the monitor will check, checked here so a bad file is a setup error.
  const Verdict v = service::check_incision(incision_msg_);
  if (!v.ok()) throw ConfigError("planner: scenario " + scenario_.source + ": incision: " + v.what());
  scenario_msg_.scenario = scenario_.name;
  scenario_msg_.num_steps = static_cast<int32_t>(scenario_.steps.size());
  plan_msg_.num_joints = dof_;
}

// --- inputs --------------------------------------------------------------------------------------

Verdict ScenarioRunner::on_joint_state(const joint_state_t& msg, int64_t now, int64_t /*now_wall*/) {
  Verdict v = service::check_joint_state(msg, arm_);
  if (v.ok()) {
    v = service::check_joint_limits("positions", msg.positions.data(), msg.positions.size(), arm_,
                                    kStateLimitTolerance);
  }
  if (v.ok()) v = state_gate_.admit(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  for (int i = 0; i < dof_; ++i) {
    q_meas_[i] = msg.positions[static_cast<std::size_t>(i)];
    qd_meas_[i] = msg.velocities[static_cast<std::size_t>(i)];
  }
  state_seq_ = msg.seq;
  state_time_ = now;
  has_state_ = true;
  return v;
}

Verdict ScenarioRunner::on_rcm_status(const rcm_status_t& msg, int64_t now, int64_t /*now_wall*/) {
  Verdict v;
  if (msg.mode < rcm_status_t::MODE_HOLD || msg.mode > rcm_status_t::MODE_HANDS_ON) {
    v = Verdict::reject(Reject::kOutOfRange, "mode %d: expected MODE_HOLD..MODE_HANDS_ON (0..3)", msg.mode);
  }
  if (v.ok()) v = service::check_finite("incision_point", msg.incision_point, 3, "m");
  if (v.ok() && msg.joint_state_seq >= 0) {  // with a joint state the RCM figures must be numbers
    v = service::check_finite("x_c_norm", msg.x_c_norm, "m");
    if (v.ok()) v = service::check_finite("insertion_depth", msg.insertion_depth, "m");
  }
  if (v.ok()) v = status_gate_.admit(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  rcm_status_ = msg;
  status_time_ = now;
  ++status_count_;
  return v;
}

Verdict ScenarioRunner::on_safety(const safety_t& msg, int64_t /*now*/, int64_t /*now_wall*/) {
  Verdict v = service::check_safety(msg);
  if (v.ok()) v = safety_gate_.admit(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  safety_ = msg;
  has_safety_ = true;
  return v;
}

Verdict ScenarioRunner::on_heartbeat(const heartbeat_t& msg, int64_t now, int64_t /*now_wall*/) {
  service::FreshnessGate* gate = msg.service == config_.controller_service ? &controller_gate_
                                 : msg.service == config_.monitor_service  ? &monitor_gate_
                                                                           : nullptr;
  if (!gate) return Verdict::accept();  // other services (and this one): not used
  if (!std::isfinite(msg.period) || msg.period <= 0.0 || msg.period > 60.0) {
    return Verdict::reject(Reject::kOutOfRange, "heartbeat period %g s of %s: expected (0, 60] s", msg.period,
                           msg.service.c_str());
  }
  Verdict v = gate->admit(msg.auth.writer, msg.seq);
  if (!v.ok()) return v;
  const service::PeerEvent event = peers_.observe(msg, now);
  if (event == service::PeerEvent::kRestarted || event == service::PeerEvent::kDuplicate) {
    // Between ticks: the note waits for the next step().
    const bool duplicate = event == service::PeerEvent::kDuplicate;
    pending_notes_.push_back({duplicate, msg.service + (duplicate ? ": a second process, pid " : " restarted as pid ") +
                                             std::to_string(msg.pid)});
  }
  return v;
}

bool ScenarioRunner::on_plan_result(PlanResult result) {
  const steps::PlannedMove* move = awaited_plan();
  if (!move || move->plan_id != result.id) return false;
  plan_result_ = std::move(result);
  return true;
}

// --- readiness and guards ------------------------------------------------------------------------

bool ScenarioRunner::state_fresh(int64_t now, double timeout) const {
  return has_state_ && now - state_time_ <= to_us(timeout);
}

std::string ScenarioRunner::waiting_for(int64_t now) const {
  if (!state_fresh(now, config_.state_timeout)) return "a fresh joint_state_t";
  if (status_count_ == 0 || now - status_time_ > to_us(config_.lost_timeout)) return "an rcm_status_t";
  const std::string& controller = config_.controller_service;
  const service::Peer* peer = peers_.alive(controller, now);
  if (!peer) return "a " + controller + " heartbeat";
  if (const int n = peers_.live_count(controller, now); n > 1) {
    return "a single " + controller + " (" + std::to_string(n) + " processes send its heartbeat)";
  }
  if (peer->state.rfind("running", 0) != 0) {
    return controller + " running (its heartbeat says '" + peer->state.substr(0, 40) + "')";
  }
  if (rcm_status_.stop_latched) {
    return "the stop latched in " + controller + " to be cleared (" +
           service::safety_cause_name(rcm_status_.stop_cause) + ": " + rcm_status_.stop_reason + ")";
  }
  // A restarted planner's first incision is a writer change the controller latches on; until its
  // status names one of this planner's incisions, that latch may still be on its way.
  if (first_incision_time_ < 0 || status_time_ <= first_incision_time_ || rcm_status_.incision_seq < 0 ||
      rcm_status_.incision_seq >= incision_seq_) {
    return controller + " to use this planner's incision (its status names incision seq " +
           std::to_string(rcm_status_.incision_seq) + "; this planner has sent 0.." + std::to_string(incision_seq_ - 1) +
           ")";
  }
  if (peers_.alive(config_.monitor_service, now)) {
    if (!has_safety_) return "a safety verdict from " + config_.monitor_service;
    if (safety_.state == safety_t::STATE_STOP) return "the safety stop to clear (" + safety_.reason + ")";
  }
  return {};
}

std::string ScenarioRunner::running_fault(int64_t now) const {
  const std::string& controller = config_.controller_service;
  if (!state_fresh(now, config_.lost_timeout)) {
    return "no joint_state_t for " + format(config_.lost_timeout) + " s";
  }
  if (now - status_time_ > to_us(config_.lost_timeout))
    return "no rcm_status_t for " + format(config_.lost_timeout) + " s";
  const service::Peer* peer = peers_.alive(controller, now);
  if (!peer) return controller + " heartbeat lost";
  if (const int n = peers_.live_count(controller, now); n > 1) {
    return std::to_string(n) + " " + controller + " processes on the bus: two systems share it";
  }
  if (peer->pid != controller_pid_) {
    return controller + " restarted (pid " + std::to_string(peer->pid) + ", was " + std::to_string(controller_pid_) +
           "): its plan and mode are gone";
  }
  return {};
}

bool ScenarioRunner::settled(const JointVector& goal, int64_t now) const {
  if (!state_fresh(now, config_.state_timeout) || goal.size() != dof_) return false;
  return (q_meas_ - goal).cwiseAbs().maxCoeff() <= config_.settle_tolerance &&
         qd_meas_.cwiseAbs().maxCoeff() <= config_.still_velocity;
}

// --- the tick ------------------------------------------------------------------------------------

const RunnerOutput& ScenarioRunner::step(int64_t now, int64_t now_wall) {
  out_.clear();
  wall_ = now_wall;
  for (RunnerNote& n : pending_notes_) out_.notes.push_back(std::move(n));
  pending_notes_.clear();
  publish_incision(now);
  switch (state_) {
    case ScenarioState::kWaiting:
      waiting_reason_ = waiting_for(now);
      if (waiting_reason_.empty()) {
        controller_pid_ = peers_.alive(config_.controller_service, now)->pid;
        note("ready: joint state, " + config_.controller_service + " running (pid " + std::to_string(controller_pid_) +
             ")" + (peers_.alive(config_.monitor_service, now) ? ", safety ok" : " (no safety monitor seen)"));
        start_step(0, now);
      } else if (config_.start_timeout > 0.0 && now - waiting_since_ > to_us(config_.start_timeout)) {
        fail("not ready after " + format(config_.start_timeout) + " s: waiting for " + waiting_reason_, now);
      }
      break;
    case ScenarioState::kRunning:
      if (has_safety_ && safety_.state == safety_t::STATE_STOP) {
        finish(ScenarioState::kAborted, "safety stop from '" + safety_.source + "': " + safety_.reason, now);
      } else if (rcm_status_.stop_latched) {
        finish(ScenarioState::kAborted,
               "stop latched in " + config_.controller_service + " (" +
                   service::safety_cause_name(rcm_status_.stop_cause) + "): " + rcm_status_.stop_reason,
               now);
      } else if (const std::string fault = running_fault(now); !fault.empty()) {
        fail(fault, now);
      } else if (advance(now) == steps::Progress::kDone) {
        end_step(now);
      }
      break;
    default:
      break;
  }
  if (now >= next_status_) publish_scenario_status(now);
  return out_;
}

const RunnerOutput& ScenarioRunner::abort(const std::string& reason, int64_t now, int64_t now_wall) {
  out_.clear();
  wall_ = now_wall;
  if (!finished()) finish(ScenarioState::kAborted, reason, now);
  return out_;
}

double ScenarioRunner::tick_rate() const {
  for (const ScenarioStep& spec : scenario_.steps) {
    if (spec.kind == StepKind::kHandsOn) return std::max(config_.rate, config_.hand_rate);
  }
  return config_.rate;
}

bool ScenarioRunner::finished() const {
  return state_ == ScenarioState::kDone || state_ == ScenarioState::kFailed || state_ == ScenarioState::kAborted;
}

std::string ScenarioRunner::describe() const {
  std::string out = "step=" + std::to_string(step_index_);
  if (step_index_ >= 0)
    out += std::string(" kind=") + to_string(scenario_.steps[static_cast<std::size_t>(step_index_)].kind);
  out += std::string(" state=") + to_string(state_);
  if (planning()) out += " planning=1";
  return out;
}

// --- steps ---------------------------------------------------------------------------------------

void ScenarioRunner::start_step(int index, int64_t now) {
  step_index_ = index;
  step_start_ = now;
  state_ = ScenarioState::kRunning;
  const ScenarioStep& spec = scenario_.steps[static_cast<std::size_t>(index)];
  motion_v_u_.setZero();
  plan_result_.reset();
  if (spec.kind == StepKind::kApproach) last_run_index_ = -1;
  step_ = make_step(spec);
  if (spec.kind == StepKind::kRun) last_run_index_ = spec.run_index;
  if (is_rcm_motion(spec.kind) && in_rcm_ && scenario_.incision.motion.moving() && !incision_moving_) {
    incision_moving_ = true;  // the breathing starts with the first RCM step, from the still centre
    incision_t0_ = now;
    note("incision motion starts: " + figure(scenario_.incision.motion.amplitude) + " m at " +
         figure(scenario_.incision.motion.frequency) + " Hz");
    publish_incision(now);  // t = 0: the still centre, with the velocity the controller feeds forward
  }
  note("step " + std::to_string(index + 1) + "/" + std::to_string(scenario_.steps.size()) + ": " +
       to_string(spec.kind) + (spec.kind == StepKind::kRun ? " " + std::to_string(spec.run_index) : std::string()));
  publish_scenario_status(now);
}

void ScenarioRunner::end_step(int64_t now) {
  const ScenarioStep& spec = scenario_.steps[static_cast<std::size_t>(step_index_)];
  if (spec.kind == StepKind::kReturn) {
    since_pose_.clear();
    last_run_index_ = -1;
  }
  motion_v_u_.setZero();
  detail_ = "step done";
  publish_scenario_status(now);
  note("step " + std::to_string(step_index_ + 1) + "/" + std::to_string(scenario_.steps.size()) + " " +
       to_string(spec.kind) + " done in " + figure(to_s(now - step_start_)) + " s");
  if (step_index_ + 1 < static_cast<int>(scenario_.steps.size())) {
    start_step(step_index_ + 1, now);
  } else {
    finish(ScenarioState::kDone, "all " + std::to_string(scenario_.steps.size()) + " steps done", now);
  }
}

void ScenarioRunner::finish(ScenarioState state, const std::string& why, int64_t now) {
  const bool was_running = state_ == ScenarioState::kRunning;
  state_ = state;
  detail_ = why;
  plan_result_.reset();
  if (state != ScenarioState::kDone && was_running) {
    if (hand_active()) publish_hand(Eigen::Matrix<double, 6, 1>::Zero(), now, true);  // let go
    if (in_rcm_) publish_motion(Eigen::Vector4d::Zero());
    request(controller_request_t::MODE_HOLD, -1);  // stop where the arm is
  }
  motion_v_u_.setZero();
  note("scenario '" + scenario_.name + "' " + to_string(state) +
           (state == ScenarioState::kDone ? "" : " at step " + std::to_string(step_index_ + 1)) + ": " + why,
       state != ScenarioState::kDone);
  publish_scenario_status(now);
}

void ScenarioRunner::fail(const std::string& why, int64_t now) {
  if (!finished()) finish(ScenarioState::kFailed, why, now);
}

void ScenarioRunner::note(const std::string& text, bool error) { out_.notes.push_back({error, text}); }

// --- outputs -------------------------------------------------------------------------------------

Verdict ScenarioRunner::send_plan(const ApproachPlan& plan, const steps::PlannedMove& move, const char* name) {
  const JointTrajectory& t = plan.trajectory;
  const auto n = static_cast<std::size_t>(t.size());
  const auto nj = static_cast<std::size_t>(dof_);
  plan_msg_.utime = wall_;
  plan_msg_.seq = plan_seq_next_++;
  plan_msg_.name = name;
  plan_msg_.joint_state_seq = move.state_seq;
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
  if (v.ok()) out_.messages.emplace_back(plan_msg_);
  return v;
}

void ScenarioRunner::request(int8_t mode, int64_t plan_seq) {
  controller_request_t msg{};
  msg.utime = wall_;
  msg.seq = request_seq_++;
  msg.mode = mode;
  msg.plan_seq = plan_seq;
  msg.time_scale = 1.0;
  msg.rcm_gain = 0.0;
  msg.who = kPlannerService;
  // Statuses accepted after this one show whether the controller took the request.
  status_count_at_request_ = status_count_;
  out_.messages.emplace_back(std::move(msg));
}

void ScenarioRunner::publish_motion(const Eigen::Vector4d& v_u) {
  tool_motion_t msg{};
  msg.utime = wall_;
  msg.seq = motion_seq_++;
  msg.insertion_speed = v_u[0];
  for (int i = 0; i < 3; ++i) msg.angular_velocity[i] = v_u[i + 1];
  out_.messages.emplace_back(msg);
}

void ScenarioRunner::publish_hand(const Eigen::Matrix<double, 6, 1>& wrench, int64_t now, bool force) {
  if (!force && now < next_hand_) return;
  // Due again one period on, less a quarter period so that a tick at exactly the hand rate never skips.
  const int64_t period = to_us(1.0 / config_.hand_rate);
  next_hand_ = now + period - period / 4;
  wrench_t msg{};
  msg.utime = wall_;
  msg.seq = hand_seq_++;
  msg.frame = wrench_t::FRAME_TOOL;
  msg.point[2] = -arm_.tool_handle;  // the handle, tool_handle up the tool axis from the tip
  for (int i = 0; i < 3; ++i) {
    msg.force[i] = wrench[i];
    msg.torque[i] = wrench[i + 3];
  }
  msg.compensated = true;
  msg.sensor_sequence = -1;
  msg.sensor_status = 0;
  msg.source = "sim-hand";
  out_.messages.emplace_back(std::move(msg));
}

void ScenarioRunner::publish_incision(int64_t now) {
  const IncisionMotion& motion = scenario_.incision.motion;
  if (!incision_moving_ && now < next_incision_) return;
  next_incision_ = now + kStillIncisionPeriod;  // still: 1 Hz; moving: every tick
  const double t = to_s(now - incision_t0_);
  const Eigen::Vector3d centre =
      scenario_.incision.center + (incision_moving_ ? motion.offset(t) : Eigen::Vector3d::Zero());
  const Eigen::Vector3d velocity = incision_moving_ ? motion.velocity(t) : Eigen::Vector3d::Zero();
  incision_msg_.utime = wall_;
  incision_msg_.seq = incision_seq_++;
  if (first_incision_time_ < 0) first_incision_time_ = now;
  for (int i = 0; i < 3; ++i) {
    incision_msg_.centre[i] = centre[i];
    incision_msg_.linear_velocity[i] = velocity[i];
    incision_msg_.angular_velocity[i] = 0.0;
  }
  out_.messages.emplace_back(incision_msg_);
}

void ScenarioRunner::publish_scenario_status(int64_t now) {
  scenario_status_t& s = scenario_msg_;
  s.utime = wall_;
  s.seq = scenario_seq_++;
  s.state = static_cast<int8_t>(state_);
  s.step_index = step_index_;
  const ScenarioStep* spec = step_index_ >= 0 ? &scenario_.steps[static_cast<std::size_t>(step_index_)] : nullptr;
  // scenario_status_t names a `run: K` step "move" with run_index K; a return belongs to the run it undoes.
  s.step_kind = !spec ? "" : spec->kind == StepKind::kRun ? "move" : to_string(spec->kind);
  const auto* ret = std::get_if<steps::ReturnStep>(&step_);
  s.run_index = !spec ? -1 : spec->kind == StepKind::kReturn && ret ? ret->run_index : spec->run_index;
  for (int i = 0; i < 4; ++i) s.v_u[i] = motion_v_u_[i];
  s.step_elapsed = spec ? to_s(now - step_start_) : 0.0;
  const bool timed = spec && (spec->kind == StepKind::kRun || spec->kind == StepKind::kMove ||
                              spec->kind == StepKind::kHold || spec->kind == StepKind::kHandsOn);
  s.step_duration = timed ? spec->duration : -1.0;
  switch (state_) {
    case ScenarioState::kWaiting:
      s.detail = "waiting for " + waiting_reason_;
      break;
    case ScenarioState::kRunning:
      s.detail = phase_text();
      break;
    default:
      s.detail = detail_;
  }
  next_status_ = now + to_us(1.0 / config_.status_rate);
  out_.messages.emplace_back(s);
}

}  // namespace trocar
