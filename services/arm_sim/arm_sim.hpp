#pragma once

// trocar-arm-sim: the default stand-in for the arm. ArmSim is the servo model (no I/O, driven with
// explicit times, so tests step it with a manual clock); ArmSimNode wires it to LCM (joint
// commands in, joint state and heartbeat out) and runs it at a fixed rate.

#include <array>
#include <cstdint>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "force_sensor.hpp"
#include "tissue.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/netft/simulated_netft.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/arm_model_t.hpp"
#include "trocar/service/arm_announcement.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/heartbeat.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/options.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Name arm_sim uses in logs and heartbeats.
inline constexpr const char* kArmSimService = "arm_sim";

//! Servo model and I/O settings of the simulated arm, in SI units.
struct ArmSimConfig {
  //! Default command resolution: 1 us of a servo spanning 180 deg over 1000 us = 0.18 deg [rad].
  static constexpr double kDefaultQuantum = 0.18 * std::numbers::pi / 180.0;

  double publish_rate = 500.0;  //!< joint state rate, also the integration step [Hz]
  double time_constant = 0.02;  //!< first-order lag of every servo, 0 = none [s]
  //! Speed limit per joint, or one value for all; empty = the arm's max_velocity [rad/s].
  std::vector<double> rate_limit;
  double quantum = kDefaultQuantum;  //!< command resolution, 0 = off [rad]
  //! Resolution of the joint encoders: reported positions are multiples of it, 0 = off [rad].
  double encoder_resolution = 0.0;
  //! Follow the command's feed-forward velocities between commands (the joint position interface
  //! of a torque-controlled arm: FRI, libfranka); false = positions only (a hobby servo).
  bool velocity_feedforward = false;
  //! A command's velocity is followed for at most this long after its arrival, then the target
  //! stays (a controller that stops does not leave the arm ramping until command_timeout) [s].
  double feedforward_horizon = 0.01;
  double command_timeout = 0.1;      //!< older commands are rejected; silence this long = hold [s]
  //! Commands this far past a joint limit are accepted, then clamped to it [rad].
  double limit_tolerance = 1e-6;
  std::vector<double> initial;  //!< start positions; empty = mid-range of every joint [rad]
  std::string command_channel = channel::kJointCommand;  //!< joint_command_t input
  std::string state_channel = channel::kJointState;      //!< joint_state_t output
  std::string heartbeat_channel = channel::kHeartbeat;   //!< heartbeat_t output
  std::string safety_channel = channel::kSafety;                 //!< safety_t input (release of a writer hold)
  std::string safety_command_channel = channel::kSafetyCommand;  //!< safety_command_t input (the clear)
  std::string incision_channel = channel::kIncision;  //!< incision_t input (the wall's tissue point)
  std::string hand_channel = channel::kSimHand;       //!< wrench_t input (the simulated hand)
  std::string tissue_channel = channel::kTissue;      //!< tissue_t output, with every joint state
  std::string arm_model_channel = channel::kArmModel;  //!< arm_model_t output, at start and 1 Hz

  TissueConfig tissue;        //!< the incision wall
  ForceSensorConfig sensor;   //!< the tool load and the hand input of the wrist F/T sensor
  //! Incision centre before any incision_t (a scenario's), none = no wall until one arrives [m].
  std::optional<Eigen::Vector3d> incision;
  int netft_port = 0;         //!< UDP port of the simulated Net F/T on 127.0.0.1, 0 = no sensor [-]
  double netft_rate = 1000.0;           //!< its record rate [Hz]
  double netft_counts_per_force = 1e6;  //!< its counts per newton [1/N]
  double netft_counts_per_torque = 1e6; //!< its counts per newton metre [1/(N m)]
  double netft_noise_force = 0.0;       //!< white noise on each force [N rms]
  double netft_noise_torque = 0.0;      //!< white noise on each torque [N m rms]

  //! Checks every value against `arm` (sizes = dof, rates > 0, initial inside the limits, ...).
  //! @throw trocar::ConfigError naming the field, the value and what was expected.
  void validate(const ArmModel& arm) const;
};

//! Overlays the values of an arm_sim YAML file (see services/arm_sim/arm_sim.yaml) onto `config`;
//! angles in the file are in its `units: {angle: deg|rad}` (default rad).
//! @throw trocar::ConfigError naming the file, the field, the value and what was expected.
void load_arm_sim_config(const std::string& path, ArmSimConfig& config);

//! Command-line values of trocar-arm-sim; unset ones leave the config (defaults, YAML) alone.
struct ArmSimFlags {
  std::optional<double> publish_rate;         //!< --rate [Hz]
  std::optional<double> time_constant;        //!< --time-constant [s]
  std::vector<double> rate_limit_deg_s;       //!< --rate-limit-deg-s, 1 or dof values [deg/s]
  std::optional<double> quantum_deg;          //!< --quantum-deg [deg]
  std::optional<double> encoder_resolution_deg;  //!< --encoder-resolution-deg [deg]
  std::optional<bool> velocity_feedforward;   //!< --velocity-feedforward
  std::optional<double> tissue_stiffness;     //!< --tissue-stiffness [N/m]
  std::optional<double> tissue_damping;       //!< --tissue-damping [N s/m]
  std::optional<double> tool_mass;            //!< --tool-mass [kg]
  std::vector<double> tool_com;               //!< --tool-com, 3 values, sensor frame [m]
  std::optional<double> hand_timeout;         //!< --hand-timeout [s]
  std::optional<int> netft_port;              //!< --netft-port, 0 = no sensor
  std::optional<double> netft_rate;           //!< --netft-rate [Hz]
  std::optional<double> command_timeout;      //!< --command-timeout [s]
  std::optional<double> limit_tolerance_deg;  //!< --limit-tolerance-deg [deg]
  std::vector<double> initial_deg;            //!< --initial-deg [deg]
  std::vector<double> initial_rad;            //!< --initial-rad [rad]
};

//! Applies `flags` on top of `config` (converted to SI); the channels are named by
//! service::ChannelFlags in main.cpp.
//! @throw trocar::ConfigError when both --initial-deg and --initial-rad are given.
void apply_arm_sim_flags(const ArmSimFlags& flags, ArmSimConfig& config);

//! What the simulated arm is doing.
enum class ArmMotion {
  kIdle,      //!< no command accepted yet: holding the initial configuration
  kTracking,  //!< following the latest command
  kHolding,   //!< commands went stale: holding where the arm was when they stopped
};

//! Short name of a motion state ("idle", "tracking", "holding").
const char* to_string(ArmMotion motion);

//! Servo-like joint dynamics: each joint moves toward its quantised command target with
//! q' = clamp(v_ff + (target - q) / time_constant, -rate_limit, +rate_limit), integrated exactly,
//! so the result does not depend on the step size; v_ff = 0 unless velocity_feedforward, then the
//! command's velocity, and the target ramps with it (target' = v_ff, stopping at the joint limit
//! and feedforward_horizon after the command). Commands are validated (size, finite, limits, stale,
//! order) and rejected ones counted; when no command arrives for command_timeout the target
//! becomes the current position (hold, velocity 0). Never throws or allocates after construction.
class ArmSim {
 public:
  //! Simulation starting at monotonic time `start` [us] from config.initial or mid-range.
  //! @throw trocar::ConfigError when config does not validate against arm.
  ArmSim(ArmModel arm, ArmSimConfig config, int64_t start);

  //! Validates and applies a command received at monotonic `now` [us], wall clock `now_wall`
  //! [us]: the arm is first stepped to `now`, then moves toward the command's positions.
  service::Verdict on_command(const joint_command_t& msg, int64_t now, int64_t now_wall);
  //! A second live writer, or a new one, of joint commands (`what` names both): the arm holds where
  //! it is and refuses every command until a monitor verdict names an operator's clear that this
  //! arm received after the fault (the follower rule of service::SafetyLatch).
  void on_writer_fault(const char* what, int64_t now);
  //! A monitor verdict received at `now` [us]: read only while a writer hold is latched (release).
  service::Verdict on_safety(const safety_t& msg, int64_t now);
  //! An operator's safety command received at `now` [us]: a clear is remembered while held.
  service::Verdict on_safety_command(const safety_command_t& msg, int64_t now);
  //! True while a writer fault holds the arm.
  bool writer_held() const { return latch_.latched(); }
  //! The writer-fault latch (released by an operator's clear the monitor accepted).
  const service::SafetyLatch& latch() const { return latch_; }
  //! Reason of the writer hold, "" when none.
  const char* hold_reason() const { return latch_.reason(); }
  //! Integrates the dynamics up to monotonic time `now` [us]; earlier times are ignored.
  void step(int64_t now);
  //! A joint_state_t sized for the arm, names "joint1".."jointN" (set-up time; allocates).
  joint_state_t make_state_message() const;
  //! Fills a message from make_state_message() with the current state and the next seq.
  void fill_state(joint_state_t& msg, int64_t wall_utime);

  //! Joint positions, exact [rad].
  const JointVector& positions() const { return q_; }
  //! Joint positions as the encoders report them (multiples of encoder_resolution) [rad].
  double measured_position(int joint) const { return quantise(q_[joint], config_.encoder_resolution); }
  //! Joint velocities at the last step [rad/s].
  const JointVector& velocities() const { return v_; }
  //! Target the servos move to: quantised, clamped command, or the hold position [rad].
  const JointVector& target() const { return target_; }
  //! Feed-forward velocity of the target, 0 without velocity_feedforward [rad/s].
  const JointVector& feedforward() const { return v_ff_; }
  //! Speed limits in use [rad/s].
  const JointVector& rate_limits() const { return rate_limit_; }
  //! Current motion state.
  ArmMotion motion() const { return motion_; }
  //! Monotonic time the state refers to [us].
  int64_t time() const { return time_; }
  //! seq of the last applied command, -1 before the first.
  int64_t command_seq() const { return command_seq_; }
  //! Commands applied [count].
  int64_t commands_accepted() const { return accepted_; }
  //! Commands rejected for `reason` [count].
  int64_t commands_rejected(service::Reject reason) const {
    return rejected_[static_cast<std::size_t>(reason)];
  }
  //! Commands rejected for any reason [count].
  int64_t commands_rejected() const;
  //! Times the command stream went stale and the arm switched to holding [count].
  int64_t stale_holds() const { return stale_holds_; }
  //! The arm model.
  const ArmModel& arm() const { return arm_; }
  //! The configuration in use.
  const ArmSimConfig& config() const { return config_; }

  //! `q` rounded to the nearest multiple of `quantum` [rad]; q itself when quantum <= 0.
  static double quantise(double q, double quantum);

 private:
  void integrate(double dt);

  ArmModel arm_;
  ArmSimConfig config_;
  int dof_;
  JointVector q_;
  JointVector v_;
  JointVector target_;
  JointVector v_ff_;
  JointVector rate_limit_;
  int64_t time_;
  int64_t timeout_us_;
  int64_t horizon_us_;
  int64_t last_command_time_ = 0;
  bool ramp_active_ = false;  // the target ramps with v_ff_ until last_command_time_ + horizon_us_
  ArmMotion motion_ = ArmMotion::kIdle;
  service::FreshnessGate gate_;
  // Only writer faults latch it (the controller obeys the monitor; the arm obeys who may command it).
  // No watch on the monitor's silence (an hour), no monitor required: the latch is only released.
  service::SafetyLatch latch_{service::MonitorWatchConfig{3'600'000'000, false}};
  service::SafetyCommandGate safety_command_gate_;
  int64_t command_seq_ = -1;
  int64_t command_writer_ = 0;  // auth.writer of the command applied last
  int64_t state_seq_ = 0;
  int64_t accepted_ = 0;
  int64_t stale_holds_ = 0;
  std::array<int64_t, service::kRejectCount> rejected_{};
};

//! ArmSim on LCM: subscribes joint commands, the incision and the simulated hand; publishes joint
//! state and tissue_t every tick and a heartbeat whose state carries the counters ("running;
//! motion=... commands=... rejected=... "); serves the wrist F/T reading through a
//! SimulatedNetFt when config.netft_port != 0.
class ArmSimNode {
 public:
  //! Opens LCM (options.lcm_url), subscribes the command, incision and hand channels, opens the
  //! simulated Net F/T when config.netft_port != 0; time from `clock`.
  //! @throw trocar::Error when the config is invalid or LCM cannot be opened.
  ArmSimNode(ArmModel arm, ArmSimConfig config, const service::ServiceOptions& options,
             const service::Clock& clock);

  //! Steps the simulation to clock.now(), publishes joint state, and a heartbeat when due.
  //! Incoming commands are dispatched by node().handle_*() (run() does it between ticks).
  void tick();
  //! Runs at config.publish_rate until service::stop_requested(); heartbeats "starting" first
  //! and "stopping" last. Returns the process exit code (0).
  int run();
  //! The heartbeat state: "running; motion=<m> commands=<n> command_seq=<s> overruns=<o>
  //! rejected=<total> [<CHANNEL>.<reason>=<n> ...]".
  std::string status() const;

  //! The simulation.
  ArmSim& sim() { return sim_; }
  //! The LCM node (publish, handle, counters).
  service::LcmNode& node() { return node_; }
  //! Fixed-rate loop overruns so far [count].
  int64_t overruns() const { return overruns_; }
  //! The incision wall.
  const TissueModel& tissue() const { return tissue_; }
  //! The wrist F/T sensor model.
  const ForceSensorModel& sensor() const { return sensor_; }
  //! The simulated Net F/T, nullptr when config.netft_port == 0.
  netft::SimulatedNetFt* netft() { return netft_.get(); }

 private:
  const service::Clock& clock_;
  ArmSim sim_;
  service::LcmNode node_;
  service::HeartbeatPublisher heartbeat_;
  joint_state_t state_msg_{};
  Kinematics kinematics_;
  TissueModel tissue_;
  ForceSensorModel sensor_;
  std::unique_ptr<netft::SimulatedNetFt> netft_;
  tissue_t tissue_msg_{};
  arm_model_t arm_model_msg_{};  // announced at start and every service::kArmModelPeriod
  int64_t next_arm_model_ = 0;   // monotonic time of the next announcement [us]
  bool logged_contact_ = false;
  ArmMotion logged_motion_ = ArmMotion::kIdle;
  int64_t overruns_ = 0;
};

}  // namespace trocar
