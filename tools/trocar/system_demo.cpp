#include "system_demo.hpp"

#include <unistd.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <memory>
#include <ostream>
#include <sstream>
#include <vector>

#include "log_command.hpp"
#include "log_plot.hpp"
#include "scenario_observer.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/launch/launcher.hpp"
#include "trocar/scenario.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/stop_signal.hpp"
#include "trocar/view/replay.hpp"
#include "trocar/view/view_server.hpp"

namespace trocar {
namespace {

namespace fs = std::filesystem;

constexpr double kDemoReadyTimeout = 15.0;  // each service must be ready within this of its start [s]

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
  // A bus of its own unless --lcm-url names one: on the default URL the demo would join whatever
  // system already runs there ($LCM_DEFAULT_URL included), and two controllers would drive one arm.
  const bool own_bus = options.system.lcm_url.empty();
  fs::create_directories(options.out_dir);
  const fs::path out_dir = fs::absolute(options.out_dir);
  const fs::path run_dir = out_dir / "run";
  // --record-dir: the recording's directory, default the out dir; one timestamped file per run.
  const fs::path record_dir = options.record_dir.empty() ? out_dir : fs::absolute(options.record_dir);
  if (options.record) fs::create_directories(record_dir);
  const std::string log_path =
      options.record ? (record_dir / ("trocar-demo-" + timestamp() + ".lcm")).string() : "";

  std::string key_note;
  launch::ensure_bus_key((run_dir / "bus.key").string(), &key_note);
  launch::SystemConfig config = options.system;
  if (own_bus) config.lcm_url = launch::free_lcm_url();
  config.run_dir = run_dir.string();
  config.recording = log_path;
  config.planner = true;
  config.planner_optional = false;
  config.planner_exits_when_done = true;
  config.die_with_parent = true;  // no service outlives the demo, even a killed one
  config.channel_prefix.clear();   // the observer listens to the standard channel names
  config.session = launch::begin_run_session();  // a key of its own: no other run's recording is taken
  const launch::SystemDescription system = launch::describe_system(config);
  const Scenario& scenario = system.scenario;
  const ArmModel& arm = system.arm;
  const std::string arm_path = options.system.arm.empty() ? scenario.arm_path : options.system.arm;
  const std::string& url = system.lcm_url;

  // Timeout: the runs and their returns, plus the approach and every hand-over, generously.
  double planned = 0.0;
  for (const RunSpec& run : scenario.runs) planned += 2.0 * run.duration;
  for (const ScenarioStep& step : scenario.steps) {
    if (step.kind == StepKind::kHandsOn || step.kind == StepKind::kHold) planned += step.duration;
  }
  const double timeout = options.timeout > 0.0 ? options.timeout : 3.0 * planned + 180.0;

  service::SystemClock clock;
  service::LcmNode node(url, clock);
  ScenarioObserver observer(arm, scenario.incision, node);
  launch::BusWatch watch(node, "", clock);
  service::install_stop_handlers();

  out << "trocar demo: scenario " << options.system.scenario << "\n  arm " << arm.name << " (" << arm_path
      << "), LCM " << url << (own_bus ? " (a bus of its own)" : "") << "\n  service logs in " << run_dir.string()
      << "\n  bus session " << system.session << "\n";
  if (!key_note.empty()) out << "  note: " << key_note << "\n";
  launch::Supervisor supervisor(run_dir.string());
  if (!own_bus) launch::refuse_other_systems(node, watch);
  supervisor.set_bus({url, "", system.session});
  if (options.record) out << "  recording to " << log_path << "\n";
  // --view: the live view on the demo's bus, read-only, from before the first service starts.
  std::unique_ptr<view::ViewServer> viewer;
  if (options.view) {
    view::ViewServerOptions view_options;
    view_options.lcm_url = url;
    view_options.port = options.view_port;
    viewer = std::make_unique<view::ViewServer>(view_options, node.key());
    out << "  live view: " << viewer->start() << "\n" << std::flush;
  }
  launch::LaunchSettings settings;
  settings.ready_timeout = kDemoReadyTimeout;
  settings.on_ready = [&out](const launch::ServiceLaunch& s, const launch::ServiceRecord& record, double) {
    out << "  " << s.spec.name << " running (" << record.scheduling << ")\n" << std::flush;
  };
  try {
    launch::start_system(system, supervisor, node, watch, settings);
  } catch (const launch::LaunchError& e) {
    throw Error(std::string("demo: ") + e.what());
  }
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
    for (const launch::ServiceRecord& r : supervisor.services()) {
      if (r.name != launch::kLoggerName && !supervisor.alive(r.name)) gone = r.name;
    }
    if (!gone.empty()) {
      // The planner exits right after its last status: give that datagram time to arrive.
      const auto drain_until = std::chrono::steady_clock::now() + std::chrono::seconds(1);
      while (!observer.finished() && std::chrono::steady_clock::now() < drain_until) node.handle_timeout(20);
      if (observer.finished()) continue;
      failure = gone + " exited before the scenario ended; see its log in " + (run_dir / "logs").string();
      break;
    }
  }
  supervisor.stop_all(5.0);
  if (viewer) viewer->stop();
  if (!failure.empty()) out << "demo stopped: " << failure << "\n";

  print_table(observer.observed(), arm.name, out);
  const std::string summary_path = (out_dir / "summary.json").string();
  std::ofstream file(summary_path);
  if (!file) throw Error("demo: cannot write " + summary_path);
  DemoSummary summary = to_summary(observer.observed(), arm.name, log_path);
  summary.arm_path = arm_path;
  summary.arm_backend = launch::to_string(options.system.backend);
  // The run's own recording checked independently (`trocar log check`); the verdict goes into the summary.
  std::string summary_text = summary_json(summary);
  if (nlohmann::json doc = nlohmann::json::parse(summary_text, nullptr, false); doc.is_object()) {
    doc["bus_session"] = system.session;  // `trocar log check --session` of this run's recording
    summary_text = doc.dump(2) + "\n";
  }
  const int check = log_path.empty() ? 0 : check_demo_recording(log_path, arm_path, summary_text, out);
  // A hands-on scenario: its figures from the recording, passivity recomputed at every sample (a
  // violation fails the demo); a scenario without HANDS_ON adds nothing.
  const int hands_on = log_path.empty() ? 2 : add_hands_on_figures(log_path, summary_text, out);
  file << summary_text;
  out << "\nsummary: " << summary_path << "\n";
  if (!log_path.empty()) out << "recording: " << log_path << "\n";
  // --view: the replay of the recording in one HTML file beside summary.json (`trocar log view`).
  if (options.view && !log_path.empty()) {
    try {
      view::ReplayOptions replay;
      replay.recording = log_path;
      replay.output = (out_dir / "run.html").string();
      const view::ReplayReport r = view::write_replay(replay);
      out << "replay: " << replay.output << " (" << r.bytes / 1024 << " KiB, " << r.frames << " frames)\n";
    } catch (const Error& e) {
      out << "replay: not made: " << e.what() << "\n";
    }
  }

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
  return failure.empty() && observer.succeeded() && check == 0 && hands_on != 1 ? 0 : 1;
}

}  // namespace trocar
