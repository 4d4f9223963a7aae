#pragma once

// trocar-rcm-controller: the only writer of TROCAR_JOINT_COMMAND. RcmController runs hold / track
// plan / RCM at a fixed rate (or on every new joint state) on the latest valid joint state,
// incision, tool motion and safety verdict, and publishes joint commands, rcm_status_t and a
// heartbeat. A test drives it with memq:// and a ManualClock: publish into node(),
// node().handle_pending(), advance, tick() (or on_deadline() for the watchdog of the state trigger).

#include <array>
#include <cstdint>
#include <numbers>
#include <string>

#include <Eigen/Core>

#include "trocar/arm_model.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/options.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/tool_motion_t.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Name rcm_controller uses in logs and heartbeats.
inline constexpr const char* kRcmControllerService = "rcm_controller";

//! Controller mode; values equal joint_command_t::MODE_*.
enum class ControllerMode : int8_t { kHold = 0, kTrack = 1, kRcm = 2 };

//! Short name of a mode ("hold", "track", "rcm").
const char* to_string(ControllerMode mode);

//! What starts a control step.
enum class ControlTrigger : int8_t {
  kRate,   //!< every RateLoop deadline (a fixed rate)
  kState,  //!< every new valid joint state; the RateLoop is a watchdog when states stop
};

//! Short name of a trigger ("rate", "state").
const char* to_string(ControlTrigger trigger);

//! Largest controller_request_t.time_scale a TRACK request may ask for [-].
inline constexpr double kMaxTimeScale = 20.0;

//! Rejects (kOutOfRange) a plan some segment of which moves a joint faster than its max_velocity
//! x (1 + `tolerance`) when played at `time_scale` (segment speed |Δq| / (Δt x time_scale)); the
//! text names the plan, the segment, the joint (1-based), the speed and the limit. No allocation.
service::Verdict check_plan_speed(const plan_t& plan, const ArmModel& arm, double time_scale, double tolerance);

//! Settings of the controller, in SI units.
struct RcmControllerConfig {
  double rate = 500.0;                                 //!< control rate, (0, 1000] [Hz]
  double status_rate = 50.0;                           //!< rcm_status_t rate, <= rate [Hz]
  //! Joint state older than this is stale: hold. 10 periods of a 50 Hz servo bridge, so that the
  //! jitter of a serial status loop does not drop a real arm out of RCM [s].
  double state_timeout = 0.2;
  double tool_motion_timeout = 0.2;                    //!< tool motion older than this counts as v_u = 0 [s]
  double rcm_entry_tolerance = 1e-3;                   //!< RCM is entered only when ‖x_c‖ is below this [m]
  double limit_band = 5.0 * std::numbers::pi / 180.0;  //!< speed falls linearly to 0 in this band [rad]
  double state_limit_tolerance = 2.0 * std::numbers::pi / 180.0;  //!< joint states further out are rejected [rad]
  double plan_limit_tolerance = 1e-6;                             //!< plan points further out are rejected [rad]
  double plan_start_tolerance = 2.0 * std::numbers::pi / 180.0;   //!< TRACK refused if plan[0] is further from q [rad]
  double max_insertion_speed = 0.05;                              //!< |v_u[0]| above this is rejected [m/s]
  double max_angular_rate = 1.0;                                  //!< |v_u[1..3]| above this is rejected [rad/s]
  double rcm_gain = 50.0;                                         //!< default RCM error gain K_c [1/s]
  double plan_speed_tolerance = 0.01;  //!< TRACK refused if a segment is faster than max_velocity x (1 + this) [-]
  bool require_safety = true;          //!< without a fresh safety_t from safety_source: refuse TRACK/RCM, hold
  double safety_timeout = 0.5;         //!< no accepted safety_t for this long = safety missing [s]
  std::string safety_source = "distance_monitor";  //!< safety_t.source obeyed; others are out_of_range
  double max_incision_speed = 0.05;                //!< |incision linear_velocity| above this is rejected [m/s]
  double max_incision_angular_rate = 1.0;          //!< |incision angular_velocity| above this is rejected [rad/s]
  double incision_timeout = 0.2;    //!< incision velocity older than this counts as 0 (the pose never expires) [s]
  double max_incision_jump = 5e-3;  //!< RCM: centre further than this from the prediction is rejected [m]
  //! TRACK/RCM: a joint further than this from its command is "not following" [rad]. The servo lag
  //! at full speed is v_max · τ (lab_arm, arm_sim: 60°/s · 0.02 s = 1.2°).
  double max_tracking_error = 5.0 * std::numbers::pi / 180.0;
  //! Not following for longer than this: HOLD where the arm is [s].
  double tracking_timeout = 0.25;
  ControlTrigger trigger = ControlTrigger::kRate;             //!< what starts a control step
  std::string state_channel = "TROCAR_JOINT_STATE";           //!< joint_state_t input
  std::string command_channel = "TROCAR_JOINT_COMMAND";       //!< joint_command_t output
  std::string incision_channel = "TROCAR_INCISION";           //!< incision_t input
  std::string tool_motion_channel = "TROCAR_TOOL_MOTION";     //!< tool_motion_t input
  std::string plan_channel = "TROCAR_PLAN";                   //!< plan_t input
  std::string request_channel = "TROCAR_CONTROLLER_REQUEST";  //!< controller_request_t input
  std::string safety_channel = "TROCAR_SAFETY";               //!< safety_t input
  std::string safety_command_channel = "TROCAR_SAFETY_COMMAND";  //!< safety_command_t input (clears)
  std::string status_channel = "TROCAR_RCM_STATUS";           //!< rcm_status_t output
  std::string heartbeat_channel = "TROCAR_HEARTBEAT";         //!< heartbeat_t output

  //! Names every channel options.channel_prefix + its default name.
  void apply_prefix(const service::ServiceOptions& options);
  //! @throw trocar::ConfigError naming the field, the value and what was expected.
  void validate() const;
};

//! The controller. Integration in RCM mode is from the *commanded* state (q_cmd += q̇ dt with q̇
//! from RcmLaw at q_cmd), so the servo lag and quantisation of the arm do not feed back into the
//! integrator; entry into RCM and rcm_status_t use the *measured* state. Without a joint state for
//! state_timeout the controller switches to HOLD and keeps publishing hold commands at the last
//! commanded position; before the first joint state it publishes nothing.
class RcmController {
 public:
  //! `incision` is the default incision (scenario), replaced by live incision_t messages.
  //! @throw trocar::Error when the config is invalid or LCM cannot be opened.
  RcmController(ArmModel arm, const IncisionSpec& incision, RcmControllerConfig config,
                const service::ServiceOptions& options, const service::Clock& clock);

  //! One control step: mode logic, publish the joint command, status and heartbeat when due.
  void tick();
  //! What run() does at every RateLoop deadline: with the rate trigger one tick(); with the state
  //! trigger a tick() only when no joint state has started a step for two periods (the watchdog
  //! that keeps HOLD, the timeouts, status and heartbeat going when states stop).
  void on_deadline();
  //! Runs at config.rate until service::stop_requested(); returns the exit code (0).
  int run();
  //! Heartbeat state: "running; mode=.. safety=.. trigger=.. cycles=.. commands=.. state_seq=..
  //! refused=.. overruns=.. slow_steps=.. cycle_max_us=.. wake_late_max_us=.. rejected=..".
  std::string status() const;

  service::LcmNode& node() { return node_; }
  ControllerMode mode() const { return mode_; }
  //! Commanded joint positions [rad].
  const JointVector& commanded() const { return q_cmd_; }
  //! Commanded joint velocities [rad/s].
  const JointVector& commanded_velocity() const { return qd_cmd_; }
  //! RCM state of the last measured joint state with the incision in use.
  const RcmState& measured_rcm() const { return measured_rcm_; }
  //! Mode requests refused (wrong mode, safety, no plan, RCM error too large) [count].
  int64_t refused() const { return refused_; }
  //! Holds because the measured joints stayed too far from the commanded ones [count].
  int64_t tracking_faults() const { return tracking_faults_; }
  //! Joint commands published [count].
  int64_t commands() const { return command_seq_; }
  //! Control steps run, triggered or by the loop [count].
  int64_t cycles() const { return cycles_; }
  //! Overruns: with the rate trigger, deadlines the loop missed (RateLoop::overruns()); with the
  //! state trigger, steps whose validation + compute + publish took longer than one period [count].
  int64_t overruns() const { return overruns_; }
  //! True when TRACK/RCM are allowed by the safety channel at monotonic time `now` [us]: no STOP
  //! since the last OK and, with require_safety, a safety_t from safety_source within safety_timeout.
  bool safety_allows_motion(int64_t now) const;
  //! Rejections for `reason` over every input channel [count].
  int64_t rejected(service::Reject reason) const;
  const RcmControllerConfig& config() const { return config_; }

 private:
  service::Verdict on_state(const joint_state_t& msg);
  service::Verdict on_incision(const incision_t& msg);
  service::Verdict on_tool_motion(const tool_motion_t& msg);
  service::Verdict on_plan(const plan_t& msg);
  service::Verdict on_request(const controller_request_t& msg);
  service::Verdict on_safety(const safety_t& msg);
  service::Verdict on_safety_command(const safety_command_t& msg);
  bool state_fresh(int64_t now) const;
  bool safety_fresh(int64_t now) const;
  const char* safety_refusal(int64_t now) const;
  service::Verdict check_incision_jump(const incision_t& msg, const Eigen::Vector3d& centre,
                                       const Eigen::Vector3d& velocity) const;
  void timed_tick(int64_t start_ns, bool count_overrun);
  void enter_hold(const JointVector& q, const char* why);
  void step_track(int64_t now);
  void step_rcm(int64_t now, double dt);
  void limit_velocity(JointVector& qd, double dt) const;
  void check_tracking(int64_t now);
  void publish_command(int64_t wall);
  void publish_status(int64_t wall);
  void update_measured_rcm();

  const service::Clock& clock_;
  ArmModel arm_;
  Kinematics kin_;
  RcmControllerConfig config_;
  RcmLaw law_;
  service::LcmNode node_;
  service::HeartbeatPublisher heartbeat_;
  int dof_;

  // inputs
  service::FreshnessGate state_gate_, incision_gate_, tool_gate_, plan_gate_, request_gate_, safety_gate_;
  service::FreshnessGate safety_command_gate_{1'000'000};
  int64_t stop_utime_ = 0;         // wall time the current stop began [us]
  int64_t last_clear_utime_ = -1;  // utime of the last valid REQUEST_CLEAR, -1 = none [us]
  bool unreleased_ok_logged_ = false;
  JointVector q_meas_;
  int64_t state_seq_ = -1;
  int64_t state_time_ = 0;  // monotonic receipt time [us]
  bool has_state_ = false;
  Eigen::Vector3d incision_point_;
  Eigen::Vector3d incision_velocity_ = Eigen::Vector3d::Zero();
  int64_t incision_seq_ = -1;
  int64_t incision_utime_ = 0;  // utime of the incision in use (0: the scenario's) [us]
  int64_t incision_time_ = 0;   // monotonic receipt time [us]
  Eigen::Vector4d tool_motion_ = Eigen::Vector4d::Zero();
  int64_t tool_seq_ = -1;
  int64_t tool_time_ = 0;
  plan_t plan_{};
  bool has_plan_ = false;
  int8_t safety_state_ = safety_t::STATE_OK;
  int8_t safety_cause_ = safety_t::CAUSE_NONE;
  int64_t tracking_since_ = -1;  // monotonic time the tracking error first exceeded its bound [us]
  int64_t tracking_faults_ = 0;  // holds because the arm did not follow [count]
  bool stop_active_ = false;  // a STOP was seen and no OK since
  bool has_safety_ = false;   // a safety_t from safety_source was accepted
  int64_t safety_time_ = 0;   // monotonic receipt time of the last one [us]
  bool safety_live_ = false;  // last tick saw a fresh safety_t (for logging the transitions)

  // controller
  ControllerMode mode_ = ControllerMode::kHold;
  bool commanding_ = false;  // a hold position exists (first joint state seen)
  JointVector q_cmd_, qd_cmd_, hold_;
  plan_t track_plan_{};
  int64_t track_start_ = 0;
  double track_scale_ = 1.0;
  int64_t last_tick_ = 0;
  int64_t next_status_ = 0;
  int64_t status_period_us_;
  int64_t refused_ = 0;
  int64_t command_seq_ = 0;
  int64_t status_seq_ = 0;
  int64_t overruns_ = 0;
  int64_t cycles_ = 0;
  int64_t cycle_max_ns_ = 0;      // longest step, validation + compute + publish [ns]
  int64_t slow_steps_ = 0;        // steps longer than one period, either trigger [count]
  int64_t wake_late_max_ns_ = 0;  // run(): latest wake-up after a deadline [ns]
  int64_t period_ns_;             // 1 / rate [ns]
  int64_t last_triggered_ = 0;    // monotonic time of the last state-triggered step [us]
  bool triggered_once_ = false;
  RcmState measured_rcm_;
  Eigen::Vector3d measured_tip_ = Eigen::Vector3d::Zero();
  ArmFrames frames_;
  Jacobian jac_;
  RcmInput rcm_input_;
  RcmOutput rcm_output_;
  joint_command_t command_msg_{};
  rcm_status_t status_msg_{};
};

}  // namespace trocar
