#include "record.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <lcm/lcm-cpp.hpp>
#include <ostream>
#include <vector>

#include "supervisor.hpp"
#include "trocar/error.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/stop_signal.hpp"

extern char** environ;

namespace trocar {
namespace {

namespace fs = std::filesystem;

std::string fixed(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

double now_s() { return static_cast<double>(service::monotonic_ns()) * 1e-9; }

//! How a waitpid() status reads.
std::string describe_status(int status) {
  if (WIFEXITED(status)) return "exited with code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "killed by signal " + std::to_string(WTERMSIG(status));
  return "ended (status " + std::to_string(status) + ")";
}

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

//! Starts `argv` in its own process group, stdin from /dev/null, stdout and stderr inherited.
pid_t spawn_logger(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none, all;
  sigemptyset(&none);
  sigfillset(&all);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &all);
  posix_spawnattr_setpgroup(&attr, 0);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETPGROUP);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argv[0], &actions, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0) throw Error("record: cannot start " + args[0] + ": " + std::strerror(rc));
  return pid;
}

//! Waits up to `timeout_s` [s] for `pid`; true (and `status` set) once it has ended.
bool wait_for(pid_t pid, double timeout_s, int& status) {
  const double deadline = now_s() + timeout_s;
  for (;;) {
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) return true;
    if (r < 0 && errno != EINTR) return true;  // not our child any more: nothing left to wait for
    if (now_s() > deadline) return false;
    ::usleep(20'000);
  }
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
  const std::string logger = find_on_path(options.logger);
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

  service::install_stop_handlers();
  // lcm-logger 1.3.1: -l is rejected (only --lcm-url= works); -q keeps its stdout quiet, errors
  // still reach stderr. The file name is chosen here, so no -s/-i.
  const pid_t pid = spawn_logger({logger, "-q", "--lcm-url=" + url, path});
  out << "recording " << url << " into " << path << " ("
      << (options.duration > 0.0 ? "for " + fixed(options.duration, 1) + " s, " : std::string())
      << "Ctrl-C to stop)\n"
      << std::flush;

  const double start = now_s();
  int status = 0;
  bool ended = false;
  while (!service::stop_requested() && (options.duration <= 0.0 || now_s() - start < options.duration)) {
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) {
      ended = true;
      break;
    }
    ::usleep(50'000);
  }
  const double elapsed = now_s() - start;
  if (ended) {
    out << "record: lcm-logger " << describe_status(status) << " after " << fixed(elapsed, 1)
        << " s, expected it to run until stopped (see its message above)\n";
  } else {
    ::kill(pid, SIGINT);  // lcm-logger flushes and closes the file on SIGINT
    if (!wait_for(pid, 5.0, status)) {
      ::kill(pid, SIGKILL);
      wait_for(pid, 5.0, status);
      out << "record: lcm-logger did not stop within 5 s of SIGINT and was killed; the file may end early\n";
    }
  }

  if (!fs::exists(path, ec)) {
    out << "record: no recording was written (" << path << " does not exist)\n";
    return 1;
  }
  const LogSummary summary = summarize_log(path);
  out << "recorded " << summary.events << " events on " << summary.channels.size() << " channels in "
      << fixed(elapsed, 1) << " s (" << fixed(static_cast<double>(summary.bytes) / 1e6, 2) << " MB): " << path
      << "\n";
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
