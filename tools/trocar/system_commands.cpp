#include "system_commands.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <ostream>

#include "status.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

namespace fs = std::filesystem;

//! Executable, heartbeat name and whether `up` must have it.
struct ServiceBinary {
  const char* executable;
  const char* name;
};
constexpr ServiceBinary kArmSim{"trocar-arm-sim", "arm_sim"};
constexpr ServiceBinary kMonitor{"trocar-distance-monitor", "distance_monitor"};
constexpr ServiceBinary kController{"trocar-rcm-controller", "rcm_controller"};
constexpr ServiceBinary kPlanner{"trocar-planner", "planner"};
constexpr const char* kLoggerName = "lcm_logger";

std::string joined(const JointVector& q) {
  std::string out;
  char text[40];
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    std::snprintf(text, sizeof text, "%.17g", q[i]);
    if (i > 0) out += ',';
    out += text;
  }
  return out;
}

std::string fixed(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

bool executable_exists(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec) && !find_on_path(path).empty();
}

}  // namespace

std::vector<ServiceSpec> up_services(const UpOptions& options, std::vector<std::string>& notes) {
  if (options.scenario.empty()) throw InvalidArgument("up: --scenario is empty: expected a scenario YAML");
  const Scenario scenario = load_scenario(options.scenario);
  const std::string arm_path = options.arm.empty() ? scenario.arm_path : options.arm;
  const ArmModel arm = load_arm_model(arm_path);
  if (scenario.start.size() != arm.dof()) {
    throw ConfigError("up: scenario " + options.scenario + " start has " + std::to_string(scenario.start.size()) +
                      " joint angles, arm " + arm_path + " has " + std::to_string(arm.dof()) +
                      " joints: expected equal counts");
  }
  const std::string bin_dir = options.bin_dir.empty() ? executable_dir() : options.bin_dir;
  const std::string url = service::resolve_lcm_url(options.lcm_url).url;
  std::vector<std::string> common = {"--lcm-url", url};
  if (!options.channel_prefix.empty()) {
    SystemChannels::with_prefix(options.channel_prefix);  // validates the characters
    common.insert(common.end(), {"--channel-prefix", options.channel_prefix});
  }
  const std::string scenario_path = fs::absolute(options.scenario).lexically_normal().string();
  const std::string arm_abs = fs::absolute(arm_path).lexically_normal().string();

  std::vector<ServiceSpec> specs;
  if (!options.record_dir.empty()) {
    const std::string logger = find_on_path("lcm-logger");
    if (logger.empty()) throw Error("up: --record needs lcm-logger, not found on $PATH");
    const std::string dir = fs::absolute(options.record_dir).lexically_normal().string();
    // lcm-logger 1.3.1: -l is rejected, and --increment/--strftime swallow the file name.
    specs.push_back({kLoggerName, logger, {"-i", "-s", "--lcm-url=" + url, dir + "/trocar-%Y%m%d-%H%M%S.lcm"}});
  }
  // The three fixed-rate loops, as in `trocar demo`: on a loaded machine a compiler can otherwise
  // hold one off its CPU for longer than the 0.1-0.2 s stale timeouts. The planner plans at normal
  // priority.
  const int priority = options.realtime ? kUpRealtimePriority : 0;
  auto add = [&](const ServiceBinary& binary, std::vector<std::string> args, int realtime_priority) {
    const std::string path = (fs::path(bin_dir) / binary.executable).string();
    if (!executable_exists(path)) {
      throw Error("up: " + std::string(binary.executable) + " not found in " + bin_dir +
                  ": expected the service beside trocar (build it, or pass --bin-dir)");
    }
    args.insert(args.end(), common.begin(), common.end());
    specs.push_back({binary.name, path, std::move(args), realtime_priority});
  };
  add(kArmSim, {"--arm", arm_abs, "--initial-rad", joined(scenario.start)}, priority);
  add(kMonitor, {"--arm", arm_abs, "--scenario", scenario_path}, priority);
  add(kController, {"--arm", arm_abs, "--scenario", scenario_path}, priority);
  if (options.planner) {
    const std::string planner = (fs::path(bin_dir) / kPlanner.executable).string();
    if (executable_exists(planner)) {
      add(kPlanner, {"--arm", arm_abs, "--scenario", scenario_path}, 0);
    } else {
      notes.push_back(std::string(kPlanner.executable) + " is not built in " + bin_dir + ": skipped");
    }
  }
  return specs;
}

int run_up(const UpOptions& options, std::ostream& out) {
  if (!std::isfinite(options.timeout) || options.timeout <= 0.0) {
    throw InvalidArgument("up: --timeout " + std::to_string(options.timeout) + " s: expected a positive value");
  }
  std::vector<std::string> notes;
  const std::vector<ServiceSpec> specs = up_services(options, notes);
  for (const std::string& note : notes) out << "note: " << note << "\n";
  if (!options.record_dir.empty()) {
    std::error_code ec;
    fs::create_directories(options.record_dir, ec);
    if (ec) throw Error("up: cannot create --record dir '" + options.record_dir + "': " + ec.message());
  }

  const SystemChannels channels = SystemChannels::with_prefix(options.channel_prefix);
  service::SystemClock clock;
  service::LcmNode node(options.lcm_url, clock);  // listening before the first heartbeat is sent
  SystemMonitor monitor(node, channels, clock);

  Supervisor supervisor(options.run_dir);  // refuses a run dir whose services are alive
  out << "starting in " << options.run_dir << " on " << node.url() << "\n";
  auto fail = [&](const std::string& why) {
    out << "up: " << why << "\nstopping what was started:\n";
    for (const ServiceExit& e : supervisor.stop_all()) out << "  " << e.name << ": " << e.describe() << "\n";
    return 1;
  };
  auto now_s = [] { return static_cast<double>(service::monotonic_ns()) * 1e-9; };
  const double start = now_s();
  // One at a time, each once the one before says "running" (from the PID started here): the
  // monitor latches a stop when no joint state arrives within 0.2 s of its start, and the
  // controller needs the monitor's verdicts. lcm-logger sends no heartbeat: started first, not waited for.
  for (const ServiceSpec& spec : specs) {
    const pid_t pid = supervisor.start(spec);
    const ServiceRecord record = supervisor.services().back();
    char line[64];
    std::snprintf(line, sizeof line, "  %-18s pid %-8d ", spec.name.c_str(), static_cast<int>(pid));
    out << line << "log " << record.log_path << ", scheduling " << record.scheduling << "\n" << std::flush;
    if (spec.name == kLoggerName) continue;
    const double started = now_s();
    while (!monitor.has_run(spec.name, pid)) {
      try {
        supervisor.check_running();
      } catch (const Error& e) {
        return fail(e.what());
      }
      if (service::stop_requested()) return fail("interrupted while waiting for " + spec.name + " to start");
      if (now_s() - started > options.timeout) {
        return fail("no \"running\" heartbeat on " + channels.heartbeat + " from " + spec.name + " within " +
                    fixed(options.timeout, 1) + " s of its start (see its log " + record.log_path + ")");
      }
      node.handle_timeout(50);
    }
    out << "    running after " << fixed(now_s() - started, 1) << " s\n" << std::flush;
  }
  const double elapsed = now_s() - start;
  out << "up: all services running after " << fixed(elapsed, 1) << " s; `trocar status --run-dir " << options.run_dir
      << "` shows them, `trocar down --run-dir " << options.run_dir << "` stops them\n";
  supervisor.detach();
  return 0;
}

int run_down(const DownOptions& options, std::ostream& out) {
  if (!std::isfinite(options.timeout) || options.timeout <= 0.0) {
    throw InvalidArgument("down: --timeout " + std::to_string(options.timeout) + " s: expected a positive value");
  }
  const std::vector<ServiceRecord> records = Supervisor::read_run_dir(options.run_dir);
  if (records.empty()) {
    out << "down: no services recorded in " << options.run_dir << " (nothing to stop)\n";
    return 0;
  }
  const std::vector<ServiceExit> exits = Supervisor::stop_run_dir(options.run_dir, options.timeout);
  bool all_gone = true;
  for (const ServiceExit& e : exits) {
    char head[64];
    std::snprintf(head, sizeof head, "  %-18s pid %-8d ", e.name.c_str(), static_cast<int>(e.pid));
    out << head << e.describe() << "\n";
    for (const ServiceRecord& r : records) {
      // A service's last words (e.g. "stopping (signal 15) after ... rejected=0"): its exit code is
      // not ours to read, since `trocar up` that started it has exited.
      const std::string last = r.name == e.name ? log_tail(r.log_path, 1) : std::string();
      if (!last.empty()) out << "  " << last << "\n";
    }
    all_gone = all_gone && e.gone;
  }
  out << (all_gone ? "down: all stopped, " + options.run_dir + "/services.json removed\n"
                   : std::string("down: some services could not be stopped\n"));
  return all_gone ? 0 : 1;
}

}  // namespace trocar
