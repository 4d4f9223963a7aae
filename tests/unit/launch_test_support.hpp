#pragma once

// What the tests of tools/launch (launch_test, supervisor_test) share: generous waits (shared,
// noisy machine), file contents, whether a process has ended, and a fixture with a fresh
// temporary folder.

#include <gtest/gtest.h>
#include <sys/types.h>
#include <time.h>
#include <unistd.h>

#include <signal.h>
#include <sys/wait.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "thrown_message.hpp"
#include "trocar/launch/supervisor.hpp"

namespace trocar::launch::test {

using trocar::test::thrown_message;

//! Every wait of these tests gives up after this long [s]; nothing asserts how long anything took.
inline constexpr double kWaitTimeout = 20.0;

//! CLOCK_MONOTONIC [s].
//! A ServiceSpec running `executable` with `args` as `name`, every other field at its default (so
//! a field added to ServiceSpec needs no change here).
inline ServiceSpec spec(std::string name, std::string executable, std::vector<std::string> args) {
  ServiceSpec s;
  s.name = std::move(name);
  s.executable = std::move(executable);
  s.args = std::move(args);
  return s;
}

inline double now_s() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

//! Polls `condition` every 5 ms until it holds or `timeout_s` [s] passed; its last value.
inline bool wait_until(const std::function<bool()>& condition, double timeout_s = kWaitTimeout) {
  const double end = now_s() + timeout_s;
  while (now_s() < end) {
    if (condition()) return true;
    usleep(5000);
  }
  return condition();
}

//! The whole file ("" when it cannot be read).
inline std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

//! The process is gone, or a zombie that nobody has reaped yet (not our child).
inline bool ended(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string text;
  std::getline(stat, text);
  return text.empty() || text.find(") Z") != std::string::npos;
}

//! Runs `start` in a forked copy of this process, which then waits to be killed: it is killed with
//! SIGKILL, so no destructor runs (what `start` creates must outlive it: allocate it, never free
//! it). Returns the pids `start` returned ({-1, -1} on a failure).
inline std::array<pid_t, 2> pids_of_a_killed_parent(const std::function<std::array<pid_t, 2>()>& start) {
  std::array<pid_t, 2> pids = {-1, -1};
  int fds[2];
  if (pipe(fds) != 0) return pids;
  const pid_t parent = fork();
  if (parent == 0) {
    close(fds[0]);
    try {  // the forked copy of the test must never return into gtest
      const std::array<pid_t, 2> started = start();
      if (write(fds[1], started.data(), sizeof started) == static_cast<ssize_t>(sizeof started)) pause();
    } catch (...) {
    }
    _exit(1);
  }
  close(fds[1]);
  if (parent > 0 && read(fds[0], pids.data(), sizeof pids) != static_cast<ssize_t>(sizeof pids)) pids = {-1, -1};
  close(fds[0]);
  if (parent > 0) {
    kill(parent, SIGKILL);
    waitpid(parent, nullptr, 0);
  }
  return pids;
}

//! A fresh folder /tmp/<prefix>-XXXXXX per test, removed afterwards.
class TempDirTest : public ::testing::Test {
 protected:
  explicit TempDirTest(std::string prefix) : prefix_(std::move(prefix)) {}
  void SetUp() override {
    std::string pattern = "/tmp/" + prefix_ + "-XXXXXX";
    ASSERT_NE(mkdtemp(pattern.data()), nullptr);
    base_ = pattern;
  }
  void TearDown() override {
    std::error_code ec;
    std::filesystem::remove_all(base_, ec);
  }

  std::filesystem::path base_;

 private:
  std::string prefix_;
};

}  // namespace trocar::launch::test
