#include "trocar/launch/process.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <utility>

#include "trocar/error.hpp"

extern char** environ;

namespace trocar::launch {
namespace {

namespace fs = std::filesystem;

int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

void pause_ms(long ms) {
  const timespec pause{0, ms * 1'000'000};
  nanosleep(&pause, nullptr);  // EINTR: the caller's loop re-checks
}

//! The environment with `extra` ("NAME=value") replacing or adding entries.
std::vector<std::string> environment_with(const std::vector<std::string>& extra) {
  auto name_of = [](const std::string& entry) { return entry.substr(0, entry.find('=')); };
  std::vector<std::string> out;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry = *e;
    bool replaced = false;
    for (const std::string& x : extra) replaced = replaced || name_of(x) == name_of(entry);
    if (!replaced) out.push_back(entry);
  }
  out.insert(out.end(), extra.begin(), extra.end());
  return out;
}

std::vector<char*> pointers(std::vector<std::string>& strings) {
  std::vector<char*> out;
  out.reserve(strings.size() + 1);
  for (std::string& s : strings) out.push_back(s.data());
  out.push_back(nullptr);
  return out;
}

//! A descriptor closed when this goes out of scope.
class Fd {
 public:
  explicit Fd(int fd = -1) : fd_(fd) {}
  ~Fd() { reset(); }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }
  void reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

 private:
  int fd_;
};

//! In the child, between fork and exec: only async-signal-safe calls. Reports errno on
//! `error_fd` and exits 127 when a step fails.
[[noreturn]] void exec_child(const SpawnOptions& options, pid_t parent, int stdin_fd, int log_fd, int error_fd,
                             const char* path, char* const* argv, char* const* envp) {
  auto fail = [error_fd]() {
    const int error = errno;
    [[maybe_unused]] const ssize_t n = ::write(error_fd, &error, sizeof error);
    _exit(127);
  };
  if (options.group == ProcessGroup::kOwnSession && ::setsid() < 0) fail();
  if (options.group == ProcessGroup::kOwnGroup && ::setpgid(0, 0) < 0) fail();
  if (options.die_with_parent) {
    if (::prctl(PR_SET_PDEATHSIG, SIGKILL) < 0) fail();
    if (::getppid() != parent) _exit(127);  // the parent is already gone
  }
  // Handlers and the mask are inherited through fork (trocar blocks SIGINT while it stops
  // services): the child starts with every signal at its default and none blocked.
  struct sigaction dfl {};
  dfl.sa_handler = SIG_DFL;
  sigemptyset(&dfl.sa_mask);
  for (int s = 1; s < NSIG; ++s) ::sigaction(s, &dfl, nullptr);  // SIGKILL/SIGSTOP refuse: fine
  sigset_t none;
  sigemptyset(&none);
  ::sigprocmask(SIG_SETMASK, &none, nullptr);
  if (stdin_fd >= 0 && ::dup2(stdin_fd, STDIN_FILENO) < 0) fail();
  if (log_fd >= 0 && (::dup2(log_fd, STDOUT_FILENO) < 0 || ::dup2(log_fd, STDERR_FILENO) < 0)) fail();
  // No inherited descriptors (LCM sockets, a run dir's lock, other children's pipes); the error
  // pipe is close-on-exec.
  const unsigned first = STDERR_FILENO + 1;
  const auto err = static_cast<unsigned>(error_fd);
  if (err > first) ::close_range(first, err - 1, 0);
  ::close_range(err + 1, ~0U, 0);
  ::execve(path, argv, envp);
  fail();
  _exit(127);  // not reached: fail() exits
}

}  // namespace

std::string ProcessExit::describe() const {
  if (!status_known) return "ended";
  if (exited) return "exited with code " + std::to_string(code);
  if (signal != 0) return "killed by " + signal_name(signal);
  return "ended";
}

Process::Process(const SpawnOptions& options) {
  const std::string found = find_on_path(options.executable);
  if (found.empty() || !is_executable_file(found)) {
    throw Error("launch: executable '" + options.executable + "' " +
                (options.executable.find('/') == std::string::npos ? "not found on $PATH"
                                                                   : "does not exist or is not executable"));
  }
  path_ = fs::absolute(found).lexically_normal().string();
  std::vector<std::string> argv_storage = {path_};
  argv_storage.insert(argv_storage.end(), options.args.begin(), options.args.end());
  std::vector<std::string> env_storage = environment_with(options.extra_env);
  const std::vector<char*> argv = pointers(argv_storage);
  const std::vector<char*> envp = pointers(env_storage);

  Fd stdin_fd(options.null_stdin ? ::open("/dev/null", O_RDONLY | O_CLOEXEC) : -1);
  if (options.null_stdin && stdin_fd.get() < 0) {
    throw Error("launch: cannot open /dev/null for " + path_ + ": " + std::strerror(errno));
  }
  Fd log_fd(
      options.log_path.empty() ? -1 : ::open(options.log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644));
  if (!options.log_path.empty() && log_fd.get() < 0) {
    throw Error("launch: cannot create the log " + options.log_path + " of " + path_ + ": " + std::strerror(errno));
  }
  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC) != 0) throw Error("launch: pipe for " + path_ + ": " + std::strerror(errno));
  Fd error_read(pipe_fds[0]);
  Fd error_write(pipe_fds[1]);

  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw Error("launch: cannot fork for " + path_ + ": " + std::strerror(errno));
  if (pid == 0) {
    exec_child(options, parent, stdin_fd.get(), log_fd.get(), error_write.get(), path_.c_str(), argv.data(),
               envp.data());
  }
  pid_ = pid;
  // Also from here, so that the group exists before the first signal even if the child has not
  // run yet (EACCES once it has exec'd, which means it did it itself).
  if (options.group == ProcessGroup::kOwnGroup) ::setpgid(pid, pid);
  error_write.reset();
  int child_errno = 0;
  ssize_t n = 0;
  do {
    n = ::read(error_read.get(), &child_errno, sizeof child_errno);
  } while (n < 0 && errno == EINTR);
  if (n == static_cast<ssize_t>(sizeof child_errno)) {  // exec (or a step before it) failed
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    pid_ = -1;
    throw Error("launch: cannot start " + path_ + ": " + std::strerror(child_errno));
  }
}

Process::~Process() { kill_and_reap(); }

Process::Process(Process&& other) noexcept
    : pid_(std::exchange(other.pid_, -1)), reaped_(other.reaped_), exit_(other.exit_), path_(std::move(other.path_)) {}

Process& Process::operator=(Process&& other) noexcept {
  if (this != &other) {
    kill_and_reap();
    pid_ = std::exchange(other.pid_, -1);
    reaped_ = other.reaped_;
    exit_ = other.exit_;
    path_ = std::move(other.path_);
  }
  return *this;
}

void Process::kill_and_reap() noexcept {
  if (pid_ > 0 && running()) {
    signal(SIGKILL);
    while (::waitpid(pid_, nullptr, 0) < 0 && errno == EINTR) {
    }
    reaped_ = true;
  }
  pid_ = -1;
}

bool Process::running() {
  if (pid_ <= 0 || reaped_) return false;
  int wstatus = 0;
  pid_t r = 0;
  do {
    r = ::waitpid(pid_, &wstatus, WNOHANG);
  } while (r < 0 && errno == EINTR);
  if (r == 0) return true;
  reaped_ = true;
  exit_ = ProcessExit{};
  if (r == pid_) {
    exit_.exited = WIFEXITED(wstatus);
    exit_.code = exit_.exited ? WEXITSTATUS(wstatus) : -1;
    exit_.signal = WIFSIGNALED(wstatus) ? WTERMSIG(wstatus) : 0;
  } else {  // not waitable (reaped elsewhere): gone, status unknown
    exit_.status_known = false;
  }
  return false;
}

std::optional<ProcessExit> Process::exit_status() {
  if (pid_ <= 0 && !reaped_) return std::nullopt;
  if (running()) return std::nullopt;
  return exit_;
}

bool Process::signal(int signal_number) {
  if (pid_ <= 0 || reaped_) return false;
  // Until it is reaped the pid (and so its group id) cannot be reused. A group signal reaches
  // what it started too; a child that left the group (or never led one) gets it alone.
  if (::getpgid(pid_) == pid_ && ::kill(-pid_, signal_number) == 0) return true;
  return ::kill(pid_, signal_number) == 0;
}

ProcessExit Process::wait_from(int64_t start_ns, double timeout_s) {
  const bool bounded = std::isfinite(timeout_s);
  const int64_t deadline = bounded ? start_ns + static_cast<int64_t>(timeout_s * 1e9) : 0;
  bool killed = false;
  while (running()) {
    if (bounded && !killed && now_ns() > deadline) {
      signal(SIGKILL);
      killed = true;
    }
    pause_ms(2);
  }
  ProcessExit out = exit_;
  out.killed = killed;
  out.seconds = static_cast<double>(now_ns() - start_ns) * 1e-9;
  return out;
}

ProcessExit Process::wait(double timeout_s) { return wait_from(now_ns(), timeout_s); }

ProcessExit Process::stop(int signal_number, double timeout_s) {
  const int64_t start = now_ns();
  signal(signal_number);
  return wait_from(start, timeout_s);
}

void Process::release() { pid_ = -1; }

bool is_executable_file(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode) && ::access(path.c_str(), X_OK) == 0;
}

std::string find_on_path(const std::string& name) {
  if (name.empty()) return {};
  if (name.find('/') != std::string::npos) return name;
  const char* env = std::getenv("PATH");
  const std::string path = env != nullptr ? env : "/usr/local/bin:/usr/bin:/bin";
  std::istringstream dirs(path);
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const std::string candidate = ((dir.empty() ? fs::path(".") : fs::path(dir)) / name).string();
    if (is_executable_file(candidate)) return candidate;
  }
  return {};
}

std::string executable_dir() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw Error("launch: cannot read /proc/self/exe: " + ec.message());
  return self.parent_path().string();
}

std::string log_tail(const std::string& path, int lines) {
  std::ifstream in(path);
  if (!in || lines <= 0) return {};
  std::deque<std::string> last;
  std::string line;
  while (std::getline(in, line)) {
    last.push_back(line);
    if (static_cast<int>(last.size()) > lines) last.pop_front();
  }
  std::string out;
  for (const std::string& l : last) out += "  | " + l + "\n";
  if (!out.empty()) out.pop_back();
  return out;
}

std::string signal_name(int signal_number) {
  switch (signal_number) {
    case SIGTERM:
      return "SIGTERM";
    case SIGKILL:
      return "SIGKILL";
    case SIGINT:
      return "SIGINT";
    case SIGSEGV:
      return "SIGSEGV";
    case SIGABRT:
      return "SIGABRT";
    case SIGHUP:
      return "SIGHUP";
    default:
      return "signal " + std::to_string(signal_number);
  }
}

}  // namespace trocar::launch
