#pragma once

// `trocar up` and `trocar down`: start the services (and optionally lcm-logger) as detached
// processes recorded in a run dir, and stop them again from another `trocar` process.

#include <iosfwd>
#include <string>
#include <vector>

#include "supervisor.hpp"

namespace trocar {

//! `trocar up` flags.
struct UpOptions {
  std::string lcm_url;                //!< empty = $LCM_DEFAULT_URL or the default; resolved once, passed to all
  std::string channel_prefix;         //!< passed to every service as --channel-prefix
  std::string run_dir = "build/run";  //!< services.json and logs/
  std::string scenario;               //!< scenario YAML: incision, start configuration, steps
  std::string arm;                    //!< arm YAML, empty = the scenario's
  bool planner = true;                //!< start trocar-planner when it is built
  std::string record_dir;             //!< non-empty: lcm-logger records every channel there
  std::string bin_dir;                //!< where the services are, empty = beside `trocar`
  double timeout = 30.0;              //!< each service must say "running" within this of its start [s]
  //! Arm sim, monitor and controller under SCHED_FIFO kUpRealtimePriority when the system allows it.
  bool realtime = true;
};

//! SCHED_FIFO priority `up` asks for the arm sim, the monitor and the controller (as `trocar demo`) [-].
constexpr int kUpRealtimePriority = 20;

//! The services `up` starts for `options`, in start order (lcm-logger first when recording), with
//! their real-time priority (kUpRealtimePriority for the arm sim, monitor and controller when
//! options.realtime, else 0).
//! Notes (e.g. "trocar-planner not built: skipped") are appended to `notes`.
//! @throw trocar::Error when the scenario or arm cannot be loaded, they disagree on the number of
//! joints, or a trocar executable is missing.
std::vector<ServiceSpec> up_services(const UpOptions& options, std::vector<std::string>& notes);

//! Starts the system one service at a time: each heartbeat service is started once the one before
//! it said "running" (the monitor latches a stop when no joint state comes within 0.2 s of its
//! start, so the arm sim must be publishing first). Prints name, PID, log and scheduling of each,
//! and leaves them running. Returns 0 when up; 1 when a service died, timed out or the wait was
//! interrupted (everything started is stopped again).
//! @throw trocar::Error on a setup error (bad flag, scenario, run dir in use, executable missing).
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
