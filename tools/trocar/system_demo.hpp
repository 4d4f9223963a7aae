#pragma once

// `trocar demo`: the report's experiment on the real system. Starts lcm-logger and every service
// as its own process on one LCM URL, lets trocar-planner run the scenario, measures it with a
// ScenarioObserver, prints the table, writes summary.json and stops everything again.

#include <iosfwd>
#include <string>

namespace trocar {

//! What `trocar demo` runs, on what and where it writes.
struct SystemDemoOptions {
  std::string scenario;             //!< scenario YAML (config/scenarios/*.yaml)
  std::string arm_override;         //!< arm YAML replacing the scenario's, empty = the scenario's
  std::string out_dir = "build/demo";  //!< summary.json, the recording and run/ (service logs) go here
  std::string lcm_url;              //!< empty = $LCM_DEFAULT_URL or the default (this host only)
  //! "sim": trocar-arm-sim stands in for the arm; "firmware-sim": trocar-bridge driving the real
  //! firmware ELF in simavr (trocar-firmware-sim) over a pseudo-terminal.
  std::string arm_backend = "sim";
  std::string firmware_elf;         //!< firmware-sim: the ELF, empty = the build's Uno ELF beside bin/
  std::string calibration;          //!< firmware-sim: servo calibration YAML (config/calibration/)
  std::string bin_dir;              //!< where the service executables are, empty = beside `trocar`
  double timeout = 0.0;             //!< give up after this long, <= 0 = from the scenario's length [s]
  bool record = true;               //!< record every channel with lcm-logger
  bool plots = true;                //!< plot the recording at the end (trocar log plot into <out>/plots)
  std::string record_dir;           //!< directory of the recording, empty = out_dir
  bool realtime = true;             //!< arm sim, monitor and controller under SCHED_FIFO when allowed
  bool kinematic = false;           //!< run the in-process kinematic experiment instead (no processes)
};

//! Runs the demo; prints progress and the table on `out`. Returns 0 when the scenario finished
//! (DONE), 1 when it failed, was aborted or timed out, 2 on a setup error.
//! @throw trocar::Error when the scenario, arm or executables cannot be used.
int run_system_demo(const SystemDemoOptions& options, std::ostream& out);

}  // namespace trocar
