#pragma once

// `trocar demo`: the report's experiment on the real system. Starts lcm-logger and every service
// (launch::describe_system, the same description as `trocar up`) as its own process on a bus of
// its own, lets trocar-planner run the scenario, measures it with a ScenarioObserver, prints the
// table, writes summary.json and stops everything again.

#include <iosfwd>
#include <string>

#include "trocar/launch/system.hpp"

namespace trocar {

//! What `trocar demo` runs, on what and where it writes.
struct SystemDemoOptions {
  //! What to start: scenario, arm (empty = the scenario's), backend (sim: trocar-arm-sim;
  //! firmware-sim: trocar-bridge driving the real firmware ELF in simavr over a pseudo-terminal),
  //! bin dir, priorities. lcm_url empty = a bus of its own (launch::free_lcm_url(): a free port,
  //! this host only), so the demo never joins a system that already runs; else this URL (refused
  //! when another system is on it). The demo sets run dir, recording and planner flags.
  launch::SystemConfig system;
  std::string out_dir = "build/demo";  //!< summary.json, the recording and run/ (service logs) go here
  double timeout = 0.0;             //!< give up after this long, <= 0 = from the scenario's length [s]
  bool record = true;               //!< record every channel with lcm-logger
  bool plots = true;                //!< plot the recording at the end (trocar log plot into <out>/plots)
  std::string record_dir;           //!< directory of the recording, empty = out_dir
  bool kinematic = false;           //!< run the in-process kinematic experiment instead (no processes)
  bool view = false;                //!< serve the live view (trocar view) during the run, write <out>/run.html
  int view_port = 8765;             //!< the live view's port on 127.0.0.1, 0 = any free one
};

//! Runs the demo; prints progress and the table on `out`. Returns 0 when the scenario finished
//! (DONE), 1 when it failed, was aborted or timed out, 2 on a setup error.
//! @throw trocar::Error when the scenario, arm or executables cannot be used.
int run_system_demo(const SystemDemoOptions& options, std::ostream& out);

}  // namespace trocar
