#include "system_demo.hpp"

#include <unistd.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <ostream>
#include <set>
#include <sstream>
#include <vector>

#include "log_plot.hpp"
#include "scenario_observer.hpp"
#include "supervisor.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/scenario.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

namespace fs = std::filesystem;

constexpr int kDemoRealtimePriority = 20;  // SCHED_FIFO priority of the demo's control loops [-]

std::string joined(const JointVector& q) {
  std::ostringstream s;
  s << std::setprecision(17);
  for (int i = 0; i < q.size(); ++i) s << (i ? "," : "") << q[i];
  return s.str();
}

std::string timestamp() {
  const std::time_t now = std::time(nullptr);
  std::tm local{};
  localtime_r(&now, &local);
  char text[32];
  std::strftime(text, sizeof text, "%Y%m%d-%H%M%S", &local);
  return text;
}

std::string v_u_text(const Eigen::Vector4d& v) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(3) << "[" << v[0] << ", " << v[1] << ", " << v[2] << ", " << v[3] << "]";
  return s.str();
}

// Rounding noise would print as "-0.0000".
double shown(double x) { return std::abs(x) < 5e-9 ? 0.0 : x; }

std::string step_line(const StepFigures& s, int num_steps) {
  std::ostringstream line;
  line << "step " << s.index + 1 << "/" << num_steps << " " << s.kind;
  if (s.run_index >= 0) line << " (run " << s.run_index + 1 << ")";
  return line.str();
}

std::string step_figures(const StepFigures& s) {
  std::ostringstream line;
  line << std::scientific << std::setprecision(2) << s.result << " after " << std::fixed << std::setprecision(2)
       << s.duration << " s: ";
  line << std::scientific << std::setprecision(2);
  if (s.kind == "approach") {
    line << "tip error " << s.position_error << " m, axis error " << s.rotation_error << " rad";
  } else {
    if (s.v_u.squaredNorm() > 0.0) line << "v_u " << v_u_text(s.v_u) << ", ";
    line << "max|x_c| " << s.max_rcm_error << " m, depth " << std::fixed << std::setprecision(4)
         << shown(s.depth_start) << " -> " << shown(s.depth_end) << " m";
  }
  line << std::scientific << std::setprecision(2) << ", min clearance " << s.min_clearance << " m, joint margin "
       << std::fixed << std::setprecision(3) << s.min_joint_margin << " rad";
  if (s.safety_stops) line << ", " << s.safety_stops << " safety stop(s)";
  return line.str();
}

void print_table(const ObservedScenario& seen, const std::string& arm, std::ostream& out) {
  out << "\nscenario " << seen.scenario << " on " << arm << ": "
      << (seen.state == scenario_status_t::STATE_DONE ? "done" : "NOT COMPLETED") << " (" << seen.detail << ")\n";
  for (const StepFigures& s : seen.steps) {
    if (s.kind != "approach") continue;
    out << std::scientific << std::setprecision(2) << "approach: position error " << s.position_error
        << " m  axis error " << s.rotation_error << " rad  min clearance " << s.min_clearance << " m  ("
        << s.result << ")\n";
    break;
  }
  const bool any_run = std::any_of(seen.steps.begin(), seen.steps.end(),
                                   [](const StepFigures& s) { return s.kind == "move" && s.run_index >= 0; });
  if (!any_run) out << "  (the figures are where the arm stood when the step ended)\nNo RCM runs were made.\n";
  if (any_run) {
    out << "\n  v_u [m/s, rad/s x3]          max|x_c| m  rms|x_c| m  clearance m  depth start->end m    "
           "joint margin rad  stops\n";
  }
  for (const StepFigures& s : seen.steps) {
    if (s.kind != "move" || s.run_index < 0) continue;
    out << "  " << v_u_text(s.v_u) << "  " << std::scientific << std::setprecision(2) << s.max_rcm_error << "    "
        << s.rms_rcm_error << "    " << s.min_clearance << "     " << std::fixed << std::setprecision(4)
        << shown(s.depth_start) << " -> " << shown(s.depth_end) << "     " << std::setprecision(3)
        << s.min_joint_margin << "            " << s.safety_stops << (s.result == "done" ? "" : "  (" + s.result + ")")
        << "\n";
  }
  out << "joint states evaluated: " << seen.joint_states << ", safety stops: " << seen.safety_stops;
  if (seen.max_joint_limit_excess > 0.0) {
    out << ", a joint went " << seen.max_joint_limit_excess << " rad beyond its limit";
  }
  out << "\n";
}

}  // namespace

int run_system_demo(const SystemDemoOptions& options, std::ostream& out) {
  const Scenario scenario = load_scenario(options.scenario);
  const std::string arm_path = options.arm_override.empty() ? scenario.arm_path : options.arm_override;
  const ArmModel arm = load_arm_model(arm_path);
  if (scenario.start.size() != static_cast<int>(arm.joints.size())) {
    throw ConfigError("demo: " + scenario.source + ": start has " + std::to_string(scenario.start.size()) +
                      " joint angles but arm " + arm.name + " (" + arm_path + ") has " +
                      std::to_string(arm.joints.size()) + " joints");
  }
  if (options.arm_backend != "sim" && options.arm_backend != "firmware-sim") {
    throw ConfigError("demo: --arm-backend '" + options.arm_backend + "': expected 'sim' or 'firmware-sim'");
  }
  const bool firmware = options.arm_backend == "firmware-sim";
  const std::string url = service::resolve_lcm_url(options.lcm_url).url;
  const std::string bin = options.bin_dir.empty() ? executable_dir() : options.bin_dir;
  std::vector<std::string> executables = {"trocar-distance-monitor", "trocar-rcm-controller", "trocar-planner"};
  if (firmware) {
    executables.insert(executables.end(), {"trocar-firmware-sim", "trocar-bridge"});
  } else {
    executables.push_back("trocar-arm-sim");
  }
  // The firmware ELF the build makes beside bin/ (hardware_bridge/firmware/uno/).
  const fs::path elf = !options.firmware_elf.empty()
                           ? fs::path(options.firmware_elf)
                           : fs::path(bin) / ".." / "hardware_bridge" / "firmware" / "uno" / "trocar_firmware.elf";
  if (firmware && !fs::exists(elf)) {
    throw Error("demo: firmware ELF " + elf.lexically_normal().string() +
                " not found; build it (target trocar_firmware_uno) or pass --firmware-elf");
  }
  if (firmware && !fs::exists(options.calibration)) {
    throw ConfigError("demo: calibration file '" + options.calibration + "' not found (config/calibration/*.yaml)");
  }
  for (const std::string& exe : executables) {
    if (access((fs::path(bin) / exe).c_str(), X_OK) != 0) {
      throw Error("demo: executable " + (fs::path(bin) / exe).string() +
                  " not found or not executable; build it with scripts/build.sh");
    }
  }
  fs::create_directories(options.out_dir);
  const fs::path out_dir = fs::absolute(options.out_dir);
  // --record-dir: the recording's directory, default the out dir; one timestamped file per run.
  const fs::path record_dir = options.record_dir.empty() ? out_dir : fs::absolute(options.record_dir);
  if (options.record) fs::create_directories(record_dir);
  const std::string log_path =
      options.record ? (record_dir / ("trocar-demo-" + timestamp() + ".lcm")).string() : "";

  // Timeout: the runs and their returns, plus the approach and every hand-over, generously.
  double planned = 0.0;
  for (const RunSpec& run : scenario.runs) planned += 2.0 * run.duration;
  const double timeout = options.timeout > 0.0 ? options.timeout : 3.0 * planned + 180.0;

  service::SystemClock clock;
  service::LcmNode node(url, clock);
  ScenarioObserver observer(arm, scenario.incision, node);
  std::set<std::string> running;  // services whose heartbeat said "running"
  node.subscribe<heartbeat_t>("TROCAR_HEARTBEAT", [&running](const heartbeat_t& msg, const service::MessageInfo&) {
    if (msg.state.rfind("running", 0) == 0) running.insert(msg.service);
    return service::Verdict::accept();
  });
  service::install_stop_handlers();

  out << "trocar demo: scenario " << options.scenario << "\n  arm " << arm.name << " (" << arm_path << "), LCM "
      << url << "\n  service logs in " << (out_dir / "run").string() << "\n";
  Supervisor supervisor((out_dir / "run").string());
  const std::string url_flag = "--lcm-url=" + url;
  if (options.record) {
    supervisor.start({"lcm-logger", "lcm-logger", {"-q", "--lcm-url=" + url, log_path}});
    out << "  recording to " << log_path << "\n";
  }
  // Each service starts once the one it listens to runs: the monitor latches a stop when joint
  // states do not come, and the controller needs both.
  // `ready` overrides "its heartbeat says running" (the bridge says so before the link is up).
  auto start_and_wait = [&](const ServiceSpec& spec, const std::function<bool()>& ready = {}) {
    supervisor.start(spec);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
    while (ready ? !ready() : !running.count(spec.name)) {
      node.handle_timeout(20);
      if (service::stop_requested()) throw Error("demo: interrupted while starting " + spec.name);
      if (!supervisor.alive(spec.name) || std::chrono::steady_clock::now() > deadline) {
        supervisor.stop_all(5.0);
        throw Error("demo: " + spec.name + " did not report running within 15 s; see " +
                    (out_dir / "run" / "logs" / (spec.name + ".log")).string());
      }
    }
    std::string scheduling;
    for (const ServiceRecord& r : supervisor.services()) {
      if (r.name == spec.name) scheduling = r.scheduling;
    }
    out << "  " << spec.name << " running (" << scheduling << ")\n" << std::flush;
  };
  // The three fixed-rate loops get a real-time priority when the system allows it: on a shared
  // two-core machine a compiler can otherwise hold one off its CPU for longer than the 0.1-0.2 s
  // stale timeouts, and the monitor rightly stops the arm. The planner plans at normal priority.
  const int priority = options.realtime ? kDemoRealtimePriority : 0;
  if (firmware) {
    // The real firmware ELF in simavr, its UART on a pty that trocar-bridge opens with termios; the
    // bridge publishes the joint state from the pulses the firmware reports applying. The simulator
    // runs an AVR core in real time and hardly ever sleeps: below the control loops' priority, so
    // that it never holds one of them off its CPU, and above the rest of the machine.
    const fs::path pty = out_dir / "run" / "firmware.pty";
    fs::remove(pty);
    start_and_wait({"firmware_sim", (fs::path(bin) / "trocar-firmware-sim").string(),
                    {elf.lexically_normal().string(), "--pty-link", pty.string()}, priority / 2},
                   [&pty] { return fs::exists(pty); });
    start_and_wait({"bridge", (fs::path(bin) / "trocar-bridge").string(),
                    {url_flag, "--port", pty.string(), "--transport", "termios", "--auto-arm", "--arm", arm_path,
                     "--calibration", options.calibration, "--initial-rad", joined(scenario.start)},
                    priority},
                   [&observer] { return observer.observed().joint_states > 0; });
  } else {
    start_and_wait({"arm_sim", (fs::path(bin) / "trocar-arm-sim").string(),
                    {url_flag, "--arm", arm_path, "--initial-rad", joined(scenario.start)}, priority});
  }
  start_and_wait({"distance_monitor", (fs::path(bin) / "trocar-distance-monitor").string(),
                  {url_flag, "--arm", arm_path, "--scenario", scenario.source}, priority});
  start_and_wait({"rcm_controller", (fs::path(bin) / "trocar-rcm-controller").string(),
                  {url_flag, "--arm", arm_path, "--scenario", scenario.source}, priority});
  supervisor.start({"planner", (fs::path(bin) / "trocar-planner").string(),
                    {url_flag, "--arm", arm_path, "--scenario", scenario.source, "--exit-when-done"}});
  out << "\n";

  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
  std::size_t announced = 0;  // steps whose start line was printed
  std::size_t reported = 0;   // steps whose figures were printed
  std::string failure;
  double finished_at = -1.0;
  while (true) {
    node.handle_timeout(50);
    const ObservedScenario& seen = observer.observed();
    // A step's figures are final once the next step (or the end) was announced.
    const std::size_t complete = observer.finished() ? seen.steps.size() : (seen.steps.empty() ? 0 : seen.steps.size() - 1);
    for (; reported < complete; ++reported) {
      if (reported >= announced) {
        out << "[" << std::fixed << std::setprecision(1) << std::setw(6) << elapsed() << " s] "
            << step_line(seen.steps[reported], seen.num_steps) << "\n";
        announced = reported + 1;
      }
      out << "          " << step_figures(seen.steps[reported]) << "\n" << std::flush;
    }
    for (; announced < seen.steps.size(); ++announced) {
      out << "[" << std::fixed << std::setprecision(1) << std::setw(6) << elapsed() << " s] "
          << step_line(seen.steps[announced], seen.num_steps) << "\n" << std::flush;
    }
    if (observer.finished()) {
      if (finished_at < 0.0) finished_at = elapsed();
      if (elapsed() - finished_at > 0.5) break;  // let the recording catch the last messages
      continue;
    }
    if (service::stop_requested()) {
      failure = "interrupted";
      break;
    }
    if (elapsed() > timeout) {
      failure = "timed out after " + std::to_string(static_cast<int>(timeout)) + " s";
      break;
    }
    std::string gone;
    for (const ServiceRecord& r : supervisor.services()) {
      if (r.name != "lcm-logger" && !supervisor.alive(r.name)) gone = r.name;
    }
    if (!gone.empty()) {
      // The planner exits right after its last status: give that datagram time to arrive.
      const auto drain_until = std::chrono::steady_clock::now() + std::chrono::seconds(1);
      while (!observer.finished() && std::chrono::steady_clock::now() < drain_until) node.handle_timeout(20);
      if (observer.finished()) continue;
      failure = gone + " exited before the scenario ended; see its log in " + (out_dir / "run" / "logs").string();
      break;
    }
  }
  supervisor.stop_all(5.0);
  if (!failure.empty()) out << "demo stopped: " << failure << "\n";

  print_table(observer.observed(), arm.name, out);
  const std::string summary_path = (out_dir / "summary.json").string();
  std::ofstream file(summary_path);
  if (!file) throw Error("demo: cannot write " + summary_path);
  nlohmann::json summary = nlohmann::json::parse(summary_json(observer.observed(), arm.name, log_path));
  summary["arm_backend"] = options.arm_backend;
  file << summary.dump(2) << "\n";
  out << "\nsummary: " << summary_path << "\n";
  if (!log_path.empty()) out << "recording: " << log_path << "\n";

  // Figures of the recording (`trocar log plot`, docs/logs.md); a plotting problem is reported, not fatal.
  if (!log_path.empty() && options.plots) {
    file.close();
    try {
      LogPlotOptions plot;
      plot.log = log_path;
      plot.out_dir = (out_dir / "plots").string();
      plot.arm = arm_path;
      plot.summary = summary_path;
      plot_log(plot, out);
    } catch (const Error& e) {
      out << "plots: not made: " << e.what() << "\n";
    }
  }
  return failure.empty() && observer.succeeded() ? 0 : 1;
}

}  // namespace trocar
