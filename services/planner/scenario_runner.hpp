#pragma once

// ScenarioRunner: the planner's decisions, pure. It waits until the arm, rcm_controller and (when
// present) the safety monitor are ready, then sequences the scenario's steps. Inputs are decoded
// messages with the receiver's monotonic receive time (and wall time for the freshness gates);
// step() returns what to publish (incision, plans, mode requests, tool motions, scenario status)
// and, when a step needs one, a plan request. Planning (IK and a path search, up to seconds) is
// not done here: the node runs plan_for() on a worker and hands the result back with
// on_plan_result(), so the tick never waits for it. No LCM, no logging, no clock inside.

#include <cstdint>
#include <numbers>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "scenario_steps.hpp"
#include "trocar/approach_planner.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/peer_watch.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/tool_motion_t.hpp"
#include "trocar/wrench_t.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Name the planner uses in heartbeats, logs and controller_request_t.who.
inline constexpr const char* kPlannerService = "planner";

//! Timing and tolerances of the scenario runner, in SI units.
struct ScenarioRunnerConfig {
  double rate = 50.0;            //!< tick rate = tool motion and moving-incision rate, [10, 500] [Hz]
  double status_rate = 2.0;      //!< scenario_status_t rate between step start and end [Hz]
  double state_timeout = 0.2;    //!< a joint state older than this is not fresh [s]
  double lost_timeout = 1.0;     //!< a running step fails after this long without joint state or status [s]
  double request_timeout = 1.0;  //!< a mode request not seen in rcm_status_t within this fails [s]
  double settle_timeout = 10.0;  //!< after a plan's end, the arm must settle within this [s]
  double settle_tolerance = 0.5 * std::numbers::pi / 180.0;  //!< settled: every joint this close [rad]
  double still_velocity = 1.0 * std::numbers::pi / 180.0;    //!< settled: every joint slower [rad/s]
  double start_timeout = 0.0;                                //!< fail when not ready after this, 0 = wait forever [s]
  double insert_timeout_factor = 2.0;  //!< an insert fails after this x its nominal time + 5 s [-]
  double plan_timeout = 60.0;          //!< a plan not back from the worker after this fails [s]
  //! A plan starts from the state it was asked for; the arm moving more than this while it was
  //! computed fails the step (half the controller's 2 deg TRACK start tolerance) [rad].
  double plan_start_tolerance = 1.0 * std::numbers::pi / 180.0;
  double hand_rate = 100.0;     //!< simulated hand (wrench_t) rate of a hands_on step, [10, 1000] [Hz]
  std::string controller_service = "rcm_controller";  //!< heartbeat service name of the controller
  std::string monitor_service = "distance_monitor";   //!< heartbeat service name of the safety monitor

  //! @throw trocar::ConfigError naming the field, the value and what was expected.
  void validate() const;
};

//! Scenario state; values equal scenario_status_t::STATE_*.
enum class ScenarioState : int8_t { kWaiting = 0, kRunning = 1, kDone = 2, kFailed = 3, kAborted = 4 };

//! Lower-case name of a scenario state ("waiting", "running", "done", "failed", "aborted").
const char* to_string(ScenarioState state);

//! What a plan request asks for.
enum class PlanKind : int8_t {
  kApproach,  //!< ApproachPlanner::plan(start, scenario runs)
  kReturn,    //!< ApproachPlanner::plan_move(start, goal)
};

//! Planning the runner wants done off its tick.
struct PlanRequest {
  int64_t id = -1;  //!< echoed in PlanResult::id
  PlanKind kind = PlanKind::kApproach;
  JointVector start;  //!< measured positions to plan from [rad]
  JointVector goal;   //!< kReturn: the approach pose [rad]
};

//! The worker's answer to a PlanRequest.
struct PlanResult {
  int64_t id = -1;    //!< PlanRequest::id
  ApproachPlan plan;  //!< ok, or the planner's failure
};

//! The approach planner for `scenario`'s ring on `arm`: `settings` with the scenario's standoff and
//! clearance_margin.
//! @throw trocar::ConfigError / InvalidArgument when the settings, the arm or the ring are invalid.
ApproachPlanner make_approach_planner(const ArmModel& arm, const Scenario& scenario, ApproachSettings settings);

//! Computes the answer to `request` with `planner` (slow: call it on a worker).
ApproachPlan plan_for(const ApproachPlanner& planner, const std::vector<RunSpec>& runs, const PlanRequest& request);

//! A message to publish, on the channel of its type.
//! wrench_t is the simulated hand (channel TROCAR_SIM_HAND).
using Publication = std::variant<incision_t, plan_t, controller_request_t, tool_motion_t, scenario_status_t, wrench_t>;

//! An event worth a log line.
struct RunnerNote {
  bool error = false;  //!< a failure or abort (else progress)
  std::string text;
};

//! What one call of the runner wants done.
struct RunnerOutput {
  std::vector<Publication> messages;        //!< publish in this order
  std::optional<PlanRequest> plan_request;  //!< start this planning on the worker
  std::vector<RunnerNote> notes;            //!< log these

  //! Empties every part (keeps capacity).
  void clear();
};

//! The scenario sequencer: one step() per tick at config.rate.
class ScenarioRunner {
 public:
  //! Starts waiting at monotonic `now` [us]. `scenario.start` is not used (plans start from the
  //! measured state); `arm` replaces the scenario's arm when the caller loaded another one.
  //! @throw trocar::ConfigError when the config, the arm, the scenario or its incision is invalid.
  ScenarioRunner(ArmModel arm, Scenario scenario, ScenarioRunnerConfig config, int64_t now);

  //! A joint state received at monotonic `now` / wall `now_wall` [us]: checked (size, finite,
  //! limits +- 2 deg, order, age) and kept, or rejected with the reason.
  service::Verdict on_joint_state(const joint_state_t& msg, int64_t now, int64_t now_wall);
  //! The controller's status: mode, stop latch, RCM figures (finite whenever it names a state).
  service::Verdict on_rcm_status(const rcm_status_t& msg, int64_t now, int64_t now_wall);
  //! The monitor's verdict.
  service::Verdict on_safety(const safety_t& msg, int64_t now, int64_t now_wall);
  //! Heartbeats of the controller and the monitor (liveness, restarts, duplicates); others ignored.
  service::Verdict on_heartbeat(const heartbeat_t& msg, int64_t now, int64_t now_wall);
  //! The worker's answer; false (and dropped) when no step waits for it (late, after an abort).
  bool on_plan_result(PlanResult result);

  //! One tick at monotonic `now` / wall `now_wall` [us]: readiness, the current step, incision and
  //! scenario status when due. The output is valid until the next call.
  const RunnerOutput& step(int64_t now, int64_t now_wall);
  //! Aborts a waiting or running scenario (STATE_ABORTED with `reason`): zero tool motion and a
  //! HOLD request when it was running.
  const RunnerOutput& abort(const std::string& reason, int64_t now, int64_t now_wall);

  //! The rate step() should be called at: config.rate, or the hand rate when that is higher and the
  //! scenario has a hands_on step (the hand is published from the tick) [Hz].
  double tick_rate() const;
  //! "step=<i> kind=<kind> state=<state>" (heartbeat detail).
  std::string describe() const;
  //! Where the scenario is.
  ScenarioState state() const { return state_; }
  //! True once done, failed or aborted.
  bool finished() const;
  //! True while a plan request is out.
  bool planning() const;
  //! 0-based index of the current (or last) step, -1 before the first.
  int step_index() const { return step_index_; }
  //! Why the scenario failed or was aborted, "step done" / "all N steps done" otherwise.
  const std::string& detail() const { return detail_; }
  //! The approach pose of the last approach, empty before [rad].
  const JointVector& approach_pose() const { return approach_pose_; }
  //! The last approach plan.
  const ApproachPlan& last_plan() const { return last_plan_; }
  //! The scenario being run.
  const Scenario& scenario() const { return scenario_; }
  //! The settings in use.
  const ScenarioRunnerConfig& config() const { return config_; }

 private:
  // scenario_runner.cpp: readiness, guards, bookkeeping, outputs
  bool state_fresh(int64_t now, double timeout) const;
  std::string waiting_for(int64_t now) const;
  std::string running_fault(int64_t now) const;
  bool settled(const JointVector& goal, int64_t now) const;
  bool status_since_request() const { return status_count_ > status_count_at_request_; }
  void start_step(int index, int64_t now);
  void end_step(int64_t now);
  void finish(ScenarioState state, const std::string& why, int64_t now);
  void fail(const std::string& why, int64_t now);
  void note(const std::string& text, bool error = false);
  service::Verdict send_plan(const ApproachPlan& plan, const steps::PlannedMove& move, const char* name);
  void request(int8_t mode, int64_t plan_seq);
  int64_t hold_reasked_ = 0;  // monotonic time enter_hold() last sent HOLD again [us]
  void publish_motion(const Eigen::Vector4d& v_u);
  // The hand's wrench [f N; m N m] in tool axes at the handle, when a sample is due or `now_` forced.
  void publish_hand(const Eigen::Matrix<double, 6, 1>& wrench, int64_t now, bool force);
  bool hand_active() const;
  void publish_incision(int64_t now);
  void publish_scenario_status(int64_t now);

  // scenario_steps.cpp: one advance per step kind
  steps::Step make_step(const ScenarioStep& spec) const;
  steps::Progress advance(int64_t now);
  steps::Progress advance(steps::ApproachStep& step, int64_t now);
  steps::Progress advance(steps::InsertStep& step, int64_t now);
  steps::Progress advance(steps::ReturnStep& step, int64_t now);
  steps::Progress advance(steps::HandsOnStep& step, int64_t now);
  steps::Progress advance(steps::TimedMotion& motion, bool record, int64_t now);
  steps::Progress advance(steps::PlannedMove& move, PlanKind kind, int64_t now);
  steps::Progress enter_rcm(int64_t since, int64_t now);
  steps::Progress enter_hold(int64_t since, int64_t now);
  bool left_rcm(int64_t now);
  const steps::PlannedMove* awaited_plan() const;
  void end_motion(const steps::TimedMotion& motion, bool record, int64_t now);
  std::string phase_text() const;

  ArmModel arm_;
  Scenario scenario_;
  ScenarioRunnerConfig config_;
  int dof_;

  // inputs
  service::FreshnessGate state_gate_, status_gate_, safety_gate_, controller_gate_, monitor_gate_;
  JointVector q_meas_, qd_meas_;
  int64_t state_seq_ = -1;
  int64_t state_time_ = 0;  // monotonic receipt time [us]
  bool has_state_ = false;
  rcm_status_t rcm_status_{};
  int64_t status_time_ = 0;   // monotonic receipt time [us]
  int64_t status_count_ = 0;  // rcm_status_t accepted [count]
  safety_t safety_{};
  bool has_safety_ = false;
  service::PeerWatch peers_;
  std::optional<PlanResult> plan_result_;

  // scenario
  ScenarioState state_ = ScenarioState::kWaiting;
  std::string detail_;
  int step_index_ = -1;
  int64_t step_start_ = 0;
  steps::Step step_;
  int32_t controller_pid_ = -1;  // the controller the scenario started with
  int64_t status_count_at_request_ = 0;
  int64_t plan_seq_next_ = 0;
  int64_t plan_id_next_ = 0;
  JointVector approach_pose_;
  ApproachPlan last_plan_;
  bool in_rcm_ = false;
  int last_run_index_ = -1;                     // the last `run: K` since the approach pose was reached
  std::vector<steps::TimedMotion> since_pose_;  // RCM motions since the approach pose, as run
  Eigen::Vector4d motion_v_u_ = Eigen::Vector4d::Zero();
  int64_t waiting_since_ = 0;
  std::string waiting_reason_;

  // outputs
  RunnerOutput out_;
  std::vector<RunnerNote> pending_notes_;  // from the handlers, returned by the next step()
  int64_t wall_ = 0;                       // wall time of the call being served [us]
  bool incision_moving_ = false;
  int64_t incision_t0_ = 0;
  int64_t next_incision_ = 0;
  int64_t first_incision_time_ = -1;  // monotonic time of this planner's first incision_t, -1 before it [us]
  int64_t next_status_ = 0;
  int64_t request_seq_ = 0, motion_seq_ = 0, incision_seq_ = 0, scenario_seq_ = 0, hand_seq_ = 0;
  int64_t next_hand_ = 0;  // monotonic time the next hand sample is due [us]
  incision_t incision_msg_{};
  scenario_status_t scenario_msg_{};
  plan_t plan_msg_{};
};

}  // namespace trocar
