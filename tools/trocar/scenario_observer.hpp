#pragma once

// What `trocar demo` measures while the planner runs a scenario: it listens to the live system
// (joint state, incision, safety, scenario status) and computes every figure of summary.json
// itself from the *measured* joint states with the arm model, independently of what the
// controller and the monitor report about themselves.

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "trocar/arm_model.hpp"
#include "trocar/clearance.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/lcm_node.hpp"

namespace trocar {

//! Figures of one scenario step, from the joint states measured while it ran.
struct StepFigures {
  int index = -1;                                 //!< 0-based step index
  std::string kind;                               //!< "approach", "insert", "move", "hold", "return"
  int run_index = -1;                             //!< scenario run the step belongs to, -1 = none
  Eigen::Vector4d v_u = Eigen::Vector4d::Zero();  //!< v_u the step applied [m/s, rad/s x3]
  std::string result = "running";                 //!< "done", "failed: ..", "aborted: .." or "running"
  double duration = 0.0;                          //!< step time reported by the planner [s]
  int64_t samples = 0;                            //!< joint states evaluated [count]
  double max_rcm_error = 0.0;                     //!< max ‖x_c‖ [m]
  double rms_rcm_error = 0.0;                     //!< RMS ‖x_c‖ [m]
  double min_clearance = 0.0;                     //!< smallest link–ring clearance [m]
  double depth_start = 0.0;                       //!< insertion depth at the first sample [m]
  double depth_end = 0.0;                         //!< insertion depth at the last sample [m]
  double min_joint_margin = 0.0;                  //!< smallest distance of a joint to a limit [rad]
  double position_error = 0.0;                    //!< tool tip to incision point at the last sample [m]
  double rotation_error = 0.0;                    //!< tool axis to ring axis at the last sample [rad]
  int safety_stops = 0;                           //!< transitions into STATE_STOP during the step
};

//! Everything the observer saw of one scenario.
struct ObservedScenario {
  std::string scenario;             //!< scenario name from the planner
  int8_t state = -1;                //!< last scenario_status_t.state, -1 = none received
  std::string detail;               //!< last scenario_status_t.detail
  int num_steps = 0;                //!< steps the planner announced
  std::vector<StepFigures> steps;   //!< one per step seen, in order
  int64_t joint_states = 0;         //!< joint states evaluated [count]
  int safety_stops = 0;             //!< transitions into STATE_STOP while observing
  std::string last_safety_reason;   //!< reason of the last STOP seen
  double max_joint_limit_excess = 0.0;  //!< largest distance any joint went beyond a limit, 0 = never [rad]
};

//! Channel names the observer listens to.
struct ObserverChannels {
  std::string joint_state = "TROCAR_JOINT_STATE";          //!< joint_state_t
  std::string incision = "TROCAR_INCISION";                //!< incision_t
  std::string safety = "TROCAR_SAFETY";                    //!< safety_t
  std::string scenario_status = "TROCAR_SCENARIO_STATUS";  //!< scenario_status_t
  std::string rcm_status = "TROCAR_RCM_STATUS";            //!< rcm_status_t (mode only)
};

//! Subscribes to the system's channels on `node` and accumulates StepFigures per scenario step.
//! The incision in use is the latest valid incision_t, extrapolated to each joint state's time
//! with its velocity; until one arrives, the scenario's.
class ScenarioObserver {
 public:
  //! @throw trocar::Error when the incision of the scenario is not a valid ring.
  ScenarioObserver(ArmModel arm, const IncisionSpec& incision, service::LcmNode& node,
                   const ObserverChannels& channels = {});

  //! True once the planner reported DONE, FAILED or ABORTED.
  bool finished() const;
  //! True once the planner reported DONE.
  bool succeeded() const;
  //! Figures so far.
  const ObservedScenario& observed() const { return observed_; }
  //! Controller mode from the last rcm_status_t, -1 = none received.
  int8_t controller_mode() const { return controller_mode_; }
  //! Step index of the last scenario status, -1 = none.
  int current_step() const { return current_step_; }

  //! Evaluates one joint state (public so that tests and replays can feed states directly).
  void add_joint_state(const joint_state_t& msg);
  //! Applies one scenario status.
  void add_scenario_status(const scenario_status_t& msg);
  //! Applies one safety verdict.
  void add_safety(const safety_t& msg);
  //! Applies one incision.
  void add_incision(const incision_t& msg);

 private:
  StepFigures* current();

  ArmModel arm_;
  Kinematics kin_;
  Ring ring_;
  Eigen::Vector3d incision_velocity_ = Eigen::Vector3d::Zero();
  int64_t incision_utime_ = 0;
  ObservedScenario observed_;
  int current_step_ = -1;
  bool stopped_ = false;
  int8_t controller_mode_ = -1;
  std::vector<double> sum_sq_;
  int64_t last_state_seq_ = -1;
  int64_t last_state_utime_ = 0;
};

//! summary.json as the README documents it: arm, approach, runs (the `move`/`run` steps), every
//! step, the log path and the scenario outcome.
std::string summary_json(const ObservedScenario& observed, const std::string& arm_name, const std::string& log_path);

}  // namespace trocar
