#include "record.hpp"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <lcm/lcm-cpp.hpp>
#include <ostream>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/launch/process.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/session_key.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

namespace fs = std::filesystem;

std::string fixed(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

double now_s() { return static_cast<double>(service::monotonic_ns()) * 1e-9; }

//! Fails unless a file can be created in `dir` (a root user passes access(W_OK) even on a
//! read-only file system, so this creates and removes the very file lcm-logger will write).
void check_writable(const std::string& dir, const std::string& path) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw Error("record: --out " + dir + " is not writable: cannot create " + path + ": " + std::strerror(errno) +
                "; expected a directory this user can write");
  }
  ::close(fd);
  ::unlink(path.c_str());
}

}  // namespace

std::string recording_path(const std::string& dir, std::time_t now) {
  std::tm local{};
  localtime_r(&now, &local);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &local);
  const std::string base = (fs::path(dir) / ("trocar-" + std::string(stamp))).string();
  std::string path = base + ".lcm";
  std::error_code ec;
  for (int n = 2; fs::exists(path, ec); ++n) path = base + "-" + std::to_string(n) + ".lcm";
  return path;
}

LogSummary summarize_log(const std::string& path) {
  LogSummary summary;
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec) throw Error("record: cannot read recording " + path + ": " + ec.message());
  summary.bytes = static_cast<int64_t>(size);
  lcm::LogFile log(path, "r");
  if (!log.good()) throw Error("record: cannot open recording " + path + " with lcm::LogFile");
  int64_t first = 0, last = 0;
  while (const lcm::LogEvent* event = log.readNextEvent()) {
    if (summary.events == 0) first = event->timestamp;
    last = event->timestamp;
    ++summary.events;
    ++summary.channels[event->channel];
  }
  summary.seconds = summary.events > 1 ? static_cast<double>(last - first) * 1e-6 : 0.0;
  return summary;
}

int run_record(const RecordOptions& options, std::ostream& out) {
  if (!std::isfinite(options.duration) || options.duration < 0.0) {
    throw InvalidArgument("record: --duration " + std::to_string(options.duration) +
                          " s: expected a finite value >= 0 (0 = until Ctrl-C)");
  }
  const std::string logger = launch::find_on_path(options.logger);
  if (logger.empty() || ::access(logger.c_str(), X_OK) != 0) {
    throw Error("record: " + options.logger + " not found" +
                (options.logger.find('/') == std::string::npos ? " on $PATH" : "") +
                ": expected LCM's logger; install liblcm-bin (scripts/setup.sh does)");
  }
  if (options.out_dir.empty()) throw InvalidArgument("record: --out is empty: expected a directory");
  std::error_code ec;
  fs::create_directories(options.out_dir, ec);
  if (ec) {
    throw Error("record: cannot create --out directory " + options.out_dir + ": " + ec.message() +
                "; expected a directory this user can write");
  }
  const std::string dir = fs::absolute(options.out_dir).lexically_normal().string();
  const std::string path = recording_path(dir, std::time(nullptr));
  check_writable(options.out_dir, path);
  const std::string url = service::resolve_lcm_url(options.lcm_url).url;
  // The run's session (global --session or $TROCAR_BUS_SESSION) beside the recording, so that
  // `trocar log info|check` verify its MACs with the key it was signed with.
  const std::optional<service::SessionNonce> session = service::resolve_session("");
  if (session) service::write_session_file(service::session_file_for(path), *session);

  service::install_stop_handlers();
  // lcm-logger 1.3.1: -l is rejected (only --lcm-url= works); -q keeps its stdout quiet, errors
  // still reach stderr (inherited). Its own process group: the terminal's Ctrl-C reaches only
  // `trocar`, which then stops it with SIGINT so that it flushes. The file name is chosen here.
  launch::SpawnOptions spawn;
  spawn.executable = logger;
  spawn.args = {"-q", "--lcm-url=" + url, path};
  spawn.group = launch::ProcessGroup::kOwnGroup;
  spawn.die_with_parent = true;
  launch::Process process(spawn);
  out << "recording " << url << " into " << path << " ("
      << (options.duration > 0.0 ? "for " + fixed(options.duration, 1) + " s, " : std::string()) << "Ctrl-C to stop)\n";
  if (session)
    out << "bus session " << service::session_hex(*session) << " written to " << service::session_file_for(path)
        << "\n";
  out << std::flush;

  const double start = now_s();
  bool ended = false;
  while (!service::stop_requested() && (options.duration <= 0.0 || now_s() - start < options.duration)) {
    if (!process.running()) {
      ended = true;
      break;
    }
    ::usleep(50'000);
  }
  const double elapsed = now_s() - start;
  if (ended) {
    out << "record: lcm-logger " << process.exit_status()->describe() << " after " << fixed(elapsed, 1)
        << " s, expected it to run until stopped (see its message above)\n";
  } else {
    const launch::ProcessExit exit = process.stop(SIGINT, 5.0);  // lcm-logger flushes and closes on SIGINT
    if (exit.killed) {
      out << "record: lcm-logger did not stop within 5 s of SIGINT and was killed; the file may end early\n";
    }
  }

  if (!fs::exists(path, ec)) {
    out << "record: no recording was written (" << path << " does not exist)\n";
    return 1;
  }
  const LogSummary summary = summarize_log(path);
  out << "recorded " << summary.events << " events on " << summary.channels.size() << " channels in "
      << fixed(elapsed, 1) << " s (" << fixed(static_cast<double>(summary.bytes) / 1e6, 2) << " MB): " << path << "\n";
  for (const auto& [channel, count] : summary.channels) {
    char line[160];
    std::snprintf(line, sizeof line, "  %-28s %10lld\n", channel.c_str(), static_cast<long long>(count));
    out << line;
  }
  if (summary.events == 0) {
    out << "record: no message heard on " << url << ": is the system running there (`trocar status`)?\n";
    return 1;
  }
  return ended ? 1 : 0;
}

}  // namespace trocar
