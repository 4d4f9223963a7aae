#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace trocar {

//! What `trocar demo` runs and where it writes.
struct ExperimentOptions {
  std::string scenario;      //!< scenario YAML (config/scenarios/*.yaml)
  std::string arm_override;  //!< arm YAML replacing the scenario's arm; empty = the scenario's
  std::string out_dir = "build/demo";  //!< summary.json is written here
  double control_rate = 1000.0;        //!< rate of the simulated RCM loop [Hz]
  double safety_clearance = 0.0;       //!< a run stops when the clearance falls below this [m]
};

//! Figures of one v_u run under the RCM law.
struct RunSummary {
  Eigen::Vector4d v_u = Eigen::Vector4d::Zero();  //!< [m/s, rad/s, rad/s, rad/s]
  double duration = 0.0;                          //!< simulated time actually run [s]
  double max_rcm_error = 0.0;                     //!< max ‖x_c‖ [m]
  double rms_rcm_error = 0.0;                     //!< RMS ‖x_c‖ [m]
  double min_clearance = 0.0;                     //!< smallest arm–ring clearance [m]
  double depth_start = 0.0;                       //!< insertion depth at the start [m]
  double depth_end = 0.0;                         //!< insertion depth at the end [m]
  double min_joint_margin = 0.0;                  //!< smallest distance of a joint to a limit [rad]
  double min_task_scale = 1.0;                    //!< smallest v_u scale the speed limits imposed [-]
  int safety_stops = 0;                           //!< stops (clearance or joint limit) in this run
  std::string stop_reason;                        //!< why the run stopped early, empty if it did not
};

//! Figures of the approach from the start configuration to the incision.
struct ApproachSummary {
  bool reachable = false;          //!< the approach pose was found within tolerance and limits
  double position_error = 0.0;     //!< tool tip to ring centre at the approach pose [m]
  double rotation_error = 0.0;     //!< tool axis to ring axis angle at the approach pose [rad]
  double min_clearance = 0.0;      //!< smallest clearance along the whole approach path [m]
  double standoff_clearance = 0.0; //!< clearance at the stand-off pose [m]
  double duration = 0.0;           //!< duration of the timed approach plan [s]
  int points = 0;                  //!< points of the timed approach plan [-]
  std::string route;               //!< "direct" or the via points the path takes
  std::string failure;             //!< why the approach failed, empty when reachable
  std::vector<double> q;           //!< approach pose [rad]
};

//! Everything `trocar demo` reports.
struct ExperimentSummary {
  std::string arm;             //!< arm model name
  std::string arm_path;        //!< arm model file
  ApproachSummary approach;    //!< the approach
  std::vector<RunSummary> runs;  //!< one per scenario run
};

//! Runs the scenario's approach and v_u runs on the kinematic arm model (no LCM, no servo model).
//! @throw Error when the scenario or arm files cannot be used.
ExperimentSummary run_experiment(const ExperimentOptions& options);

//! Runs the experiment, prints a table on `out` and writes summary.json; returns the exit code.
//! @throw Error when the scenario or arm files cannot be used or the summary cannot be written.
int run_experiment(const ExperimentOptions& options, std::ostream& out);

}  // namespace trocar
