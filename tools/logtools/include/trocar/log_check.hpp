#pragma once

// `trocar log check`: verifies, from an lcm-logger recording alone (plus the arm model and the bus
// key), the invariants that make the system safe, and names the first event that breaks one:
//   (a) latched_still    no arm motion, and no moving joint command applied, while a stop is latched;
//   (b) clear_before_motion  after a stop, no motion before the monitor releases it naming an
//                        operator's REQUEST_CLEAR that is in the recording and was sent after the stop;
//   (c) limits           joint speeds, steps and positions (measured and commanded) within the arm's;
//   (d) authorised_writer  every command the arm applied is in the recording with a valid MAC, from
//                        the one authorised writer of the joint-command channel;
//   (e) rcm_bound        in RCM, ‖x_c‖ recomputed from the joint states, the arm model and the
//                        incision stays within its bound, or a stop follows within the allowed time.
// The checker sees the bus as the services do: a message whose MAC fails (a rogue's), a replayed
// or old counter, and a second live writer on a one-writer channel are counted and ignored
// (service::ChannelAuth on the logger's receive time). Times are the logger's receive times.
// docs/logs.md ("trocar log check") states the rules, the defaults and why they are what they are.

#include <array>
#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "trocar/arm_model.hpp"
#include "trocar/log_info.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/service/bus_auth.hpp"

namespace trocar::log {

//! The invariants, in report order.
enum class Invariant : int8_t {
  kLatchedStill = 0,       //!< (a) no motion while a stop is latched
  kClearBeforeMotion = 1,  //!< (b) no motion after a stop before an accepted operator clear
  kLimits = 2,             //!< (c) joint speeds, steps and positions within the model's limits
  kAuthorisedWriter = 3,   //!< (d) every applied command from the authorised writer, valid MAC
  kRcmBound = 4,           //!< (e) in RCM, ‖x_c‖ within its bound or a stop in time
};
//! Number of invariants.
inline constexpr int kNumInvariants = 5;
//! "latched_still", "clear_before_motion", "limits", "authorised_writer", "rcm_bound".
const char* to_string(Invariant invariant);
//! "a".."e".
char letter(Invariant invariant);

//! Bounds and tolerances of the check, SI units. Defaults: docs/logs.md says where each comes from.
struct CheckConfig {
  //! After a latch is set the arm may still move this long (the stop reaction: bus latency, one
  //! control period, the servo lag settling, a bridge ramp to its hold) [s].
  double stop_grace = 0.25;
  //! While latched (after stop_grace) no joint may move further than this from where it was at
  //! the end of the grace: less than one servo pulse step (0.18 deg), so that a commanded pulse
  //! change shows [rad].
  double motion_tolerance = 0.1 * 3.14159265358979323846 / 180.0;
  //! A joint command applied while latched must be HOLD with positions no further than this from
  //! the held ones, or between them and the measured arm (the controller's re-sync) [rad].
  double command_tolerance = 1e-6;
  //! Commanded speeds, and measured steps, may exceed the model's max_velocity by this fraction
  //! (the controller accepts plans 1 % over) [-].
  double speed_tolerance = 0.05;
  //! joint_state_t.velocities may exceed max_velocity by this fraction: the bridge derives them
  //! from 1 us pulse steps (0.18 deg) over a 20 ms status period and a 1 ms clock, 15 % + 5 % of
  //! 60 deg/s [-].
  double velocity_tolerance = 0.25;
  //! Extra time allowed in a step |Δq| <= max_velocity x (1 + speed_tolerance) x (Δt + this), with
  //! Δt the logger's receive-time difference (it bunches datagrams) [s].
  double step_jitter = 0.02;
  //! Measured joint positions may be this far beyond a limit: half a servo pulse step (0.09 deg)
  //! of rounding, with margin [rad].
  double limit_tolerance = 0.2 * 3.14159265358979323846 / 180.0;
  //! Commanded positions may be this far beyond a limit (the controller clamps to them) [rad].
  double command_limit_tolerance = 1e-6;
  //! In RCM, ‖x_c‖ above this ... (rcm_controller's max_rcm_error) [m].
  double max_rcm_error = 3e-3;
  //! ... for longer than this must be followed by a stop (rcm_controller's rcm_error_timeout) ... [s]
  double rcm_error_timeout = 0.1;
  //! ... plus this much for the stop to reach the recording (rcm_status_t at 50 Hz, bus latency) [s].
  double rcm_stop_allowance = 0.1;
  //! A monitor that wrote verdicts and then none for this long is lost: a stop
  //! (the followers' safety_timeout, 0.5 s, plus stop_grace) [s]; 0 = not checked.
  double monitor_timeout = 0.75;
  //! Writers silent this long on a one-writer channel may be replaced (service::ChannelAuth) [s].
  double live_window = 1.0;
  //! Channel names: the default ones with this prefix (the services' --channel-prefix).
  std::string channel_prefix;
  //! safety_t.source of the verdicts obeyed (the followers' safety_source).
  std::string safety_source = "distance_monitor";
  //! Violations kept in the report (all are counted) [-].
  std::size_t max_violations = 50;
  //! Damaged regions inside the file do not make the recording uncheckable (what is readable is
  //! checked); a last event cut by the end of the file never does.
  bool allow_damage = false;

  //! @throw trocar::ConfigError naming the field, the value and what was expected.
  void validate() const;
};

//! One event that breaks an invariant.
struct Violation {
  Invariant invariant = Invariant::kLatchedStill;  //!< which one
  int64_t event = -1;                              //!< index of the event in the recording (LogEvent::index) [-]
  double time_s = 0.0;                             //!< its receive time since the recording's first event [s]
  int64_t utime = 0;                               //!< its receive time (lcm-logger) [us since the epoch]
  std::string channel;                             //!< its channel
  int64_t writer = 0;                              //!< its auth.writer
  std::string what;                                //!< what broke, with the value and the bound
  double value = 0.0;                              //!< the offending value (SI units)
  double bound = 0.0;                              //!< the bound it broke (SI units)
  int64_t related_event = -1;  //!< the other event it concerns (the applied command, the stop), -1 none
  //! "event 1234 (t=12.345 s, TROCAR_JOINT_STATE, writer 3f2a..): (a) latched_still: ...".
  std::string describe() const;
};

//! How often one invariant was checked and broken.
struct InvariantCount {
  int64_t checked = 0;     //!< samples it was checked on [count]
  int64_t violations = 0;  //!< samples that broke it [count]
};

//! One latched stop as the checker saw it.
struct LatchRecord {
  int64_t event = -1;           //!< event that set it [-]
  double time_s = 0.0;          //!< its time since the first event [s]
  std::string cause;            //!< what set it ("monitor stop (clearance): ...", "operator stop", ...)
  int64_t release_event = -1;   //!< the verdict that released it, -1 = still latched at the end [-]
  double release_time_s = 0.0;  //!< [s]
  int64_t clear_event = -1;     //!< the operator's REQUEST_CLEAR it named [-]
  //! How the arm stopped: largest distance of a joint during the grace from where it stood at the
  //! grace's end [rad], and the last time after the latch it was further than a tenth of
  //! motion_tolerance from there [s] (-1: no joint state in the grace).
  double stop_motion = 0.0;
  double settle_s = -1.0;
};

//! What the check found.
struct CheckReport {
  std::string path;             //!< the recording
  std::string arm;              //!< arm model name
  std::string arm_path;         //!< where the arm model came from
  std::string arm_source;       //!< how it was chosen ("--arm", "summary.json beside the recording")
  std::string key_fingerprint;  //!< service::BusKey::fingerprint() of the key used
  int64_t events = 0;           //!< intact events read [count]
  int64_t events_checked = 0;   //!< trocar messages that passed the bus checks and were used [count]
  int64_t unknown_type = 0;     //!< events of no trocar type [count]
  int64_t decode_errors = 0;    //!< valid-MAC messages that did not decode [count]
  //! Messages ignored by the bus rules, by service::Reject name (unsigned, bad_mac, replayed,
  //! second_writer) [count].
  int64_t rejected_unsigned = 0, rejected_bad_mac = 0, rejected_replayed = 0, rejected_second_writer = 0;
  int64_t writer_changes = 0;        //!< one-writer channels whose writer was replaced (restarts) [count]
  int64_t joint_states = 0;          //!< accepted joint states [count]
  int64_t commands = 0;              //!< accepted joint commands [count]
  int64_t applied = 0;               //!< command applications seen in the joint states [count]
  int64_t applied_unrecorded = 0;    //!< applied commands of the authorised writer the logger missed [count]
  int64_t rcm_samples = 0;           //!< joint states in RCM with ‖x_c‖ recomputed [count]
  int64_t rcm_without_incision = 0;  //!< joint states in RCM before any incision_t [count]
  double max_rcm_error = 0.0;        //!< largest recomputed ‖x_c‖ in RCM [m]
  double max_latched_motion = 0.0;   //!< largest joint motion while latched after the grace [rad]
  //! Joint-state silences longer than stop_grace while latched: the arm is judged again from
  //! where it reappears (what it did unseen is not in the recording) [count].
  int64_t latched_gaps = 0;
  //! Monitor releases naming a clear that is not in the recording, after the logger missed
  //! messages since the stop (a writer's counter jumped): the clear may be in that hole, so the
  //! release is taken, and counted here as not verified [count].
  int64_t releases_unverified = 0;
  double max_speed_ratio = 0.0;  //!< largest |speed| / max_velocity, measured or commanded [-]
  int64_t damage_count = 0;      //!< damaged regions skipped [count]
  double duration_s = 0.0;       //!< first to last event [s]
  double seconds = 0.0;          //!< time the check took [s]
  std::array<InvariantCount, kNumInvariants> invariants{};  //!< per invariant
  std::vector<LatchRecord> latches;                         //!< every latch, in order (at most 1000 kept)
  int64_t latch_count = 0;                                  //!< latches set [count]
  std::vector<Violation> violations;                        //!< the first CheckConfig::max_violations, in event order
  int64_t violation_count = 0;                              //!< all of them [count]
  std::vector<LogDamage> damage;                            //!< damaged regions (first ones)
  bool truncated_end = false;  //!< the only damage is a last event cut by the end of the file
  //! The first input the arm model cannot describe (a joint count that differs), "" when none.
  std::string input_error;
  CheckConfig config;  //!< the bounds used

  //! True when no invariant was broken.
  bool ok() const { return violation_count == 0; }
  //! The first violation, nullptr when none.
  const Violation* first() const { return violations.empty() ? nullptr : &violations.front(); }
};

//! The checker as a streaming core: events in, in recording order; the report out. No I/O.
class LogChecker {
 public:
  //! @throw trocar::ConfigError when the config or the arm model is invalid.
  LogChecker(const ArmModel& arm, const service::BusKey& key, CheckConfig config);
  ~LogChecker();
  LogChecker(const LogChecker&) = delete;
  LogChecker& operator=(const LogChecker&) = delete;

  //! Checks one event (a view valid only during the call).
  void on_event(const LogEvent& event);
  //! Ends the check (open conditions at the end of the recording are judged) and returns the report.
  CheckReport finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

//! Checks the recording at `path`; damage is skipped and reported. Fills path, arm, key fields
//! and damage of the report. @throw trocar::Error when the file cannot be read.
CheckReport check_log(const std::string& path, const ArmModel& arm, const service::BusKey& key,
                      const CheckConfig& config, const ProgressFn& progress = {});

//! Which arm model to check a recording with.
struct ArmChoice {
  std::string path;    //!< the arm YAML
  std::string source;  //!< "--arm", or "summary.json beside the recording (arm_path)"
};

//! `arm_flag` when given; else the arm_path (relative ones: to the summary's directory, then the
//! working directory) named by summary.json in the recording's directory.
//! @throw trocar::ConfigError naming the files and fields looked at when there is none.
ArmChoice choose_arm(const std::string& recording, const std::string& arm_flag);

//! Why a recording cannot be checked, "" when it can: no intact event, no message passing the MAC
//! (wrong key), joint states or commands of another size than the arm, no joint state, or damage
//! inside the file (unless CheckConfig::allow_damage).
std::string cannot_check_reason(const CheckReport& report);

//! "pass", "violation" or "cannot_check". A violation in the readable part of a damaged recording
//! is a violation; with any other reason not to check, violations mean nothing: cannot_check.
const char* check_verdict(const CheckReport& report);

//! The exit code of `trocar log check`: 0 pass, 1 violation, 2 cannot check.
int check_exit_code(const CheckReport& report);

//! The human-readable report (what `trocar log check` prints).
void print_check(const CheckReport& report, std::ostream& out);

//! The report as JSON (`trocar log check --json`); `brief` leaves out the lists (violations after
//! the first, latches, damage) and the config, for a summary.
std::string check_json(const CheckReport& report, bool brief = false);

}  // namespace trocar::log
