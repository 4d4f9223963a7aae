#include "distance_monitor.hpp"

#include <spdlog/spdlog.h>

#include <array>
#include <utility>

#include "trocar/service/rate_loop.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar {
namespace {

const char* state_name(int8_t state) {
  static constexpr const char* kNames[] = {"ok", "warn", "stop"};  // STATE_* order
  return name_in(kNames, state);
}

//! How an event of the core is logged: its level and its first words.
struct EventLog {
  spdlog::level::level_enum level;
  const char* what;
};

//! Indexed by MonitorEventKind.
constexpr std::array<EventLog, 16> kEventLogs = {{
    {spdlog::level::err, "STOP latched"},
    {spdlog::level::info, "released"},
    {spdlog::level::warn, "also a stop (the first cause stays latched)"},
    {spdlog::level::warn, "WARN"},
    {spdlog::level::info, "OK"},
    {spdlog::level::warn, "operator stop"},
    {spdlog::level::warn, "clear refused"},
    {spdlog::level::info, "clear accepted"},
    {spdlog::level::info, "first incision"},
    {spdlog::level::warn, "incision rejected, ring in use kept"},
    {spdlog::level::warn, "incision confirmed"},
    {spdlog::level::info, "tool inserted"},
    {spdlog::level::info, "tool out"},
    {spdlog::level::warn, "controller"},
    {spdlog::level::warn, "controller"},
    {spdlog::level::err, "writer fault"},
}};
static_assert(static_cast<std::size_t>(MonitorEventKind::kWriterFault) + 1 == kEventLogs.size(),
              "one kEventLogs entry per MonitorEventKind");

}  // namespace

DistanceMonitorNode::DistanceMonitorNode(ArmModel arm, DistanceMonitorConfig config,
                                         const service::ServiceOptions& options, const service::Clock& clock)
    : clock_(clock),
      core_(std::move(arm), std::move(config), clock.now()),
      node_(options.lcm_url, clock, options.key_file),
      heartbeat_(node_, core_.config().heartbeat_channel, kDistanceMonitorService, options.heartbeat_rate, clock) {
  const DistanceMonitorConfig& c = core_.config();
  core_.set_writer(node_.writer());
  node_.on_writer_fault([this](const service::WriterFault& f) {
    // Every fault latches and is counted; an intruder's stream is logged once a second.
    quiet_writer_fault_ = !f.log;
    emit(core_.on_writer_fault(f.describe().c_str(), f.second_live, clock_.now(), clock_.wall_utime()));
    quiet_writer_fault_ = false;
  });
  // One accepted clear accepts a restarted process on all its channels (the heartbeat channel is
  // subscribed below, so every live process is heard).
  node_.watch_latch(core_.latch());
  wire(c.state_channel, &MonitorCore::on_joint_state);
  wire(c.incision_channel, &MonitorCore::on_incision);
  wire(c.safety_command_channel, &MonitorCore::on_safety_command);
  wire(c.command_channel, &MonitorCore::on_joint_command);
  wire(c.heartbeat_channel, &MonitorCore::on_heartbeat);

  const ArmModel& a = core_.arm();
  spdlog::info(
      "arm {} ({} joints) on {}: {} -> {}, {}; clearance stop {} m, warn {} m, joint limit tolerance {} rad, "
      "stale {} s, command stale {} s, controller '{}'; incision speed <= {} m/s, jump <= {} m, drift <= {} m "
      "while the tool is inserted (deeper than {} m)",
      a.name, a.dof(), node_.url(), c.state_channel, c.clearance_channel, c.safety_channel, c.clearance_stop,
      c.clearance_warn, c.joint_limit_tolerance, c.stale_timeout, c.command_stale_timeout, c.controller_service,
      c.incision_limits.max_speed, c.incision_limits.max_jump, c.incision_limits.max_drift, c.insertion_tolerance);
  // Nothing is judged by its sender's utime any more: the flag only marks an analysis monitor.
  if (c.replay) spdlog::warn("replay mode: for recordings only; this monitor must not guard a live arm");
  if (const auto& ring = core_.ring()) {
    spdlog::info("ring centre ({:.4f}, {:.4f}, {:.4f}) m, radius {} m, tube {} m", ring->center.x(), ring->center.y(),
                 ring->center.z(), ring->radius, ring->tube_radius);
  } else {
    spdlog::info("no incision yet: waiting for {}", c.incision_channel);
  }
  // The first verdict at once, so readers do not wait a period.
  emit(core_.update(clock_.now(), clock_.wall_utime()));
}

template <typename T>
void DistanceMonitorNode::wire(const std::string& channel, Handler<T> handler) {
  node_.subscribe<T>(channel, [this, handler](const T& msg, const service::MessageInfo&) {
    return emit((core_.*handler)(msg, clock_.now(), clock_.wall_utime()));
  });
}

service::Verdict DistanceMonitorNode::emit(const MonitorOutput& out) {
  if (out.clearance) node_.publish(core_.config().clearance_channel, core_.clearance());
  if (out.safety) node_.publish(core_.config().safety_channel, core_.safety());
  log_events();
  return out.verdict;
}

void DistanceMonitorNode::log_events() {
  for (const MonitorEvent& e : core_.events()) {
    if (quiet_writer_fault_ && e.kind == MonitorEventKind::kWriterFault) continue;
    const EventLog& log = kEventLogs[static_cast<std::size_t>(e.kind)];
    spdlog::log(log.level, "{} ({}): {}", log.what, service::safety_cause_name(e.cause), e.what());
  }
  core_.clear_events();
}

void DistanceMonitorNode::tick() {
  emit(core_.update(clock_.now(), clock_.wall_utime()));
  heartbeat_.tick([this] { return status(); });
}

std::string DistanceMonitorNode::status() const {
  const safety_t& s = core_.safety();
  std::string out = "running; safety=";
  out += state_name(s.state);
  out += " cause=";
  out += service::safety_cause_name(s.cause);
  out += " states=" + std::to_string(core_.states_evaluated());
  out += " clears_refused=" + std::to_string(core_.clears_refused());
  out += " incisions_bounded=" + std::to_string(core_.incisions_bounded());
  out += core_.tool_inserted() ? " inserted=1" : " inserted=0";
  out += ' ';
  out += node_.rejection_summary();
  return out;
}

int DistanceMonitorNode::run() {
  heartbeat_.publish("starting");
  service::RateLoop loop(core_.config().loop_rate);
  while (!service::stop_requested()) {
    loop.wait(&node_);
    if (service::stop_requested()) break;
    tick();
  }
  spdlog::info("stopping (signal {}) after {} joint states; {}", service::stop_signal(), core_.states_evaluated(),
               node_.rejection_summary());
  heartbeat_.publish("stopping; " + node_.rejection_summary());
  return 0;
}

}  // namespace trocar
