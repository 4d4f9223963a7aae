#include "status.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <ostream>
#include <set>

#include "trocar/error.hpp"
#include "trocar/service/validation.hpp"

namespace trocar {
namespace {

using service::Reject;
using service::Verdict;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDefaultPeriod = 0.5;  // [s] when a heartbeat announces none

//! Heartbeat services whose liveness is judged by heartbeat; other run-dir entries by PID only.
bool sends_heartbeat(const std::string& name) {
  static const std::set<std::string> kNames = {"arm_sim", "distance_monitor", "rcm_controller", "planner",
                                               "hardware_bridge"};
  return kNames.count(name) != 0;
}

std::string fixed(double value, int decimals) {
  if (std::isnan(value)) return "?";  // e.g. the controller's "not known yet"
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

std::string pad(const std::string& text, std::size_t width) {
  return text.size() >= width ? text + " " : text + std::string(width - text.size(), ' ');
}

}  // namespace

SystemChannels SystemChannels::with_prefix(const std::string& prefix) {
  for (char c : prefix) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) {
      throw InvalidArgument("--channel-prefix '" + prefix + "': character '" + std::string(1, c) +
                            "' not allowed, expected letters, digits or '_'");
    }
  }
  SystemChannels c;
  for (std::string* name : {&c.heartbeat, &c.rcm_status, &c.safety, &c.clearance, &c.scenario_status,
                            &c.safety_command, &c.tool_motion, &c.controller_request}) {
    *name = prefix + *name;
  }
  return c;
}

std::string state_word(const std::string& state) {
  std::size_t end = 0;
  while (end < state.size() && (std::isalnum(static_cast<unsigned char>(state[end])) || state[end] == '_')) ++end;
  return state.substr(0, end);
}

std::string state_details(const std::string& state) {
  const auto sep = state.find("; ");
  if (sep == std::string::npos) return {};
  return state.substr(sep + 2);
}

std::string detail_value(const std::string& details, const std::string& key) {
  const std::string needle = key + "=";
  std::size_t pos = 0;
  while ((pos = details.find(needle, pos)) != std::string::npos) {
    if (pos == 0 || details[pos - 1] == ' ') {
      const auto start = pos + needle.size();
      const auto end = details.find(' ', start);
      return details.substr(start, end == std::string::npos ? std::string::npos : end - start);
    }
    pos += needle.size();
  }
  return {};
}

Verdict check_heartbeat(const heartbeat_t& msg) {
  if (msg.service.empty() || msg.service.size() > 64) {
    return Verdict::reject(Reject::kOutOfRange, "heartbeat service name of %zu characters: expected 1 to 64",
                           msg.service.size());
  }
  if (msg.state.empty()) return Verdict::reject(Reject::kOutOfRange, "heartbeat state of %s is empty", msg.service.c_str());
  Verdict v = service::check_finite("period", msg.period, "s");
  if (!v.ok()) return v;
  if (msg.period < 0.0) return Verdict::reject(Reject::kOutOfRange, "heartbeat period %g s: expected >= 0", msg.period);
  return Verdict::accept();
}

Verdict check_rcm_status(const rcm_status_t& msg) {
  if (msg.mode < rcm_status_t::MODE_HOLD || msg.mode > rcm_status_t::MODE_RCM) {
    return Verdict::reject(Reject::kOutOfRange, "mode %d: expected 0 (HOLD), 1 (TRACK) or 2 (RCM)", msg.mode);
  }
  // NaN is the controller's "not known yet" (no joint state); infinities are never valid.
  const struct {
    const char* field;
    const double* values;
    int n;
  } fields[] = {{"x_c", msg.x_c, 2},
                {"x_c_norm", &msg.x_c_norm, 1},
                {"insertion_depth", &msg.insertion_depth, 1},
                {"tip_position", msg.tip_position, 3},
                {"incision_point", msg.incision_point, 3}};
  for (const auto& f : fields) {
    for (int i = 0; i < f.n; ++i) {
      if (std::isinf(f.values[i])) {
        return Verdict::reject(Reject::kNonFinite, "%s[%d] = %g m: expected a finite value (or NaN = unknown)",
                               f.field, i, f.values[i]);
      }
    }
  }
  return Verdict::accept();
}

Verdict check_clearance_summary(const clearance_t& msg) {
  Verdict v = service::check_size("link_clearances", static_cast<int64_t>(msg.link_clearances.size()),
                                  msg.num_links, "num_links");
  if (v.ok()) {
    v = service::check_size("joint_limit_terms", static_cast<int64_t>(msg.joint_limit_terms.size()), msg.num_joints,
                            "num_joints");
  }
  if (v.ok()) v = service::check_finite("min_clearance", msg.min_clearance, "m");
  if (v.ok()) v = service::check_finite("min_joint_margin", msg.min_joint_margin, "rad");
  if (v.ok()) v = service::check_finite("joint_limit_metric", msg.joint_limit_metric, "-");
  return v;
}

Verdict check_scenario_status(const scenario_status_t& msg) {
  if (msg.state < scenario_status_t::STATE_WAITING || msg.state > scenario_status_t::STATE_ABORTED) {
    return Verdict::reject(Reject::kOutOfRange, "scenario state %d: expected 0 to 4", msg.state);
  }
  Verdict v = service::check_finite("v_u", msg.v_u, 4, "-");
  if (v.ok()) v = service::check_finite("step_elapsed", msg.step_elapsed, "s");
  if (v.ok()) v = service::check_finite("step_duration", msg.step_duration, "s");
  return v;
}

SystemMonitor::SystemMonitor(service::LcmNode& node, const SystemChannels& channels, const service::Clock& clock)
    : clock_(clock) {
  node.subscribe<heartbeat_t>(channels.heartbeat, [this](const heartbeat_t& msg, const service::MessageInfo&) {
    Verdict v = check_heartbeat(msg);
    if (!v.ok()) return v;
    HeartbeatView& view = heartbeats_[msg.service];
    view.service = msg.service;
    view.pid = msg.pid;
    view.state = msg.state;
    view.period = msg.period;
    view.received = clock_.now();
    ++view.count;
    if (std::find(view.pids.begin(), view.pids.end(), msg.pid) == view.pids.end()) view.pids.push_back(msg.pid);
    if (state_word(msg.state) == "running") {
      std::vector<int32_t>& pids = running_pids_[msg.service];
      if (std::find(pids.begin(), pids.end(), msg.pid) == pids.end()) pids.push_back(msg.pid);
    }
    return v;
  });
  node.subscribe<rcm_status_t>(channels.rcm_status, [this](const rcm_status_t& msg, const service::MessageInfo&) {
    Verdict v = check_rcm_status(msg);
    if (v.ok()) v = rcm_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
    if (v.ok()) rcm_status_ = msg;
    return v;
  });
  node.subscribe<safety_t>(channels.safety, [this](const safety_t& msg, const service::MessageInfo&) {
    Verdict v = service::check_safety(msg);
    if (v.ok()) v = safety_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
    if (v.ok()) {
      safety_ = msg;
      safety_received_ = clock_.now();
    }
    return v;
  });
  node.subscribe<clearance_t>(channels.clearance, [this](const clearance_t& msg, const service::MessageInfo&) {
    Verdict v = check_clearance_summary(msg);
    if (v.ok()) v = clearance_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
    if (v.ok()) clearance_ = msg;
    return v;
  });
  node.subscribe<scenario_status_t>(channels.scenario_status,
                                    [this](const scenario_status_t& msg, const service::MessageInfo&) {
                                      Verdict v = check_scenario_status(msg);
                                      if (v.ok()) v = scenario_gate_.admit(msg.utime, msg.seq, clock_.wall_utime());
                                      if (v.ok()) scenario_status_ = msg;
                                      return v;
                                    });
}

bool SystemMonitor::heartbeat_alive(const std::string& service) const {
  const auto it = heartbeats_.find(service);
  if (it == heartbeats_.end()) return false;
  const std::string word = state_word(it->second.state);
  if (word != "running" && word != "starting") return false;
  const double period = it->second.period > 0.0 ? it->second.period : kDefaultPeriod;
  return static_cast<double>(clock_.now() - it->second.received) <= 3.0 * period * 1e6;
}

bool SystemMonitor::has_run(const std::string& service, pid_t pid) const {
  const auto it = running_pids_.find(service);
  if (it == running_pids_.end()) return false;
  return pid < 0 || std::find(it->second.begin(), it->second.end(), pid) != it->second.end();
}

std::string mode_name(int mode) {
  switch (mode) {
    case rcm_status_t::MODE_HOLD: return "HOLD";
    case rcm_status_t::MODE_TRACK: return "TRACK";
    case rcm_status_t::MODE_RCM: return "RCM";
    default: return "mode " + std::to_string(mode);
  }
}

std::string safety_state_name(int state) {
  switch (state) {
    case safety_t::STATE_OK: return "OK";
    case safety_t::STATE_WARN: return "WARN";
    case safety_t::STATE_STOP: return "STOP";
    default: return "state " + std::to_string(state);
  }
}

std::string safety_cause_name(int cause) {
  switch (cause) {
    case safety_t::CAUSE_NONE: return "none";
    case safety_t::CAUSE_CLEARANCE: return "clearance";
    case safety_t::CAUSE_JOINT_LIMIT: return "joint_limit";
    case safety_t::CAUSE_STALE_INPUT: return "stale_input";
    case safety_t::CAUSE_OPERATOR: return "operator";
    case safety_t::CAUSE_INTERNAL: return "internal";
    default: return "cause " + std::to_string(cause);
  }
}

std::string scenario_state_name(int state) {
  switch (state) {
    case scenario_status_t::STATE_WAITING: return "waiting";
    case scenario_status_t::STATE_RUNNING: return "running";
    case scenario_status_t::STATE_DONE: return "done";
    case scenario_status_t::STATE_FAILED: return "failed";
    case scenario_status_t::STATE_ABORTED: return "aborted";
    default: return "state " + std::to_string(state);
  }
}

StatusReport build_status_report(const SystemMonitor& monitor, const std::vector<RunDirEntry>& run_dir) {
  StatusReport report;
  std::vector<std::string> expected;
  for (const RunDirEntry& e : run_dir) expected.push_back(e.record.name);
  if (expected.empty()) expected = kCoreServices;
  std::vector<std::string> names = expected;
  for (const auto& [name, view] : monitor.heartbeats()) {
    if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
  }

  report.all_alive = true;
  for (const std::string& name : names) {
    ServiceRow row;
    row.name = name;
    const auto hb = monitor.heartbeats().find(name);
    const bool heard = hb != monitor.heartbeats().end();
    const RunDirEntry* entry = nullptr;
    for (const RunDirEntry& e : run_dir) {
      if (e.record.name == name) entry = &e;
    }
    std::string note;
    if (heard) {
      row.pid = hb->second.pid;
      row.state = state_word(hb->second.state);
      const std::string details = state_details(hb->second.state);
      row.rejected = detail_value(details, "rejected");
      // Everything but "rejected=<n>", which has its own column.
      std::string rest;
      std::size_t pos = 0;
      while (pos < details.size()) {
        auto end = details.find(' ', pos);
        if (end == std::string::npos) end = details.size();
        const std::string item = details.substr(pos, end - pos);
        if (!item.empty() && item.rfind("rejected=", 0) != 0) rest += (rest.empty() ? "" : " ") + item;
        pos = end + 1;
      }
      row.details = rest;
      if (hb->second.pids.size() > 1) note = "heartbeats from " + std::to_string(hb->second.pids.size()) + " pids";
    } else {
      row.state = "-";
    }
    if (row.rejected.empty()) row.rejected = "-";

    if (entry != nullptr) {
      if (row.pid < 0) row.pid = entry->record.pid;
      if (heard && hb->second.pid != entry->record.pid) {
        note = "heartbeat pid " + std::to_string(hb->second.pid) + " is not the run dir's " +
               std::to_string(entry->record.pid);
      }
      if (!entry->process_alive) {
        row.alive = false;
        note = "process " + std::to_string(entry->record.pid) + " is gone (see " + entry->record.log_path + ")";
      } else if (sends_heartbeat(name)) {
        row.alive = monitor.heartbeat_alive(name);
        if (!heard) note = "no heartbeat (process " + std::to_string(entry->record.pid) + " runs)";
      } else {
        row.alive = true;
        if (!heard) note = "process running (sends no heartbeat)";
      }
    } else {
      row.alive = monitor.heartbeat_alive(name);
      if (!heard) note = "no heartbeat";
      else if (!row.alive && row.state == "running") note = "heartbeat overdue";
    }
    if (!note.empty()) row.details = row.details.empty() ? note : note + "; " + row.details;
    const bool is_expected = std::find(expected.begin(), expected.end(), name) != expected.end();
    if (is_expected && !row.alive) report.all_alive = false;
    report.services.push_back(std::move(row));
  }

  const auto& rcm = monitor.rcm_status();
  if (rcm) {
    report.lines.push_back("controller  mode " + mode_name(rcm->mode) + ", |x_c| " + fixed(rcm->x_c_norm * 1e3, 3) +
                           " mm, depth " + fixed(rcm->insertion_depth * 1e3, 2) + " mm, obeys safety " +
                           safety_state_name(rcm->safety_state));
  } else {
    report.lines.push_back("controller  no TROCAR_RCM_STATUS heard");
  }
  const auto& safety = monitor.safety();
  if (safety) {
    report.lines.push_back("safety      " + safety_state_name(safety->state) + (safety->latched ? " (latched)" : "") +
                           ", cause " + safety_cause_name(safety->cause) +
                           (safety->reason.empty() ? std::string() : ": " + safety->reason));
  } else {
    report.lines.push_back("safety      no TROCAR_SAFETY heard");
  }
  const auto& clearance = monitor.clearance();
  if (clearance) {
    report.lines.push_back("clearance   min " + fixed(clearance->min_clearance * 1e3, 2) + " mm (link " +
                           std::to_string(clearance->min_link + 1) + "), joint margin " +
                           fixed(clearance->min_joint_margin * 180.0 / kPi, 1) + " deg (joint " +
                           std::to_string(clearance->min_margin_joint + 1) + ")");
  } else {
    report.lines.push_back("clearance   no TROCAR_CLEARANCE heard");
  }
  const auto& scenario = monitor.scenario_status();
  if (scenario) {
    std::string line = "scenario    " + scenario->scenario + ": " + scenario_state_name(scenario->state);
    if (scenario->step_index >= 0) {
      line += ", step " + std::to_string(scenario->step_index + 1) + "/" + std::to_string(scenario->num_steps) + " " +
              scenario->step_kind + " " + fixed(scenario->step_elapsed, 1) + " s";
      if (scenario->step_duration >= 0.0) line += " of " + fixed(scenario->step_duration, 1) + " s";
    }
    if (!scenario->detail.empty()) line += " (" + scenario->detail + ")";
    report.lines.push_back(line);
  } else {
    report.lines.push_back("scenario    no TROCAR_SCENARIO_STATUS heard");
  }
  return report;
}

std::string format_status(const StatusReport& report) {
  std::size_t name_width = 8;
  for (const ServiceRow& row : report.services) name_width = std::max(name_width, row.name.size() + 2);
  std::string out = pad("SERVICE", name_width) + pad("ALIVE", 7) + pad("PID", 9) + pad("STATE", 10) +
                    pad("REJECTED", 10) + "DETAILS\n";
  for (const ServiceRow& row : report.services) {
    out += pad(row.name, name_width) + pad(row.alive ? "yes" : "NO", 7) +
           pad(row.pid > 0 ? std::to_string(row.pid) : "-", 9) + pad(row.state, 10) + pad(row.rejected, 10) +
           row.details + "\n";
  }
  out += "\n";
  for (const std::string& line : report.lines) out += line + "\n";
  return out;
}

int run_status(const StatusOptions& options, std::ostream& out) {
  if (!std::isfinite(options.listen) || options.listen <= 0.0 || options.listen > 3600.0) {
    throw InvalidArgument("--listen " + std::to_string(options.listen) + " s: expected a value in (0, 3600] s");
  }
  const SystemChannels channels = SystemChannels::with_prefix(options.channel_prefix);
  std::vector<RunDirEntry> run_dir;
  for (const ServiceRecord& r : Supervisor::read_run_dir(options.run_dir)) {
    run_dir.push_back({r, Supervisor::record_alive(r)});
  }
  service::SystemClock clock;
  service::LcmNode node(options.lcm_url, clock);
  SystemMonitor monitor(node, channels, clock);
  const int64_t deadline = service::monotonic_ns() + static_cast<int64_t>(options.listen * 1e9);
  while (service::monotonic_ns() < deadline) {
    if (node.handle_until(deadline) < 0) throw Error("status: LCM error while listening on " + node.url());
  }
  const StatusReport report = build_status_report(monitor, run_dir);
  out << "listened " << fixed(options.listen, 1) << " s on " << node.url();
  if (!run_dir.empty()) out << ", run dir " << options.run_dir;
  out << "\n\n" << format_status(report);
  if (node.rejected_total() > 0) out << "inputs rejected by trocar status: " << node.rejection_summary() << "\n";
  out << (report.all_alive ? "all expected services alive\n" : "NOT all expected services alive\n");
  return report.all_alive ? 0 : 1;
}

}  // namespace trocar
