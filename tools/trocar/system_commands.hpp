#pragma once

// `trocar up` and `trocar down`: start the services (and optionally lcm-logger) as detached
// processes recorded in a run dir, and stop them again from another `trocar` process.

#include <iosfwd>
#include <string>
#include <vector>

#include "trocar/launch/system.hpp"

namespace trocar {

//! `trocar up` flags.
struct UpOptions {
  //! What to start (scenario, arm, backend, bin dir, URL, prefix, planner, priorities); up sets
  //! its run_dir and recording.
  launch::SystemConfig system;
  std::string run_dir = "build/run";  //!< services.json (with the bus) and logs/
  std::string record_dir;             //!< non-empty: lcm-logger records every channel there
  double timeout = 30.0;              //!< each service must be ready within this of its start [s]
};

//! The system `up` starts for `options` (launch::describe_system), in start order: lcm-logger
//! first when recording (into `record_dir`/trocar-YYYYmmdd-HHMMSS.lcm), the arm backend, monitor,
//! controller, planner (skipped with a note when not built).
//! @throw trocar::Error when the scenario or arm cannot be loaded, they disagree on the number of
//! joints, or an executable is missing.
launch::SystemDescription up_system(const UpOptions& options);

//! Refuses a bus on which another system's services send heartbeats (naming each service and
//! pid), then starts the system one service at a time, each once the one before it is ready
//! (the monitor latches a stop when no joint state comes within 0.2 s of its start, so the arm
//! must be publishing first). Prints name, PID, log and scheduling of each, records the bus in
//! the run dir and leaves them running. Returns 0 when up; 1 when a service died, timed out,
//! another system appeared or the wait was interrupted (everything started is stopped again).
//! @throw trocar::Error on a setup error (bad flag, scenario, run dir in use, executable
//! missing, another system on the bus).
int run_up(const UpOptions& options, std::ostream& out);

//! `trocar down` flags.
struct DownOptions {
  std::string run_dir = "build/run";  //!< where `trocar up` recorded the services
  double timeout = 5.0;               //!< time between SIGTERM and SIGKILL, per service [s]
};

//! Stops the services recorded in the run dir (reverse start order) and prints how each ended;
//! 0 when all are gone (or none was recorded), 1 otherwise.
//! @throw trocar::Error when the timeout is invalid or services.json cannot be parsed.
int run_down(const DownOptions& options, std::ostream& out);

}  // namespace trocar
