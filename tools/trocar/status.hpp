#pragma once

// `trocar status`: what the running system says about itself. SystemMonitor listens to the
// heartbeat, controller, safety, clearance, scenario and bridge channels and keeps the latest of
// each; build_status_report() joins that with a run dir's PIDs into the table format_status()
// prints. With a run dir, it listens on the bus (URL, channel prefix) its system was started on.
// Each service's row names its writer id (auth.writer of its heartbeats) and the inputs it
// rejected (heartbeat_t.rejections: unsigned, bad_mac, replayed, second_writer, ... per channel);
// the listener's own rejections (a rogue's datagrams on the channels it reads) are shown too.

#include <sys/types.h>

#include <cstdint>
#include <iosfwd>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "trocar/bridge_status_t.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/launch/supervisor.hpp"
#include "trocar/launch/system.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/peer_watch.hpp"

namespace trocar {

//! The channels the CLI reads and writes: the standard names (trocar/service/channels.hpp)
//! behind an optional prefix.
struct SystemChannels {
  std::string heartbeat = channel::kHeartbeat;                    //!< heartbeat_t, every service
  std::string rcm_status = channel::kRcmStatus;                   //!< rcm_status_t, rcm_controller
  std::string safety = channel::kSafety;                          //!< safety_t, distance_monitor
  std::string clearance = channel::kClearance;                    //!< clearance_t, distance_monitor
  std::string scenario_status = channel::kScenarioStatus;         //!< scenario_status_t, planner
  std::string safety_command = channel::kSafetyCommand;           //!< safety_command_t, written by the CLI
  std::string tool_motion = channel::kToolMotion;                 //!< tool_motion_t, written by teleop
  std::string controller_request = channel::kControllerRequest;   //!< controller_request_t, CLI/planner
  std::string bridge_status = channel::kBridgeStatus;             //!< bridge_status_t, bridge

  //! The standard names with `prefix` in front (letters, digits, '_').
  //! @throw trocar::InvalidArgument naming the prefix and the character not allowed.
  static SystemChannels with_prefix(const std::string& prefix);
};

//! Heartbeat services `trocar up` starts, in start order (the planner only when built).
inline const std::vector<std::string> kCoreServices = {launch::kArmSimName, launch::kMonitorName,
                                                       launch::kControllerName};

//! What the last heartbeat of one service said.
struct HeartbeatView {
  std::string service;         //!< heartbeat_t.service
  int32_t pid = -1;            //!< heartbeat_t.pid
  std::string state;           //!< whole state string
  double period = 0.0;         //!< announced period [s]
  int64_t received = 0;        //!< monotonic receive time of the clock given to SystemMonitor [us]
  int64_t count = 0;           //!< heartbeats received from it [count]
  int64_t writer = 0;          //!< auth.writer of its last heartbeat (checked by its MAC) [-]
  std::string rejections;      //!< heartbeat_t.rejections: "rejected=<n> <CHANNEL>.<reason>=<n> ..."
};

//! Inputs one process dropped on one channel for one reason.
struct RejectionCount {
  std::string channel;  //!< channel name
  std::string reason;   //!< service::to_string(Reject): "bad_mac", "unsigned", "replayed", ...
  int64_t count = 0;    //!< [count]
};

//! A process's rejected inputs: the total and the nonzero counters by channel and reason.
struct Rejections {
  int64_t total = -1;                   //!< -1 when the process did not say
  std::vector<RejectionCount> counts;   //!< in the order the process listed them
  //! "rejected=<n>" and "<CHANNEL>.<reason>=<n>" items out of a space-separated text (a
  //! heartbeat's rejections field or its state details); other items are ignored.
  static Rejections parse(const std::string& text);
  //! The counters of `node`.
  static Rejections of(const service::LcmNode& node);
  //! "TROCAR_SAFETY bad_mac=4 unsigned=1, TROCAR_PLAN replayed=2" ("" when none).
  std::string describe() const;
};

//! True when `item` is a "<CHANNEL>.<reason>=<n>" counter (reason one of service::Reject's names).
bool is_rejection_item(const std::string& item);

//! First word of a heartbeat state ("running", "error:" -> "error"); see services/README.md.
std::string state_word(const std::string& state);
//! The details after "; " of a heartbeat state, "" when there are none.
std::string state_details(const std::string& state);
//! Value of `key=` in space-separated details, "" when absent.
std::string detail_value(const std::string& details, const std::string& key);

//! Keeps the latest heartbeat of each service (liveness by service::PeerWatch) and the latest
//! controller, safety, clearance, scenario and bridge messages; every input is validated with
//! trocar/service/validation.hpp (rejections are counted by the node).
class SystemMonitor {
 public:
  //! Subscribes on `node`; `clock` stamps receive times (liveness is judged against it).
  SystemMonitor(service::LcmNode& node, const SystemChannels& channels, const service::Clock& clock);

  //! Heartbeats by service name.
  const std::map<std::string, HeartbeatView>& heartbeats() const { return heartbeats_; }
  //! True when a writer of `service` is alive by service::PeerWatch (heard within 3 of its
  //! periods, not stopping) and its last heartbeat's first word is "running" or "starting".
  bool heartbeat_alive(const std::string& service) const;
  //! Live writers of `service` now [count]; more than one means two systems share the bus.
  int live_pids(const std::string& service) const { return peers_.live_count(service, clock_.now()); }

  //! Latest controller status, if any.
  const std::optional<rcm_status_t>& rcm_status() const { return rcm_status_; }
  //! Latest safety verdict, if any.
  const std::optional<safety_t>& safety() const { return safety_; }
  //! Latest clearance, if any.
  const std::optional<clearance_t>& clearance() const { return clearance_; }
  //! Latest scenario progress, if any.
  const std::optional<scenario_status_t>& scenario_status() const { return scenario_status_; }
  //! Latest bridge status, if any.
  const std::optional<bridge_status_t>& bridge_status() const { return bridge_status_; }
  //! The node it listens with (its writer id and its own rejection counters).
  const service::LcmNode& node() const { return node_; }

 private:
  const service::LcmNode& node_;
  const service::Clock& clock_;
  std::map<std::string, HeartbeatView> heartbeats_;
  service::PeerWatch peers_;
  std::optional<rcm_status_t> rcm_status_;
  std::optional<safety_t> safety_;
  std::optional<clearance_t> clearance_;
  std::optional<scenario_status_t> scenario_status_;
  std::optional<bridge_status_t> bridge_status_;
  service::FreshnessGate rcm_gate_;
  service::FreshnessGate safety_gate_;
  service::FreshnessGate clearance_gate_;
  service::FreshnessGate scenario_gate_;
  service::FreshnessGate bridge_gate_;
};

//! A service as a run dir records it, and whether its process still runs.
struct RunDirEntry {
  launch::ServiceRecord record;  //!< from services.json
  bool process_alive = false;  //!< Supervisor::record_alive(record)
};

//! One row of the status table.
struct ServiceRow {
  std::string name;          //!< service name
  bool alive = false;        //!< process (run dir) and heartbeat (if it sends one) alive
  pid_t pid = -1;            //!< from the heartbeat, else the run dir, -1 unknown
  std::string writer;        //!< its heartbeats' auth.writer (service::writer_name), "-" when none
  std::string state;         //!< heartbeat state word, "-" when none
  std::string rejected;      //!< rejected-input total (heartbeat rejections field, else its details), "-" when none
  std::vector<RejectionCount> rejections;  //!< the nonzero counters by channel and reason
  std::string details;       //!< the rest of the heartbeat details, or a note
};

//! What `trocar status` prints.
struct StatusReport {
  std::vector<ServiceRow> services;  //!< expected services first (run dir order), then others heard
  bool all_alive = false;            //!< every expected service alive
  std::vector<std::string> lines;    //!< controller, safety, clearance, scenario lines
  std::string listener_writer;       //!< writer id of the listening node (`trocar status` itself)
  Rejections listener;               //!< what the listening node rejected (e.g. a rogue's datagrams)
};

//! Joins heartbeats and run-dir PIDs. Expected services are the run dir's when it has any, else
//! kCoreServices; services heard but not expected are listed too. A run-dir service that sends no
//! heartbeat (lcm_logger) is judged by its PID alone.
StatusReport build_status_report(const SystemMonitor& monitor, const std::vector<RunDirEntry>& run_dir);

//! The report as a table, the rejected inputs by service, channel and reason, and summary lines.
std::string format_status(const StatusReport& report);

//! The report as one JSON object (`trocar status --json`): services (name, alive, pid, writer,
//! state, rejected, rejections, details), listener (writer, rejected, rejections), lines, all_alive.
std::string status_json(const StatusReport& report);

//! Controller mode name: "HOLD", "TRACK", "RCM" or "mode <n>".
std::string mode_name(int mode);
//! Safety state name: "OK", "WARN", "STOP" or "state <n>".
std::string safety_state_name(int state);
//! Safety cause name: service::safety_cause_name() ("none", "clearance", ..., "incision"), or
//! "cause <n>" for a value that is none of safety_t's.
std::string safety_cause_name(int cause);
//! Scenario state name: "waiting", "running", "done", "failed", "aborted".
std::string scenario_state_name(int state);

//! `trocar status` flags.
struct StatusOptions {
  std::string lcm_url;             //!< empty = the run dir's recorded URL, else $LCM_DEFAULT_URL or the default
  std::string channel_prefix;      //!< prefix of every channel name, empty = the run dir's recorded one
  std::string run_dir = "build/run";  //!< services.json of `trocar up`; missing = heartbeats only
  std::string session;  //!< the global --session; empty = the run dir's, else $TROCAR_BUS_SESSION (run_bus_key)
  double listen = 1.5;             //!< how long to listen [s]
  bool json = false;               //!< print status_json() instead of the table
};

//! Listens for `options.listen` seconds on the bus (the run dir's recorded one unless --lcm-url
//! is given) and prints the report (table, or JSON with options.json) on `out`; 0 when every
//! expected service is alive, 1 otherwise.
//! @throw trocar::Error on a bad flag value, an unusable LCM URL or an unreadable services.json.
int run_status(const StatusOptions& options, std::ostream& out);

}  // namespace trocar
