#pragma once

// The decisions of trocar-distance-monitor, apart from LCM: on every joint state the clearance of
// every link (capsule) to the incision ring (torus) and the joint-limit metric (clearance_t); the
// safety verdict (OK / WARN / latched STOP with cause and reason, safety_t) from the clearance,
// the joint limits, stale inputs, a lost or duplicated controller and an incision that moved
// more than it may (while the tool is inserted, also more than max_incision_drift from where it
// went in). The stop latch is service::SafetyLatch in its authority role: a STOP is released only
// by an operator's REQUEST_CLEAR received while no stop condition holds and after the monitor
// has measured a fresh joint state against a ring itself, and every safety_t names the clear
// accepted last so that the followers (controller, bridge) release.
//
// Files: monitor_core.cpp (inputs, latch, verdict), monitor_evaluation.cpp (clearance, joint
// limits, insertion), monitor_incision.cpp (incisions and the clear that confirms one).
//
// Pure: decoded messages go in with the monotonic receive time and the receiver's wall clock
// (for message ages and utime stamps); what to publish and what to log comes out. No LCM, no
// logging, no clock; no allocation per message after construction.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>

#include "trocar/arm_model.hpp"
#include "trocar/clearance.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/incision_guard.hpp"
#include "trocar/service/peer_watch.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Name distance_monitor uses in logs, heartbeats and safety_t.source.
inline constexpr const char* kDistanceMonitorService = "distance_monitor";

//! Thresholds, timeouts and channels of the monitor, in SI units.
struct DistanceMonitorConfig {
  double clearance_stop = 0.002;       //!< clearance below this latches a STOP [m]
  double clearance_warn = 0.005;       //!< clearance below this is a WARN [m]
  double joint_limit_tolerance = 0.0;  //!< a joint beyond a limit by more than this is a STOP [rad]
  double stale_timeout = 0.2;          //!< joint state older than this latches a STOP [s]
  //! Once joint commands were seen, silence this long latches a STOP (controller lost) [s].
  double command_stale_timeout = 0.2;
  //! Service whose heartbeat is watched (service::PeerWatch): once seen, none alive = controller
  //! lost, two alive = two writers of joint commands; both STOP.
  std::string controller_service = "rcm_controller";
  double safety_rate = 20.0;  //!< safety_t publish rate (also on every change) [Hz]
  double loop_rate = 100.0;   //!< rate of the timeout checks [Hz]
  //! Bounds on incision_t: announced velocities, the centre's motion over receive time and, while
  //! the tool is inserted, its distance from the centre where the tool went in (max_drift; also
  //! the farthest a clear may confirm a rejected incision). The defaults equal the controller's.
  service::IncisionLimits incision_limits;
  //! The tool is inserted while its tip is past the incision centre by more than this along the
  //! tool axis, with the axis inside the ring [m].
  double insertion_tolerance = 1e-3;
  //! Replay of a recording (lcm-logplayer): message utimes are the recording's, so their age is not
  //! checked (order still is); stale inputs are judged by arrival time as always. Analysis only.
  bool replay = false;
  //! Incision ring until an incision_t arrives; empty = none (no clearance until a message).
  std::optional<IncisionSpec> incision;
  std::string state_channel = channel::kJointState;              //!< joint_state_t input
  std::string command_channel = channel::kJointCommand;          //!< joint_command_t input
  std::string incision_channel = channel::kIncision;             //!< incision_t input
  std::string safety_command_channel = channel::kSafetyCommand;  //!< safety_command_t input
  std::string heartbeat_channel = channel::kHeartbeat;           //!< heartbeat_t in and out
  std::string clearance_channel = channel::kClearance;           //!< clearance_t output
  std::string safety_channel = channel::kSafety;                 //!< safety_t output

  //! Checks every value against a range where supervision still works (clearance_stop >= 0,
  //! timeouts <= 1 s, rates fast enough for the followers' watch, incision limits, ring valid,
  //! channels set).
  //! @throw trocar::ConfigError naming the field, the value and what was expected.
  void validate() const;
};

//! What a MonitorEvent reports; the node turns each into one log line.
enum class MonitorEventKind : int8_t {
  kLatched,              //!< a STOP latched (cause, text = reason)
  kReleased,             //!< an operator's clear released the latch (text = the released reason)
  kAlsoStop,             //!< another stop condition while already latched (the first cause stays)
  kWarn,                 //!< the verdict became WARN (text = reason)
  kOk,                   //!< the verdict became OK
  kOperatorStop,         //!< an operator's REQUEST_STOP (text = who: reason)
  kClearRefused,         //!< a REQUEST_CLEAR refused: a stop condition holds (text = it)
  kClearAccepted,        //!< a REQUEST_CLEAR accepted with nothing latched (named in safety_t)
  kIncisionFirst,        //!< the first ring (text = centre and radius)
  kIncisionRejected,     //!< an incision moved more than the limits allow (text = by how much)
  kIncisionConfirmed,    //!< an operator's clear moved the ring to the newest rejected incision
  kToolInserted,         //!< the tool went in: the incision's drift is bounded from here (text = where)
  kToolWithdrawn,        //!< the tool is out: the drift bound is released
  kControllerRestarted,  //!< the controller's heartbeat came from a new pid
  kControllerDuplicate,  //!< two controllers alive under one name
  kWriterFault,          //!< two live writers, or a new writer, on a one-writer input channel
};

//! One thing worth a log line, with its text.
struct MonitorEvent {
  static constexpr std::size_t kTextSize = 240;  //!< longest text kept, NUL included [bytes]
  MonitorEventKind kind = MonitorEventKind::kOk;
  int8_t cause = safety_t::CAUSE_NONE;  //!< safety_t.CAUSE_* it concerns, if any
  std::array<char, kTextSize> text{};   //!< NUL-terminated detail
  //! The detail ("" when none).
  const char* what() const { return text.data(); }
};

//! What one call of the core asks the node to do.
struct MonitorOutput {
  service::Verdict verdict;  //!< the input's verdict, for its channel counters (accept for ticks)
  bool clearance = false;    //!< publish MonitorCore::clearance() (new)
  bool safety = false;       //!< publish MonitorCore::safety() (changed or due; utime and seq set)
};

//! The monitor's decisions. Each input is validated (content, order and age by the receiver's
//! wall clock `now_wall` [us]) and applied at monotonic receive time `now` [us].
class MonitorCore {
 public:
  //! Most events kept between two clear_events() [count]; later ones are counted as dropped.
  static constexpr std::size_t kMaxEvents = 16;
  //! Clearance reported for a link that has no capsule (zero length): far, but finite [m].
  static constexpr double kNoCapsuleClearance = 1e9;

  //! A monitor started at monotonic `now` [us]: the joint state is stale if none arrives within
  //! stale_timeout. The first update() publishes the first verdict.
  //! @throw trocar::ConfigError when the config or the arm is invalid.
  MonitorCore(ArmModel arm, DistanceMonitorConfig config, int64_t now);

  //! A joint state: clearance_t (when a ring is known) and the verdict it implies.
  MonitorOutput on_joint_state(const joint_state_t& msg, int64_t now, int64_t now_wall);
  //! A joint command: evidence that the controller is alive (its content is the arm's business).
  MonitorOutput on_joint_command(const joint_command_t& msg, int64_t now, int64_t now_wall);
  //! An incision: checked by service::IncisionGuard (shape, velocities, the centre's motion for
  //! the receive time elapsed). A well-formed, fresh incision that moved too far is rejected, the
  //! ring in use is kept, and a STOP (CAUSE_INCISION) holds until an incision within the bounds is
  //! accepted again or an operator's clear confirms the newest rejected one (on_safety_command).
  MonitorOutput on_incision(const incision_t& msg, int64_t now, int64_t now_wall);
  //! An operator's command, admitted by service::SafetyCommandGate (a stop by its age only, a
  //! clear within the age limit and applied once); REQUEST_STOP latches; REQUEST_CLEAR is accepted when no stop condition holds (latched or not) and a
  //! fresh joint state was measured against a ring; it is then named in every later safety_t.
  //! When a rejected incision is the only stop condition and lies within max_incision_drift of
  //! the ring in use (and of where the tool went in, while inserted), the clear first confirms
  //! it: the ring moves there and the last joint state is measured against it.
  MonitorOutput on_safety_command(const safety_command_t& msg, int64_t now, int64_t now_wall);
  //! A heartbeat; only config.controller_service's count (liveness, restart, duplicates).
  MonitorOutput on_heartbeat(const heartbeat_t& msg, int64_t now, int64_t now_wall);
  //! Time passes: timeouts, and safety_t when its period is due.
  MonitorOutput update(int64_t now, int64_t now_wall);
  //! A second live writer, or a new one, on an input channel (`what` names channel and writers): a
  //! latched stop (CAUSE_WRITER); while two writers were live within the last second, clears are
  //! refused.
  MonitorOutput on_writer_fault(const char* what, bool second_live, int64_t now, int64_t now_wall);
  //! This monitor's writer id on the bus (its LcmNode's): a clear must name it.
  void set_writer(int64_t writer) { latch_.set_writer(writer); }

  //! The verdict as last published (or about to be).
  const safety_t& safety() const { return safety_; }
  //! The last clearance computed.
  const clearance_t& clearance() const { return clearance_msg_; }
  //! The latch (cause, reason, accepted clear, clears refused).
  const service::SafetyLatch& latch() const { return latch_; }
  //! The ring in use, if any.
  const std::optional<Ring>& ring() const { return ring_; }
  //! Joint states evaluated [count].
  int64_t states_evaluated() const { return states_; }
  //! REQUEST_CLEAR refused because a stop condition held [count].
  int64_t clears_refused() const { return latch_.clears_refused(); }
  //! Incisions rejected for their motion or announced velocity (IncisionGuard) [count].
  int64_t incisions_bounded() const { return incisions_bounded_; }
  //! True while the tool is inserted (the incision's drift is bounded from where it went in).
  bool tool_inserted() const { return anchored_; }
  //! What happened since the last clear_events(), oldest first.
  std::span<const MonitorEvent> events() const { return {events_.data(), event_count_}; }
  //! Forgets the events (the node calls it after logging them).
  void clear_events() { event_count_ = 0; }
  //! Events lost because more than kMaxEvents came between two clear_events() [count].
  int64_t events_dropped() const { return events_dropped_; }
  //! The configuration in use.
  const DistanceMonitorConfig& config() const { return config_; }
  //! The arm model.
  const ArmModel& arm() const { return arm_; }

 private:
  //! What holds right now, before latching.
  struct Condition {
    int8_t state = safety_t::STATE_OK;
    int8_t cause = safety_t::CAUSE_NONE;
    std::array<char, service::SafetyLatch::kReasonSize> reason{};
    void set(int8_t new_state, int8_t new_cause, const char* format, ...) __attribute__((format(printf, 4, 5)));
  };

  bool evaluate(const joint_state_t& msg);
  bool evaluate_pose();
  //! Anchors the incision guard when the tool goes in, releases it when the tool is out.
  void track_insertion();
  //! Age (both), future, seq and once (clears) of an operator's command at wall time `now_wall`.
  //! Judges an operator's clear and applies what the latch decides.
  void apply_clear(const safety_command_t& msg, int64_t now, MonitorOutput& out);
  //! True (with the reason in `why`) when a clear at `now` must be refused; may confirm the
  //! newest rejected incision first (`reevaluated`: the pose was measured against it).
  bool clear_refused(const safety_command_t& msg, int64_t now, Condition& why, bool& reevaluated);
  //! Moves the ring to the newest rejected incision when it lies within max_drift; else false
  //! with the reason in `why`.
  bool confirm_pending(const safety_command_t& msg, int64_t now, Condition& why);
  Condition current_condition(int64_t now, bool with_incision = true) const;
  bool controller_condition(int64_t now, Condition& out) const;
  //! Latches what the current condition requires and marks safety_t for publishing in `out`.
  void publish(MonitorOutput& out, int64_t now, int64_t now_wall, bool force);
  void note_latched(int64_t now_wall);
  void event(MonitorEventKind kind, int8_t cause, const char* format, ...) __attribute__((format(printf, 4, 5)));

  ArmModel arm_;
  DistanceMonitorConfig config_;
  Kinematics kin_;
  std::optional<Ring> ring_;
  service::SafetyLatch latch_;
  service::IncisionGuard incision_guard_;
  service::PeerWatch peers_;

  service::FreshnessGate state_gate_;
  service::FreshnessGate command_gate_;
  service::FreshnessGate incision_gate_;
  service::SafetyCommandGate safety_command_gate_;  // no order across writers; a clear applied once
  service::FreshnessGate controller_hb_gate_;

  Condition state_condition_;    // conditions that depend on the last joint state
  bool pose_evaluated_ = false;  // the last joint state was measured against a ring
  bool anchored_ = false;        // the tool is inserted: incision_guard_ bounds the drift from anchor_
  Eigen::Vector3d anchor_ = Eigen::Vector3d::Zero();  // ring centre when the tool went in [m]
  // The newest well-formed incision moved more than allowed: the ring in use may be wrong.
  bool incision_refused_ = false;
  Condition incision_condition_;
  Ring pending_ring_;  // the newest rejected incision, which an operator's clear confirms
  int64_t pending_writer_ = 0;
  int64_t writer_conflict_time_ = -1;  // monotonic time two live writers were last seen [us]
  int64_t pending_seq_ = 0;
  int8_t last_cause_ = safety_t::CAUSE_NONE;  // cause of the last condition (for kAlsoStop)
  int64_t start_time_ = 0;
  int64_t last_state_time_ = -1;    // monotonic receive time of the last accepted state [us]
  int64_t last_command_time_ = -1;  // monotonic receive time of the last accepted command [us]
  bool controller_seen_ = false;    // a heartbeat of config_.controller_service was accepted
  int64_t stale_us_;
  int64_t command_stale_us_;
  int64_t states_ = 0;
  int64_t incisions_bounded_ = 0;

  safety_t safety_{};
  int64_t stop_wall_utime_ = 0;  // wall time of latch_.latched_at(), for safety_t.latched_utime [us]
  int64_t safety_seq_ = 0;
  int64_t last_safety_publish_ = 0;
  bool safety_published_ = false;
  int64_t safety_period_us_;
  clearance_t clearance_msg_{};
  int64_t clearance_seq_ = 0;
  JointVector q_;
  JointVector terms_;
  ArmFrames frames_{};
  ArmCapsules capsules_{};
  ArmClearance arm_clearance_{};

  std::array<MonitorEvent, kMaxEvents> events_{};
  std::size_t event_count_ = 0;
  int64_t events_dropped_ = 0;
};

}  // namespace trocar
