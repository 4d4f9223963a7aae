#pragma once

// Starts trocar's services (or any executable, e.g. lcm-logger) as processes in their own session,
// output to <run_dir>/logs/<name>.log, records them and the bus they share (LCM URL, channel
// prefix) in <run_dir>/services.json so that another `trocar` process (`down`, `status`) can find
// them, and stops them in reverse start order.

#include <sys/types.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "trocar/launch/process.hpp"

namespace trocar::launch {

//! What to start: a name (letters, digits, '_' or '-'), an executable and its arguments.
struct ServiceSpec {
  std::string name;               //!< unique within a run dir; the log is logs/<name>.log
  std::string executable;         //!< path, or a bare name looked up on $PATH (as a shell does)
  std::vector<std::string> args;  //!< arguments after argv[0]
  //! > 0: run under SCHED_FIFO with this priority (1..99) when the system allows it, so that a
  //! loaded machine does not starve a control loop; 0 = normal scheduling [-].
  int realtime_priority = 0;
  //! SIGKILL when the supervising thread ends, even by SIGKILL (`trocar demo`, whose services
  //! must not outlive it); false for services that are detached (`trocar up`).
  bool die_with_parent = false;
  //! "NAME=value" entries added to its environment (`trocar chaos`: LD_PRELOAD of libfaketime).
  std::vector<std::string> env;
};

//! The bus a run dir's services were started on.
struct RunBus {
  std::string lcm_url;         //!< the URL every service got
  std::string channel_prefix;  //!< the --channel-prefix every service got ("" = none)
  //! The run's bus session every service got (32 hex digits, "bus_session"; "" = none: the
  //! system key). `trocar status|safety --run-dir` sign and check with its key.
  std::string session;
};

//! A started process as services.json records it.
struct ServiceRecord {
  std::string name;               //!< ServiceSpec::name
  pid_t pid = -1;                 //!< process id (= its process group and session id)
  std::string executable;         //!< absolute path that was executed
  std::vector<std::string> args;  //!< arguments after argv[0]
  int64_t start_utime = 0;        //!< wall-clock start time [us since the Unix epoch]
  std::string start_time;         //!< the same, local time as text ("2024-05-01 12:00:00")
  std::string log_path;           //!< file receiving its stdout and stderr
  int64_t proc_start_ticks = -1;  //!< /proc/<pid>/stat start time, tells a reused pid apart [ticks]
  //! "normal", "SCHED_FIFO <priority>", or why the requested real-time priority was not applied.
  std::string scheduling = "normal";
};

//! How a service ended (or that it did not): its ProcessExit, with name, pid and context.
struct ServiceExit : ProcessExit {
  std::string name;         //!< ServiceSpec::name
  pid_t pid = -1;           //!< process id
  bool was_running = true;  //!< false: it had already ended before the stop request
  bool gone = true;         //!< false when it could not be stopped (e.g. EPERM)
  // status_known is false for a process that is not our child (`trocar down`).

  //! One line for humans, e.g. "exited with code 0 after SIGTERM (0.12 s)".
  std::string describe() const;
};

//! Owns the processes it starts: the destructor stops them (SIGTERM, SIGKILL after a timeout)
//! unless detach() was called, so no service outlives a failed or interrupted `trocar` command.
//! Constructing one installs service::install_stop_handlers() when SIGINT still has its default
//! action: a Ctrl-C then sets service::stop_requested() instead of killing `trocar` (and orphaning
//! the services); callers' wait loops must check it.
class Supervisor {
 public:
  //! Default time a service gets between SIGTERM and SIGKILL [s].
  static constexpr double kDefaultStopTimeout = 5.0;

  //! Uses `run_dir` (created with logs/ when missing).
  //! @throw trocar::Error when run_dir cannot be created, or holds services.json with live services.
  explicit Supervisor(std::string run_dir);
  //! Stops every service still running (kDefaultStopTimeout each) unless detach() was called.
  ~Supervisor();
  Supervisor(const Supervisor&) = delete;
  Supervisor& operator=(const Supervisor&) = delete;

  //! Records the bus the services are started on in services.json (`trocar status --run-dir`
  //! listens there). Call before start().
  void set_bus(const RunBus& bus);

  //! Starts `spec` (launch::Process) in a new session (setsid), stdin from /dev/null, stdout and
  //! stderr to logs/<name>.log (truncated), no inherited descriptors; records it in services.json.
  //! @throw trocar::Error naming the executable when it cannot be found or spawned, or the name is
  //! invalid or already used.
  pid_t start(const ServiceSpec& spec);

  //! Starts `spec` again under the name of a service of this supervisor that has ended (killed
  //! or exited): a new process (a new writer on the bus), its output to logs/<name>.<n>.log for
  //! the n-th restart so that the log of the one that ended stays. Returns the new pid.
  //! @throw trocar::Error when no service of that name was started, it still runs, or it cannot
  //! be spawned.
  pid_t restart(const ServiceSpec& spec);

  //! Sends `signal_number` to the process group of `name` (SIGKILL, SIGSTOP, SIGCONT, ...);
  //! false when it has already ended.
  //! @throw trocar::Error when no service of that name was started.
  bool signal(const std::string& name, int signal_number);

  //! True while `name` runs; reaps it (and keeps its exit status) when it has ended.
  //! @throw trocar::Error when no service of that name was started.
  bool alive(const std::string& name);

  //! Exit status of `name` once it has ended, nullopt while it runs.
  //! @throw trocar::Error when no service of that name was started.
  std::optional<ServiceExit> exit_status(const std::string& name);

  //! Throws when a started service has ended (by itself): names it, its exit status and the last
  //! `tail_lines` lines of its log. Call it while waiting for services to come up.
  //! @throw trocar::Error describing the first service found dead.
  void check_running(int tail_lines = 15);

  //! Every service started, in start order.
  std::vector<ServiceRecord> services() const;

  //! Stops every service, in reverse start order, one at a time: SIGTERM to its process group,
  //! SIGKILL after `timeout_s` [s]. SIGINT, SIGTERM and SIGHUP are blocked meanwhile, so an
  //! impatient Ctrl-C cannot leave orphans. Removes services.json. Returns how each ended, in
  //! stop order.
  std::vector<ServiceExit> stop_all(double timeout_s = kDefaultStopTimeout);

  //! Leaves the services running when this object is destroyed (`trocar up`); services.json
  //! stays for `trocar down`.
  void detach();

  //! The run directory.
  const std::string& run_dir() const { return run_dir_; }

  //! Services recorded in `run_dir`/services.json, empty when there is none.
  //! @throw trocar::Error when services.json exists but cannot be parsed.
  static std::vector<ServiceRecord> read_run_dir(const std::string& run_dir);

  //! The bus recorded in `run_dir`/services.json, nullopt when there is no file or it records none.
  //! @throw trocar::Error when services.json exists but cannot be parsed.
  static std::optional<RunBus> read_run_bus(const std::string& run_dir);

  //! True while the recorded process runs (same pid and start time, not a zombie); works for
  //! processes that are not this process's children.
  static bool record_alive(const ServiceRecord& record);

  //! Stops the services recorded in `run_dir` from another process (`trocar down`), in reverse
  //! start order: SIGTERM, SIGKILL after `timeout_s` [s]; removes services.json when all are gone.
  //! Exit codes of non-children are unknown (status_known = false).
  //! @throw trocar::Error when services.json cannot be parsed.
  static std::vector<ServiceExit> stop_run_dir(const std::string& run_dir, double timeout_s = kDefaultStopTimeout);

 private:
  struct Child {
    ServiceRecord record;
    Process process;
    bool reaped = false;
    ServiceExit exit;
    int restarts = 0;
  };
  Child spawn(const ServiceSpec& spec, const std::string& log_path) const;
  Child& find(const std::string& name);
  bool poll(Child& child);
  void write_services() const;

  std::string run_dir_;
  std::optional<RunBus> bus_;
  std::vector<Child> children_;
  int lock_fd_ = -1;
  bool detached_ = false;
};

}  // namespace trocar::launch
