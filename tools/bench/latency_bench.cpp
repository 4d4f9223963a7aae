// trocar-latency-bench: joint state -> joint command latency through the real trocar-rcm-controller
// process, against the bare LCM round trip of trocar-lcm-echo measured in the same run, and the
// controller's cycle overruns at 1 kHz (docs/benchmarks.md, issue 3). Figures are printed, never
// asserted: the exit status only says whether every case ran.
//
// Each case: start the process on a unique udpm port, publish joint_state_t at --rate (the send
// time of every seq kept), record the receive time of the first joint_command_t carrying each
// source_seq, then stop the process. Cases: echo; controller (--trigger state) in HOLD; the same
// in RCM (incision sent, the states at the approach pose, an RCM request); then the overrun run:
// the controller with the default rate trigger in RCM for --duration, overruns and cycles read
// from its heartbeat (overruns=, cycles=) at the start and the end of the window.

#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <lcm/lcm-cpp.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "bench_main.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/error.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/launch/process.hpp"
#include "trocar/pose_ik.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/scenario.hpp"

namespace {

using nlohmann::json;
using trocar::bench::load_average;

int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

int64_t wall_utime() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

void sleep_until_ns(int64_t deadline) {
  const timespec ts{static_cast<time_t>(deadline / 1'000'000'000), static_cast<long>(deadline % 1'000'000'000)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

//! A child process (launch::Process) with its output in a log file; it gets SIGKILL when the
//! bench dies (PR_SET_PDEATHSIG), and the destructor kills and reaps it, so nothing is left running.
class Child {
 public:
  Child(const std::string& path, const std::vector<std::string>& args, const std::string& log_path)
      : process_(trocar::launch::SpawnOptions{path, args, log_path, true, trocar::launch::ProcessGroup::kInherited,
                                              true, {}}) {}

  //! SIGTERM, then SIGKILL after `timeout_s` [s]; returns the exit code (-signal when killed).
  int stop(double timeout_s) {
    const trocar::launch::ProcessExit e = process_.stop(SIGTERM, timeout_s);
    return e.exited ? e.code : -e.signal;
  }

 private:
  trocar::launch::Process process_;
};

//! Latency figures of one case [us].
struct LatencyStats {
  int64_t sent = 0;      //!< states published in the window [count]
  int64_t answered = 0;  //!< of those, answered by a command with that source_seq [count]
  double p50 = NAN, p90 = NAN, p99 = NAN, max = NAN, mean = NAN;
  double send_late_p99 = NAN;  //!< the bench's own lateness publishing states (its scheduling noise) [us]
};

double percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return NAN;
  const auto rank = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(sorted.size())));
  return sorted[std::min(sorted.size() - 1, rank == 0 ? 0 : rank - 1)];
}

//! Figures of the controller's heartbeat that the bench reads.
struct Heartbeat {
  bool seen = false;
  int64_t received_ns = 0;
  int64_t overruns = -1, cycles = -1, commands = -1, cycle_max_us = -1, slow_steps = -1, wake_late_max_us = -1;
  std::string mode;
};

int64_t field(const std::string& state, const std::string& key) {
  const std::size_t at = state.find(" " + key + "=");
  if (at == std::string::npos) return -1;
  return std::strtoll(state.c_str() + at + key.size() + 2, nullptr, 10);
}

std::string word(const std::string& state, const std::string& key) {
  const std::size_t at = state.find(" " + key + "=");
  if (at == std::string::npos) return "";
  const std::size_t start = at + key.size() + 2;
  return state.substr(start, state.find(' ', start) - start);
}

struct Settings {
  double rate = 1000.0;            // state rate = controller rate [Hz]
  double latency_duration = 10.0;  // each latency window [s]
  double overrun_duration = 60.0;  // overrun window [s]
  std::string url;
  std::string controller_exe;
  std::string echo_exe;
  std::string log_dir;
  int fifo_priority = 0;  // > 0: children run under chrt -f <priority>
  int rounds = 3;         // latency rounds; each runs every case once, in a rotated order
  std::string arm_path;
  std::string scenario_path;
};

//! One measurement session on the shared URL: states out, commands and heartbeats in.
class Session {
 public:
  Session(const Settings& settings, const trocar::JointVector& q, const trocar::Scenario& scenario)
      : settings_(settings), scenario_(scenario), pub_(settings.url), ctl_(settings.url), rx_(settings.url) {
    if (!pub_.good() || !ctl_.good() || !rx_.good()) {
      throw trocar::Error("latency-bench: cannot open LCM URL " + settings.url);
    }
    state_.num_joints = static_cast<int32_t>(q.size());
    for (int i = 0; i < q.size(); ++i) {
      state_.names.push_back("j" + std::to_string(i + 1));
      state_.positions.push_back(q[i]);
      state_.velocities.push_back(0.0);
    }
    state_.command_seq = -1;
    rx_.subscribe("TROCAR_JOINT_COMMAND", &Session::on_command, this);
    rx_.subscribe("TROCAR_HEARTBEAT", &Session::on_heartbeat, this);
  }

  ~Session() { stop_states(); }
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  //! Pumps received messages for `seconds` [s].
  void pump(double seconds) {
    const int64_t end = monotonic_ns() + static_cast<int64_t>(seconds * 1e9);
    while (monotonic_ns() < end) rx_.handleTimeout(2);
  }
  //! Pumps until `pred()` or `timeout_s` [s]; returns pred().
  template <class Pred>
  bool pump_until(Pred&& pred, double timeout_s) {
    const int64_t end = monotonic_ns() + static_cast<int64_t>(timeout_s * 1e9);
    while (!pred() && monotonic_ns() < end) rx_.handleTimeout(2);
    return pred();
  }

  //! Starts publishing states at the rate (not recorded until measure()).
  void start_states() {
    stop_.store(false);
    measuring_.store(false);
    base_.store(-1);
    publisher_ = std::thread([this] { publish_loop(); });
  }
  //! Records `count` states from now and their answers; returns when they were sent and answers
  //! had 0.3 s more to arrive. Publishing goes on afterwards until stop_states().
  LatencyStats measure(int64_t count) {
    send_ns_.assign(static_cast<std::size_t>(count), 0);
    late_ns_.assign(static_cast<std::size_t>(count), 0);
    recv_ns_.assign(static_cast<std::size_t>(count), 0);
    count_.store(count);
    measuring_.store(true);
    while (!measured_.load()) rx_.handleTimeout(2);
    pump(0.3);
    base_.store(-1);  // answers from now on are not recorded
    measured_.store(false);
    LatencyStats s;
    s.sent = count;
    std::vector<double> latencies;
    std::vector<double> late;
    latencies.reserve(static_cast<std::size_t>(count));
    for (std::size_t i = 0; i < send_ns_.size(); ++i) {
      late.push_back(static_cast<double>(late_ns_[i]) * 1e-3);
      if (recv_ns_[i] == 0) continue;
      latencies.push_back(static_cast<double>(recv_ns_[i] - send_ns_[i]) * 1e-3);
    }
    s.answered = static_cast<int64_t>(latencies.size());
    std::sort(latencies.begin(), latencies.end());
    std::sort(late.begin(), late.end());
    if (!latencies.empty()) {
      s.p50 = percentile(latencies, 50);
      s.p90 = percentile(latencies, 90);
      s.p99 = percentile(latencies, 99);
      s.max = latencies.back();
      double sum = 0.0;
      for (double x : latencies) sum += x;
      s.mean = sum / static_cast<double>(latencies.size());
    }
    s.send_late_p99 = percentile(late, 99);
    return s;
  }
  //! Stops the state publisher.
  void stop_states() {
    stop_.store(true);
    if (publisher_.joinable()) publisher_.join();
  }

  //! Sends the scenario's incision (still) once.
  void send_incision() {
    trocar::incision_t msg{};
    msg.utime = wall_utime();
    msg.seq = incision_seq_++;
    for (int i = 0; i < 3; ++i) {
      msg.centre[i] = scenario_.incision.center[i];
      for (int j = 0; j < 3; ++j) msg.rotation[3 * i + j] = scenario_.incision.rotation(i, j);
    }
    msg.radius = scenario_.incision.radius;
    msg.tube_radius = scenario_.incision.tube_radius;
    ctl_.publish("TROCAR_INCISION", &msg);
  }
  //! Sends a mode request.
  void request(int8_t mode) {
    trocar::controller_request_t msg{};
    msg.utime = wall_utime();
    msg.seq = request_seq_++;
    msg.mode = mode;
    msg.plan_seq = -1;
    msg.who = "trocar-latency-bench";
    ctl_.publish("TROCAR_CONTROLLER_REQUEST", &msg);
  }

  int64_t commands() const { return commands_; }
  int8_t last_mode() const { return last_mode_; }
  const Heartbeat& heartbeat() const { return heartbeat_; }

 private:
  void publish_loop() {
    const int64_t period = static_cast<int64_t>(std::llround(1e9 / settings_.rate));
    std::vector<uint8_t> buffer;
    int64_t deadline = monotonic_ns() + period;
    int64_t index = -1;  // position in the measured window, -1 outside it
    while (!stop_.load()) {
      sleep_until_ns(deadline);
      const int64_t now = monotonic_ns();
      if (index < 0 && measuring_.load()) {
        index = 0;
        base_.store(seq_);
        measuring_.store(false);
      }
      state_.utime = wall_utime();
      state_.seq = seq_++;
      const int size = state_.getEncodedSize();
      if (buffer.size() < static_cast<std::size_t>(size)) buffer.resize(static_cast<std::size_t>(size));
      state_.encode(buffer.data(), 0, size);
      const int64_t sent = monotonic_ns();
      if (index >= 0) {
        send_ns_[static_cast<std::size_t>(index)] = sent;
        late_ns_[static_cast<std::size_t>(index)] = now - deadline;
      }
      pub_.publish("TROCAR_JOINT_STATE", buffer.data(), static_cast<unsigned>(size));
      if (index >= 0 && ++index == count_.load()) {
        index = -1;
        measured_.store(true);
      }
      deadline += period;
      if (monotonic_ns() > deadline + period) deadline = monotonic_ns();  // late: no burst to catch up
    }
  }

  void on_command(const lcm::ReceiveBuffer* rbuf, const std::string&) {
    const int64_t now = monotonic_ns();
    if (command_.decode(rbuf->data, 0, static_cast<int>(rbuf->data_size)) < 0) return;
    ++commands_;
    last_mode_ = command_.mode;
    const int64_t base = base_.load();
    if (base < 0) return;
    const int64_t index = command_.source_seq - base;
    if (index < 0 || index >= static_cast<int64_t>(recv_ns_.size())) return;
    auto& slot = recv_ns_[static_cast<std::size_t>(index)];
    if (slot == 0) slot = now;  // the first answer counts
  }

  void on_heartbeat(const lcm::ReceiveBuffer* rbuf, const std::string&) {
    trocar::heartbeat_t msg;
    if (msg.decode(rbuf->data, 0, static_cast<int>(rbuf->data_size)) < 0) return;
    if (msg.service != "rcm_controller" || msg.state.rfind("running", 0) != 0) return;
    heartbeat_.seen = true;
    heartbeat_.received_ns = monotonic_ns();
    heartbeat_.overruns = field(msg.state, "overruns");
    heartbeat_.cycles = field(msg.state, "cycles");
    heartbeat_.commands = field(msg.state, "commands");
    heartbeat_.cycle_max_us = field(msg.state, "cycle_max_us");
    heartbeat_.slow_steps = field(msg.state, "slow_steps");
    heartbeat_.wake_late_max_us = field(msg.state, "wake_late_max_us");
    heartbeat_.mode = word(msg.state, "mode");
  }

  const Settings& settings_;
  const trocar::Scenario& scenario_;
  lcm::LCM pub_;  // the publisher thread's only
  lcm::LCM ctl_;  // incision and requests, main thread
  lcm::LCM rx_;   // commands and heartbeats, main thread
  trocar::joint_state_t state_{};
  trocar::joint_command_t command_{};
  std::thread publisher_;
  std::atomic<bool> stop_{false}, measuring_{false}, measured_{false};
  std::atomic<int64_t> base_{-1}, count_{0};
  int64_t seq_ = 0;
  std::vector<int64_t> send_ns_, late_ns_, recv_ns_;
  int64_t commands_ = 0;
  int8_t last_mode_ = -1;
  Heartbeat heartbeat_;
  int64_t incision_seq_ = 0;
  int64_t request_seq_ = 0;
};

json to_json(const LatencyStats& s) {
  auto num = [](double x) { return std::isfinite(x) ? json(x) : json(nullptr); };
  return {{"sent", s.sent},       {"answered", s.answered}, {"lost", s.sent - s.answered},
          {"p50_us", num(s.p50)}, {"p90_us", num(s.p90)},   {"p99_us", num(s.p99)},
          {"max_us", num(s.max)}, {"mean_us", num(s.mean)}, {"sender_late_p99_us", num(s.send_late_p99)}};
}

struct CaseResult {
  bool ok = false;
  std::string error;
  LatencyStats latency;
  int64_t overruns = -1, cycles = -1, cycle_max_us = -1, slow_steps = -1, wake_late_max_us = -1;
  int exit_code = 0;
};

enum class Kind { kEcho, kControllerHold, kControllerRcm, kOverrun };

CaseResult run_case(const Settings& settings, Kind kind, const trocar::JointVector& q, const trocar::Scenario& scenario,
                    const std::string& name, double duration) {
  CaseResult result;
  Session session(settings, q, scenario);
  std::vector<std::string> args = {"--lcm-url", settings.url};
  std::string exe = settings.echo_exe;
  if (kind != Kind::kEcho) {
    exe = settings.controller_exe;
    const std::string rate = std::to_string(static_cast<int>(settings.rate));
    args.insert(args.end(), {"--arm", settings.arm_path, "--scenario", settings.scenario_path, "--rate", rate,
                             "--require-safety=false", "--heartbeat-rate", "10", "--log-level", "warn"});
    if (kind != Kind::kOverrun) args.insert(args.end(), {"--trigger", "state"});
  }
  if (settings.fifo_priority > 0) {
    args.insert(args.begin(), {"-f", std::to_string(settings.fifo_priority), exe});
    exe = "/usr/bin/chrt";
  }
  Child child(exe, args, settings.log_dir + "/" + name + ".log");
  session.start_states();
  auto fail = [&](const std::string& why) {
    session.stop_states();
    result.exit_code = child.stop(2.0);
    result.error = why + " (log: " + settings.log_dir + "/" + name + ".log)";
    return result;
  };
  if (!session.pump_until([&] { return session.commands() > 0; }, 10.0)) return fail("no command within 10 s");
  if (kind == Kind::kControllerRcm || kind == Kind::kOverrun) {
    session.send_incision();
    session.pump(0.1);
    const bool rcm = session.pump_until(
        [&] {
          if (session.last_mode() == trocar::joint_command_t::MODE_RCM) return true;
          session.request(trocar::controller_request_t::MODE_RCM);
          session.pump(0.2);
          return session.last_mode() == trocar::joint_command_t::MODE_RCM;
        },
        5.0);
    if (!rcm) return fail("the controller did not enter RCM within 5 s");
  }
  session.pump(0.5);  // settle: page faults, caches, the first heartbeat
  Heartbeat start{};
  if (kind != Kind::kEcho) {
    const int64_t after = monotonic_ns();
    if (!session.pump_until([&] { return session.heartbeat().received_ns > after; }, 2.0)) {
      return fail("no controller heartbeat");
    }
    start = session.heartbeat();
  }
  result.latency = session.measure(static_cast<int64_t>(std::llround(duration * settings.rate)));
  if (kind != Kind::kEcho) {
    const int64_t after = monotonic_ns();
    if (!session.pump_until([&] { return session.heartbeat().received_ns > after; }, 2.0)) {
      return fail("no controller heartbeat after the window");
    }
    const Heartbeat& end = session.heartbeat();
    result.overruns = end.overruns - start.overruns;
    result.cycles = end.cycles - start.cycles;
    result.cycle_max_us = end.cycle_max_us;
    result.slow_steps = end.slow_steps - start.slow_steps;
    result.wake_late_max_us = end.wake_late_max_us;
    if ((kind == Kind::kControllerRcm || kind == Kind::kOverrun) &&
        session.last_mode() != trocar::joint_command_t::MODE_RCM) {
      return fail("the controller left RCM during the window");
    }
  }
  session.stop_states();
  result.exit_code = child.stop(2.0);
  result.ok = result.exit_code == 0;
  if (!result.ok) result.error = "exit code " + std::to_string(result.exit_code);
  return result;
}

std::string us(double x) {
  if (!std::isfinite(x)) return "-";
  std::ostringstream out;
  out << std::fixed << std::setprecision(x < 100 ? 1 : 0) << x;
  return out.str();
}

//! Parses the flags, runs every case and prints the figures; the exit code (1: a case failed).
int run(int argc, char** argv) {
  CLI::App app{
      "trocar-latency-bench: joint state -> joint command latency through trocar-rcm-controller against a bare "
      "LCM echo, and the controller's overruns at 1 kHz (docs/benchmarks.md)"};
  Settings settings;
  bool quick = false;
  bool json_out = false;
  int port = 0;
  const std::string self_dir = std::filesystem::canonical("/proc/self/exe").parent_path().string();
  settings.controller_exe = self_dir + "/trocar-rcm-controller";
  settings.echo_exe = self_dir + "/trocar-lcm-echo";
  settings.arm_path = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  settings.scenario_path = std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml";
  CLI::Option* latency_opt =
      app.add_option("--latency-duration", settings.latency_duration, "each latency window (default 10, quick 1) [s]")
          ->check(CLI::PositiveNumber);
  CLI::Option* duration_opt =
      app.add_option("--duration", settings.overrun_duration, "overrun window (default 60, quick 2) [s]")
          ->check(CLI::PositiveNumber);
  app.add_option("--rate", settings.rate, "joint state rate = controller rate [Hz]")
      ->check(CLI::Range(1.0, 1000.0))
      ->capture_default_str();
  app.add_option("--rounds", settings.rounds,
                 "latency rounds, each running every case once in a rotated order, so that echo and controller "
                 "are measured side by side (default 3, quick 1)")
      ->check(CLI::Range(1, 20));
  app.add_flag("--quick", quick, "1 s latency windows, 2 s overrun window (smoke run)");
  app.add_flag("--json", json_out, "print one JSON object instead of the table");
  app.add_option("--port", port, "udpm port (default: derived from the pid)")->check(CLI::Range(1024, 65535));
  app.add_option("--controller", settings.controller_exe, "trocar-rcm-controller executable")
      ->check(CLI::ExistingFile)
      ->capture_default_str();
  app.add_option("--echo", settings.echo_exe, "trocar-lcm-echo executable")
      ->check(CLI::ExistingFile)
      ->capture_default_str();
  app.add_option("--log-dir", settings.log_dir, "process logs (default /tmp/trocar-latency-bench-<pid>)");
  app.add_option("--fifo-priority", settings.fifo_priority,
                 "run the echo and the controller under chrt -f <priority> (SCHED_FIFO; default 0 = not)")
      ->check(CLI::Range(0, 99));
  CLI11_PARSE(app, argc, argv);
  if (quick && latency_opt->count() == 0) settings.latency_duration = 1.0;
  if (quick && duration_opt->count() == 0) settings.overrun_duration = 2.0;
  if (quick && app.count("--rounds") == 0) settings.rounds = 1;
  if (port == 0) port = 20000 + static_cast<int>((getpid() * 4 + 3) % 40000);
  settings.url = "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0";
  if (settings.log_dir.empty()) settings.log_dir = "/tmp/trocar-latency-bench-" + std::to_string(getpid());
  std::filesystem::create_directories(settings.log_dir);

  // The approach pose (tool tip on the ring centre along the ring axis): RCM is feasible there.
  const trocar::ArmModel arm = trocar::load_arm_model(settings.arm_path);
  const trocar::Scenario scenario = trocar::load_scenario(settings.scenario_path);
  trocar::PoseIkOptions ik_options;
  ik_options.time_limit = 0.05;
  ik_options.position_tolerance = 1e-10;
  ik_options.rotation_tolerance = 1e-10;
  const trocar::PoseIk ik(arm, ik_options);
  trocar::PoseIkResult pose;
  ik.solve_axis(trocar::AxisTarget{scenario.incision.center, scenario.incision.rotation.col(2)}, scenario.start,
                pose);
  const trocar::Kinematics kin(arm);
  trocar::ArmFrames frames;
  kin.forward(pose.q, frames);
  const double x_c = trocar::compute_rcm_state(frames, scenario.incision.center).x_c_norm;
  if (!pose.ok || !(x_c < 1e-6)) {
    std::cerr << "trocar-latency-bench: no approach pose for " << settings.scenario_path << " (|x_c| " << x_c
              << " m): expected < 1e-6 m\n";
    return 2;
  }

  json out = {
      {"tool", "trocar-latency-bench"},
      {"settings",
       {{"rate_hz", settings.rate},
        {"latency_duration_s", settings.latency_duration},
        {"overrun_duration_s", settings.overrun_duration},
        {"quick", quick},
        {"fifo_priority", settings.fifo_priority},
        {"url", settings.url},
        {"log_dir", settings.log_dir}}},
      {"machine",
       {{"hardware_concurrency", std::thread::hardware_concurrency()}, {"load_average_at_start", load_average()}}},
      {"latency", json::object()},
      {"ratios", json::object()},
      {"overrun", json::object()},
      {"goals", json::object()}};
  if (!json_out) {
    std::cout << "trocar-latency-bench: " << settings.rate << " Hz states, " << settings.latency_duration
              << " s per latency case, " << settings.overrun_duration << " s overrun run, "
              << std::thread::hardware_concurrency() << " hardware threads, load average " << load_average().dump()
              << "\n  logs in " << settings.log_dir << "\n\n"
              << "  case                                  sent   lost   p50 us   p90 us   p99 us   max us"
                 "   send-late p99 us   overruns/cycles\n";
  }
  bool all_ok = true;
  struct Spec {
    Kind kind;
    std::string name;
    std::string title;
  };
  const std::vector<Spec> specs = {
      {Kind::kEcho, "echo", "trocar-lcm-echo (bare LCM)"},
      {Kind::kControllerHold, "controller_hold", "controller --trigger state, HOLD"},
      {Kind::kControllerRcm, "controller_rcm", "controller --trigger state, RCM"},
  };
  auto row = [&](const std::string& title, const CaseResult& r) {
    if (json_out) return;
    std::cout << "  " << std::left << std::setw(36) << title << std::right << std::setw(6) << r.latency.sent
              << std::setw(7) << r.latency.sent - r.latency.answered << std::setw(9) << us(r.latency.p50)
              << std::setw(9) << us(r.latency.p90) << std::setw(9) << us(r.latency.p99) << std::setw(9)
              << us(r.latency.max) << std::setw(19) << us(r.latency.send_late_p99);
    if (r.cycles >= 0) std::cout << "   " << r.overruns << "/" << r.cycles;
    if (!r.ok) std::cout << "   FAILED: " << r.error;
    std::cout << "\n";
  };
  // Round r runs the cases starting at spec r % n, so no case always meets the same moment of a
  // shared machine's load; ratios are taken within a round (echo and controller seconds apart)
  // and the median over rounds is reported with every round's value.
  std::vector<std::vector<CaseResult>> results(specs.size());
  for (int round = 0; round < settings.rounds; ++round) {
    for (std::size_t k = 0; k < specs.size(); ++k) {
      const std::size_t i = (k + static_cast<std::size_t>(round)) % specs.size();
      const Spec& spec = specs[i];
      const std::string tag = spec.name + (settings.rounds > 1 ? "_r" + std::to_string(round + 1) : "");
      CaseResult r = run_case(settings, spec.kind, pose.q, scenario, tag, settings.latency_duration);
      all_ok = all_ok && r.ok;
      row(spec.title + (settings.rounds > 1 ? " #" + std::to_string(round + 1) : ""), r);
      results[i].push_back(std::move(r));
    }
  }
  auto median = [](std::vector<double> v) {
    v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
    if (v.empty()) return static_cast<double>(NAN);
    std::sort(v.begin(), v.end());
    return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  };
  for (std::size_t i = 0; i < specs.size(); ++i) {
    const Spec& spec = specs[i];
    // The round with the median p99 stands for the case; every round is listed too.
    std::vector<std::size_t> order(results[i].size());
    for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
    std::sort(order.begin(), order.end(),
              [&](std::size_t a, std::size_t b) { return results[i][a].latency.p99 < results[i][b].latency.p99; });
    const CaseResult& r = results[i][order[order.size() / 2]];
    json j = to_json(r.latency);
    j["ok"] = r.ok;
    if (!r.ok) j["error"] = r.error;
    if (r.cycles >= 0) {
      j["overruns"] = r.overruns;
      j["cycles"] = r.cycles;
      j["cycle_max_us"] = r.cycle_max_us;
      j["slow_steps"] = r.slow_steps;
    }
    j["rounds"] = json::array();
    for (const CaseResult& each : results[i]) j["rounds"].push_back(to_json(each.latency));
    out["latency"][spec.name] = j;
    if (spec.kind == Kind::kEcho) continue;
    std::vector<double> ratio99, ratio50;
    for (std::size_t round = 0; round < results[i].size(); ++round) {
      ratio99.push_back(results[i][round].latency.p99 / results[0][round].latency.p99);
      ratio50.push_back(results[i][round].latency.p50 / results[0][round].latency.p50);
    }
    const double r99 = median(ratio99);
    const double r50 = median(ratio50);
    out["ratios"]["p99_" + spec.name + "_over_echo"] = std::isfinite(r99) ? json(r99) : json(nullptr);
    out["ratios"]["p50_" + spec.name + "_over_echo"] = std::isfinite(r50) ? json(r50) : json(nullptr);
    out["ratios"]["p99_" + spec.name + "_over_echo_per_round"] = ratio99;
    out["goals"]["p99_" + spec.name + "_le_1.5x_echo"] = std::isfinite(r99) && r99 <= 1.5;
  }
  const CaseResult over =
      run_case(settings, Kind::kOverrun, pose.q, scenario, "controller_overrun", settings.overrun_duration);
  all_ok = all_ok && over.ok;
  const double percent =
      over.cycles > 0 ? 100.0 * static_cast<double>(over.overruns) / static_cast<double>(over.cycles) : NAN;
  out["overrun"] = {{"trigger", "rate"},
                    {"mode", "rcm"},
                    {"ok", over.ok},
                    {"duration_s", settings.overrun_duration},
                    {"cycles", over.cycles},
                    {"overruns", over.overruns},
                    {"percent", std::isfinite(percent) ? json(percent) : json(nullptr)},
                    {"cycle_max_us", over.cycle_max_us},
                    {"slow_steps", over.slow_steps},
                    {"wake_late_max_us", over.wake_late_max_us},
                    {"latency", to_json(over.latency)}};
  if (!over.ok) out["overrun"]["error"] = over.error;
  out["goals"]["overruns_below_0.1_percent"] = std::isfinite(percent) && percent < 0.1;
  out["machine"]["load_average_at_end"] = load_average();
  if (json_out) {
    std::cout << out.dump(2) << "\n";
  } else {
    row("controller --trigger rate, RCM", over);
    std::cout << "\n  p99 ratio controller/echo: HOLD "
              << (out["ratios"]["p99_controller_hold_over_echo"].is_number()
                      ? us(out["ratios"]["p99_controller_hold_over_echo"].get<double>() * 100) + " %"
                      : "-")
              << ", RCM "
              << (out["ratios"]["p99_controller_rcm_over_echo"].is_number()
                      ? us(out["ratios"]["p99_controller_rcm_over_echo"].get<double>() * 100) + " %"
                      : "-")
              << " (goal <= 150 %; median over " << settings.rounds << " round(s), each ratio within one round)\n  overruns (rate trigger, RCM, " << settings.overrun_duration
              << " s): " << over.overruns << " of " << over.cycles
              << " cycles = " << (std::isfinite(percent) ? std::to_string(percent) : std::string("-"))
              << " % (goal < 0.1 %); steps longer than a period " << over.slow_steps << ", longest step "
              << over.cycle_max_us << " us, latest wake-up " << over.wake_late_max_us << " us\n  load average at end "
              << load_average().dump() << "\n";
  }
  return all_ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  return trocar::bench::guarded_main("trocar-latency-bench", [&] { return run(argc, argv); });
}
