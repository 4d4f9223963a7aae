#include "trocar/chaos/campaign.hpp"

#include <signal.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <memory>
#include <optional>
#include <ostream>
#include <random>
#include <sstream>

#include <spdlog/spdlog.h>

#include "scenario_observer.hpp"
#include "trocar/bridge_status_t.hpp"
#include "trocar/chaos/datagram_relay.hpp"
#include "trocar/chaos/serial_relay.hpp"
#include "trocar/clearance.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/error.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/launch/launcher.hpp"
#include "trocar/launch/process.hpp"
#include "trocar/launch/supervisor.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/run_figures.hpp"
#include "trocar/run_summary.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/service/session_key.hpp"
#include "trocar/service/stop_signal.hpp"
#include "trocar/service/validation.hpp"
#include "trocar/tool_motion_t.hpp"

namespace trocar::chaos {
namespace {

namespace fs = std::filesystem;
using service::Verdict;

constexpr const char* kDebianLibfaketime = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1";
constexpr const char* kOperator = "chaos-operator";
constexpr double kReadyTimeout = 20.0;  // each service must be ready within this of its start [s]
constexpr double kSettle = 1.0;         // after an episode or a restart, before the operator acts [s]
constexpr double kClearRetry = 1.0;     // between two clears the monitor refused [s]
constexpr double kClearTimeout = 3.0;   // `trocar safety clear --timeout` [s]
constexpr double kWriterSilence =
    1.2;  // a replaced writer is silent this long first: ChannelAuth's 1 s live window [s]
constexpr double kRecoveryWindow = 30.0;  // the arm must move within this of an accepted clear [s]
constexpr double kMotion = 0.2 * 3.14159265358979323846 / 180.0;  // "moved": a joint this far from where it stood [rad]
constexpr double kWindDown = 25.0;          // after the duration: time left to recover the last stop [s]
constexpr double kPassTimeout = 300.0;      // --passes: one pass may take this long at most [s]
constexpr double kStatusAge = 1.0;          // a participant's latch is known from a status this recent [s]
constexpr double kFixedStepDelay = 1.0;     // --clock-steps: this far into each RCM move [s]
constexpr double kMaxClockOffset = 20.5;    // random clock steps keep every offset within this [s]
constexpr double kOffsetResolution = 0.05;  // a service's clock offset seen changed when it moved more than this [s]
constexpr std::size_t kMaxEvents = 5000;    // events kept in chaos.json
constexpr double kInsertedDepth = 0.001;    // deeper than this, a new approach is refused: withdraw first [m]
constexpr double kWithdrawSpeed = 0.01;     // the operator withdraws the tool at this speed under RCM [m/s]
constexpr double kOperatorPeriod = 0.02;    // the operator's tool motion period [s]
constexpr double kWithdrawTimeout = 30.0;   // the withdrawal must be done within this [s]

const std::array<const char*, kFaultKinds> kKindNames = {"kill",  "stop-cont",  "loss",       "duplicate", "reorder",
                                                         "delay", "clock-step", "line-noise", "unplug"};

double uniform(std::mt19937_64& random, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(random);
}

template <typename T>
const T& pick(std::mt19937_64& random, const std::vector<T>& from) {
  return from[std::uniform_int_distribution<std::size_t>(0, from.size() - 1)(random)];
}

std::string fixed(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", decimals, value);
  return text;
}

std::string signed_seconds(double s) {
  char text[32];
  std::snprintf(text, sizeof text, "%+.3f s", s);
  return text;
}

//! libfaketime's timestamp file of one service: a relative offset ("+10.000000"), re-read at every
//! clock call (FAKETIME_NO_CACHE=1).
class FaketimeFile {
 public:
  explicit FaketimeFile(std::string path) : path_(std::move(path)) { write(); }
  void step(double seconds) {
    offset_ += seconds;
    write();
  }
  double offset() const { return offset_; }
  const std::string& path() const { return path_; }

 private:
  void write() const {
    // Written whole and renamed: the service never reads half a line.
    const std::string tmp = path_ + ".tmp";
    {
      std::ofstream out(tmp);
      char text[48];
      std::snprintf(text, sizeof text, "%+.6f\n", offset_);
      out << text;
      if (!out) throw Error("chaos: cannot write " + tmp);
    }
    std::error_code ec;
    fs::rename(tmp, path_, ec);
    if (ec) throw Error("chaos: cannot write " + path_ + ": " + ec.message());
  }

  std::string path_;
  double offset_ = 0.0;
};

//! One fault episode in progress.
struct Episode {
  FaultKind kind = FaultKind::kKill;
  std::string target;  // service (kill, stop-cont, clock-step)
  Direction direction = Direction::kAtoB;
  bool both = false;            // datagram faults: both directions
  double start = 0.0;           // campaign time [s]
  double end = 0.0;             // when it is undone [s]
  DatagramFaults datagram;      // the relay's faults meanwhile
  LineNoise noise;              // the serial line's meanwhile
  DatagramCounts relay_before;  // relay counters at its start (datagram faults counted per datagram)
  SerialCounts serial_before;
};

//! What a participant of the stop latch said last.
struct LatchView {
  bool seen = false;
  bool latched = false;
  int8_t cause = 0;
  std::string reason;
  int64_t received = 0;  // monotonic [us]
  bool known(int64_t now) const { return seen && now - received <= static_cast<int64_t>(kStatusAge * 1e6); }
};

class Campaign {
 public:
  Campaign(const ChaosOptions& options, std::ostream& out)
      : o_(options), out_(out), random_(options.seed), kind_random_(options.seed ^ 0x5DEECE66Dull) {}
  int run(ChaosReport& report);

 private:
  double t() const { return static_cast<double>(service::monotonic_ns() - start_ns_) * 1e-9; }
  int64_t now_us() const { return clock_.now(); }
  void note(const std::string& kind, const std::string& text);
  void setup();
  void start();
  void subscribe();
  void loop();
  void tick();
  void track_latch();
  void track_pass();
  void begin_pass_restart(const std::string& why);
  void advance_pass_restart();
  bool inserted() const;
  double depth() const;  // of the tool tip past the incision point, from the last joint state [m]
  void announce();
  void withdraw();
  template <typename T>
  void publish(const char* channel, T& msg, int64_t& seq);
  void operate();
  void schedule();
  void begin_episode();
  void end_episode();
  void apply_fixed_clock_steps();
  void restart(const std::string& name);
  bool service_ready(const std::string& name);
  bool everything_ready(bool without_planner = false);
  void restore_all();
  void finish_pass(const std::string& outcome_if_unknown);
  void check_recordings();
  void count_episode_faults(const Episode& e);
  bool latched_now() const;
  std::string latch_cause() const;
  const std::string& arm_name() const;
  std::vector<std::string> lcm_services() const;

  const ChaosOptions& o_;
  std::ostream& out_;
  std::mt19937_64 random_;
  // Kinds come in rounds, each a seeded shuffle of every enabled kind: any run of that many
  // episodes holds each kind once, however the campaign's timing went.
  std::mt19937_64 kind_random_;
  std::vector<FaultKind> kind_bag_;
  ChaosReport* report_ = nullptr;
  service::SystemClock clock_;
  int64_t start_ns_ = 0;

  // Set-up.
  std::vector<FaultKind> kinds_;  // drawn at random
  bool fixed_steps_ = false;
  bool split_ = false;
  bool firmware_ = false;
  fs::path out_dir_, run_dir_;
  std::string url_a_, url_b_;
  std::string recording_a_, recording_b_;
  launch::SystemDescription system_;
  std::map<std::string, launch::ServiceSpec> specs_;
  std::map<std::string, std::unique_ptr<FaketimeFile>> faketime_;
  std::map<std::string, double> offset_candidate_;  // each faketime service's last heartbeat offset [s]
  std::string trocar_exe_;

  // Running.
  std::unique_ptr<launch::Supervisor> supervisor_;
  std::unique_ptr<service::LcmNode> node_a_, node_b_, observer_node_;
  // The operator's hands on the planner's channels while no planner runs, a new writer each time
  // (as a new `trocar teleop` would be): receivers never take back a writer that was replaced.
  std::unique_ptr<service::LcmNode> operator_node_;
  std::unique_ptr<launch::BusWatch> watch_a_;
  std::unique_ptr<DatagramRelay> relay_;
  std::unique_ptr<SerialRelay> serial_;
  DatagramFaults background_;
  std::vector<nlohmann::json> events_;

  // Latch and motion.
  LatchView monitor_, controller_, bridge_;
  bool latched_ = false;
  double latched_at_ = -1.0;
  // A stop latched since the last accepted clear: the operator clears before any motion, even when
  // every participant that latched has restarted since (a new process starts released).
  bool stop_pending_clear_ = false;
  std::vector<double> positions_;  // last measured joint positions (the arm's bus)
  int64_t positions_received_ = 0;

  // Passes.
  std::unique_ptr<ScenarioObserver> observer_;
  int pass_index_ = 0;
  double pass_started_ = 0.0;
  int passes_ended_ = 0;
  // A new pass: planner and controller stopped, writers silent, a new controller; when the tool
  // is still inserted the operator withdraws it under RCM (announcing itself as the writer of the
  // planner's channels, then a clear) and the controller is replaced once more; then a new planner.
  enum class Restart : int8_t {
    kNone,
    kStopping,
    kSilence,
    kController,
    kAnnounce,
    kWithdraw,
    kPlanner
  } restart_ = Restart::kNone;
  double restart_since_ = 0.0;
  bool withdrawn_ = false;      // this restart withdrew the tool already
  bool withdraw_done_ = false;  // the tool is out: HOLD requested
  double next_operator_publish_ = 0.0;
  double next_rcm_request_ = 0.0;
  incision_t incision_{};  // the planner's last incision, re-published while no planner runs
  bool have_incision_ = false;
  int8_t controller_mode_ = -1;  // rcm_status_t.mode
  int64_t request_seq_ = 0, motion_seq_ = 0, incision_seq_ = 0;
  std::unique_ptr<Kinematics> kinematics_;
  std::optional<Ring> ring_;
  int last_move_step_ = -1;
  double next_fixed_step_at_ = -1.0;
  std::size_t fixed_steps_done_ = 0;

  // Faults and operator.
  std::optional<Episode> episode_;
  double next_episode_at_ = 0.0;
  double quiet_since_ = 0.0;  // last episode end or restart
  std::optional<launch::Process> clear_;
  double clear_started_ = 0.0;
  double last_clear_end_ = -100.0;
  std::optional<double> recovery_since_;  // an accepted clear waits for motion
  std::vector<double> recovery_positions_;
  double faults_end_ = 0.0;  // no new episode after this (campaign time) [s]
  bool winding_down_ = false;
};

void Campaign::note(const std::string& kind, const std::string& text) {
  out_ << "[" << std::setw(7) << fixed(t(), 1) << " s] " << text << "\n" << std::flush;
  if (events_.size() < kMaxEvents)
    events_.push_back({{"t", std::round(t() * 1000.0) / 1000.0}, {"kind", kind}, {"what", text}});
}

const std::string& Campaign::arm_name() const {
  static const std::string sim = launch::kArmSimName, bridge = launch::kBridgeName;
  return firmware_ ? bridge : sim;
}

std::vector<std::string> Campaign::lcm_services() const {
  return {arm_name(), launch::kMonitorName, launch::kControllerName, launch::kPlannerName};
}

void Campaign::setup() {
  ChaosReport& r = *report_;
  if (!std::isfinite(o_.duration) || o_.duration < 0.0 || o_.duration > 86400.0) {
    throw InvalidArgument("chaos: --duration " + std::to_string(o_.duration) + " s: expected [0, 86400] s");
  }
  if (o_.passes < 0) throw InvalidArgument("chaos: --passes " + std::to_string(o_.passes) + ": expected >= 0");
  if (o_.duration <= 0.0 && o_.passes == 0) {
    throw InvalidArgument("chaos: neither --duration nor --passes given: expected a bound on the campaign");
  }
  firmware_ = o_.system.backend == launch::ArmBackend::kFirmwareSim;
  std::vector<FaultKind> enabled = o_.faults;
  if (enabled.empty() && !o_.no_faults) {
    for (std::size_t k = 0; k < kFaultKinds; ++k) {
      const auto kind = static_cast<FaultKind>(k);
      if (firmware_ || !is_serial_fault(kind)) enabled.push_back(kind);
    }
  }
  if (o_.no_faults) enabled.clear();
  for (FaultKind k : enabled) {
    if (is_serial_fault(k) && !firmware_) {
      throw ConfigError(std::string("chaos: --faults ") + to_string(k) +
                        ": the serial line exists only with --arm-backend firmware-sim");
    }
  }
  const bool clock_faults = std::find(enabled.begin(), enabled.end(), FaultKind::kClockStep) != enabled.end();
  fixed_steps_ = !o_.clock_steps.empty();
  if (fixed_steps_ && !clock_faults) {
    throw ConfigError("chaos: --clock-steps without clock-step among --faults: expected both or neither");
  }
  for (double s : o_.clock_steps) {
    if (!std::isfinite(s) || std::abs(s) > 3600.0) {
      throw InvalidArgument("chaos: --clock-steps value " + std::to_string(s) + " s: expected within +-3600 s");
    }
  }
  for (FaultKind k : enabled) {
    if (k == FaultKind::kClockStep && fixed_steps_) continue;  // at the RCM moves, not drawn
    kinds_.push_back(k);
  }
  for (FaultKind k : enabled) split_ = split_ || is_datagram_fault(k);

  std::vector<std::string> faked = o_.faketime;
  if (faked.empty() && clock_faults) faked = lcm_services();
  if (clock_faults && faked.empty()) throw ConfigError("chaos: clock-step faults need a service under --faketime");
  const std::string libfaketime = o_.libfaketime.empty() ? kDebianLibfaketime : o_.libfaketime;
  if (!faked.empty() && !fs::exists(libfaketime)) {
    throw ConfigError("chaos: libfaketime " + libfaketime +
                      " not found: expected Debian's package libfaketime (or pass --libfaketime)");
  }

  out_dir_ = fs::absolute(o_.out_dir);
  run_dir_ = out_dir_ / "run";
  fs::create_directories(run_dir_);
  for (const char* old : {"chaos-A.lcm", "chaos-B.lcm", "chaos.json"}) fs::remove(out_dir_ / old);
  for (const auto& entry : fs::directory_iterator(out_dir_)) {
    if (entry.path().filename().string().rfind("pass-", 0) == 0) fs::remove(entry.path());
  }
  std::string key_note;
  launch::ensure_bus_key((run_dir_ / "bus.key").string(), &key_note);
  if (!key_note.empty()) out_ << "chaos: note: " << key_note << "\n";
  url_a_ = launch::free_lcm_url();
  do {
    url_b_ = launch::free_lcm_url();
  } while (url_b_ == url_a_);
  trocar_exe_ = (fs::path(launch::executable_dir()) / "trocar").string();

  launch::SystemConfig config = o_.system;
  config.lcm_url = url_a_;
  config.channel_prefix.clear();
  config.run_dir = run_dir_.string();
  config.session = launch::begin_run_session();  // a key of its own: no other run's recording is taken
  recording_a_ = (out_dir_ / "chaos-A.lcm").string();
  config.recording = recording_a_;
  config.planner = true;
  config.planner_optional = false;
  config.planner_exits_when_done = true;  // one planner = one pass; its end starts the next
  config.die_with_parent = true;
  if (split_) config.service_lcm_url[arm_name()] = url_b_;
  const bool serial_faults = std::any_of(enabled.begin(), enabled.end(), is_serial_fault);
  if (serial_faults) config.bridge_port = (run_dir_ / "bridge.pty").string();
  for (const std::string& name : faked) {
    const std::string path = (run_dir_ / ("faketime-" + name + ".txt")).string();
    faketime_[name] = std::make_unique<FaketimeFile>(path);
    // A real wall-clock step never moves CLOCK_MONOTONIC: libfaketime leaves it alone.
    config.service_env[name] = {"LD_PRELOAD=" + libfaketime, "FAKETIME_TIMESTAMP_FILE=" + path, "FAKETIME_NO_CACHE=1",
                                "FAKETIME_DONT_FAKE_MONOTONIC=1"};
    r.faketime.push_back(name);
  }
  system_ = launch::describe_system(config);
  if (split_) {
    // The arm's bus is recorded too, right after bus A's logger.
    recording_b_ = (out_dir_ / "chaos-B.lcm").string();
    launch::ServiceLaunch logger = system_.services.front();
    logger.spec.name = std::string(launch::kLoggerName) + "_b";
    logger.spec.args = {"-q", "--lcm-url=" + url_b_, recording_b_};
    system_.services.insert(system_.services.begin() + 1, logger);
    // Its session beside it too, as launch writes bus A's: `trocar log check` finds the run's key.
    if (!system_.session.empty()) {
      service::write_session_file(service::session_file_for(recording_b_),
                                  service::parse_session(system_.session, "chaos: the run's session"));
    }
  }
  for (const launch::ServiceLaunch& s : system_.services) specs_[s.spec.name] = s.spec;
  r.split_buses = split_;
  r.arm_backend = launch::to_string(o_.system.backend);
  if (split_) {
    // Background faults of the enabled kinds, all the time; episodes make them heavy for a while.
    for (FaultKind k : enabled) {
      if (k == FaultKind::kLoss) background_.loss = 0.005;
      if (k == FaultKind::kDuplicate) background_.duplicate = 0.005;
      if (k == FaultKind::kReorder) background_.reorder = 0.005;
      if (k == FaultKind::kDelay) background_.delay = 0.01;
    }
  }
  out_ << "trocar chaos: seed " << o_.seed << ", " << (o_.duration > 0.0 ? fixed(o_.duration, 0) + " s of faults" : "")
       << (o_.passes > 0 ? (o_.duration > 0.0 ? ", " : "") + std::to_string(o_.passes) + " pass(es)" : "")
       << ", arm backend " << r.arm_backend << "\n  bus A " << url_a_;
  if (split_) out_ << ", the arm on bus B " << url_b_ << " behind a datagram relay";
  out_ << "\n  faults:";
  for (FaultKind k : enabled) out_ << " " << to_string(k);
  if (enabled.empty()) out_ << " none";
  if (!faked.empty()) {
    out_ << "\n  under libfaketime:";
    for (const std::string& s : faked) out_ << " " << s;
  }
  out_ << "\n  logs in " << (run_dir_ / "logs").string() << "\n" << std::flush;
}

void Campaign::subscribe() {
  using service::MessageInfo;
  const std::string& prefix = "";
  node_a_->subscribe<safety_t>(prefix + channel::kSafety, [this](const safety_t& m, const MessageInfo& info) {
    const Verdict v = service::check_safety(m);
    if (!v.ok()) return v;
    if (m.source == launch::kMonitorName) {
      monitor_ = {true, m.latched != 0 || m.state == safety_t::STATE_STOP, m.cause, m.reason, info.recv_time};
    }
    if (observer_) observer_->add_safety(m);
    return v;
  });
  node_a_->subscribe<rcm_status_t>(channel::kRcmStatus, [this](const rcm_status_t& m, const MessageInfo& info) {
    const Verdict v = service::check_rcm_status(m);
    if (v.ok()) {
      controller_ = {true, m.stop_latched != 0, m.stop_cause, m.stop_reason, info.recv_time};
      controller_mode_ = m.mode;
    }
    return v;
  });
  node_a_->subscribe<bridge_status_t>(
      channel::kBridgeStatus, [this](const bridge_status_t& m, const MessageInfo& info) {
        const Verdict v = service::check_bridge_status(m);
        if (v.ok()) bridge_ = {true, m.stop_latched != 0, m.stop_cause, m.stop_reason, info.recv_time};
        return v;
      });
  node_a_->subscribe<scenario_status_t>(channel::kScenarioStatus,
                                        [this](const scenario_status_t& m, const MessageInfo&) {
                                          const Verdict v = service::check_scenario_status(m);
                                          if (v.ok() && observer_) observer_->add_scenario_status(m);
                                          return v;
                                        });
  node_a_->subscribe<incision_t>(channel::kIncision, [this](const incision_t& m, const MessageInfo& info) {
    const Verdict v = service::check_incision(m);
    if (!v.ok() || (operator_node_ && info.writer == operator_node_->writer())) return v;  // the operator's copy
    if (observer_) observer_->add_incision(m);
    incision_ = m;
    have_incision_ = true;
    return v;
  });
  // What the services under libfaketime say the time is: their heartbeats' utime against this
  // process's wall clock (the steps really reached them), each heard on its own bus (the relay's
  // delays would show as offsets).
  auto clock_seen = [this](bool arm_bus) {
    return [this, arm_bus](const heartbeat_t& m, const MessageInfo& info) {
      const Verdict v = service::check_heartbeat(m);
      if (!v.ok() || faketime_.count(m.service) == 0 || (split_ && (m.service == arm_name()) != arm_bus)) return v;
      std::vector<double>& seen = report_->clock_offsets_seen[m.service];
      // Against LCM's receive time (this process's wall clock at the socket: dispatch may lag). A
      // level counts once two heartbeats in a row show it: one held up by the scheduler is no
      // clock step, nor is libfaketime's rare true time for one call (FAKETIME_NO_CACHE re-reads
      // the file on every call, unguarded against the process's other threads, LCM's receive thread).
      const double offset = 1e-6 * static_cast<double>(m.utime - info.recv_utime);
      double& candidate = offset_candidate_[m.service];
      const bool confirmed = std::abs(offset - candidate) <= kOffsetResolution;
      candidate = offset;
      if (confirmed && (seen.empty() || std::abs(offset - seen.back()) > kOffsetResolution)) {
        seen.push_back(std::round(offset * 1000.0) / 1000.0 + 0.0);  // + 0.0: no "-0"
      }
      return v;
    };
  };
  node_a_->subscribe<heartbeat_t>(channel::kHeartbeat, clock_seen(false));
  if (split_) node_b_->subscribe<heartbeat_t>(channel::kHeartbeat, clock_seen(true));
  // The arm as it moved: on its own bus, before the relay.
  service::LcmNode& arm_bus = split_ ? *node_b_ : *node_a_;
  arm_bus.subscribe<joint_state_t>(channel::kJointState, [this](const joint_state_t& m, const MessageInfo& info) {
    const Verdict v = service::check_joint_state(m, system_.arm);
    if (!v.ok()) return v;
    positions_.assign(m.positions.begin(), m.positions.end());
    positions_received_ = info.recv_time;
    if (observer_) observer_->add_joint_state(m);
    return v;
  });
}

void Campaign::start() {
  start_ns_ = service::monotonic_ns();
  // The relay's duplicates and reorders are rejected by this process's nodes too, by design: only
  // errors are worth a line here (the services log theirs).
  spdlog::set_level(spdlog::level::err);
  kinematics_ = std::make_unique<Kinematics>(system_.arm);
  ring_ = make_ring(system_.scenario.incision);
  node_a_ = std::make_unique<service::LcmNode>(url_a_, clock_);
  if (split_) node_b_ = std::make_unique<service::LcmNode>(url_b_, clock_);
  observer_node_ = std::make_unique<service::LcmNode>("memq://", clock_);  // the observers are fed by hand
  watch_a_ = std::make_unique<launch::BusWatch>(*node_a_, "", clock_);
  subscribe();
  if (split_) {
    // arm_sim holds no stop latch: a clear lost on its way to bus B would leave that recording
    // with motion after a stop and no clear in it, so with the sim backend the operator's commands
    // cross unfaulted. The bridge is a latch participant: with firmware-sim they are faulted too.
    std::vector<std::string> spared;
    if (!firmware_) spared.push_back(channel::kSafetyCommand);
    relay_ = std::make_unique<DatagramRelay>(url_a_, url_b_, o_.seed * 0x9E3779B97F4A7C15ull + 1, spared);
    relay_->set_faults(Direction::kAtoB, background_);
    relay_->set_faults(Direction::kBtoA, background_);
  }
  supervisor_ = std::make_unique<launch::Supervisor>(run_dir_.string());
  supervisor_->set_bus({url_a_, "", system_.session});
  launch::LaunchSettings settings;
  settings.ready_timeout = kReadyTimeout;
  settings.on_ready = [this](const launch::ServiceLaunch& s, const launch::ServiceRecord& record, double) {
    out_ << "  " << s.spec.name << " running (pid " << record.pid << ", " << record.scheduling << ")\n" << std::flush;
    // The serial relay goes between the simulator and the bridge once the simulator's pty exists.
    if (s.spec.name == launch::kFirmwareSimName && !serial_ && specs_.count(launch::kBridgeName)) {
      const std::vector<std::string>& args = specs_[launch::kBridgeName].args;
      const auto port = std::find(args.begin(), args.end(), "--port");
      if (port != args.end() && port + 1 != args.end() && *(port + 1) != s.ready_file) {
        serial_ = std::make_unique<SerialRelay>(s.ready_file, *(port + 1), o_.seed * 0xD1B54A32D192ED03ull + 2);
      }
    }
  };
  try {
    launch::start_system(system_, *supervisor_, *node_a_, *watch_a_, settings);
  } catch (const launch::LaunchError& e) {
    throw Error(std::string("chaos: ") + e.what());
  }
  pass_index_ = 1;
  pass_started_ = t();
  observer_ = std::make_unique<ScenarioObserver>(system_.arm, system_.scenario.incision, *observer_node_);
  quiet_since_ = t();
  next_episode_at_ = t() + uniform(random_, 2.0, 4.0);  // the first approach gets going
  faults_end_ = o_.duration;
  note("start", "system running; pass 1");
}

bool Campaign::latched_now() const {
  const int64_t now = now_us();
  return (monitor_.known(now) && monitor_.latched) || (controller_.known(now) && controller_.latched) ||
         (bridge_.known(now) && bridge_.latched);
}

std::string Campaign::latch_cause() const {
  const int64_t now = now_us();
  for (const LatchView* v : {&monitor_, &controller_, &bridge_}) {
    if (v->known(now) && v->latched) return service::safety_cause_name(v->cause);
  }
  return "unknown";
}

void Campaign::track_latch() {
  const bool latched = latched_now();
  if (latched && !latched_) {
    stop_pending_clear_ = true;
    ++report_->stops_latched;
    const std::string cause = latch_cause();
    ++report_->stop_causes[cause];
    latched_at_ = t();
    std::string why;
    for (const LatchView* v : {&monitor_, &controller_, &bridge_}) {
      if (v->known(now_us()) && v->latched && why.empty()) why = v->reason;
    }
    note("stop", "stop latched (" + cause + "): " + why.substr(0, 160));
    if (recovery_since_) {
      note("recovery", "no motion between the accepted clear and this stop: not a recovery");
      recovery_since_.reset();
    }
  }
  if (!latched && latched_) {
    note("release", "stop released");
    next_episode_at_ = std::max(next_episode_at_, t() + uniform(random_, 2.0, 5.0));  // motion first
  }
  latched_ = latched;
  // Recovery: an accepted clear, then the arm moves again.
  if (recovery_since_ && !latched && !positions_.empty() && positions_.size() == recovery_positions_.size()) {
    double moved = 0.0;
    for (std::size_t i = 0; i < positions_.size(); ++i)
      moved = std::max(moved, std::abs(positions_[i] - recovery_positions_[i]));
    if (moved > kMotion) {
      ++report_->recoveries;
      note("recovery", "motion resumed " + fixed(t() - *recovery_since_, 2) + " s after the accepted clear");
      recovery_since_.reset();
    } else if (t() - *recovery_since_ > kRecoveryWindow) {
      note("recovery", "no motion within " + fixed(kRecoveryWindow, 0) + " s of the accepted clear");
      recovery_since_.reset();
    }
  }
}

void Campaign::finish_pass(const std::string& outcome_if_unknown) {
  if (!observer_) return;
  const ObservedScenario& seen = observer_->observed();
  PassResult p;
  p.index = pass_index_;
  p.outcome = seen.state < 0 ? outcome_if_unknown : to_summary(seen, "", "").outcome;
  p.detail = seen.detail;
  for (const StepFigures& s : seen.steps) {
    if (s.is_run() && s.result == "done") {
      ++p.runs_done;
      p.max_rcm_error = std::max(p.max_rcm_error, s.max_rcm_error);
    }
  }
  p.safety_stops = seen.safety_stops;
  DemoSummary summary = to_summary(seen, system_.arm.name, recording_a_);
  summary.arm_path = system_.arm_path;
  summary.arm_backend = report_->arm_backend;
  p.summary_path = (out_dir_ / ("pass-" + std::to_string(pass_index_) + ".json")).string();
  write_summary(summary, p.summary_path);
  note("pass", "pass " + std::to_string(pass_index_) + " " + p.outcome + " (" + p.detail.substr(0, 120) + "), " +
                   std::to_string(p.runs_done) + " RCM run(s) done");
  report_->passes.push_back(p);
  ++passes_ended_;
  observer_.reset();
}

void Campaign::track_pass() {
  if (restart_ != Restart::kNone) return;
  if (supervisor_->alive(launch::kPlannerName)) {
    if (o_.passes > 0 && t() - pass_started_ > kPassTimeout) {
      report_->errors.push_back("pass " + std::to_string(pass_index_) + " did not end within " +
                                fixed(kPassTimeout, 0) + " s");
      finish_pass("running");
      winding_down_ = true;
    }
    return;
  }
  // The planner exited: its scenario ended (done, aborted, failed) or it was killed.
  node_a_->handle_until(service::monotonic_ns() + 300'000'000);  // its last status may still be on the way
  finish_pass("killed");
  if (o_.passes > 0 && passes_ended_ >= o_.passes && t() >= faults_end_) {
    winding_down_ = true;
    return;
  }
  begin_pass_restart("the planner ended");
}

// A new pass is a new planner, and with it a new controller: receivers accept a new writer on a
// one-writer channel only as a latched stop, and the controller meets the new planner's writer on
// each channel at that channel's first message (the plan comes only after the clear), so an old
// controller would latch again at every new planner's first plan.
void Campaign::begin_pass_restart(const std::string& why) {
  note("pass", "new pass (" + why + "): a new rcm_controller and planner");
  restart_ = Restart::kStopping;
  restart_since_ = t();
  if (supervisor_->alive(launch::kPlannerName)) supervisor_->signal(launch::kPlannerName, SIGTERM);
  if (supervisor_->alive(launch::kControllerName)) supervisor_->signal(launch::kControllerName, SIGTERM);
}

void Campaign::advance_pass_restart() {
  switch (restart_) {
    case Restart::kNone:
      return;
    case Restart::kStopping: {
      const bool planner = supervisor_->alive(launch::kPlannerName);
      const bool controller = supervisor_->alive(launch::kControllerName);
      if (planner || controller) {
        if (t() - restart_since_ > 5.0) {
          if (planner) supervisor_->signal(launch::kPlannerName, SIGKILL);
          if (controller) supervisor_->signal(launch::kControllerName, SIGKILL);
        }
        return;
      }
      restart_ = Restart::kSilence;
      restart_since_ = t();
      return;
    }
    case Restart::kSilence:
      if (t() - restart_since_ < kWriterSilence) return;
      restart(launch::kControllerName);
      restart_ = Restart::kController;
      restart_since_ = t();
      return;
    case Restart::kController:
      if (!service_ready(launch::kControllerName)) {
        if (t() - restart_since_ > kReadyTimeout) {
          report_->errors.push_back("rcm_controller not ready " + fixed(kReadyTimeout, 0) + " s after its restart");
          restart(launch::kControllerName);
          restart_since_ = t();
        }
        return;
      }
      if (!withdrawn_ && inserted()) {
        note("pass", "the tool is " + fixed(1e3 * depth(), 1) +
                         " mm deep: the operator withdraws it under RCM before a new approach");
        restart_ = Restart::kAnnounce;
        restart_since_ = t();
        announce();
        return;
      }
      withdrawn_ = false;
      if (stop_pending_clear_ && !latched_) return;  // everything that latched restarted: clear first
      restart(launch::kPlannerName);
      ++pass_index_;
      pass_started_ = t();
      last_move_step_ = -1;
      observer_ = std::make_unique<ScenarioObserver>(system_.arm, system_.scenario.incision, *observer_node_);
      restart_ = Restart::kPlanner;
      restart_since_ = t();
      return;
    case Restart::kAnnounce:
      // The controller latched on the operator as a new writer; the operator's clear (operate())
      // releases it.
      withdraw();
      if (latched_ || stop_pending_clear_ || clear_ || t() - restart_since_ < kSettle) return;
      restart_ = Restart::kWithdraw;
      restart_since_ = t();
      withdraw_done_ = false;
      return;
    case Restart::kWithdraw:
      withdraw();
      if (!withdraw_done_ && t() - restart_since_ < kWithdrawTimeout) return;
      if (!withdraw_done_)
        report_->errors.push_back("the operator could not withdraw the tool within " + fixed(kWithdrawTimeout, 0) +
                                  " s");
      if (t() - restart_since_ < 0.3 && withdraw_done_) return;
      // The new planner needs a controller that never heard the operator on its channels.
      operator_node_.reset();
      withdrawn_ = true;
      begin_pass_restart("tool withdrawn");
      return;
    case Restart::kPlanner:
      if (!service_ready(launch::kPlannerName) && t() - restart_since_ < kReadyTimeout) return;
      restart_ = Restart::kNone;
      quiet_since_ = t();
      return;
  }
}

bool Campaign::inserted() const { return depth() > kInsertedDepth; }

double Campaign::depth() const {
  if (positions_.empty() || !kinematics_ || !ring_) return 0.0;
  JointVector q(static_cast<Eigen::Index>(positions_.size()));
  for (std::size_t i = 0; i < positions_.size(); ++i) q[static_cast<Eigen::Index>(i)] = positions_[i];
  ArmFrames frames;
  if (kinematics_->forward(q, frames) != Status::kOk) return 0.0;
  SampleFigures sample;
  evaluate_sample(*kinematics_, *ring_, q, frames, sample);
  return sample.rcm.depth;
}

template <typename T>
void Campaign::publish(const char* channel, T& msg, int64_t& seq) {
  msg.utime = clock_.wall_utime();
  msg.seq = seq++;
  operator_node_->publish(channel, msg);
}

// The operator takes the planner's place on its channels: a copy of its last incision, a HOLD
// request and a still tool motion, so that every receiver meets the new writer now, before the clear.
void Campaign::announce() {
  operator_node_ = std::make_unique<service::LcmNode>(url_a_, clock_);
  request_seq_ = motion_seq_ = incision_seq_ = 0;
  if (have_incision_) publish(channel::kIncision, incision_, incision_seq_);
  controller_request_t request{};
  request.mode = controller_request_t::MODE_HOLD;
  request.plan_seq = -1;
  request.who = kOperator;
  publish(channel::kControllerRequest, request, request_seq_);
  tool_motion_t still{};
  publish(channel::kToolMotion, still, motion_seq_);
  next_operator_publish_ = t() + kOperatorPeriod;
}

// Out along the tool axis under RCM (rcm_controller's depth_tolerance refuses TRACK deeper), then HOLD.
void Campaign::withdraw() {
  if (t() < next_operator_publish_) return;
  next_operator_publish_ = t() + kOperatorPeriod;
  if (have_incision_ && static_cast<int64_t>(t() * 10.0) != static_cast<int64_t>((t() - kOperatorPeriod) * 10.0)) {
    publish(channel::kIncision, incision_, incision_seq_);  // at 10 Hz, as a still incision's keep-alive
  }
  tool_motion_t motion{};
  if (restart_ == Restart::kWithdraw && !withdraw_done_) {
    const bool rcm = controller_mode_ == controller_request_t::MODE_RCM;
    if (!rcm && t() >= next_rcm_request_) {
      controller_request_t request{};
      request.mode = controller_request_t::MODE_RCM;
      request.plan_seq = -1;
      request.who = kOperator;
      publish(channel::kControllerRequest, request, request_seq_);
      next_rcm_request_ = t() + 0.25;
    }
    if (rcm && inserted()) motion.insertion_speed = -kWithdrawSpeed;
    if (rcm && !inserted()) {
      withdraw_done_ = true;
      restart_since_ = t();
      controller_request_t hold{};
      hold.mode = controller_request_t::MODE_HOLD;
      hold.plan_seq = -1;
      hold.who = kOperator;
      publish(channel::kControllerRequest, hold, request_seq_);
      note("pass", "tool withdrawn (depth " + fixed(1e3 * depth(), 1) + " mm); HOLD");
    }
  }
  publish(channel::kToolMotion, motion, motion_seq_);
}

void Campaign::restart(const std::string& name) {
  launch::ServiceSpec spec = specs_.at(name);
  if (name == arm_name() && !positions_.empty()) {
    // A power-cycled arm stands where it stood: it starts from the last measured positions.
    const auto flag = std::find(spec.args.begin(), spec.args.end(), "--initial-rad");
    if (flag != spec.args.end() && flag + 1 != spec.args.end()) {
      JointVector q(static_cast<Eigen::Index>(positions_.size()));
      for (std::size_t i = 0; i < positions_.size(); ++i) q[static_cast<Eigen::Index>(i)] = positions_[i];
      *(flag + 1) = launch::joined(q);
    }
  }
  const pid_t pid = supervisor_->restart(spec);
  ++report_->restarts;
  quiet_since_ = t();
  note("restart", "restarted " + name + " (pid " + std::to_string(pid) + ", a new writer)");
}

bool Campaign::service_ready(const std::string& name) {
  for (const launch::ServiceRecord& r : supervisor_->services()) {
    if (r.name == name) return supervisor_->alive(name) && watch_a_->running(name, r.pid);
  }
  return false;
}

bool Campaign::everything_ready(bool without_planner) {
  for (const std::string& name : lcm_services()) {
    if (without_planner && name == launch::kPlannerName) continue;
    if (!service_ready(name)) return false;
  }
  return true;
}

void Campaign::operate() {
  if (clear_) {
    if (clear_->running()) return;
    const std::optional<launch::ProcessExit> e = clear_->exit_status();
    clear_.reset();
    last_clear_end_ = t();
    if (e && e->exited && e->code == 0) {
      ++report_->clears_accepted;
      stop_pending_clear_ = false;
      note("clear", "clear accepted; waiting for motion");
      recovery_since_ = t();
      recovery_positions_ = positions_;
    } else {
      note("clear", "clear not accepted (" + (e ? e->describe() : std::string("unknown")) + ")");
    }
    return;
  }
  // While a pass restarts, the operator clears once the new controller runs (before the planner).
  const bool operator_drives =
      restart_ == Restart::kAnnounce || restart_ == Restart::kWithdraw ||
      (restart_ == Restart::kController && !latched_ && service_ready(launch::kControllerName));
  if (!(latched_ || stop_pending_clear_) || episode_ || (restart_ != Restart::kNone && !operator_drives)) return;
  if (t() - quiet_since_ < kSettle || t() - last_clear_end_ < kClearRetry) return;
  // A service restarting: its cause is not gone yet (no planner while the operator drives).
  if (!everything_ready(operator_drives)) return;
  launch::SpawnOptions spawn;
  spawn.executable = trocar_exe_;
  spawn.args = {"safety",    "clear",
                "--lcm-url", url_a_,
                "--timeout", fixed(kClearTimeout, 1),
                "--who",     kOperator,
                "--reason",  "chaos campaign seed " + std::to_string(o_.seed) + ": " + latch_cause()};
  spawn.log_path = (run_dir_ / "logs" / ("clear-" + std::to_string(report_->clears_sent + 1) + ".log")).string();
  spawn.group = launch::ProcessGroup::kOwnGroup;
  spawn.die_with_parent = true;
  clear_.emplace(spawn);
  clear_started_ = t();
  ++report_->clears_sent;
  note("clear", "trocar safety clear (" + latch_cause() + ")");
}

void Campaign::count_episode_faults(const Episode& e) {
  ChaosReport& r = *report_;
  const std::string name = to_string(e.kind);
  ++r.episodes[name];
  if (!e.target.empty()) ++r.targets[name + ":" + e.target];
}

void Campaign::begin_episode() {
  Episode e;
  if (kind_bag_.empty()) {
    kind_bag_ = kinds_;
    std::shuffle(kind_bag_.begin(), kind_bag_.end(), kind_random_);
  }
  e.kind = kind_bag_.back();
  kind_bag_.pop_back();
  e.start = t();
  std::vector<std::string> targets = lcm_services();
  switch (e.kind) {
    case FaultKind::kKill: {
      e.target = pick(random_, targets);
      e.end = e.start + uniform(random_, 0.3, 1.5);  // down time
      supervisor_->signal(e.target, SIGKILL);
      note("kill", "kill -9 " + e.target + "; restart in " + fixed(e.end - e.start, 2) + " s");
      break;
    }
    case FaultKind::kStopCont: {
      if (firmware_) targets.push_back(launch::kFirmwareSimName);
      e.target = pick(random_, targets);
      e.end = e.start + uniform(random_, 0.05, 1.2);
      supervisor_->signal(e.target, SIGSTOP);
      note("stop-cont", "SIGSTOP " + e.target + " for " + fixed(e.end - e.start, 2) + " s");
      break;
    }
    case FaultKind::kLoss:
    case FaultKind::kDuplicate:
    case FaultKind::kReorder:
    case FaultKind::kDelay: {
      e.both = uniform(random_, 0.0, 1.0) < 0.4;
      e.direction = uniform(random_, 0.0, 1.0) < 0.5 ? Direction::kAtoB : Direction::kBtoA;
      e.datagram = background_;
      std::string what;
      if (e.kind == FaultKind::kLoss) {
        e.end = e.start + uniform(random_, 0.02, 0.6);
        e.datagram.loss = uniform(random_, 0.0, 1.0) < 0.5 ? 1.0 : uniform(random_, 0.1, 0.5);
        what = "loss " + fixed(100.0 * e.datagram.loss, 0) + " %";
      } else if (e.kind == FaultKind::kDuplicate) {
        e.end = e.start + uniform(random_, 0.5, 3.0);
        e.datagram.duplicate = uniform(random_, 0.2, 1.0);
        what = "duplication " + fixed(100.0 * e.datagram.duplicate, 0) + " %";
      } else if (e.kind == FaultKind::kReorder) {
        e.end = e.start + uniform(random_, 0.5, 3.0);
        e.datagram.reorder = uniform(random_, 0.1, 0.5);
        what = "reordering " + fixed(100.0 * e.datagram.reorder, 0) + " %";
      } else {
        e.end = e.start + uniform(random_, 0.5, 3.0);
        e.datagram.delay = uniform(random_, 0.3, 1.0);
        e.datagram.delay_min = uniform(random_, 0.002, 0.02);
        e.datagram.delay_max = e.datagram.delay_min + uniform(random_, 0.005, 0.06);
        what = "delay " + fixed(100.0 * e.datagram.delay, 0) + " % by " + fixed(1e3 * e.datagram.delay_min, 0) + ".." +
               fixed(1e3 * e.datagram.delay_max, 0) + " ms";
      }
      e.relay_before = relay_->total();
      for (Direction d : {Direction::kAtoB, Direction::kBtoA}) {
        if (e.both || d == e.direction) relay_->set_faults(d, e.datagram);
      }
      note(to_string(e.kind), what +
                                  (e.both                            ? " both ways"
                                   : e.direction == Direction::kAtoB ? " to the arm"
                                                                     : " from the arm") +
                                  " for " + fixed(e.end - e.start, 2) + " s");
      break;
    }
    case FaultKind::kClockStep: {
      std::vector<std::string> faked;
      for (const auto& [name, file] : faketime_) faked.push_back(name);
      e.target = pick(random_, faked);
      FaketimeFile& file = *faketime_.at(e.target);
      std::vector<double> steps = {-10.0, -0.150, 10.0};
      if (file.offset() != 0.0) steps.push_back(-file.offset());  // back to the true time
      double step = pick(random_, steps);
      if (std::abs(file.offset() + step) > kMaxClockOffset) step = -file.offset();
      file.step(step);
      report_->clock_steps_applied.push_back(step);
      e.end = e.start + 0.5;
      note("clock-step", "wall clock of " + e.target + " stepped " + signed_seconds(step) + " (now " +
                             signed_seconds(file.offset()) + ")");
      break;
    }
    case FaultKind::kLineNoise: {
      e.end = e.start + uniform(random_, 0.2, 2.0);
      e.noise.flip = uniform(random_, 0.002, 0.03);
      e.noise.drop = uniform(random_, 0.002, 0.03);
      e.serial_before = serial_->counts();
      serial_->set_noise(e.noise);
      note("line-noise", "line noise: " + fixed(100.0 * e.noise.flip, 1) + " % bytes flipped, " +
                             fixed(100.0 * e.noise.drop, 1) + " % dropped for " + fixed(e.end - e.start, 2) + " s");
      break;
    }
    case FaultKind::kUnplug: {
      e.end = e.start + uniform(random_, 0.3, 3.0);
      serial_->unplug();
      note("unplug", "serial line unplugged for " + fixed(e.end - e.start, 2) + " s");
      break;
    }
  }
  count_episode_faults(e);
  episode_ = e;
}

void Campaign::end_episode() {
  Episode& e = *episode_;
  ChaosReport& r = *report_;
  const std::string name = to_string(e.kind);
  switch (e.kind) {
    case FaultKind::kKill:
      ++r.faults[name];
      if (e.target == launch::kControllerName) {
        // The planner fails without its controller; the next pass brings both back.
        begin_pass_restart("rcm_controller killed");
      } else if (e.target != launch::kPlannerName) {
        restart(e.target);
      }  // a killed planner: track_pass() starts the next pass
      break;
    case FaultKind::kStopCont:
      ++r.faults[name];
      supervisor_->signal(e.target, SIGCONT);
      note(name, "SIGCONT " + e.target);
      break;
    case FaultKind::kLoss:
    case FaultKind::kDuplicate:
    case FaultKind::kReorder:
    case FaultKind::kDelay:
      relay_->set_faults(Direction::kAtoB, background_);
      relay_->set_faults(Direction::kBtoA, background_);
      break;
    case FaultKind::kClockStep:
      ++r.faults[name];
      break;
    case FaultKind::kLineNoise:
      serial_->set_noise({});
      break;
    case FaultKind::kUnplug:
      ++r.faults[name];
      serial_->plug();
      note(name, "serial line plugged back in");
      break;
  }
  quiet_since_ = t();
  next_episode_at_ = t() + uniform(random_, 1.5, 4.0);
  episode_.reset();
}

void Campaign::restore_all() {
  if (episode_) end_episode();
  if (relay_) {
    relay_->set_faults(Direction::kAtoB, {});
    relay_->set_faults(Direction::kBtoA, {});
  }
  if (serial_) {
    serial_->set_noise({});
    serial_->plug();
  }
}

void Campaign::schedule() {
  if (episode_) {
    if (t() >= episode_->end) end_episode();
    return;
  }
  if (kinds_.empty() || winding_down_ || t() >= faults_end_ || t() < next_episode_at_) return;
  if (latched_ || clear_ || restart_ != Restart::kNone || !everything_ready()) return;
  if (!relay_ && std::any_of(kinds_.begin(), kinds_.end(), is_datagram_fault)) throw Error("chaos: no datagram relay");
  if (!serial_ && std::any_of(kinds_.begin(), kinds_.end(), is_serial_fault)) throw Error("chaos: no serial relay");
  begin_episode();
}

void Campaign::apply_fixed_clock_steps() {
  if (!fixed_steps_ || !observer_ || fixed_steps_done_ >= o_.clock_steps.size()) return;
  const ObservedScenario& seen = observer_->observed();
  if (!seen.steps.empty()) {
    const StepFigures& s = seen.steps.back();
    if (s.is_run() && s.index != last_move_step_ && s.result == "running") {
      last_move_step_ = s.index;
      next_fixed_step_at_ = t() + kFixedStepDelay;
    }
  }
  if (next_fixed_step_at_ < 0.0 || t() < next_fixed_step_at_) return;
  next_fixed_step_at_ = -1.0;
  const double step = o_.clock_steps[fixed_steps_done_++];
  for (auto& [name, file] : faketime_) {
    file->step(step);
    report_->clock_steps_applied.push_back(step);
    ++report_->faults[to_string(FaultKind::kClockStep)];
    ++report_->episodes[to_string(FaultKind::kClockStep)];
    ++report_->targets[std::string(to_string(FaultKind::kClockStep)) + ":" + name];
    note("clock-step", "wall clock of " + name + " stepped " + signed_seconds(step) + " during RCM run " +
                           std::to_string(seen.steps.back().run_index + 1) + " (now " + signed_seconds(file->offset()) +
                           ")");
  }
}

void Campaign::tick() {
  node_a_->handle_timeout(10);
  if (node_b_) node_b_->handle_pending();
  node_a_->handle_pending();
  track_latch();
  track_pass();
  advance_pass_restart();
  apply_fixed_clock_steps();
  schedule();
  operate();
  if (relay_ && !relay_->error().empty()) throw Error("chaos: datagram relay stopped: " + relay_->error());
  if (serial_ && !serial_->error().empty()) throw Error("chaos: serial relay stopped: " + serial_->error());
}

void Campaign::loop() {
  double wind_down_since = -1.0;
  while (!service::stop_requested()) {
    tick();
    if (o_.passes > 0) {
      // --passes: the end of the last pass ends the campaign (once the duration, if any, passed).
      if (winding_down_) break;
      continue;
    }
    if (t() < faults_end_) continue;
    if (wind_down_since < 0.0) {
      restore_all();
      winding_down_ = true;
      wind_down_since = t();
      note("end", "faults over; the operator recovers the last stop");
    }
    const bool recovered =
        !latched_ && !stop_pending_clear_ && !recovery_since_ && !clear_ && restart_ == Restart::kNone;
    if (recovered || t() - wind_down_since > kWindDown) break;
  }
  if (service::stop_requested()) report_->errors.push_back("interrupted");
  restore_all();
}

void Campaign::check_recordings() {
  ChaosReport& r = *report_;
  std::vector<std::pair<std::string, std::string>> recordings = {{"A", recording_a_}};
  if (!recording_b_.empty()) recordings.emplace_back("B", recording_b_);
  r.checked = true;
  for (const auto& [bus, path] : recordings) {
    RecordingCheck c;
    c.bus = bus;
    c.path = path;
    c.output_path = (out_dir_ / ("log-check-" + bus + ".json")).string();
    launch::SpawnOptions spawn;
    spawn.executable = trocar_exe_;
    spawn.args = {"log", "check", path, "--arm", system_.arm_path, "--json"};
    spawn.log_path = c.output_path;
    spawn.group = launch::ProcessGroup::kOwnGroup;
    spawn.die_with_parent = true;
    launch::Process check(spawn);
    const launch::ProcessExit e = check.wait(600.0);
    c.exit_code = e.exited ? e.code : -1;
    std::ifstream in(c.output_path);
    std::stringstream text;
    text << in.rdbuf();
    try {
      const nlohmann::json doc = nlohmann::json::parse(text.str());
      c.violations = doc.value("violation_count", 0);
      if (doc.contains("violations") && doc["violations"].is_array() && !doc["violations"].empty()) {
        const nlohmann::json& v = doc["violations"].front();
        c.first = v.is_object() ? v.value("describe", v.dump()) : v.dump();
      }
    } catch (const nlohmann::json::exception&) {
      c.first = text.str().substr(0, 400);  // not JSON: what it said
    }
    if (c.exit_code == 1) c.violations = std::max(c.violations, 1);
    if (c.exit_code != 0 && c.exit_code != 1) r.checked = false;
    r.violations += c.violations;
    note("check", "trocar log check " + path + ": " +
                      (c.exit_code == 0   ? std::string("pass")
                       : c.exit_code == 1 ? std::to_string(c.violations) + " violation(s): " + c.first.substr(0, 200)
                       : c.exit_code == 2 ? "cannot check: " + c.first.substr(0, 200)
                                          : "not available (" + e.describe() + ")"));
    r.checks.push_back(std::move(c));
  }
}

int Campaign::run(ChaosReport& report) {
  report_ = &report;
  report.command = o_.command_line;
  report.seed = o_.seed;
  report.duration = o_.duration;
  setup();
  try {
    start();
    loop();
  } catch (const Error& e) {
    report.errors.push_back(e.what());
    out_ << "chaos: " << e.what() << "\n";
  }
  if (observer_) finish_pass("running");
  if (clear_) clear_.reset();
  if (supervisor_) supervisor_->stop_all(5.0);
  // Datagram and line faults are counted per affected datagram and byte, background included.
  if (relay_) {
    const DatagramCounts c = relay_->total();
    const std::pair<FaultKind, int64_t> per_kind[] = {{FaultKind::kLoss, c.lost},
                                                      {FaultKind::kDuplicate, c.duplicated},
                                                      {FaultKind::kReorder, c.reordered},
                                                      {FaultKind::kDelay, c.delayed}};
    for (const auto& [kind, n] : per_kind) {
      if (n > 0) report.faults[to_string(kind)] = n;
    }
    report.datagrams = c;
  }
  if (serial_) {
    const SerialCounts c = serial_->counts();
    if (c.flipped + c.dropped > 0) report.faults[to_string(FaultKind::kLineNoise)] = c.flipped + c.dropped;
    report.serial = c;
  }
  relay_.reset();
  serial_.reset();
  // A stop not cleared yet counts even when every participant that latched restarted since.
  report.unrecovered = (latched_ || stop_pending_clear_ ? 1 : 0) + (recovery_since_ ? 1 : 0);
  for (const auto& [kind, n] : report.faults) report.faults_total += n;
  check_recordings();
  report.elapsed = t();
  report.json_path = (out_dir_ / "chaos.json").string();
  nlohmann::json doc = nlohmann::json::parse(report_json(report));
  doc["events"] = events_;
  std::ofstream file(report.json_path);
  file << doc.dump(2) << "\n";
  if (!file) throw Error("chaos: cannot write " + report.json_path);
  return report.checked && report.violations == 0 && report.errors.empty() ? 0 : 1;
}

}  // namespace

const char* const kFaultCounting =
    "kill: one per kill -9 (each followed by a restart); stop-cont: one per SIGSTOP/SIGCONT pair; "
    "loss, duplicate, reorder, delay: one per datagram the relay dropped, sent twice, held back behind "
    "the next one or sent late, in background (0.5-1 % of the datagrams) and in episodes; clock-step: "
    "one per step of one service's wall clock; line-noise: one per byte flipped or dropped; unplug: one "
    "per unplug and plug back in.";

const char* to_string(FaultKind kind) {
  const auto i = static_cast<std::size_t>(kind);
  return i < kKindNames.size() ? kKindNames[i] : "unknown";
}

FaultKind parse_fault_kind(const std::string& text) {
  for (std::size_t i = 0; i < kKindNames.size(); ++i) {
    if (text == kKindNames[i]) return static_cast<FaultKind>(i);
  }
  std::string expected;
  for (const char* n : kKindNames) expected += std::string(expected.empty() ? "" : ", ") + n;
  throw ConfigError("chaos: fault kind '" + text + "': expected one of " + expected + " (or none)");
}

bool is_datagram_fault(FaultKind kind) {
  return kind == FaultKind::kLoss || kind == FaultKind::kDuplicate || kind == FaultKind::kReorder ||
         kind == FaultKind::kDelay;
}

bool is_serial_fault(FaultKind kind) { return kind == FaultKind::kLineNoise || kind == FaultKind::kUnplug; }

int run_chaos(const ChaosOptions& options, std::ostream& out, ChaosReport* report) {
  ChaosReport local;
  ChaosReport& r = report != nullptr ? *report : local;
  Campaign campaign(options, out);
  const int code = campaign.run(r);
  out << "\n" << report_markdown(r) << "\nreport: " << r.json_path << "\n";
  if (!options.report_md.empty()) {
    const std::string label =
        !options.report_label.empty() ? options.report_label : r.arm_backend + " seed " + std::to_string(r.seed);
    write_markdown_block(options.report_md, label, report_markdown(r));
    out << "figures written into " << options.report_md << "\n";
  }
  return code;
}

}  // namespace trocar::chaos
