#pragma once

// The one accumulator of a run's figures (max/rms ‖x_c‖, min clearance, insertion depth at start and
// end, min joint margin, stops, samples, duration, result), fed one configuration at a time by the
// kinematic demo (its rollouts), the demo's observer (the measured joint states) and `trocar log
// reanalyze` (the recorded ones), so that the three mean the same by every figure.

#include <cstdint>
#include <limits>
#include <string>

#include <Eigen/Core>

#include "trocar/clearance.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! What one configuration shows relative to the incision ring.
struct SampleFigures {
  RcmState rcm;  //!< RCM error and insertion depth with respect to the ring centre [m]
  double clearance = -std::numeric_limits<double>::infinity();  //!< arm–ring clearance, -inf if not computable [m]
  int clearance_link = -1;      //!< link of the closest capsule (Capsule::link), -1 if not computable
  double joint_margin = 0.0;    //!< smallest distance of a joint to a limit, < 0 outside [rad]
  double position_error = 0.0;  //!< tool tip to ring centre [m]
  double rotation_error = 0.0;  //!< angle between tool axis n_t and ring axis a_c [rad]
};

//! Figures of `q` whose forward kinematics are `frames`, relative to `ring`; no allocation.
void evaluate_sample(const Kinematics& kinematics, const Ring& ring, const JointVector& q, const ArmFrames& frames,
                     SampleFigures& out);

//! Figures of one run (or scenario step), accumulated sample by sample; SI units.
struct RunFigures {
  static constexpr double kNone = std::numeric_limits<double>::infinity();  //!< a minimum with no sample yet

  Eigen::Vector4d v_u = Eigen::Vector4d::Zero();  //!< operator motion of the run [m/s, rad/s x3]
  double duration = 0.0;                          //!< run time [s]
  int64_t samples = 0;                            //!< configurations evaluated [count]
  double max_rcm_error = 0.0;                     //!< max ‖x_c‖ [m]
  double rms_rcm_error = 0.0;                     //!< RMS ‖x_c‖ [m]
  double min_clearance = kNone;                   //!< smallest arm–ring clearance, kNone before a sample [m]
  double depth_start = 0.0;                       //!< insertion depth at the first sample [m]
  double depth_end = 0.0;                         //!< insertion depth at the last sample [m]
  double min_joint_margin = kNone;  //!< smallest distance of a joint to a limit, kNone before a sample [rad]
  double position_error = 0.0;      //!< tool tip to ring centre at the last sample [m]
  double rotation_error = 0.0;      //!< tool axis to ring axis at the last sample [rad]
  int safety_stops = 0;             //!< stops during the run [count]
  //! Samples whose clearance could not be computed; not in min_clearance, and a run with any is
  //! not clean (the writer reports them) [count].
  int64_t clearance_failures = 0;
  //! "running", then "done", "failed: <why>", "aborted: <why>" or "stopped: <why>".
  std::string result = "running";

  //! Adds one configuration: ‖x_c‖ into max and RMS, depth (the first is the start, the last the
  //! end), clearance and joint margin into their minima, the errors of the last sample.
  void add(const SampleFigures& sample);
  //! Adds one configuration of which only the RCM state, clearance [m] and joint margin [rad] are known.
  void add(const RcmState& rcm, double clearance, double joint_margin);

 private:
  double sum_sq_rcm_error_ = 0.0;  // Σ‖x_c‖² over the samples [m²]
};

}  // namespace trocar
