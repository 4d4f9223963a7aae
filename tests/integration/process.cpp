#include "process.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>

namespace trocar::integration {
namespace {

int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

ExitStatus to_status(const launch::ProcessExit& e) {
  ExitStatus out;
  out.timed_out = e.killed;
  out.exited = e.exited && !e.killed;
  out.code = out.exited ? e.code : -1;
  out.signal = e.killed ? 0 : e.signal;
  out.seconds = e.seconds;
  return out;
}

launch::Process spawn(const std::string& path, const std::vector<std::string>& args, const std::string& log_path,
                      const std::vector<std::string>& extra_env) {
  launch::SpawnOptions options;
  options.executable = path;
  options.args = args;
  options.log_path = log_path;
  options.null_stdin = false;  // as a shell would: tests redirect it themselves
  options.group = launch::ProcessGroup::kOwnGroup;
  options.die_with_parent = true;
  options.extra_env = extra_env;
  try {
    return launch::Process(options);
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("spawn ") + path + ": " + e.what());
  }
}

}  // namespace

ChildProcess::ChildProcess(const std::string& path, const std::vector<std::string>& args, std::string log_path,
                           const std::vector<std::string>& extra_env)
    : process_(spawn(path, args, log_path, extra_env)), pid_(process_.pid()), log_path_(std::move(log_path)) {}

ChildProcess::~ChildProcess() = default;  // launch::Process SIGKILLs and reaps it

bool ChildProcess::running() { return process_.running(); }

ExitStatus ChildProcess::stop(int signal_number, double timeout_s) {
  return to_status(process_.stop(signal_number, timeout_s));
}

ExitStatus ChildProcess::wait(double timeout_s) { return to_status(process_.wait(timeout_s)); }

std::string ChildProcess::log() const {
  std::ifstream in(log_path_);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

void print_logs(std::initializer_list<const ChildProcess*> processes) {
  for (const ChildProcess* p : processes) {
    if (p != nullptr) std::cerr << "--- " << p->log_path() << " ---\n" << p->log();
  }
}

TempDir::TempDir(const std::string& name) {
  std::string pattern = "/tmp/trocar-" + name + "-XXXXXX";
  if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp " + pattern + " failed");
  path_ = pattern;
}

TempDir::~TempDir() {
  if (::testing::Test::HasFailure()) {
    std::cerr << "kept " << path_.string() << "\n";
  } else {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
}

int unique_port() {
  static int counter = 0;
  const int slot = (static_cast<int>(getpid()) * 4 + counter++) % 40000;
  return 20000 + slot;
}

std::string udpm_url(int port) { return "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0"; }

int64_t wall_utime() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

double monotonic_s() { return static_cast<double>(monotonic_ns()) * 1e-9; }

}  // namespace trocar::integration
