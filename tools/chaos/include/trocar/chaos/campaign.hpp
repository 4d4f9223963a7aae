#pragma once

// `trocar chaos`: a seeded, bounded fault campaign on the running system. It starts the system as
// `trocar demo` does (launch::describe_system, lcm-logger on every bus), with the arm on a bus of
// its own behind a DatagramRelay when datagram faults are asked for, trocar-bridge behind a
// SerialRelay for line faults, and services under libfaketime for clock steps. Then, for the
// whole duration, it keeps the report scenario running (a new planner when one pass ends) and
// injects one fault episode after another, drawn from the seed: kill -9 and restart, SIGSTOP /
// SIGCONT, datagram loss, duplication, reordering and delay, wall-clock steps, line noise and
// unplugging. It acts as the operator: once a fault's cause is gone and a stop is latched it runs
// `trocar safety clear`, and counts a recovery when the clear is accepted and the arm moves
// again. At the end it runs `trocar log check` on every recording and reports everything.

#include <cstdint>
#include <iosfwd>
#include <map>
#include <string>
#include <vector>

#include "trocar/chaos/datagram_relay.hpp"
#include "trocar/chaos/serial_relay.hpp"
#include "trocar/launch/system.hpp"

namespace trocar::chaos {

//! What a fault episode does.
enum class FaultKind : int8_t {
  kKill,       //!< kill -9 of a service, then its restart (a new writer)
  kStopCont,   //!< SIGSTOP of a service, SIGCONT after a while
  kLoss,       //!< datagrams between the buses dropped
  kDuplicate,  //!< datagrams sent twice
  kReorder,    //!< datagrams held back behind the next one
  kDelay,      //!< datagrams sent late (by unequal delays: reordered too)
  kClockStep,  //!< a service's wall clock stepped (libfaketime's timestamp file)
  kLineNoise,  //!< bits flipped and bytes dropped on the bridge's serial line
  kUnplug,     //!< the bridge's serial line pulled and plugged back in
};
//! Number of FaultKind values.
inline constexpr std::size_t kFaultKinds = 9;

//! "kill", "stop-cont", "loss", "duplicate", "reorder", "delay", "clock-step", "line-noise", "unplug".
const char* to_string(FaultKind kind);
//! The kind named `text` (to_string's names).
//! @throw trocar::ConfigError naming the value and every expected one.
FaultKind parse_fault_kind(const std::string& text);
//! True for the kinds the relay between the buses injects (loss, duplicate, reorder, delay).
bool is_datagram_fault(FaultKind kind);
//! True for the kinds on the serial line (line-noise, unplug): firmware-sim only.
bool is_serial_fault(FaultKind kind);

//! What `trocar chaos` runs.
struct ChaosOptions {
  uint64_t seed = 1;            //!< seeds every random choice (episodes, targets, datagram decisions)
  double duration = 60.0;       //!< inject faults for this long [s] (0 with passes > 0: until those passes ended)
  int passes = 0;               //!< > 0: end once this many scenario passes ended (and duration passed)
  launch::SystemConfig system;  //!< scenario, arm backend, bin dir (the tool sets buses, recording, planner)
  std::string out_dir = "build/chaos";  //!< chaos.json, recordings, pass summaries, run/ (logs) go here
  std::string report_md;                //!< non-empty: write the figures into this Markdown file (a block of its own)
  //! Kinds to inject; empty = every kind the backend supports (line-noise and unplug need firmware-sim).
  std::vector<FaultKind> faults;
  bool no_faults = false;  //!< a clean run: no fault at all (`--faults none`)
  //! Services started under libfaketime, each with its own timestamp file; empty = with clock-step
  //! faults every LCM service of the system, else none.
  std::vector<std::string> faketime;
  //! Fixed wall-clock steps [s], one 1 s into each RCM move in turn, on every faketime service,
  //! instead of clock steps drawn from the seed.
  std::vector<double> clock_steps;
  std::string libfaketime;   //!< libfaketime.so.1, empty = Debian's
  std::string command_line;  //!< how the tool was called (written into the report)
  std::string report_label;  //!< names its block in report_md, empty = "<backend> seed <N>"
};

//! One scenario pass (one planner) as observed.
struct PassResult {
  int index = 0;               //!< 1-based
  std::string outcome;         //!< "done", "aborted", "failed", or "running" when the campaign ended first
  std::string detail;          //!< the planner's last detail
  std::string summary_path;    //!< summary.json of this pass (figures from the measured joint states)
  int runs_done = 0;           //!< RCM runs (moves of scenario runs) that ended "done" [count]
  double max_rcm_error = 0.0;  //!< largest max|x_c| of those runs [m]
  int safety_stops = 0;        //!< stops the pass saw [count]
};

//! `trocar log check` on one recording.
struct RecordingCheck {
  std::string bus;          //!< "A" (controller, monitor, planner) or "B" (the arm's bus)
  std::string path;         //!< the recording
  int exit_code = -1;       //!< 0 pass, 1 violation, 2 cannot check, other: `log check` not available
  int violations = 0;       //!< invariant violations named (>= 1 when exit_code is 1)
  std::string first;        //!< the first violation's line, "" when none
  std::string output_path;  //!< its full output
};

//! Everything the campaign did and saw.
struct ChaosReport {
  std::string command;  //!< ChaosOptions::command_line
  uint64_t seed = 0;
  double duration = 0.0;                    //!< asked [s]
  double elapsed = 0.0;                     //!< from the first service's start to the end of the checks [s]
  std::string arm_backend;                  //!< "sim" or "firmware-sim"
  bool split_buses = false;                 //!< the arm on bus B behind the datagram relay
  std::vector<std::string> faketime;        //!< services under libfaketime
  std::map<std::string, int64_t> faults;    //!< faults by kind (to_string names), counted as fault_counting says
  std::map<std::string, int64_t> episodes;  //!< episodes by kind
  int64_t faults_total = 0;
  std::map<std::string, int64_t> targets;   //!< kill / stop-cont / clock-step episodes per service
  std::vector<double> clock_steps_applied;  //!< every wall-clock step made [s]
  //! Per service under libfaketime, the offsets of its wall clock its heartbeats showed, in order
  //! (a new entry when it moved more than 50 ms) [s].
  std::map<std::string, std::vector<double>> clock_offsets_seen;
  int stops_latched = 0;                   //!< times the system went from released to a latched stop
  std::map<std::string, int> stop_causes;  //!< first cause named by each latch
  int clears_sent = 0;                     //!< `trocar safety clear` runs
  int clears_accepted = 0;                 //!< ... that exited 0 (monitor accepted, followers released)
  int recoveries = 0;                      //!< accepted clears after which the arm moved again
  int unrecovered = 0;                     //!< stops still latched (or not moving again) at the end
  int restarts = 0;                        //!< service restarts (after kills, and new passes' planner and controller)
  DatagramCounts datagrams;                //!< what the relay did, both directions
  SerialCounts serial;                     //!< what the serial relay did
  std::vector<PassResult> passes;
  std::vector<RecordingCheck> checks;
  int violations = 0;               //!< invariant violations over every recording (goal 0)
  bool checked = false;             //!< every recording was checked (exit 0 or 1)
  std::vector<std::string> errors;  //!< what went wrong in the campaign itself
  std::string json_path;            //!< chaos.json
};

//! How faults are counted (written into the report).
extern const char* const kFaultCounting;

//! Runs the campaign; prints progress and the figures on `out`; writes <out_dir>/chaos.json (and
//! options.report_md). Returns 0 when every recording was checked with zero violations and the
//! campaign itself had no error, 1 otherwise.
//! @throw trocar::Error on a setup error (options, scenario, executables, libfaketime missing).
int run_chaos(const ChaosOptions& options, std::ostream& out, ChaosReport* report = nullptr);

//! The report as chaos.json holds it.
std::string report_json(const ChaosReport& report);
//! The figures as a Markdown block (the command that produced them first).
std::string report_markdown(const ChaosReport& report);
//! Writes `block` into the Markdown file `path` between "<!-- trocar chaos: `label` -->" and
//! "<!-- end trocar chaos: `label` -->" (replacing an earlier block with that label, else appended).
//! @throw trocar::Error when the file cannot be written.
void write_markdown_block(const std::string& path, const std::string& label, const std::string& block);

}  // namespace trocar::chaos
