#pragma once

// Helpers for integration tests that start real trocar processes: spawn with arguments and
// output captured to a file (trocar::launch::Process), stop with a signal and check the exit,
// print their logs when a test failed, a temporary folder kept for a failed test, and a unique
// LCM URL per test.

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "trocar/launch/process.hpp"

namespace trocar::integration {

//! How a child process ended.
struct ExitStatus {
  bool timed_out = false;  //!< still running when the wait gave up (then it was SIGKILLed)
  bool exited = false;     //!< ended through exit(); `code` is valid
  int code = -1;           //!< exit code when exited [-]
  int signal = 0;          //!< terminating signal when killed by one [-]
  double seconds = 0.0;    //!< time from the stop request (or wait start) to the end [s]
};

//! A process started with launch::Process in a process group of its own; stdout and stderr go to
//! a log file. It is SIGKILLed when the test process dies, and the destructor SIGKILLs its group
//! and reaps it if it is still running, so a failing test never leaks a service.
class ChildProcess {
 public:
  //! Starts `path` with `args` (argv[0] is path), `extra_env` ("NAME=value") added to the
  //! environment, output to `log_path` (truncated).
  //! @throw std::runtime_error when the process cannot be spawned.
  ChildProcess(const std::string& path, const std::vector<std::string>& args, std::string log_path,
               const std::vector<std::string>& extra_env = {});
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  //! Process id (= its process group id).
  pid_t pid() const { return pid_; }
  //! True while the process has not ended (reaps it when it has).
  bool running();
  //! Sends `signal_number` (to its process group) and waits up to `timeout_s` [s] for the end
  //! (SIGKILL after that).
  ExitStatus stop(int signal_number, double timeout_s);
  //! Waits up to `timeout_s` [s] for the process to end by itself (SIGKILL after that).
  ExitStatus wait(double timeout_s);
  //! The log file's content so far.
  std::string log() const;
  //! Path of the log file.
  const std::string& log_path() const { return log_path_; }

 private:
  launch::Process process_;
  pid_t pid_ = -1;
  std::string log_path_;
};

//! Prints the log of each process to stderr, "--- <log path> ---" first; nullptr (not started) is
//! skipped. For a failed test's TearDown.
void print_logs(std::initializer_list<const ChildProcess*> processes);

//! A folder /tmp/trocar-<name>-XXXXXX, removed with its content at the end of a test that passed,
//! kept (and named on stderr) for one that failed.
class TempDir {
 public:
  //! @throw std::runtime_error when the folder cannot be made.
  explicit TempDir(const std::string& name);
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

//! A UDP port no other concurrently running test picks: derived from the pid and a per-process
//! counter, in [20000, 60000).
int unique_port();

//! trocar's multicast URL on `port`, host-local: "udpm://239.255.76.67:<port>?ttl=0".
std::string udpm_url(int port);

//! CLOCK_REALTIME [us], for message utimes.
int64_t wall_utime();

//! CLOCK_MONOTONIC [s], for test timeouts.
double monotonic_s();

}  // namespace trocar::integration
