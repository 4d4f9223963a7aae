#pragma once

// trocar-planner: the approach planner and scenario runner. Planner publishes the incision, waits for
// the arm, the controller and (when present) the safety monitor, then runs the scenario's steps by
// sending plans, mode requests and tool motions to rcm_controller, and reports progress on
// TROCAR_SCENARIO_STATUS. A test drives it with memq:// and a ManualClock: publish into node(),
// node().handle_pending(), advance the clock, tick().

#include <cstdint>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "trocar/approach_planner.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/options.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/tool_motion_t.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Name the planner uses in logs and heartbeats.
inline constexpr const char* kPlannerService = "planner";

//! Settings of the planner, in SI units.
struct PlannerConfig {
  double rate = 50.0;                 //!< loop rate = tool motion and moving-incision rate, [10, 500] [Hz]
  double status_rate = 2.0;           //!< scenario_status_t rate between step start and end [Hz]
  double state_timeout = 0.2;         //!< a joint state older than this is not fresh [s]
  double lost_timeout = 1.0;          //!< a running step fails after this long without joint state or status [s]
  double request_timeout = 1.0;       //!< a mode request not seen in rcm_status_t within this is refused [s]
  double settle_timeout = 10.0;       //!< after a plan's end, the arm must settle within this [s]
  double settle_tolerance = 0.5 * std::numbers::pi / 180.0;  //!< settled: every joint this close to the plan's end [rad]
  double still_velocity = 1.0 * std::numbers::pi / 180.0;    //!< settled: every joint slower than this [rad/s]
  double start_timeout = 0.0;         //!< fail when not ready to start after this, 0 = wait forever [s]
  double insert_timeout_factor = 2.0;  //!< an insert fails after this × its nominal time + 5 s [-]
  bool exit_when_done = false;        //!< run() returns after DONE / FAILED / ABORTED
  ApproachSettings approach;          //!< standoff and clearance_margin are taken from the scenario
  std::string state_channel = "TROCAR_JOINT_STATE";             //!< joint_state_t input
  std::string status_channel = "TROCAR_RCM_STATUS";             //!< rcm_status_t input
  std::string safety_channel = "TROCAR_SAFETY";                 //!< safety_t input
  std::string heartbeat_channel = "TROCAR_HEARTBEAT";           //!< heartbeat_t input and output
  std::string incision_channel = "TROCAR_INCISION";             //!< incision_t output
  std::string plan_channel = "TROCAR_PLAN";                     //!< plan_t output
  std::string request_channel = "TROCAR_CONTROLLER_REQUEST";    //!< controller_request_t output
  std::string tool_motion_channel = "TROCAR_TOOL_MOTION";       //!< tool_motion_t output
  std::string scenario_channel = "TROCAR_SCENARIO_STATUS";      //!< scenario_status_t output
  std::string controller_service = "rcm_controller";            //!< heartbeat service name of the controller
  std::string monitor_service = "distance_monitor";             //!< heartbeat service name of the safety monitor

  //! Names every channel options.channel_prefix + its default name.
  void apply_prefix(const service::ServiceOptions& options);
  //! @throw trocar::ConfigError naming the field, the value and what was expected.
  void validate() const;
};

//! Scenario state; values equal scenario_status_t::STATE_*.
enum class ScenarioState : int8_t { kWaiting = 0, kRunning = 1, kDone = 2, kFailed = 3, kAborted = 4 };

//! Lower-case name of a scenario state ("waiting", "running", "done", "failed", "aborted").
const char* to_string(ScenarioState state);

//! The planner process's logic: one tick() per loop period; planning (the approach) runs inside the
//! tick that starts the step and may take a second.
class Planner {
 public:
  //! `scenario.start` is not used (the plan starts from the measured state); `arm` replaces the
  //! scenario's arm when the caller loaded another one.
  //! @throw trocar::Error when the config, the scenario or the arm cannot be used or LCM cannot be opened.
  Planner(ArmModel arm, Scenario scenario, PlannerConfig config, const service::ServiceOptions& options,
          const service::Clock& clock);

  //! One step of the loop: state machine, incision, tool motion, scenario status and heartbeat.
  void tick();
  //! Runs at config.rate until stop_requested() or, with exit_when_done, the end of the scenario;
  //! returns the exit code (0 done or stopped idle, 1 failed/aborted with exit_when_done).
  int run();
  //! Aborts the scenario now (STATE_ABORTED with `reason`), zero tool motion and a HOLD request.
  void abort(const std::string& reason);
  //! Heartbeat state: "running; step=.. kind=.. state=.. rejected=..".
  std::string status() const;

  //! The LCM node (tests publish into it and dispatch with handle_pending()).
  service::LcmNode& node() { return node_; }
  //! Where the scenario is.
  ScenarioState state() const { return state_; }
  //! 0-based index of the current (or last) step, -1 before the first.
  int step_index() const { return step_index_; }
  //! Why the scenario failed or was aborted, empty otherwise.
  const std::string& detail() const { return detail_; }
  //! The approach pose of the last approach, empty before [rad].
  const JointVector& approach_pose() const { return approach_pose_; }
  //! The last approach plan (figures for logs and tests).
  const ApproachPlan& last_plan() const { return last_plan_; }
  //! The scenario being run.
  const Scenario& scenario() const { return scenario_; }
  //! The settings in use.
  const PlannerConfig& config() const { return config_; }

 private:
  // What a step expands to; run one after the other.
  enum class ActionKind { kApproachTrack, kPoseTrack, kRequestRcm, kRequestHold, kMotion };
  struct Action {
    ActionKind kind = ActionKind::kMotion;
    Eigen::Vector4d v_u = Eigen::Vector4d::Zero();
    double duration = 0.0;    // kMotion [s]; < 0 = until the depth is reached
    double depth = 0.0;       // kMotion with duration < 0 [m]
    bool record = true;       // kMotion: remembered for a later return
  };
  struct HeartbeatSeen {
    bool seen = false;
    int64_t time = 0;      // monotonic receipt time [us]
    double period = 0.5;   // [s]
    std::string state;
    service::FreshnessGate gate{0};
  };

  service::Verdict on_state(const joint_state_t& msg);
  service::Verdict on_status(const rcm_status_t& msg);
  service::Verdict on_safety(const safety_t& msg);
  service::Verdict on_heartbeat(const heartbeat_t& msg);

  bool state_fresh(int64_t now, double timeout) const;
  bool alive(const HeartbeatSeen& hb, int64_t now) const;
  std::string waiting_for(int64_t now) const;
  void start_step(int index, int64_t now);
  void end_step(int64_t now);
  void start_action(int64_t now);
  void step_action(int64_t now);
  void fail(const std::string& why);
  void finish(ScenarioState state, const std::string& why);
  bool send_plan(const ApproachPlan& plan, const char* name);
  void request(int8_t mode, int64_t plan_seq);
  void publish_motion(const Eigen::Vector4d& v_u);
  void publish_incision(int64_t now);
  void publish_scenario_status(int64_t now);
  bool settled(const JointVector& goal) const;

  const service::Clock& clock_;
  ArmModel arm_;
  Kinematics kin_;
  Scenario scenario_;
  PlannerConfig config_;
  ApproachPlanner planner_;
  service::LcmNode node_;
  service::HeartbeatPublisher heartbeat_;
  int dof_;

  // inputs
  service::FreshnessGate state_gate_, status_gate_, safety_gate_;
  JointVector q_meas_, qd_meas_;
  int64_t state_seq_ = -1;
  int64_t state_time_ = 0;  // monotonic receipt time [us]
  bool has_state_ = false;
  rcm_status_t rcm_status_{};
  bool has_status_ = false;
  int64_t status_time_ = 0;
  safety_t safety_{};
  bool has_safety_ = false;
  HeartbeatSeen controller_, monitor_;

  // scenario
  ScenarioState state_ = ScenarioState::kWaiting;
  std::string detail_;
  int step_index_ = -1;
  int64_t step_start_ = 0;
  std::vector<Action> actions_;
  std::size_t action_index_ = 0;
  bool action_started_ = false;
  int64_t action_start_ = 0;
  int action_phase_ = 0;
  int64_t phase_start_ = 0;
  int64_t request_wall_ = 0;  // wall utime of the last mode request [us]
  double plan_duration_ = 0.0;
  JointVector track_goal_;
  JointVector approach_pose_;
  ApproachPlan last_plan_;
  bool in_rcm_ = false;
  int last_run_index_ = -1;    // the last `run: K` since the approach pose was reached
  int return_run_index_ = -1;  // run_index reported by the current return step
  std::vector<std::pair<Eigen::Vector4d, double>> since_pose_;  // RCM motions since the approach pose
  Eigen::Vector4d motion_v_u_ = Eigen::Vector4d::Zero();
  int64_t waiting_since_ = 0;
  std::string waiting_reason_;

  // outputs
  bool incision_moving_ = false;
  int64_t incision_t0_ = 0;
  int64_t next_incision_ = 0;
  int64_t next_status_ = 0;
  int64_t plan_seq_ = 0, request_seq_ = 0, motion_seq_ = 0, incision_seq_ = 0, scenario_seq_ = 0;
  incision_t incision_msg_{};
  tool_motion_t motion_msg_{};
  scenario_status_t scenario_msg_{};
  plan_t plan_msg_{};
};

}  // namespace trocar
