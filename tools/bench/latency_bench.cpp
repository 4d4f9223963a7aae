// trocar-latency-bench: joint state -> joint command latency through the real trocar-rcm-controller
// process, against the round trip of trocar-lcm-echo measured in the same run, the cost of signing
// and checking one message, and the controller's cycle overruns at 1 kHz (docs/benchmarks.md,
// issues 3 and 10). Figures are printed, never asserted: the exit status only says whether every
// case ran (and every signed message was accepted).
//
// Every message the bench publishes is signed with the system key and every one it receives is
// checked (service::BusSigner, service::ChannelAuth), as the services require; only the bare echo
// case runs the protocol before authentication, as the floor that shows what authentication adds.
// Each case: start the process on a unique udpm port, publish joint_state_t at --rate (the send
// time of every seq kept), record the receive time of the first joint_command_t carrying each
// source_seq, then stop the process. Cases: bare echo (--no-auth); echo (check + sign); controller
// (--trigger state) in HOLD; the same in RCM (incision sent, the states at the approach pose, an
// RCM request); then the overrun run: the controller with the default rate trigger in RCM for
// --duration, overruns and cycles read from its heartbeat (overruns=, cycles=) at the start and
// the end of the window. Before them, the per-message cost of sign and check (auth_cost.hpp).
// --render and --update-doc turn a run's JSON into the figures of docs/benchmarks.md.

#include <sched.h>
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
#include <fstream>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "auth_cost.hpp"
#include "bench_main.hpp"
#include "bench_util.hpp"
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
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/lcm_node.hpp"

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
  std::string key_file;                         // the system key the children and the bench use
  std::optional<trocar::service::BusKey> key;  // loaded from key_file
};

int64_t monotonic_us() { return monotonic_ns() / 1000; }

//! One measurement session on the shared URL: states out, commands and heartbeats in. With `auth`
//! every message out is signed and every message in is checked (a refused one is counted and
//! ignored); without, the bare protocol (the echo --no-auth case).
class Session {
 public:
  Session(const Settings& settings, const trocar::JointVector& q, const trocar::Scenario& scenario, bool auth)
      : settings_(settings), scenario_(scenario), auth_(auth), pub_(settings.url), ctl_(settings.url),
        rx_(settings.url) {
    if (!pub_.good() || !ctl_.good() || !rx_.good()) {
      throw trocar::Error("latency-bench: cannot open LCM URL " + settings.url);
    }
    if (auth_) {
      state_signer_.emplace(*settings.key);
      ctl_signer_.emplace(*settings.key);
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
    publish_ctl(trocar::channel::kIncision, msg);
  }
  //! Sends a mode request.
  void request(int8_t mode) {
    trocar::controller_request_t msg{};
    msg.utime = wall_utime();
    msg.seq = request_seq_++;
    msg.mode = mode;
    msg.plan_seq = -1;
    msg.who = "trocar-latency-bench";
    publish_ctl(trocar::channel::kControllerRequest, msg);
  }

  int64_t commands() const { return commands_; }
  //! Messages in that the check refused [count]; nonzero means something else signs on this bus.
  int64_t refused() const { return refused_; }
  int8_t last_mode() const { return last_mode_; }
  const Heartbeat& heartbeat() const { return heartbeat_; }

 private:
  template <typename T>
  void publish_ctl(const char* channel, const T& msg) {
    if (auth_) {
      trocar::service::signed_publish(ctl_, *ctl_signer_, channel, msg);
    } else {
      ctl_.publish(channel, &msg);
    }
  }

  //! True when `rbuf` passes the check of `auth` (always without authentication).
  bool accepted(trocar::service::ChannelAuth& auth, const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    if (!auth_) return true;
    const auto* data = static_cast<const uint8_t*>(rbuf->data);
    if (auth.check(*settings_.key, channel, data, rbuf->data_size, monotonic_us()).verdict.ok()) return true;
    ++refused_;
    return false;
  }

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
      const int64_t sent = monotonic_ns();  // signing is part of what is measured, as in arm_sim
      if (auth_) state_signer_->sign(trocar::channel::kJointState, buffer.data(), static_cast<std::size_t>(size));
      if (index >= 0) {
        send_ns_[static_cast<std::size_t>(index)] = sent;
        late_ns_[static_cast<std::size_t>(index)] = now - deadline;
      }
      pub_.publish(trocar::channel::kJointState, buffer.data(), static_cast<unsigned>(size));
      if (index >= 0 && ++index == count_.load()) {
        index = -1;
        measured_.store(true);
      }
      deadline += period;
      if (monotonic_ns() > deadline + period) deadline = monotonic_ns();  // late: no burst to catch up
    }
  }

  void on_command(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    if (!accepted(command_auth_, rbuf, channel)) return;
    const int64_t now = monotonic_ns();  // after the check: it is part of what is measured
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

  void on_heartbeat(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    if (!accepted(heartbeat_auth_, rbuf, channel)) return;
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
  bool auth_;
  std::optional<trocar::service::BusSigner> state_signer_;  // the publisher thread's only
  std::optional<trocar::service::BusSigner> ctl_signer_;
  trocar::service::ChannelAuth command_auth_{trocar::service::WriterPolicy::kSingle};
  trocar::service::ChannelAuth heartbeat_auth_{trocar::service::WriterPolicy::kMany};
  int64_t refused_ = 0;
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
  int64_t refused = 0;  //!< messages in that the bench's check refused [count]
};

enum class Kind { kEchoBare, kEcho, kControllerHold, kControllerRcm, kOverrun };

CaseResult run_case(const Settings& settings, Kind kind, const trocar::JointVector& q, const trocar::Scenario& scenario,
                    const std::string& name, double duration) {
  CaseResult result;
  const bool auth = kind != Kind::kEchoBare;
  Session session(settings, q, scenario, auth);
  std::vector<std::string> args = {"--lcm-url", settings.url};
  if (auth) {
    args.insert(args.end(), {"--key-file", settings.key_file});
  } else {
    args.push_back("--no-auth");
  }
  std::string exe = settings.echo_exe;
  const bool echo = kind == Kind::kEcho || kind == Kind::kEchoBare;
  if (!echo) {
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
  if (!echo) {
    const int64_t after = monotonic_ns();
    if (!session.pump_until([&] { return session.heartbeat().received_ns > after; }, 2.0)) {
      return fail("no controller heartbeat");
    }
    start = session.heartbeat();
  }
  result.latency = session.measure(static_cast<int64_t>(std::llround(duration * settings.rate)));
  if (!echo) {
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
  result.refused = session.refused();
  result.ok = result.exit_code == 0 && result.refused == 0;
  if (result.exit_code != 0) {
    result.error = "exit code " + std::to_string(result.exit_code);
  } else if (result.refused != 0) {
    result.error = std::to_string(result.refused) + " messages refused by the bench's MAC/order check";
  }
  return result;
}

std::string us(double x) {
  if (!std::isfinite(x)) return "-";
  std::ostringstream out;
  out << std::fixed << std::setprecision(x < 100 ? 1 : 0) << x;
  return out.str();
}

//! `x` with `digits` decimals, "-" when it is not a number (null in the JSON).
std::string fixed(const json& x, int digits) {
  if (!x.is_number()) return "-";
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << x.get<double>();
  return out.str();
}

//! A JSON path's value, null when any step is missing.
json at(const json& j, std::initializer_list<const char*> path) {
  const json* p = &j;
  for (const char* key : path) {
    if (!p->is_object() || !p->contains(key)) return nullptr;
    p = &(*p)[key];
  }
  return *p;
}

//! The markers around the generated figures in docs/benchmarks.md.
constexpr const char* kDocBegin = "<!-- BEGIN trocar-latency-bench figures";
constexpr const char* kDocEnd = "<!-- END trocar-latency-bench figures -->";

//! The figures part of docs/benchmarks.md for one run's JSON: every number in it is read from
//! `out`, so the page says what the run measured and nothing typed by hand.
std::string render_markdown(const json& out, const std::string& json_path) {
  std::ostringstream md;
  const json& settings = out["settings"];
  md << kDocBegin << ": generated by `trocar-latency-bench --render " << json_path
     << " --update-doc docs/benchmarks.md` from that run's JSON; do not edit by hand -->\n\n";
  md << "## Figures (" << (settings.value("quick", false) ? "quick" : "full") << " run, "
     << out.value("started_utc", std::string("?")) << ", `" << out.value("command", std::string("?")) << "`)\n\n";
  const json& machine = out["machine"];
  md << machine.value("hardware_concurrency", 0) << " hardware threads; load average (1, 5, 15 min) "
     << machine["load_average_at_start"].dump() << " at the start, " << machine["load_average_at_end"].dump()
     << " at the end. " << fixed(settings["rate_hz"], 0) << " Hz states, " << fixed(settings["latency_duration_s"], 0)
     << " s per latency case, " << settings.value("rounds", 1) << " round(s), "
     << fixed(settings["overrun_duration_s"], 0) << " s overrun run, "
     << "echo and controller "
     << (settings.value("fifo_priority", 0) > 0 ? "under SCHED_FIFO " + std::to_string(settings.value("fifo_priority", 0))
                                                : std::string("at normal priority"))
     << ", the bench's threads " << machine.value("bench_scheduling", std::string("normal")) << "; key fingerprint " << out.value("key_fingerprint", std::string("?")) << ".\n\n";

  md << "### Authentication cost per message\n\n";
  const json& cost = out["auth_cost"];
  md << "| type | bytes | encode ns | **sign ns** | sign / encode | decode ns | **check ns** | check / decode |\n"
        "|---|---|---|---|---|---|---|---|\n";
  for (const char* name : trocar::bench::kAuthCostTypes) {
    const json t = at(cost, {"types", name});
    if (!t.is_object() || !t.value("ok", false)) {
      md << "| " << name << " | failed: " << (t.is_object() ? t.value("error", std::string("?")) : "not run")
         << " | | | | | | |\n";
      continue;
    }
    md << "| " << name << " | " << t["bytes"].get<int>() << " | " << fixed(at(t, {"encode_ns", "median"}), 0)
       << " | **" << fixed(at(t, {"sign_ns", "median"}), 0) << "** | " << fixed(t["sign_over_encode"], 2) << " | "
       << fixed(at(t, {"decode_ns", "median"}), 0) << " | **" << fixed(at(t, {"check_ns", "median"}), 0) << "** | "
       << fixed(t["check_over_decode"], 2) << " |\n";
  }
  md << "\nMedians (ns per message) over " << fixed(at(cost, {"types", "joint_state_t", "samples"}), 0)
     << " batches of " << fixed(at(cost, {"types", "joint_state_t", "batch"}), 0) << " calls (plan_t: "
     << fixed(at(cost, {"types", "plan_t", "samples"}), 0) << " of " << fixed(at(cost, {"types", "plan_t", "batch"}), 0)
     << "); a clock reading pair costs " << fixed(cost["clock_overhead_ns"], 0) << " ns. "
     << fixed(cost["joints"], 0) << " joints; safety_t is a latched clearance stop; plan_t has MAX_POINTS points.\n\n";

  md << "### Latency, joint state → joint command\n\n";
  md << "p99 (p50) in µs per round; each ratio within one round, the median over rounds below.\n\n";
  md << "| round | bare echo | echo (check + sign) | HOLD | RCM | echo / bare, p99 (p50) | HOLD / echo, p99 | RCM / echo, "
        "p99 |\n|---|---|---|---|---|---|---|---|\n";
  const json& latency = out["latency"];
  const std::size_t rounds = at(latency, {"echo", "rounds"}).is_array() ? latency["echo"]["rounds"].size() : 0;
  auto round_value = [&](const char* name, std::size_t r, const char* key) {
    const json rs = at(latency, {name, "rounds"});
    return rs.is_array() && r < rs.size() ? rs[r].value(key, json(nullptr)) : json(nullptr);
  };
  auto ratio = [](const json& a, const json& b) {
    return a.is_number() && b.is_number() && b.get<double>() > 0 ? json(a.get<double>() / b.get<double>())
                                                                  : json(nullptr);
  };
  for (std::size_t r = 0; r < rounds; ++r) {
    md << "| " << r + 1;
    for (const char* name : {"echo_bare", "echo", "controller_hold", "controller_rcm"}) {
      md << " | " << fixed(round_value(name, r, "p99_us"), 0) << " (" << fixed(round_value(name, r, "p50_us"), 0)
         << ")";
    }
    md << " | " << fixed(ratio(round_value("echo", r, "p99_us"), round_value("echo_bare", r, "p99_us")), 2) << " ("
       << fixed(ratio(round_value("echo", r, "p50_us"), round_value("echo_bare", r, "p50_us")), 2) << ") | "
       << fixed(ratio(round_value("controller_hold", r, "p99_us"), round_value("echo", r, "p99_us")), 2) << " | "
       << fixed(ratio(round_value("controller_rcm", r, "p99_us"), round_value("echo", r, "p99_us")), 2) << " |\n";
  }
  const json& ratios = out["ratios"];
  md << "| **median** | | | | | **" << fixed(ratios["p99_echo_over_echo_bare"], 2) << " ("
     << fixed(ratios["p50_echo_over_echo_bare"], 2) << ")** | **" << fixed(ratios["p99_controller_hold_over_echo"], 2)
     << "** | **" << fixed(ratios["p99_controller_rcm_over_echo"], 2) << "** |\n\n";

  md << "The round with the median p99 of each case:\n\n"
        "| case | sent | lost | p50 µs | p90 µs | p99 µs | max µs | sender late p99 µs | overruns / cycles |\n"
        "|---|---|---|---|---|---|---|---|---|\n";
  auto case_row = [&](const std::string& title, const json& c) {
    md << "| " << title << " | " << fixed(c.value("sent", json(nullptr)), 0) << " | "
       << fixed(c.value("lost", json(nullptr)), 0) << " | " << fixed(c.value("p50_us", json(nullptr)), 1) << " | "
       << fixed(c.value("p90_us", json(nullptr)), 1) << " | " << fixed(c.value("p99_us", json(nullptr)), 1) << " | "
       << fixed(c.value("max_us", json(nullptr)), 0) << " | " << fixed(c.value("sender_late_p99_us", json(nullptr)), 1)
       << " | ";
    if (c.contains("cycles")) {
      md << fixed(c["overruns"], 0) << " / " << fixed(c["cycles"], 0);
    } else {
      md << "—";
    }
    md << (c.value("ok", true) ? "" : " (FAILED: " + c.value("error", std::string("?")) + ")") << " |\n";
  };
  case_row("bare echo (`trocar-lcm-echo --no-auth`)", latency.value("echo_bare", json::object()));
  case_row("echo (`trocar-lcm-echo`: check + sign)", latency.value("echo", json::object()));
  case_row("controller `--trigger state`, HOLD", latency.value("controller_hold", json::object()));
  case_row("controller `--trigger state`, RCM", latency.value("controller_rcm", json::object()));
  json overrun_case = at(out, {"overrun", "latency"});
  if (overrun_case.is_object()) {
    overrun_case["overruns"] = at(out, {"overrun", "overruns"});
    overrun_case["cycles"] = at(out, {"overrun", "cycles"});
    overrun_case["ok"] = at(out, {"overrun", "ok"}).is_boolean() ? out["overrun"]["ok"].get<bool>() : false;
    overrun_case["error"] = at(out, {"overrun", "error"}).is_string() ? out["overrun"]["error"] : json("?");
    case_row("controller `--trigger rate`, RCM (" + fixed(settings["overrun_duration_s"], 0) + " s)", overrun_case);
  }
  const json& goals = out["goals"];
  auto met = [&](const char* key) { return goals.value(key, false) ? "yes" : "**no**"; };
  md << "\n| figure | value | goal | met |\n|---|---|---|---|\n";
  md << "| p99 controller / p99 echo, HOLD | " << fixed(ratios["p99_controller_hold_over_echo"], 2) << " | ≤ 1.5 | "
     << met("p99_controller_hold_le_1.5x_echo") << " |\n";
  md << "| p99 controller / p99 echo, RCM | " << fixed(ratios["p99_controller_rcm_over_echo"], 2) << " | ≤ 1.5 | "
     << met("p99_controller_rcm_le_1.5x_echo") << " |\n";
  md << "| p50 controller / p50 echo, HOLD / RCM | " << fixed(ratios["p50_controller_hold_over_echo"], 2) << " / "
     << fixed(ratios["p50_controller_rcm_over_echo"], 2) << " | — | — |\n";
  md << "| echo / bare echo (what authentication adds end to end), p50 / p99 | "
     << fixed(ratios["p50_echo_over_echo_bare"], 2) << " / " << fixed(ratios["p99_echo_over_echo_bare"], 2)
     << " | — | — |\n";
  md << "| overruns, rate trigger, RCM | " << fixed(at(out, {"overrun", "overruns"}), 0) << " of "
     << fixed(at(out, {"overrun", "cycles"}), 0) << " cycles = " << fixed(at(out, {"overrun", "percent"}), 3)
     << " % | < 0.1 % | " << met("overruns_below_0.1_percent") << " |\n\n";
  md << kDocEnd << "\n";
  return md.str();
}

//! Replaces the marked block of `doc_path` (from the kDocBegin line to the kDocEnd line) by `block`.
//! @throw trocar::Error when the file cannot be read or written or has no markers.
void update_doc(const std::string& doc_path, const std::string& block) {
  std::ifstream in(doc_path);
  if (!in) throw trocar::Error("--update-doc " + doc_path + ": cannot read it");
  std::stringstream text;
  text << in.rdbuf();
  const std::string doc = text.str();
  const std::size_t begin = doc.find(kDocBegin);
  const std::size_t end = begin == std::string::npos ? std::string::npos : doc.find(kDocEnd, begin);
  if (end == std::string::npos) {
    throw trocar::Error("--update-doc " + doc_path + ": no '" + kDocBegin + "' ... '" + kDocEnd +
                        "' block: expected the markers around the latency figures");
  }
  std::size_t after = end + std::string(kDocEnd).size();
  if (after < doc.size() && doc[after] == '\n') ++after;
  std::ofstream out(doc_path, std::ios::trunc);
  out << doc.substr(0, begin) << block << doc.substr(after);
  if (!out) throw trocar::Error("--update-doc " + doc_path + ": cannot write it");
}

json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw trocar::Error("--render " + path + ": cannot read it");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw trocar::Error("--render " + path + ": not JSON: " + e.what());
  }
}

//! This process's scheduling: "normal", or "SCHED_FIFO <priority>" when started under chrt -f.
std::string scheduling() {
  const int policy = sched_getscheduler(0);
  sched_param param{};
  sched_getparam(0, &param);
  if (policy == SCHED_FIFO) return "SCHED_FIFO " + std::to_string(param.sched_priority);
  if (policy == SCHED_RR) return "SCHED_RR " + std::to_string(param.sched_priority);
  return "normal";
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%d %H:%M UTC", &tm);
  return text;
}

//! Parses the flags, runs every case and prints the figures; the exit code (1: a case failed).
int run(int argc, char** argv) {
  CLI::App app{
      "trocar-latency-bench: joint state -> joint command latency through trocar-rcm-controller against an LCM "
      "echo (with and without authentication), the cost of signing and checking one message, and the "
      "controller's overruns at 1 kHz (docs/benchmarks.md)"};
  Settings settings;
  bool quick = false;
  bool json_out = false;
  int port = 0;
  std::string key_flag;
  std::string save_json;
  std::string render;
  std::string doc;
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
  app.add_flag("--quick", quick, "1 s latency windows, 2 s overrun window, small auth-cost counts (smoke run)");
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
  app.add_option("--key-file", key_flag,
                 "system bus key the bench, the echo and the controller sign with (default: $TROCAR_KEY_FILE, else "
                 "~/.config/trocar/bus.key)");
  app.add_option("--save-json", save_json, "also write the run's JSON to this file");
  app.add_option("--render", render, "run nothing: read a run's JSON (from --save-json) and print its markdown")
      ->check(CLI::ExistingFile);
  app.add_option("--update-doc", doc,
                 "write the run's (or --render's) markdown between the trocar-latency-bench markers of this file "
                 "(docs/benchmarks.md)")
      ->check(CLI::ExistingFile);
  CLI11_PARSE(app, argc, argv);
  if (!render.empty()) {
    const std::string md = render_markdown(read_json(render), render);
    if (doc.empty()) {
      std::cout << md;
    } else {
      update_doc(doc, md);
      std::cout << "trocar-latency-bench: figures of " << render << " written into " << doc << "\n";
    }
    return 0;
  }
  if (quick && latency_opt->count() == 0) settings.latency_duration = 1.0;
  if (quick && duration_opt->count() == 0) settings.overrun_duration = 2.0;
  if (quick && app.count("--rounds") == 0) settings.rounds = 1;
  if (port == 0) port = 20000 + static_cast<int>((getpid() * 4 + 3) % 40000);
  settings.url = "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=0";
  if (settings.log_dir.empty()) settings.log_dir = "/tmp/trocar-latency-bench-" + std::to_string(getpid());
  std::filesystem::create_directories(settings.log_dir);
  // The services refuse unsigned input: the bench and its children sign with the system key.
  settings.key_file = trocar::service::resolve_key_path(key_flag);
  settings.key = trocar::service::BusKey::load(settings.key_file);
  std::string command = std::filesystem::path(argv[0]).filename().string();
  for (int i = 1; i < argc; ++i) command += std::string(" ") + argv[i];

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
      {"started_utc", utc_now()},
      {"command", command},
      {"key_fingerprint", settings.key->fingerprint()},
      {"settings",
       {{"rate_hz", settings.rate},
        {"latency_duration_s", settings.latency_duration},
        {"overrun_duration_s", settings.overrun_duration},
        {"rounds", settings.rounds},
        {"quick", quick},
        {"fifo_priority", settings.fifo_priority},
        {"url", settings.url},
        {"log_dir", settings.log_dir}}},
      {"machine",
       {{"hardware_concurrency", std::thread::hardware_concurrency()},
        {"load_average_at_start", load_average()},
        {"bench_scheduling", scheduling()}}},
      {"auth_cost", json::object()},
      {"latency", json::object()},
      {"ratios", json::object()},
      {"overrun", json::object()},
      {"goals", json::object()}};
  if (!json_out) {
    std::cout << "trocar-latency-bench: " << settings.rate << " Hz states, " << settings.latency_duration
              << " s per latency case, " << settings.overrun_duration << " s overrun run, "
              << std::thread::hardware_concurrency() << " hardware threads, load average " << load_average().dump()
              << "\n  key " << settings.key_file << " (fingerprint " << settings.key->fingerprint() << ")"
              << "\n  logs in " << settings.log_dir << "\n\n";
  }
  bool all_ok = true;
  // The cost of one sign and one check per message type, in this run (before the processes start).
  out["auth_cost"] = trocar::bench::measure_auth_cost(*settings.key, static_cast<int>(pose.q.size()), quick);
  all_ok = all_ok && out["auth_cost"].value("ok", false);
  if (!json_out) {
    std::cout << "  authentication cost per message (median ns; sign = BusSigner::sign, check = ChannelAuth::check)\n"
              << trocar::bench::auth_cost_table(out["auth_cost"]) << "\n"
              << "  case                                  sent   lost   p50 us   p90 us   p99 us   max us"
                 "   send-late p99 us   overruns/cycles\n";
  }
  struct Spec {
    Kind kind;
    std::string name;
    std::string title;
  };
  const std::vector<Spec> specs = {
      {Kind::kEchoBare, "echo_bare", "trocar-lcm-echo --no-auth (bare LCM)"},
      {Kind::kEcho, "echo", "trocar-lcm-echo (check + sign)"},
      {Kind::kControllerHold, "controller_hold", "controller --trigger state, HOLD"},
      {Kind::kControllerRcm, "controller_rcm", "controller --trigger state, RCM"},
  };
  constexpr std::size_t kBare = 0;  // specs[kBare] is the floor of the unauthenticated protocol
  constexpr std::size_t kEcho = 1;  // specs[kEcho] is the reference of every controller case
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
  auto finite = [](double x) { return std::isfinite(x) ? json(x) : json(nullptr); };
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
    if (i == kBare) continue;
    // Controller cases against the echo (same protocol); the echo against the bare echo.
    const std::size_t ref = i == kEcho ? kBare : kEcho;
    const std::string key = spec.name + "_over_" + specs[ref].name;
    std::vector<double> ratio99, ratio50;
    for (std::size_t round = 0; round < results[i].size(); ++round) {
      ratio99.push_back(results[i][round].latency.p99 / results[ref][round].latency.p99);
      ratio50.push_back(results[i][round].latency.p50 / results[ref][round].latency.p50);
    }
    const double r99 = median(ratio99);
    const double r50 = median(ratio50);
    out["ratios"]["p99_" + key] = finite(r99);
    out["ratios"]["p50_" + key] = finite(r50);
    out["ratios"]["p99_" + key + "_per_round"] = ratio99;
    if (i != kEcho) out["goals"]["p99_" + spec.name + "_le_1.5x_echo"] = std::isfinite(r99) && r99 <= 1.5;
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
                    {"percent", finite(percent)},
                    {"cycle_max_us", over.cycle_max_us},
                    {"slow_steps", over.slow_steps},
                    {"wake_late_max_us", over.wake_late_max_us},
                    {"latency", to_json(over.latency)}};
  if (!over.ok) out["overrun"]["error"] = over.error;
  out["goals"]["overruns_below_0.1_percent"] = std::isfinite(percent) && percent < 0.1;
  out["machine"]["load_average_at_end"] = load_average();
  auto percent_text = [&](const char* key) {
    const json& r = out["ratios"][key];
    return r.is_number() ? us(r.get<double>() * 100) + " %" : std::string("-");
  };
  if (json_out) {
    std::cout << out.dump(2) << "\n";
  } else {
    row("controller --trigger rate, RCM", over);
    std::cout << "\n  p99 ratio controller/echo: HOLD " << percent_text("p99_controller_hold_over_echo") << ", RCM "
              << percent_text("p99_controller_rcm_over_echo") << " (goal <= 150 %; median over " << settings.rounds
              << " round(s), each ratio within one round)\n  authentication end to end (echo / bare echo): p50 "
              << percent_text("p50_echo_over_echo_bare") << ", p99 " << percent_text("p99_echo_over_echo_bare")
              << "\n  overruns (rate trigger, RCM, " << settings.overrun_duration << " s): " << over.overruns
              << " of " << over.cycles
              << " cycles = " << (std::isfinite(percent) ? std::to_string(percent) : std::string("-"))
              << " % (goal < 0.1 %); steps longer than a period " << over.slow_steps << ", longest step "
              << over.cycle_max_us << " us, latest wake-up " << over.wake_late_max_us << " us\n  load average at end "
              << load_average().dump() << "\n";
  }
  if (!save_json.empty()) {
    std::ofstream file(save_json, std::ios::trunc);
    file << out.dump(2) << "\n";
    if (!file) throw trocar::Error("--save-json " + save_json + ": cannot write it");
  }
  if (!doc.empty()) update_doc(doc, render_markdown(out, save_json.empty() ? "<saved JSON>" : save_json));
  return all_ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  return trocar::bench::guarded_main("trocar-latency-bench", [&] { return run(argc, argv); });
}
