#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "trocar/run_summary.hpp"

namespace trocar {

//! What `trocar demo` runs and where it writes.
struct ExperimentOptions {
  std::string scenario;      //!< scenario YAML (config/scenarios/*.yaml)
  std::string arm_override;  //!< arm YAML replacing the scenario's arm; empty = the scenario's
  std::string out_dir = "build/demo";  //!< summary.json is written here
  double control_rate = 1000.0;        //!< rate of the simulated RCM loop [Hz]
  double safety_clearance = 0.0;       //!< a run stops when the clearance falls below this [m]
};

//! Figures of the approach from the start configuration to the incision.
struct ApproachSummary {
  bool reachable = false;          //!< the approach pose was found within tolerance and limits
  double position_error = 0.0;     //!< tool tip to ring centre at the approach pose [m]
  double rotation_error = 0.0;     //!< tool axis to ring axis angle at the approach pose [rad]
  double min_clearance = 0.0;      //!< smallest clearance along the whole approach path [m]
  double duration = 0.0;           //!< duration of the timed approach plan [s]
  int points = 0;                  //!< points of the timed approach plan [-]
  std::string route;               //!< "direct" or the via points the path takes
  std::string failure;             //!< why the approach failed, empty when reachable
  std::vector<double> q;           //!< approach pose [rad]
};

//! Everything `trocar demo --kinematic` reports.
struct ExperimentSummary {
  ApproachSummary approach;  //!< the approach plan
  //! summary.json: the approach as a step (figures over its plan points), then one `move` step per
  //! scenario run, each from the approach pose.
  DemoSummary demo;
};

//! Runs the scenario's approach and v_u runs on the kinematic arm model (no LCM, no servo model).
//! @throw Error when the scenario or arm files cannot be used.
ExperimentSummary run_experiment(const ExperimentOptions& options);

//! Runs the experiment, prints a table on `out` and writes summary.json; returns the exit code.
//! @throw Error when the scenario or arm files cannot be used or the summary cannot be written.
int run_experiment(const ExperimentOptions& options, std::ostream& out);

}  // namespace trocar
