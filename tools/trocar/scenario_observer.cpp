#include "scenario_observer.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "trocar/error.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/service/validation.hpp"

namespace trocar {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// JSON has no infinity: a figure never measured is written as null.
nlohmann::json figure(double value) { return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(nullptr); }

const char* state_name(int8_t state) {
  switch (state) {
    case scenario_status_t::STATE_WAITING: return "waiting";
    case scenario_status_t::STATE_RUNNING: return "running";
    case scenario_status_t::STATE_DONE: return "done";
    case scenario_status_t::STATE_FAILED: return "failed";
    case scenario_status_t::STATE_ABORTED: return "aborted";
    default: return "none";
  }
}

}  // namespace

ScenarioObserver::ScenarioObserver(ArmModel arm, const IncisionSpec& incision, service::LcmNode& node,
                                   const ObserverChannels& channels)
    : arm_(std::move(arm)),
      kin_(arm_),
      ring_(make_ring(incision.center, incision.rotation, incision.radius, incision.tube_radius)) {
  using service::Verdict;
  node.subscribe<joint_state_t>(channels.joint_state, [this](const joint_state_t& msg, const service::MessageInfo&) {
    Verdict v = service::check_joint_state(msg, arm_);
    if (!v.ok()) return v;
    if (msg.seq <= last_state_seq_ && msg.utime <= last_state_utime_) {
      return Verdict::reject(service::Reject::kOutOfOrder, "joint state seq %lld not newer than %lld",
                             static_cast<long long>(msg.seq), static_cast<long long>(last_state_seq_));
    }
    add_joint_state(msg);
    return Verdict::accept();
  });
  node.subscribe<incision_t>(channels.incision, [this](const incision_t& msg, const service::MessageInfo&) {
    Verdict v = service::check_incision(msg);
    if (v.ok()) add_incision(msg);
    return v;
  });
  node.subscribe<safety_t>(channels.safety, [this](const safety_t& msg, const service::MessageInfo&) {
    Verdict v = service::check_safety(msg);
    if (v.ok()) add_safety(msg);
    return v;
  });
  node.subscribe<scenario_status_t>(channels.scenario_status,
                                    [this](const scenario_status_t& msg, const service::MessageInfo&) {
                                      for (double x : msg.v_u) {
                                        if (!std::isfinite(x)) return Verdict::reject(service::Reject::kNonFinite, "v_u not finite");
                                      }
                                      if (msg.step_index < -1 || msg.step_index > 10000) {
                                        return Verdict::reject(service::Reject::kOutOfRange, "step_index %d outside [-1, 10000]",
                                                               msg.step_index);
                                      }
                                      add_scenario_status(msg);
                                      return Verdict::accept();
                                    });
  node.subscribe<rcm_status_t>(channels.rcm_status, [this](const rcm_status_t& msg, const service::MessageInfo&) {
    controller_mode_ = msg.mode;
    return Verdict::accept();
  });
}

bool ScenarioObserver::finished() const {
  return observed_.state == scenario_status_t::STATE_DONE || observed_.state == scenario_status_t::STATE_FAILED ||
         observed_.state == scenario_status_t::STATE_ABORTED;
}

bool ScenarioObserver::succeeded() const { return observed_.state == scenario_status_t::STATE_DONE; }

StepFigures* ScenarioObserver::current() {
  if (current_step_ < 0 || observed_.steps.empty() || finished()) return nullptr;
  return &observed_.steps.back();
}

void ScenarioObserver::add_incision(const incision_t& msg) {
  Eigen::Matrix3d rotation;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) rotation(i, j) = msg.rotation[3 * i + j];
  }
  const Ring ring = make_ring(Eigen::Vector3d(msg.centre[0], msg.centre[1], msg.centre[2]), rotation, msg.radius,
                              msg.tube_radius);
  if (!is_valid(ring)) return;
  ring_ = ring;
  incision_velocity_ = Eigen::Vector3d(msg.linear_velocity[0], msg.linear_velocity[1], msg.linear_velocity[2]);
  incision_utime_ = msg.utime;
}

void ScenarioObserver::add_safety(const safety_t& msg) {
  const bool stop = msg.state == safety_t::STATE_STOP;
  if (stop && !stopped_) {
    ++observed_.safety_stops;
    observed_.last_safety_reason = msg.reason;
    if (StepFigures* step = current()) ++step->safety_stops;
  }
  stopped_ = stop;
}

void ScenarioObserver::add_scenario_status(const scenario_status_t& msg) {
  observed_.scenario = msg.scenario;
  observed_.num_steps = msg.num_steps;
  observed_.detail = msg.detail;
  const bool terminal = msg.state == scenario_status_t::STATE_DONE || msg.state == scenario_status_t::STATE_FAILED ||
                        msg.state == scenario_status_t::STATE_ABORTED;
  if (msg.step_index >= 0 && msg.step_index != current_step_ &&
      (msg.state == scenario_status_t::STATE_RUNNING || terminal)) {
    if (!observed_.steps.empty() && observed_.steps.back().result == "running") observed_.steps.back().result = "done";
    StepFigures step;
    step.index = msg.step_index;
    step.kind = msg.step_kind;
    step.run_index = msg.run_index;
    step.v_u = Eigen::Vector4d(msg.v_u[0], msg.v_u[1], msg.v_u[2], msg.v_u[3]);
    step.min_clearance = kInf;
    step.min_joint_margin = kInf;
    observed_.steps.push_back(step);
    sum_sq_.push_back(0.0);
    current_step_ = msg.step_index;
  }
  if (!observed_.steps.empty() && msg.step_index == current_step_) {
    StepFigures& step = observed_.steps.back();
    step.duration = std::max(step.duration, msg.step_elapsed);
    const Eigen::Vector4d v_u(msg.v_u[0], msg.v_u[1], msg.v_u[2], msg.v_u[3]);
    if (v_u.squaredNorm() > 0.0) step.v_u = v_u;  // the planner may announce a step before its v_u
    if (msg.state == scenario_status_t::STATE_FAILED) step.result = "failed: " + msg.detail;
    if (msg.state == scenario_status_t::STATE_ABORTED) step.result = "aborted: " + msg.detail;
    if (msg.state == scenario_status_t::STATE_DONE && step.result == "running") step.result = "done";
  }
  observed_.state = msg.state;
}

void ScenarioObserver::add_joint_state(const joint_state_t& msg) {
  last_state_seq_ = msg.seq;
  last_state_utime_ = msg.utime;
  ++observed_.joint_states;
  JointVector q(kin_.dof());
  for (int i = 0; i < kin_.dof(); ++i) q[i] = msg.positions[static_cast<std::size_t>(i)];
  const double margin = min_joint_margin(arm_, q);
  observed_.max_joint_limit_excess = std::max(observed_.max_joint_limit_excess, -margin);
  StepFigures* step = current();
  if (step == nullptr) return;

  ArmFrames frames;
  if (kin_.forward(q, frames) != Status::kOk) return;
  // A moving incision: where the centre is at this state's time, from the last pose and its velocity.
  const double age = incision_utime_ > 0 ? 1e-6 * static_cast<double>(msg.utime - incision_utime_) : 0.0;
  Ring ring = ring_;
  ring.center += std::clamp(age, 0.0, 0.5) * incision_velocity_;
  const RcmState rcm = compute_rcm_state(frames, ring.center);
  ArmCapsules capsules;
  kin_.capsules(frames, capsules);
  ArmClearance clearance;
  const double link_clearance = arm_clearance(capsules, ring, clearance) == Status::kOk ? clearance.clearance : -kInf;

  if (step->samples == 0) step->depth_start = rcm.depth;
  ++step->samples;
  step->depth_end = rcm.depth;
  step->max_rcm_error = std::max(step->max_rcm_error, rcm.x_c_norm);
  double& sum_sq = sum_sq_.back();
  sum_sq += rcm.x_c_norm * rcm.x_c_norm;
  step->rms_rcm_error = std::sqrt(sum_sq / static_cast<double>(step->samples));
  step->min_clearance = std::min(step->min_clearance, link_clearance);
  step->min_joint_margin = std::min(step->min_joint_margin, margin);
  const Pose& tool = frames.tool();
  step->position_error = (tool.translation() - ring.center).norm();
  const Eigen::Vector3d tool_axis = tool.linear().col(2);
  step->rotation_error = std::acos(std::clamp(tool_axis.dot(ring.rotation.col(2)), -1.0, 1.0));
}

std::string summary_json(const ObservedScenario& observed, const std::string& arm_name, const std::string& log_path) {
  nlohmann::json approach = nullptr;
  nlohmann::json runs = nlohmann::json::array();
  nlohmann::json steps = nlohmann::json::array();
  // The figures every step has; a run is a `move` step of a scenario run, listed again under "runs".
  auto figures = [](const StepFigures& s) {
    return nlohmann::json{{"v_u", {s.v_u[0], s.v_u[1], s.v_u[2], s.v_u[3]}},
                          {"duration_s", s.duration},
                          {"max_rcm_error_m", s.max_rcm_error},
                          {"rms_rcm_error_m", s.rms_rcm_error},
                          {"min_clearance_m", figure(s.min_clearance)},
                          {"depth_start_m", s.depth_start},
                          {"depth_end_m", s.depth_end},
                          {"min_joint_margin_rad", figure(s.min_joint_margin)},
                          {"safety_stops", s.safety_stops},
                          {"samples", s.samples},
                          {"result", s.result}};
  };
  for (const StepFigures& s : observed.steps) {
    nlohmann::json step = figures(s);
    step["index"] = s.index;
    step["kind"] = s.kind;
    step["run_index"] = s.run_index;
    step["final_position_error_m"] = s.position_error;
    step["final_rotation_error_rad"] = s.rotation_error;
    steps.push_back(step);
    if (s.kind == "approach" && approach.is_null()) {
      approach = {{"position_error_m", s.position_error},
                  {"rotation_error_rad", s.rotation_error},
                  {"min_clearance_m", figure(s.min_clearance)},
                  {"min_joint_margin_rad", figure(s.min_joint_margin)},
                  {"duration_s", s.duration},
                  {"result", s.result}};
    }
    if (s.kind == "move" && s.run_index >= 0) runs.push_back(figures(s));
  }
  const nlohmann::json summary = {{"arm", arm_name},
                                  {"scenario", observed.scenario},
                                  {"outcome", state_name(observed.state)},
                                  {"detail", observed.detail},
                                  {"approach", approach},
                                  {"runs", runs},
                                  {"steps", steps},
                                  {"joint_states", observed.joint_states},
                                  {"safety_stops", observed.safety_stops},
                                  {"max_joint_limit_excess_rad", observed.max_joint_limit_excess},
                                  {"log", log_path.empty() ? nlohmann::json(nullptr) : nlohmann::json(log_path)}};
  return summary.dump(2) + "\n";
}

}  // namespace trocar
