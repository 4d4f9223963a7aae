#include "trocar/launch/supervisor.hpp"

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/file.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "trocar/error.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar::launch {
namespace {

namespace fs = std::filesystem;

constexpr const char* kServicesFile = "services.json";

double monotonic_s() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

int64_t wall_utime() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

std::string local_time_text(int64_t utime) {
  const time_t seconds = static_cast<time_t>(utime / 1'000'000);
  tm local{};
  localtime_r(&seconds, &local);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%d %H:%M:%S", &local);
  return text;
}

void sleep_s(double seconds) {
  const auto whole = static_cast<time_t>(seconds);
  timespec ts{whole, static_cast<long>((seconds - static_cast<double>(whole)) * 1e9)};
  nanosleep(&ts, nullptr);  // EINTR: the caller's loop re-checks
}

//! /proc/<pid>/stat: state letter and start time [ticks]; false when the process does not exist.
bool proc_stat(pid_t pid, char& state, int64_t& start_ticks) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  if (!std::getline(in, line)) return false;
  // The command name (field 2) is in parentheses and may hold spaces: parse after the last ')'.
  const auto close = line.rfind(')');
  if (close == std::string::npos) return false;
  std::istringstream rest(line.substr(close + 1));
  std::string field;
  rest >> state;
  // Fields 4..21 are skipped; field 22 is starttime.
  for (int i = 4; i <= 21 && rest >> field; ++i) {
  }
  rest >> start_ticks;
  return static_cast<bool>(rest);
}

bool valid_name(const std::string& name) {
  if (name.empty() || name.size() > 64) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
  });
}

ServiceExit exit_of(const ServiceRecord& record, const ProcessExit& e) {
  ServiceExit out;
  static_cast<ProcessExit&>(out) = e;
  out.name = record.name;
  out.pid = record.pid;
  return out;
}

//! Signals the process group when `pid` leads one (it does: setsid), else the process only.
void signal_service(pid_t pid, int signal_number) {
  if (getpgid(pid) == pid) {
    ::kill(-pid, signal_number);
  } else {
    ::kill(pid, signal_number);
  }
}

//! Blocks SIGINT, SIGTERM and SIGHUP for its lifetime; pending ones are delivered afterwards.
class BlockStopSignals {
 public:
  BlockStopSignals() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &set, &old_);
  }
  ~BlockStopSignals() { pthread_sigmask(SIG_SETMASK, &old_, nullptr); }
  BlockStopSignals(const BlockStopSignals&) = delete;
  BlockStopSignals& operator=(const BlockStopSignals&) = delete;

 private:
  sigset_t old_{};
};

nlohmann::json to_json(const ServiceRecord& r) {
  return {{"name", r.name},
          {"pid", r.pid},
          {"executable", r.executable},
          {"args", r.args},
          {"start_utime", r.start_utime},
          {"start_time", r.start_time},
          {"log", r.log_path},
          {"proc_start_ticks", r.proc_start_ticks}};
}

}  // namespace

std::string ServiceExit::describe() const {
  std::ostringstream out;
  char secs[32];
  std::snprintf(secs, sizeof secs, "%.2f s", seconds);
  if (!was_running) {
    if (!status_known) return "was not running";
    out << "had already ended: ";
  }
  if (!gone) {
    out << "could not be stopped (still running after SIGKILL)";
    return out.str();
  }
  if (!status_known) {
    out << (killed ? "killed with SIGKILL after the timeout" : "stopped after SIGTERM") << " (" << secs << ")";
    return out.str();
  }
  if (exited) {
    out << "exited with code " << code;
    if (was_running) out << (killed ? " (SIGKILL after the timeout, " : " (after SIGTERM, ") << secs << ")";
  } else if (signal != 0) {
    out << "killed by " << signal_name(signal);
    if (killed) out << " after the timeout";
    if (was_running) out << " (" << secs << ")";
  } else {
    out << "ended";
  }
  return out.str();
}

Supervisor::Supervisor(std::string run_dir) : run_dir_(std::move(run_dir)) {
  if (run_dir_.empty()) throw Error("supervisor: run dir is empty: expected a directory path");
  std::error_code ec;
  fs::create_directories(fs::path(run_dir_) / "logs", ec);
  if (ec) {
    throw Error("supervisor: cannot create run dir '" + run_dir_ + "/logs': " + ec.message());
  }
  lock_fd_ = ::open((fs::path(run_dir_) / ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd_ < 0) {
    throw Error("supervisor: cannot open '" + run_dir_ + "/.lock': " + std::strerror(errno));
  }
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(lock_fd_);
    throw Error("supervisor: run dir '" + run_dir_ + "' is in use by another trocar process (lock held)");
  }
  std::vector<ServiceRecord> previous;
  try {
    previous = read_run_dir(run_dir_);
  } catch (const Error&) {
    previous.clear();  // an unreadable services.json from a crashed run is replaced below
  }
  std::string live;
  for (const ServiceRecord& r : previous) {
    if (record_alive(r)) live += (live.empty() ? "" : ", ") + r.name + " (pid " + std::to_string(r.pid) + ")";
  }
  if (!live.empty()) {
    ::close(lock_fd_);
    throw Error("supervisor: run dir '" + run_dir_ + "' has running services: " + live +
                "; expected none (stop them with `trocar down --run-dir " + run_dir_ + "`)");
  }
  struct sigaction current {};
  if (sigaction(SIGINT, nullptr, &current) == 0 && current.sa_handler == SIG_DFL) {
    service::install_stop_handlers();
  }
}

Supervisor::~Supervisor() {
  if (!detached_) {
    try {
      stop_all(kDefaultStopTimeout);
    } catch (...) {  // a destructor must not throw; stop_all itself only fails writing files
    }
  }
  if (lock_fd_ >= 0) ::close(lock_fd_);
}

pid_t Supervisor::start(const ServiceSpec& spec) {
  if (!valid_name(spec.name)) {
    throw Error("supervisor: service name '" + spec.name + "': expected 1 to 64 letters, digits, '_' or '-'");
  }
  for (const Child& c : children_) {
    if (c.record.name == spec.name) throw Error("supervisor: service name '" + spec.name + "' is already used");
  }
  children_.push_back(spawn(spec, (fs::path(run_dir_) / "logs" / (spec.name + ".log")).string()));
  write_services();
  return children_.back().record.pid;
}

pid_t Supervisor::restart(const ServiceSpec& spec) {
  Child& old = find(spec.name);
  if (poll(old)) {
    throw Error("supervisor: cannot restart " + spec.name + " (pid " + std::to_string(old.record.pid) +
                "): it still runs; expected it to have ended");
  }
  const int restarts = old.restarts + 1;
  Child child = spawn(spec, (fs::path(run_dir_) / "logs" / (spec.name + "." + std::to_string(restarts) + ".log")).string());
  child.restarts = restarts;
  old = std::move(child);
  write_services();
  return old.record.pid;
}

bool Supervisor::signal(const std::string& name, int signal_number) {
  Child& c = find(name);
  return poll(c) && c.process.signal(signal_number);
}

Supervisor::Child Supervisor::spawn(const ServiceSpec& spec, const std::string& log_path) const {
  const std::string path = find_on_path(spec.executable);
  if (path.empty() || !is_executable_file(path)) {
    throw Error("supervisor: executable '" + spec.executable + "' for service " + spec.name +
                (spec.executable.find('/') == std::string::npos ? " not found on $PATH"
                                                                : " does not exist or is not executable"));
  }
  ServiceRecord record;
  record.name = spec.name;
  record.executable = fs::absolute(path).lexically_normal().string();
  record.args = spec.args;
  record.log_path = log_path;

  // A session of its own: the terminal's Ctrl-C reaches only `trocar`, which stops services in order.
  SpawnOptions spawn;
  spawn.executable = record.executable;
  spawn.args = spec.args;
  spawn.log_path = record.log_path;
  spawn.group = ProcessGroup::kOwnSession;
  spawn.die_with_parent = spec.die_with_parent;
  spawn.extra_env = spec.env;
  Process process;
  try {
    process = Process(spawn);
  } catch (const Error& e) {
    throw Error("supervisor: cannot start " + spec.name + ": " + e.what());
  }
  const pid_t pid = process.pid();
  record.pid = pid;
  if (spec.realtime_priority > 0) {
    // Set from here rather than in the child: a refusal (no CAP_SYS_NICE, RLIMIT_RTPRIO) must not
    // stop the service from starting. SCHED_RESET_ON_FORK keeps helpers it spawns at normal priority.
    sched_param param{};
    param.sched_priority = std::clamp(spec.realtime_priority, 1, 99);
    if (sched_setscheduler(pid, SCHED_FIFO | SCHED_RESET_ON_FORK, &param) == 0) {
      record.scheduling = "SCHED_FIFO " + std::to_string(param.sched_priority);
    } else {
      record.scheduling = std::string("normal (SCHED_FIFO refused: ") + std::strerror(errno) + ")";
    }
  }
  record.start_utime = wall_utime();
  record.start_time = local_time_text(record.start_utime);
  char state = 0;
  int64_t ticks = -1;
  if (proc_stat(pid, state, ticks)) record.proc_start_ticks = ticks;
  Child child;
  child.record = std::move(record);
  child.process = std::move(process);
  return child;
}

void Supervisor::detach() {
  detached_ = true;
  for (Child& c : children_) c.process.release();
}

void Supervisor::set_bus(const RunBus& bus) {
  bus_ = bus;
  if (!children_.empty()) write_services();
}

Supervisor::Child& Supervisor::find(const std::string& name) {
  for (Child& c : children_) {
    if (c.record.name == name) return c;
  }
  throw Error("supervisor: no service named '" + name + "' was started in " + run_dir_);
}

bool Supervisor::poll(Child& child) {
  if (child.reaped) return false;
  const std::optional<ProcessExit> ended = child.process.exit_status();
  if (!ended) return true;
  child.reaped = true;
  child.exit = exit_of(child.record, *ended);
  return false;
}

bool Supervisor::alive(const std::string& name) { return poll(find(name)); }

std::optional<ServiceExit> Supervisor::exit_status(const std::string& name) {
  Child& c = find(name);
  if (poll(c)) return std::nullopt;
  return c.exit;
}

void Supervisor::check_running(int tail_lines) {
  for (Child& c : children_) {
    if (poll(c)) continue;
    ServiceExit e = c.exit;
    e.was_running = false;
    std::string message = "service " + c.record.name + " (pid " + std::to_string(c.record.pid) + ", " +
                          c.record.executable + ") " +
                          (e.exited        ? "exited with code " + std::to_string(e.code)
                           : e.signal != 0 ? "was killed by " + signal_name(e.signal)
                                           : std::string("ended")) +
                          " while starting, expected it to keep running";
    const std::string tail = log_tail(c.record.log_path, tail_lines);
    message += tail.empty() ? "; its log " + c.record.log_path + " is empty"
                            : "; last lines of " + c.record.log_path + ":\n" + tail;
    throw Error(message);
  }
}

std::vector<ServiceRecord> Supervisor::services() const {
  std::vector<ServiceRecord> out;
  out.reserve(children_.size());
  for (const Child& c : children_) out.push_back(c.record);
  return out;
}

std::vector<ServiceExit> Supervisor::stop_all(double timeout_s) {
  BlockStopSignals blocked;
  std::vector<ServiceExit> out;
  for (auto it = children_.rbegin(); it != children_.rend(); ++it) {
    Child& c = *it;
    if (!poll(c)) {  // ended by itself before the stop
      ServiceExit e = c.exit;
      e.was_running = false;
      out.push_back(e);
      continue;
    }
    c.exit = exit_of(c.record, c.process.stop(SIGTERM, timeout_s));
    c.reaped = true;
    out.push_back(c.exit);
  }
  children_.erase(std::remove_if(children_.begin(), children_.end(), [](const Child& c) { return c.reaped; }),
                  children_.end());
  if (children_.empty()) {
    std::error_code ec;
    fs::remove(fs::path(run_dir_) / kServicesFile, ec);
  } else {
    write_services();
  }
  return out;
}

void Supervisor::write_services() const {
  nlohmann::json doc;
  doc["run_dir"] = fs::absolute(run_dir_).lexically_normal().string();
  doc["supervisor_pid"] = static_cast<int>(getpid());
  if (bus_) {
    doc["lcm_url"] = bus_->lcm_url;
    doc["channel_prefix"] = bus_->channel_prefix;
    if (!bus_->session.empty()) doc["bus_session"] = bus_->session;
  }
  doc["services"] = nlohmann::json::array();
  for (const Child& c : children_) doc["services"].push_back(to_json(c.record));
  const fs::path final_path = fs::path(run_dir_) / kServicesFile;
  const fs::path tmp_path = fs::path(run_dir_) / (std::string(kServicesFile) + ".tmp");
  {
    std::ofstream out(tmp_path);
    out << doc.dump(2) << '\n';
    if (!out) throw Error("supervisor: cannot write " + tmp_path.string());
  }
  std::error_code ec;
  fs::rename(tmp_path, final_path, ec);  // atomic: a reader never sees half a file
  if (ec) throw Error("supervisor: cannot write " + final_path.string() + ": " + ec.message());
}

std::vector<ServiceRecord> Supervisor::read_run_dir(const std::string& run_dir) {
  const fs::path path = fs::path(run_dir) / kServicesFile;
  std::ifstream in(path);
  if (!in) return {};
  std::vector<ServiceRecord> out;
  try {
    const nlohmann::json doc = nlohmann::json::parse(in);
    for (const nlohmann::json& s : doc.at("services")) {
      ServiceRecord r;
      r.name = s.at("name").get<std::string>();
      r.pid = s.at("pid").get<pid_t>();
      r.executable = s.at("executable").get<std::string>();
      r.args = s.at("args").get<std::vector<std::string>>();
      r.start_utime = s.at("start_utime").get<int64_t>();
      r.start_time = s.value("start_time", std::string());
      r.log_path = s.at("log").get<std::string>();
      r.proc_start_ticks = s.value("proc_start_ticks", int64_t{-1});
      if (r.pid <= 0) throw Error("pid " + std::to_string(r.pid) + " of " + r.name + ": expected > 0");
      out.push_back(std::move(r));
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error("supervisor: " + path.string() + " is not a valid services file: " + e.what());
  } catch (const Error& e) {
    throw Error("supervisor: " + path.string() + ": " + e.what());
  }
  return out;
}

std::optional<RunBus> Supervisor::read_run_bus(const std::string& run_dir) {
  const fs::path path = fs::path(run_dir) / kServicesFile;
  std::ifstream in(path);
  if (!in) return std::nullopt;
  try {
    const nlohmann::json doc = nlohmann::json::parse(in);
    if (!doc.contains("lcm_url")) return std::nullopt;
    RunBus bus;
    bus.lcm_url = doc.at("lcm_url").get<std::string>();
    bus.channel_prefix = doc.value("channel_prefix", std::string());
    bus.session = doc.value("bus_session", std::string());
    if (bus.lcm_url.empty()) throw Error("lcm_url is empty: expected the URL the services were started with");
    return bus;
  } catch (const nlohmann::json::exception& e) {
    throw Error("supervisor: " + path.string() + " is not a valid services file: " + e.what());
  } catch (const Error& e) {
    throw Error("supervisor: " + path.string() + ": " + e.what());
  }
}

bool Supervisor::record_alive(const ServiceRecord& record) {
  if (record.pid <= 0) return false;
  char state = 0;
  int64_t ticks = -1;
  if (!proc_stat(record.pid, state, ticks)) return false;
  if (state == 'Z' || state == 'X') return false;  // ended, not yet reaped by its new parent
  return record.proc_start_ticks < 0 || ticks == record.proc_start_ticks;
}

std::vector<ServiceExit> Supervisor::stop_run_dir(const std::string& run_dir, double timeout_s) {
  BlockStopSignals blocked;
  const std::vector<ServiceRecord> records = read_run_dir(run_dir);
  std::vector<ServiceExit> out;
  bool all_gone = true;
  for (auto it = records.rbegin(); it != records.rend(); ++it) {
    ServiceExit e;
    e.name = it->name;
    e.pid = it->pid;
    e.status_known = false;
    if (!record_alive(*it)) {
      e.was_running = false;
      out.push_back(e);
      continue;
    }
    const double start = monotonic_s();
    signal_service(it->pid, SIGTERM);
    while (record_alive(*it)) {
      const double elapsed = monotonic_s() - start;
      if (!e.killed && elapsed > timeout_s) {
        signal_service(it->pid, SIGKILL);
        e.killed = true;
      }
      if (elapsed > timeout_s + 5.0) {
        e.gone = false;
        break;
      }
      sleep_s(0.005);
    }
    e.seconds = monotonic_s() - start;
    all_gone = all_gone && e.gone;
    out.push_back(e);
  }
  if (all_gone) {
    std::error_code ec;
    fs::remove(fs::path(run_dir) / kServicesFile, ec);
  }
  return out;
}

}  // namespace trocar::launch
