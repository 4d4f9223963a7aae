#pragma once

// `trocar status`: what the running system says about itself. SystemMonitor listens to the
// heartbeat, controller, safety, clearance and scenario channels and keeps the latest of each;
// build_status_report() joins that with a run dir's PIDs into the table format_status() prints.

#include <sys/types.h>

#include <cstdint>
#include <iosfwd>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "supervisor.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"

namespace trocar {

//! The channels the CLI reads and writes: the standard names behind an optional prefix.
struct SystemChannels {
  std::string heartbeat = "TROCAR_HEARTBEAT";                    //!< heartbeat_t, every service
  std::string rcm_status = "TROCAR_RCM_STATUS";                  //!< rcm_status_t, rcm_controller
  std::string safety = "TROCAR_SAFETY";                          //!< safety_t, distance_monitor
  std::string clearance = "TROCAR_CLEARANCE";                    //!< clearance_t, distance_monitor
  std::string scenario_status = "TROCAR_SCENARIO_STATUS";        //!< scenario_status_t, planner
  std::string safety_command = "TROCAR_SAFETY_COMMAND";          //!< safety_command_t, written by the CLI
  std::string tool_motion = "TROCAR_TOOL_MOTION";                //!< tool_motion_t, written by teleop
  std::string controller_request = "TROCAR_CONTROLLER_REQUEST";  //!< controller_request_t, CLI/planner

  //! The standard names with `prefix` in front (letters, digits, '_').
  //! @throw trocar::InvalidArgument naming the prefix and the character not allowed.
  static SystemChannels with_prefix(const std::string& prefix);
};

//! Heartbeat services `trocar up` starts, in start order (the planner only when built).
inline const std::vector<std::string> kCoreServices = {"arm_sim", "distance_monitor", "rcm_controller"};

//! What the last heartbeat of one service said.
struct HeartbeatView {
  std::string service;         //!< heartbeat_t.service
  int32_t pid = -1;            //!< heartbeat_t.pid
  std::string state;           //!< whole state string
  double period = 0.0;         //!< announced period [s]
  int64_t received = 0;        //!< monotonic receive time of the clock given to SystemMonitor [us]
  int64_t count = 0;           //!< heartbeats received from it [count]
  std::vector<int32_t> pids;   //!< every pid seen under this name (more than one: two systems share the URL)
};

//! First word of a heartbeat state ("running", "error:" -> "error"); see services/README.md.
std::string state_word(const std::string& state);
//! The details after "; " of a heartbeat state, "" when there are none.
std::string state_details(const std::string& state);
//! Value of `key=` in space-separated details, "" when absent.
std::string detail_value(const std::string& details, const std::string& key);

//! Checks a heartbeat: service 1..64 characters, state not empty, period finite and >= 0.
service::Verdict check_heartbeat(const heartbeat_t& msg);
//! Checks an rcm_status_t: mode a MODE_* value, x_c, |x_c|, depth and points finite or NaN (= not known yet).
service::Verdict check_rcm_status(const rcm_status_t& msg);
//! Checks a clearance_t without an arm: finite clearance, margin and metric, lengths consistent.
service::Verdict check_clearance_summary(const clearance_t& msg);
//! Checks a scenario_status_t: state a STATE_* value, finite times and v_u.
service::Verdict check_scenario_status(const scenario_status_t& msg);

//! Keeps the latest heartbeat of each service and the latest controller, safety, clearance and
//! scenario messages; every input is validated (rejections are counted by the node).
class SystemMonitor {
 public:
  //! Subscribes on `node`; `clock` stamps receive times (liveness is judged against it).
  SystemMonitor(service::LcmNode& node, const SystemChannels& channels, const service::Clock& clock);

  //! Heartbeats by service name.
  const std::map<std::string, HeartbeatView>& heartbeats() const { return heartbeats_; }
  //! True when `service` sent a heartbeat whose first word is "running" (or "starting") no more
  //! than 3 of its periods ago (a 0 period counts as 0.5 s).
  bool heartbeat_alive(const std::string& service) const;
  //! True when `service` with process id `pid` (< 0: any) has said "running" since construction.
  bool has_run(const std::string& service, pid_t pid = -1) const;

  //! Latest controller status, if any.
  const std::optional<rcm_status_t>& rcm_status() const { return rcm_status_; }
  //! Latest safety verdict, if any.
  const std::optional<safety_t>& safety() const { return safety_; }
  //! Monotonic receive time of the latest safety verdict [us], 0 when none.
  int64_t safety_received() const { return safety_received_; }
  //! Latest clearance, if any.
  const std::optional<clearance_t>& clearance() const { return clearance_; }
  //! Latest scenario progress, if any.
  const std::optional<scenario_status_t>& scenario_status() const { return scenario_status_; }

 private:
  const service::Clock& clock_;
  std::map<std::string, HeartbeatView> heartbeats_;
  std::map<std::string, std::vector<int32_t>> running_pids_;
  std::optional<rcm_status_t> rcm_status_;
  std::optional<safety_t> safety_;
  int64_t safety_received_ = 0;
  std::optional<clearance_t> clearance_;
  std::optional<scenario_status_t> scenario_status_;
  service::FreshnessGate rcm_gate_{0};
  service::FreshnessGate safety_gate_{0};
  service::FreshnessGate clearance_gate_{0};
  service::FreshnessGate scenario_gate_{0};
};

//! A service as a run dir records it, and whether its process still runs.
struct RunDirEntry {
  ServiceRecord record;  //!< from services.json
  bool process_alive = false;  //!< Supervisor::record_alive(record)
};

//! One row of the status table.
struct ServiceRow {
  std::string name;          //!< service name
  bool alive = false;        //!< process (run dir) and heartbeat (if it sends one) alive
  pid_t pid = -1;            //!< from the heartbeat, else the run dir, -1 unknown
  std::string state;         //!< heartbeat state word, "-" when none
  std::string rejected;      //!< rejected-input total from the heartbeat details, "-" when none
  std::string details;       //!< the rest of the heartbeat details, or a note
};

//! What `trocar status` prints.
struct StatusReport {
  std::vector<ServiceRow> services;  //!< expected services first (run dir order), then others heard
  bool all_alive = false;            //!< every expected service alive
  std::vector<std::string> lines;    //!< controller, safety, clearance, scenario lines
};

//! Joins heartbeats and run-dir PIDs. Expected services are the run dir's when it has any, else
//! kCoreServices; services heard but not expected are listed too. A run-dir service that sends no
//! heartbeat (lcm_logger) is judged by its PID alone.
StatusReport build_status_report(const SystemMonitor& monitor, const std::vector<RunDirEntry>& run_dir);

//! The report as a table and summary lines.
std::string format_status(const StatusReport& report);

//! Controller mode name: "HOLD", "TRACK", "RCM" or "mode <n>".
std::string mode_name(int mode);
//! Safety state name: "OK", "WARN", "STOP" or "state <n>".
std::string safety_state_name(int state);
//! Safety cause name: "none", "clearance", "joint_limit", "stale_input", "operator", "internal".
std::string safety_cause_name(int cause);
//! Scenario state name: "waiting", "running", "done", "failed", "aborted".
std::string scenario_state_name(int state);

//! `trocar status` flags.
struct StatusOptions {
  std::string lcm_url;             //!< empty = $LCM_DEFAULT_URL or the default
  std::string channel_prefix;      //!< prefix of every channel name
  std::string run_dir = "build/run";  //!< services.json of `trocar up`; missing = heartbeats only
  double listen = 1.5;             //!< how long to listen [s]
};

//! Listens for `options.listen` seconds and prints the report on `out`; 0 when every expected
//! service is alive, 1 otherwise.
//! @throw trocar::Error on a bad flag value, an unusable LCM URL or an unreadable services.json.
int run_status(const StatusOptions& options, std::ostream& out);

}  // namespace trocar
