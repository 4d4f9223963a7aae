// chaos.json and the Markdown figures of a campaign (campaign.hpp).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "trocar/chaos/campaign.hpp"
#include "trocar/error.hpp"

namespace trocar::chaos {
namespace {

std::string fixed(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

nlohmann::json counts_json(const DatagramCounts& c) {
  return {{"received", c.received},   {"forwarded", c.forwarded}, {"lost", c.lost},    {"duplicated", c.duplicated},
          {"reordered", c.reordered}, {"delayed", c.delayed},     {"spared", c.spared}};
}

}  // namespace

std::string report_json(const ChaosReport& r) {
  nlohmann::json doc;
  doc["command"] = r.command;
  doc["seed"] = r.seed;
  doc["duration_s"] = r.duration;
  doc["elapsed_s"] = std::round(r.elapsed * 10.0) / 10.0;
  doc["arm_backend"] = r.arm_backend;
  doc["split_buses"] = r.split_buses;
  doc["faketime"] = r.faketime;
  doc["faults"] = r.faults;
  doc["faults_total"] = r.faults_total;
  doc["fault_counting"] = kFaultCounting;
  doc["episodes"] = r.episodes;
  doc["targets"] = r.targets;
  doc["clock_steps_applied_s"] = r.clock_steps_applied;
  doc["clock_offsets_seen_s"] = r.clock_offsets_seen;
  doc["stops_latched"] = r.stops_latched;
  doc["stop_causes"] = r.stop_causes;
  doc["clears"] = {{"sent", r.clears_sent}, {"accepted", r.clears_accepted}};
  doc["recoveries"] = r.recoveries;
  doc["unrecovered"] = r.unrecovered;
  doc["restarts"] = r.restarts;
  doc["datagrams"] = counts_json(r.datagrams);
  doc["serial_bytes"] = {{"forwarded", r.serial.forwarded},
                         {"flipped", r.serial.flipped},
                         {"dropped", r.serial.dropped},
                         {"cut", r.serial.cut},
                         {"unplugs", r.serial.unplugs}};
  nlohmann::json passes = nlohmann::json::array();
  for (const PassResult& p : r.passes) {
    passes.push_back({{"index", p.index},
                      {"outcome", p.outcome},
                      {"detail", p.detail},
                      {"summary", p.summary_path},
                      {"runs_done", p.runs_done},
                      {"max_rcm_error_m", p.max_rcm_error},
                      {"safety_stops", p.safety_stops}});
  }
  doc["passes"] = passes;
  nlohmann::json checks = nlohmann::json::array();
  for (const RecordingCheck& c : r.checks) {
    checks.push_back({{"bus", c.bus},
                      {"recording", c.path},
                      {"exit_code", c.exit_code},
                      {"violations", c.violations},
                      {"first", c.first},
                      {"output", c.output_path}});
  }
  doc["checks"] = checks;
  doc["violations"] = r.violations;
  doc["checked"] = r.checked;
  doc["errors"] = r.errors;
  return doc.dump(2) + "\n";
}

std::string report_markdown(const ChaosReport& r) {
  std::ostringstream md;
  md << "Produced by `" << r.command << "` (" << r.arm_backend << " backend, " << fixed(r.elapsed, 0)
     << " s in all):\n\n";
  md << "| fault | episodes | faults |\n|---|---:|---:|\n";
  for (std::size_t k = 0; k < kFaultKinds; ++k) {
    const std::string name = to_string(static_cast<FaultKind>(k));
    const auto e = r.episodes.find(name);
    const auto f = r.faults.find(name);
    if (e == r.episodes.end() && f == r.faults.end()) continue;
    md << "| " << name << " | " << (e == r.episodes.end() ? 0 : e->second) << " | "
       << (f == r.faults.end() ? 0 : f->second) << " |\n";
  }
  md << "| **total** | | **" << r.faults_total << "** |\n\n";
  int done = 0;
  int runs = 0;
  for (const PassResult& p : r.passes) {
    done += p.outcome == "done" ? 1 : 0;
    runs += p.runs_done;
  }
  md << "- stops latched: " << r.stops_latched;
  if (!r.stop_causes.empty()) {
    md << " (";
    bool first = true;
    for (const auto& [cause, n] : r.stop_causes) {
      md << (first ? "" : ", ") << cause << " " << n;
      first = false;
    }
    md << ")";
  }
  md << "\n- operator clears: " << r.clears_sent << " sent, " << r.clears_accepted << " accepted; recoveries "
     << "(clear accepted, then the arm moved): " << r.recoveries << "; still stopped at the end: " << r.unrecovered
     << "\n- service restarts: " << r.restarts << "; scenario passes: " << r.passes.size() << " (" << done
     << " done), RCM runs completed: " << runs << "\n";
  double max_rcm = 0.0;
  for (const PassResult& p : r.passes) max_rcm = std::max(max_rcm, p.max_rcm_error);
  if (runs > 0) md << "- largest max|x_c| of the completed RCM runs: " << fixed(1e3 * max_rcm, 3) << " mm\n";
  for (const auto& [service, offsets] : r.clock_offsets_seen) {
    md << "- " << service << " under libfaketime; its heartbeats' clock offset went";
    for (double o : offsets) {
      md << " ";
      if (std::abs(o) < 0.005) {
        md << "0";
      } else {
        md << (o > 0.0 ? "+" : "") << fixed(o, 2);
      }
    }
    md << " s\n";
  }
  if (r.split_buses) {
    md << "- datagrams through the relay: " << r.datagrams.received << " (" << r.datagrams.spared
       << " of the operator's channel spared)\n";
  }
  if (r.serial.forwarded + r.serial.cut > 0) {
    md << "- serial bytes: " << r.serial.forwarded << " passed, " << r.serial.flipped << " flipped, "
       << r.serial.dropped << " dropped, " << r.serial.cut << " lost while unplugged\n";
  }
  md << "- `trocar log check`:";
  for (const RecordingCheck& c : r.checks) {
    md << " bus " << c.bus << " "
       << (c.exit_code == 0   ? "pass"
           : c.exit_code == 1 ? std::to_string(c.violations) + " violation(s)"
           : c.exit_code == 2 ? "cannot check"
                              : "not available")
       << ";";
  }
  md << " **invariant violations: " << r.violations << "**\n";
  for (const std::string& e : r.errors) md << "- campaign error: " << e << "\n";
  return md.str();
}

void write_markdown_block(const std::string& path, const std::string& label, const std::string& block) {
  const std::string begin = "<!-- trocar chaos: " + label + " -->";
  const std::string end = "<!-- end trocar chaos: " + label + " -->";
  std::string text;
  {
    std::ifstream in(path);
    std::stringstream all;
    all << in.rdbuf();
    text = all.str();
  }
  const std::string replacement = begin + "\n" + block + end;
  const std::size_t b = text.find(begin);
  const std::size_t e = b == std::string::npos ? std::string::npos : text.find(end, b);
  if (b != std::string::npos && e != std::string::npos) {
    text.replace(b, e + end.size() - b, replacement);
  } else {
    if (!text.empty() && text.back() != '\n') text += '\n';
    text += "\n" + replacement + "\n";
  }
  std::ofstream out(path);
  out << text;
  if (!out) throw Error("chaos: cannot write " + path);
}

}  // namespace trocar::chaos
