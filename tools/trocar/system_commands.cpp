#include "system_commands.hpp"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <ostream>

#include "record.hpp"
#include "trocar/error.hpp"
#include "trocar/launch/launcher.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"

namespace trocar {
namespace {

namespace fs = std::filesystem;
using launch::log_tail;
using launch::ServiceExit;
using launch::ServiceRecord;
using launch::Supervisor;

std::string fixed(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

}  // namespace

launch::SystemDescription up_system(const UpOptions& options) {
  launch::SystemConfig config = options.system;
  config.run_dir = options.run_dir;
  if (!options.record_dir.empty()) {
    std::error_code ec;
    fs::create_directories(options.record_dir, ec);
    if (ec) throw Error("up: cannot create --record dir '" + options.record_dir + "': " + ec.message());
    config.recording = recording_path(options.record_dir, std::time(nullptr));
  }
  config.planner_optional = true;
  return launch::describe_system(config);
}

int run_up(const UpOptions& options, std::ostream& out) {
  if (!std::isfinite(options.timeout) || options.timeout <= 0.0) {
    throw InvalidArgument("up: --timeout " + std::to_string(options.timeout) + " s: expected a positive value");
  }
  // A session of its own: a recording of another run replayed onto this bus is refused (bad_mac).
  UpOptions run = options;
  run.system.session = launch::begin_run_session();
  const launch::SystemDescription system = up_system(run);
  for (const std::string& note : system.notes) out << "note: " << note << "\n";
  const std::string& url = system.lcm_url;
  const std::string& prefix = options.system.channel_prefix;

  service::SystemClock clock;
  service::LcmNode node(url, clock);  // listening before the first heartbeat is sent
  launch::BusWatch watch(node, prefix, clock);
  Supervisor supervisor(options.run_dir);     // refuses a run dir whose services are alive
  launch::refuse_other_systems(node, watch);  // two controllers must never drive one arm
  supervisor.set_bus({url, prefix, system.session});
  out << "starting in " << options.run_dir << " on " << node.url()
      << (prefix.empty() ? "" : " with channel prefix " + prefix) << ", bus session " << system.session << "\n";

  // One at a time, each once the one before is ready (its heartbeat from the PID started here
  // says "running"); lcm-logger sends no heartbeat: started first, not waited for.
  launch::LaunchSettings settings;
  settings.ready_timeout = options.timeout;
  settings.on_started = [&out](const launch::ServiceLaunch& s, const ServiceRecord& record) {
    char line[64];
    std::snprintf(line, sizeof line, "  %-18s pid %-8d ", s.spec.name.c_str(), static_cast<int>(record.pid));
    out << line << "log " << record.log_path << ", scheduling " << record.scheduling << "\n" << std::flush;
  };
  settings.on_ready = [&out](const launch::ServiceLaunch&, const ServiceRecord&, double seconds) {
    out << "    running after " << fixed(seconds, 1) << " s\n" << std::flush;
  };
  const double start = static_cast<double>(service::monotonic_ns()) * 1e-9;
  try {
    launch::start_system(system, supervisor, node, watch, settings);
  } catch (const launch::LaunchError& e) {
    out << "up: " << e.what() << "\nstopping what was started:\n";
    for (const ServiceExit& x : supervisor.stop_all()) out << "  " << x.name << ": " << x.describe() << "\n";
    return 1;
  }
  const double elapsed = static_cast<double>(service::monotonic_ns()) * 1e-9 - start;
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
