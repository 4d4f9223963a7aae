#pragma once

// The approach: from a measured joint state to the tool tip at the ring centre with the tool along the
// ring axis. Joint-limited IK to a stand-off point on the ring axis, a joint-space path to it whose
// exact clearance (arm_clearance) stays above a margin at every sample (with via points when the
// straight path hits the ring), then a straight advance of the tip along the axis (IK per sample),
// time-parameterised within a fraction of the joint speed limits with smooth starts and stops.
// Used by trocar-planner (services/planner) and by `trocar demo` (tools/trocar/experiment.cpp).

#include <cstdint>
#include <string>
#include <vector>

#include "trocar/clearance.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/pose_ik.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/scenario.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Settings of ApproachPlanner, in SI units.
struct ApproachSettings {
  double standoff = 0.04;              //!< stand-off distance on the ring axis before the advance [m]
  double clearance_margin = 0.005;     //!< every path sample keeps at least this arm–ring clearance [m]
  int random_seeds = 16;               //!< random IK seeds besides the start and the mid-range [-]
  std::uint32_t random_seed = 20261213;  //!< generator seed of those IK seeds (repeatable plans) [-]
  double ik_time_limit = 0.05;         //!< wall-clock budget of one IK solve [s]
  double ik_tolerance = 1e-10;         //!< IK position [m] and axis [rad] tolerance
  int advance_samples = 100;           //!< IK samples of the straight advance [-]
  double max_advance_step = 0.0873;    //!< largest joint change between advance samples (5°) [rad]
  double path_step = 0.0087;           //!< clearance is checked at least every 0.5° of joint motion [rad]
  double velocity_fraction = 0.5;      //!< fraction of each joint's max_velocity the plan may use, (0, 1] [-]
  double ramp_time = 0.5;              //!< smooth (cosine) speed ramp at each start and stop [s]
  int max_points = 256;                //!< most trajectory points (plan_t::MAX_POINTS) [-]
  double min_point_spacing = 0.01;     //!< trajectory points are at least this far apart in time [s]
  double rollout_rate = 50.0;          //!< rate of the kinematic RCM rollouts that score poses [Hz]

  //! @throw ConfigError naming the field, its value and the expected range.
  void validate() const;
};

//! A joint trajectory: positions and velocities at increasing times, first time 0.
struct JointTrajectory {
  std::vector<double> time;          //!< time of each point, first 0, strictly increasing [s]
  std::vector<JointVector> position;  //!< joint positions at each point [rad]
  std::vector<JointVector> velocity;  //!< joint velocities at each point [rad/s]

  //! Number of points.
  int size() const { return static_cast<int>(time.size()); }
  //! Time of the last point [s] (0 when empty).
  double duration() const { return time.empty() ? 0.0 : time.back(); }
};

//! Outcome of ApproachPlanner::plan() and ApproachPlanner::plan_move().
struct ApproachPlan {
  bool ok = false;        //!< a collision-free, limit-respecting plan reaching the goal was found
  std::string failure;    //!< why not, when !ok
  std::string route;      //!< "direct" or the via points used, e.g. "via far stand-off"
  JointVector start;      //!< first point (the start clamped to the limits) [rad]
  JointVector standoff;   //!< stand-off pose on the ring axis (plan()), or the goal (plan_move()) [rad]
  JointVector goal;       //!< last point: tip at the ring centre along the ring axis [rad]
  //! Geometric path, one polyline per piece; the arm stops at the end of every piece [rad].
  std::vector<std::vector<JointVector>> pieces;
  JointTrajectory trajectory;     //!< the time-parameterised path (≤ max_points points)
  double position_error = 0.0;    //!< tool tip to ring centre at the goal [m]
  double rotation_error = 0.0;    //!< tool axis to ring axis angle at the goal [rad]
  double min_clearance = 0.0;     //!< smallest clearance along the trajectory (densely sampled) [m]
  double standoff_clearance = 0.0;  //!< clearance at the stand-off pose [m]
  double min_joint_margin = 0.0;  //!< smallest distance of a trajectory point to a joint limit [rad]
  double score = 0.0;             //!< joint margin of the chosen pose, runs included [rad]
  int candidates = 0;             //!< distinct approach poses found [-]
  double planning_time = 0.0;     //!< wall-clock time spent planning [s]
};

//! Plans approaches to one ring for one arm. Allocates (setup and planning code, not a control loop);
//! const methods, safe to share between threads.
class ApproachPlanner {
 public:
  //! @throw ConfigError when the settings are invalid; InvalidArgument when the ring is.
  ApproachPlanner(Kinematics kinematics, const Ring& ring, ApproachSettings settings);
  //! The planner of `scenario`: its incision's ring, its stand-off and clearance margin over `settings`.
  //! @throw as the constructor.
  static ApproachPlanner for_scenario(Kinematics kinematics, const Scenario& scenario, ApproachSettings settings = {});

  //! Approach from `start` [rad]. Among the approach poses found from several IK seeds, the one whose
  //! stand-off, advance and every run in `runs` (kinematic RCM rollouts from the goal) stay farthest
  //! from the joint limits is preferred; the first in that order with a collision-free route wins.
  ApproachPlan plan(const JointVector& start, const std::vector<RunSpec>& runs = {}) const;

  //! Straight joint-space move from `start` to `goal` [rad] as one smooth piece, checked against the
  //! clearance margin; fills goal, position_error and rotation_error relative to the ring centre.
  ApproachPlan plan_move(const JointVector& start, const JointVector& goal) const;

  //! Arm–ring clearance at `q` (arm_clearance, exact) [m]; -inf when q is not valid.
  double clearance(const JointVector& q) const;

  //! Smallest clearance on the straight joint segment a → b, sampled every settings.path_step [m].
  double segment_clearance(const JointVector& a, const JointVector& b) const;

  //! Smallest joint margin [rad] of a kinematic RCM rollout of `run` from `q` at settings.rollout_rate.
  double run_margin(const JointVector& q, const RunSpec& run) const;

  //! Time-parameterises `pieces` (each a polyline, the arm stopping at its end) within
  //! velocity_fraction of the joint speed limits, cosine speed ramps of ramp_time, at most max_points
  //! points that include every piece's end points exactly.
  JointTrajectory time_parameterise(const std::vector<std::vector<JointVector>>& pieces) const;

  //! The arm this plans for.
  const Kinematics& kinematics() const { return kin_; }
  //! The ring it plans to (re-orthonormalised by make_ring).
  const Ring& ring() const { return ring_; }
  //! The settings in use.
  const ApproachSettings& settings() const { return settings_; }

 private:
  struct Candidate;
  bool advance(JointVector& q, PoseIkResult& last, std::vector<JointVector>* samples) const;
  bool finish(ApproachPlan& plan) const;

  Kinematics kin_;
  Ring ring_;
  ApproachSettings settings_;
  PoseIk ik_;
  RcmLaw law_;
};

}  // namespace trocar
