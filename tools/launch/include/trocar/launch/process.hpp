#pragma once

// The one way trocar's tools start a process: fork + exec with the signals reset, stdin from
// /dev/null, stdout and stderr into a log file, no inherited descriptors, its own session or
// process group; then signal it (its whole group), wait with a timeout, SIGKILL when it does not
// end, and reap it. Used by the supervisor (`trocar up`, `trocar demo`), the recorder
// (lcm-logger), gnuplot (`trocar log plot`), trocar-latency-bench and the integration tests.

#include <sys/types.h>

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace trocar::launch {

//! Which session and process group a started process joins.
enum class ProcessGroup : int8_t {
  kOwnSession,  //!< setsid(): the terminal's Ctrl-C reaches only its parent
  kOwnGroup,    //!< setpgid(0, 0): signals to the group reach what it starts (a shell pipeline)
  kInherited,   //!< the parent's group (a Ctrl-C in the terminal reaches both)
};

//! What to start and how.
struct SpawnOptions {
  std::string executable;                          //!< path, or a bare name looked up on $PATH (as a shell does)
  std::vector<std::string> args;                   //!< arguments after argv[0] (= the resolved path)
  std::string log_path;                            //!< stdout and stderr go here (truncated); empty = inherited
  bool null_stdin = true;                          //!< stdin from /dev/null; false = inherited
  ProcessGroup group = ProcessGroup::kOwnSession;  //!< session / process group of the child
  bool die_with_parent = false;                    //!< SIGKILL when the spawning thread ends (PR_SET_PDEATHSIG)
  std::vector<std::string> extra_env;              //!< "NAME=value" entries added to the environment
};

//! How a process ended.
struct ProcessExit {
  bool exited = false;       //!< ended through exit(); `code` is valid
  int code = -1;             //!< exit code when exited [-]
  int signal = 0;            //!< terminating signal when killed by one [-]
  bool killed = false;       //!< still running at the timeout, so it was sent SIGKILL
  bool status_known = true;  //!< false when it was not ours to reap (reaped elsewhere)
  double seconds = 0.0;      //!< from the stop request (or the start of the wait) to its end [s]

  //! "exited with code 2", "killed by SIGTERM", "ended" (status unknown).
  std::string describe() const;
};

//! Waits without a time limit (Process::wait).
inline constexpr double kNoTimeout = std::numeric_limits<double>::infinity();

//! A started process. Owns it: the destructor SIGKILLs its group and reaps it unless release()
//! was called, so a failed or interrupted tool leaves nothing running. Movable, not copyable.
class Process {
 public:
  //! No process.
  Process() = default;
  //! Starts `options.executable`; returns once exec succeeded.
  //! @throw trocar::Error naming the executable when it is not found, not executable, its log
  //! file cannot be created, or exec fails.
  explicit Process(const SpawnOptions& options);
  ~Process();
  Process(Process&& other) noexcept;
  Process& operator=(Process&& other) noexcept;
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  //! Process id (-1 for none); with kOwnSession / kOwnGroup also its process group id.
  pid_t pid() const { return pid_; }
  //! Absolute path that was executed.
  const std::string& path() const { return path_; }
  //! True while it runs; reaps it (and keeps its exit status) once it has ended.
  bool running();
  //! How it ended, nullopt while it runs.
  std::optional<ProcessExit> exit_status();
  //! Sends `signal_number` to its process group when it leads one, else to it alone; false when
  //! it has already ended.
  bool signal(int signal_number);
  //! Waits up to `timeout_s` [s] (kNoTimeout: forever) for it to end by itself; SIGKILL after that.
  ProcessExit wait(double timeout_s);
  //! Sends `signal_number`, waits up to `timeout_s` [s], then SIGKILL; returns how it ended.
  ProcessExit stop(int signal_number, double timeout_s);
  //! Forgets the process: it keeps running after this object is gone (`trocar up`).
  void release();

 private:
  ProcessExit wait_from(int64_t start_ns, double timeout_s);
  void kill_and_reap() noexcept;

  pid_t pid_ = -1;
  bool reaped_ = false;
  ProcessExit exit_{};
  std::string path_;
};

//! Absolute path of `name`: as given when it contains '/', else the first executable match on
//! $PATH; empty when there is none.
std::string find_on_path(const std::string& name);

//! True when `path` is a regular file this user may execute.
bool is_executable_file(const std::string& path);

//! Directory holding the running executable (/proc/self/exe): services are found beside `trocar`.
//! @throw trocar::Error when /proc/self/exe cannot be read.
std::string executable_dir();

//! The last `lines` lines of the file at `path`, each as "  | line" ("" when it cannot be read).
std::string log_tail(const std::string& path, int lines);

//! "SIGTERM", "SIGKILL", ... or "signal <n>".
std::string signal_name(int signal_number);

}  // namespace trocar::launch
