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
  double timeout = 30.0;              //!< every service must say "running" within this [s]
};

//! The services `up` starts for `options`, in start order (lcm-logger first when recording).
//! Notes (e.g. "trocar-planner not built: skipped") are appended to `notes`.
//! @throw trocar::Error when the scenario or arm cannot be loaded, they disagree on the number of
//! joints, or a trocar executable is missing.
std::vector<ServiceSpec> up_services(const UpOptions& options, std::vector<std::string>& notes);

//! Starts the system, prints name, PID and log of each service, waits for every heartbeat
//! service to say "running" and leaves them running. Returns 0 when up; 1 when a service died,
//! timed out or the wait was interrupted (everything started is stopped again).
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
