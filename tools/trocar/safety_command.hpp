#pragma once

// `trocar safety clear|stop`: send a safety_command_t and report what every participant of the
// stop latch did with it: the distance monitor (safety_t), and the controller (rcm_status_t) and
// the bridge (bridge_status_t) when they are alive.

#include <iosfwd>
#include <string>

namespace trocar {

//! `trocar safety` flags.
struct SafetyCommandOptions {
  std::string lcm_url;         //!< empty = the run dir's recorded URL, else $LCM_DEFAULT_URL or the default
  std::string channel_prefix;  //!< prefix of every channel name, empty = the run dir's recorded one
  std::string run_dir;         //!< `trocar up`'s run dir whose bus to use, empty = none
  std::string session;         //!< the global --session; empty = the run dir's, else $TROCAR_BUS_SESSION
  bool stop = false;           //!< true: REQUEST_STOP (latch an operator stop), false: REQUEST_CLEAR
  std::string who;             //!< requester, empty = "trocar-cli:<$USER>"
  std::string reason;          //!< free text logged by the monitor
  double timeout = 3.0;        //!< how long to wait for every participant [s]
};

//! Interval between two REQUEST_STOPs while a participant has not shown its stop latched [s].
inline constexpr double kStopRepeatPeriod = 0.2;
//! A participant counts as present when its heartbeat is alive or its status came within this [s].
inline constexpr double kParticipantStatusAge = 0.5;
//! Listening this long hears every service's heartbeat at least once (2 Hz by default) [s].
inline constexpr double kDiscoverParticipants = 0.6;

//! stop: publishes REQUEST_STOP at once and again every kStopRepeatPeriod until the monitor's
//! safety_t says latched and, when they are present, the controller's rcm_status_t and the
//! bridge's bridge_status_t say stop_latched (each in a message received after the first
//! request). clear: publishes one REQUEST_CLEAR and waits until the monitor's safety_t names it
//! (clear_utime, clear_seq) and the present controller and bridge report their latch released.
//! Prints what each participant did; returns 0 on success, 1 when a participant did not latch
//! or release within the timeout (naming it and its pid), the clear was refused, or no monitor
//! answered.
//! @throw trocar::Error on a bad flag value, an unusable LCM URL or an unreadable run dir.
int run_safety_command(const SafetyCommandOptions& options, std::ostream& out);

}  // namespace trocar
