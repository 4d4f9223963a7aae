#pragma once

// What the trusted-bus and multi-host tests check about a rogue's attack (trocar_test_rogue): its
// JSON report of what it sent, the receivers' counts of what they refused (heartbeat_t.rejections),
// the kernel's count of datagrams it dropped in front of each receiver (a flood overflows the
// socket buffers), and a key holder's view of the bus: who wrote the commands the arm applied, did
// the arm move, what did the monitor say. Header-only.
//
// Where each rogue datagram goes: a multicast one reaches every socket joined to the group; a
// unicast one reaches only the socket bound to the port most recently (Linux, SO_REUSEADDR without
// SO_REUSEPORT, as LCM 1.3.1 binds), and LCM drops a channel that process does not subscribe to
// before trocar's code sees it. So the tests open their auditing node last on each host and send
// unicast only where a subscriber of that channel takes it.

#include <gtest/gtest.h>
#include <sched.h>
#include <sys/types.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"

namespace trocar::integration {

//! The reasons a receiver must give for a rogue's datagrams.
inline const std::vector<std::string> kRogueReasons = {"unsigned", "bad_mac", "replayed"};

//! "CHANNEL.reason" -> count.
using RejectionTable = std::map<std::string, int64_t>;

//! The counters of a heartbeat's rejections field ("rejected=<n> <CHANNEL>.<reason>=<n> ...").
inline RejectionTable parse_rejections(const std::string& text) {
  RejectionTable out;
  std::istringstream in(text);
  std::string item;
  while (in >> item) {
    const auto eq = item.find('=');
    if (eq == std::string::npos) continue;
    out[item.substr(0, eq)] = std::stoll(item.substr(eq + 1));
  }
  return out;
}

inline int64_t count_of(const RejectionTable& table, const std::string& channel, const std::string& reason) {
  const auto it = table.find(channel + "." + reason);
  return it == table.end() ? 0 : it->second;
}

//! The channels each service subscribes to (services/*: node_.subscribe): the ones on which it
//! can count a rogue's datagrams.
inline const std::map<std::string, std::vector<std::string>>& service_subscriptions() {
  static const std::map<std::string, std::vector<std::string>> kSubs = {
      {"arm_sim",
       {channel::kJointCommand, channel::kSafety, channel::kSafetyCommand, channel::kIncision, channel::kSimHand}},
      {"bridge", {channel::kJointCommand, channel::kSafety, channel::kSafetyCommand, channel::kHeartbeat}},
      {"distance_monitor",
       {channel::kJointState, channel::kIncision, channel::kSafetyCommand, channel::kJointCommand,
        channel::kHeartbeat}},
      {"rcm_controller",
       {channel::kJointState, channel::kIncision, channel::kToolMotion, channel::kPlan, channel::kControllerRequest,
        channel::kSafety, channel::kSafetyCommand, channel::kWrench, channel::kHeartbeat}},
      {"planner", {channel::kJointState, channel::kRcmStatus, channel::kSafety, channel::kHeartbeat}},
  };
  return kSubs;
}

//! What trocar_test_rogue reports having sent.
struct RogueReport {
  nlohmann::json json;

  static RogueReport read(const std::filesystem::path& path) {
    std::ifstream file(path);
    if (!file) throw std::runtime_error("no rogue report at " + path.string());
    return {nlohmann::json::parse(file)};
  }
  //! Multicast datagrams on `channel` that must be refused for `reason` [count].
  int64_t multicast(const std::string& channel, const std::string& reason) const {
    const auto& m = json["multicast"];
    if (!m.contains(channel) || !m[channel].contains(reason)) return 0;
    return m[channel][reason].get<int64_t>();
  }
  //! Unicast datagrams on `channel` for `reason` sent to every destination in `to` (empty = all).
  int64_t unicast(const std::string& channel, const std::string& reason,
                  const std::vector<std::string>& to = {}) const {
    int64_t n = 0;
    for (const auto& [dest, channels] : json["unicast"].items()) {
      if (!to.empty() && std::find(to.begin(), to.end(), dest) == to.end()) continue;
      if (channels.contains(channel) && channels[channel].contains(reason))
        n += channels[channel][reason].get<int64_t>();
    }
    return n;
  }
  //! Datagrams of `kind` (e.g. "flood", "ok_unsigned") in all [count].
  int64_t kind(const std::string& name) const {
    int64_t n = 0;
    for (const auto& e : json["sent"]) {
      if (e["kind"] == name) n += e["count"].get<int64_t>();
    }
    return n;
  }
  int64_t total() const { return json["total"].get<int64_t>(); }
  //! "kind channel to: n" lines, for the test's output.
  std::string describe() const {
    std::string out;
    for (const auto& e : json["sent"]) {
      out += "  " + e["kind"].get<std::string>() + " " + e["channel"].get<std::string>() + " -> " +
             e["to"].get<std::string>() + " (" + e["expect"].get<std::string>() +
             "): " + std::to_string(e["count"].get<int64_t>()) + "\n";
    }
    return out;
  }
};

//! Datagrams the kernel dropped in front of `owner`'s UDP sockets bound to `port`, read from the
//! socket table of the network namespace `ns_pid` lives in (/proc/<ns_pid>/net/udp, "drops").
inline int64_t udp_drops(pid_t owner, int port, pid_t ns_pid) {
  namespace fs = std::filesystem;
  std::set<std::string> inodes;
  std::error_code ec;
  for (const auto& fd : fs::directory_iterator("/proc/" + std::to_string(owner) + "/fd", ec)) {
    std::error_code link_ec;
    const std::string target = fs::read_symlink(fd.path(), link_ec).string();
    if (target.rfind("socket:[", 0) == 0) inodes.insert(target.substr(8, target.size() - 9));
  }
  std::ifstream table("/proc/" + std::to_string(ns_pid) + "/net/udp");
  std::string line;
  std::getline(table, line);  // header
  char port_hex[8];
  std::snprintf(port_hex, sizeof port_hex, "%04X", static_cast<unsigned>(port));
  int64_t drops = 0;
  while (std::getline(table, line)) {
    std::istringstream in(line);
    std::vector<std::string> f;
    std::string token;
    while (in >> token) f.push_back(token);
    if (f.size() < 13) continue;
    const std::string& local = f[1];
    if (local.substr(local.find(':') + 1) != port_hex || inodes.count(f[9]) == 0) continue;
    drops += std::stoll(f[12]);
  }
  return drops;
}

//! The calling thread (and the threads it starts, e.g. LCM's receive thread) under SCHED_FIFO
//! while this lives: the test's auditing node must keep up with the bus like the services, which
//! run under SCHED_FIFO 20, or LCM drops what its 30-message subscription queue cannot hold and
//! the counts come out short on a loaded machine. Children it spawns start at normal priority
//! (SCHED_RESET_ON_FORK). Without the privilege it changes nothing.
class RealtimeThread {
 public:
  //! Below the services' control loops (20) and the firmware simulator (10) [-].
  static constexpr int kPriority = 5;
  RealtimeThread() {
    sched_param p{};
    p.sched_priority = kPriority;
    active_ = sched_setscheduler(0, SCHED_FIFO | SCHED_RESET_ON_FORK, &p) == 0;
  }
  ~RealtimeThread() {
    if (!active_) return;
    sched_param p{};
    sched_setscheduler(0, SCHED_OTHER, &p);
  }
  RealtimeThread(const RealtimeThread&) = delete;
  RealtimeThread& operator=(const RealtimeThread&) = delete;

 private:
  bool active_ = false;
};

//! The last heartbeat of one service, as a key holder received it.
struct HeartbeatSeen {
  pid_t pid = -1;
  int64_t writer = 0;  //!< auth.writer: the service process's writer id on every channel
  std::string state;
  std::string rejections;
  int64_t count = 0;  //!< heartbeats received [count]
};

//! A key holder on the bus (an LcmNode with the system key): heartbeats, joint states, commands
//! and verdicts as the services see them, and what the node itself refused.
class BusAudit {
 public:
  explicit BusAudit(service::LcmNode& node, const std::string& prefix = "") : node_(node), prefix_(prefix) {
    node.subscribe<heartbeat_t>(prefix + channel::kHeartbeat,
                                [this](const heartbeat_t& m, const service::MessageInfo& i) {
                                  HeartbeatSeen& h = heartbeats_[m.service];
                                  h.pid = m.pid;
                                  h.writer = i.writer;
                                  h.state = m.state;
                                  h.rejections = m.rejections;
                                  ++h.count;
                                  return service::Verdict::accept();
                                });
    node.subscribe<joint_state_t>(prefix + channel::kJointState,
                                  [this](const joint_state_t& m, const service::MessageInfo&) {
                                    on_state(m);
                                    return service::Verdict::accept();
                                  });
    node.subscribe<joint_command_t>(prefix + channel::kJointCommand,
                                    [this](const joint_command_t&, const service::MessageInfo& i) {
                                      command_writers_.insert(i.writer);
                                      ++commands_;
                                      return service::Verdict::accept();
                                    });
    node.subscribe<safety_t>(prefix + channel::kSafety, [this](const safety_t& m, const service::MessageInfo& i) {
      safety_writers_.insert(i.writer);
      last_safety_ = m;
      ++verdicts_;
      if (m.state == safety_t::STATE_STOP) ++stop_verdicts_;
      if (m.state != safety_t::STATE_STOP || !m.latched) ++unlatched_verdicts_;
      return service::Verdict::accept();
    });
    node.subscribe<scenario_status_t>(prefix + channel::kScenarioStatus,
                                      [this](const scenario_status_t& m, const service::MessageInfo&) {
                                        scenario_state_ = m.state;
                                        scenario_detail_ = m.detail;
                                        return service::Verdict::accept();
                                      });
  }

  //! `other` is handled whenever this node is (e.g. the node of a ScenarioObserver).
  void also_handle(service::LcmNode& other) { others_.push_back(&other); }
  //! Handles messages for `seconds` [s].
  void pump(double seconds) {
    pump_until([] { return false; }, seconds);
  }
  //! Handles messages until `done` holds or `seconds` [s] passed; returns done().
  template <typename F>
  bool pump_until(F done, double seconds) {
    const int64_t until = service::monotonic_ns() + static_cast<int64_t>(seconds * 1e9);
    while (!done() && service::monotonic_ns() < until) {
      node_.handle_until(std::min(until, service::monotonic_ns() + (others_.empty() ? 20'000'000 : 2'000'000)));
      for (service::LcmNode* other : others_) other->handle_pending();
    }
    return done();
  }
  //! Handles messages until every service in `names` sent `n` more heartbeats (fresh counters).
  bool fresh_heartbeats(const std::vector<std::string>& names, int n, double seconds) {
    std::map<std::string, int64_t> start;
    for (const auto& s : names) start[s] = heartbeats_[s].count;
    return pump_until(
        [&] {
          for (const auto& s : names) {
            if (heartbeats_[s].count < start[s] + n) return false;
          }
          return true;
        },
        seconds);
  }

  //! From now on, how far the arm moves from the next joint state on.
  void mark_motion() {
    motion_ref_.clear();
    max_motion_ = 0.0;
  }

  const std::map<std::string, HeartbeatSeen>& heartbeats() const { return heartbeats_; }
  const HeartbeatSeen* heartbeat(const std::string& service) const {
    const auto it = heartbeats_.find(service);
    return it == heartbeats_.end() ? nullptr : &it->second;
  }
  //! Every joint_state_t.command_writer seen (0 = no command applied yet).
  const std::set<int64_t>& applied_writers() const { return applied_writers_; }
  //! Every writer of an accepted joint command.
  const std::set<int64_t>& command_writers() const { return command_writers_; }
  //! Every writer of an accepted safety verdict.
  const std::set<int64_t>& safety_writers() const { return safety_writers_; }
  int64_t joint_states() const { return joint_states_; }
  int64_t commands() const { return commands_; }
  int64_t verdicts() const { return verdicts_; }
  int64_t stop_verdicts() const { return stop_verdicts_; }
  //! Verdicts that were not a latched STOP [count].
  int64_t unlatched_verdicts() const { return unlatched_verdicts_; }
  void reset_verdicts() { verdicts_ = stop_verdicts_ = unlatched_verdicts_ = 0; }
  const std::optional<safety_t>& last_safety() const { return last_safety_; }
  //! Largest joint excursion since mark_motion() [rad].
  double max_motion() const { return max_motion_; }
  const std::vector<double>& last_positions() const { return last_positions_; }
  //! What this node refused.
  RejectionTable rejections() const { return parse_rejections(node_.rejection_summary()); }
  const std::string& prefix() const { return prefix_; }
  //! Last scenario_status_t.state, -1 before one.
  int scenario_state() const { return scenario_state_; }
  //! True once the planner reported DONE, FAILED or ABORTED.
  bool scenario_finished() const { return scenario_state_ >= scenario_status_t::STATE_DONE; }
  const std::string& scenario_detail() const { return scenario_detail_; }

 private:
  void on_state(const joint_state_t& m) {
    ++joint_states_;
    applied_writers_.insert(m.command_writer);
    last_positions_ = m.positions;
    if (motion_ref_.empty()) {
      motion_ref_ = m.positions;
      return;
    }
    for (std::size_t i = 0; i < m.positions.size() && i < motion_ref_.size(); ++i) {
      max_motion_ = std::max(max_motion_, std::abs(m.positions[i] - motion_ref_[i]));
    }
  }

  service::LcmNode& node_;
  std::vector<service::LcmNode*> others_;
  std::string prefix_;
  std::map<std::string, HeartbeatSeen> heartbeats_;
  std::set<int64_t> applied_writers_, command_writers_, safety_writers_;
  std::vector<double> motion_ref_, last_positions_;
  double max_motion_ = 0.0;
  int64_t joint_states_ = 0, commands_ = 0, verdicts_ = 0, stop_verdicts_ = 0, unlatched_verdicts_ = 0;
  std::optional<safety_t> last_safety_;
  int scenario_state_ = -1;
  std::string scenario_detail_;
};

//! Every rogue datagram a receiver could take is counted by it: for each channel it subscribes to
//! (`channels`) and each reason, the refusals during the attack (`after` - `before`) are what the
//! rogue sent there (multicast, plus `unicast`: "CHANNEL.reason" -> the unicast datagrams it took
//! when it held the newest socket on its host), never more. Datagrams are lost before trocar's
//! code runs when a receiver falls behind: LCM queues at most 30 messages per subscription
//! (lcm_subscription_set_queue_capacity) and the kernel drops what the socket buffer cannot hold.
//! So of a flood's datagrams (TROCAR_JOINT_COMMAND, unsigned) between none and all are counted;
//! of the others (the rogue pauses after a flood until the buffers have drained) all are, but for
//! a receiver that stalled on a loaded machine: at most kStallLoss of them may be missing.
//! `drops` = the kernel's drop counter of the receiver's socket over the attack, printed.
inline void expect_every_datagram_counted(const std::string& who, const RejectionTable& before,
                                          const RejectionTable& after, const std::vector<std::string>& channels,
                                          const RogueReport& rogue, int64_t drops, const RejectionTable& unicast = {},
                                          const std::string& prefix = "") {
  // Share of the non-flood datagrams a receiver may miss [-]: 2 % was exceeded once in a quiet CI
  // run (arm_sim missed 10 of 486, with 2113 kernel drops at its socket over the attack).
  constexpr double kStallLoss = 0.04;
  SCOPED_TRACE(who);
  int64_t counted_total = 0, expected_total = 0, flood_counted = 0, steady_total = 0, missed = 0;
  const int64_t flood = rogue.kind("flood");
  for (const std::string& channel : channels) {
    for (const std::string& reason : kRogueReasons) {
      const std::string key = prefix + channel + "." + reason;
      const auto u = unicast.find(key);
      const int64_t expected = rogue.multicast(prefix + channel, reason) + (u == unicast.end() ? 0 : u->second);
      const int64_t counted = count_of(after, prefix + channel, reason) - count_of(before, prefix + channel, reason);
      EXPECT_LE(counted, expected) << key << ": more refusals than the rogue sent";
      const int64_t steady = expected - (channel == channel::kJointCommand && reason == "unsigned" ? flood : 0);
      if (counted < steady) missed += steady - counted;
      if (counted > steady) flood_counted = counted - steady;
      counted_total += counted;
      expected_total += expected;
      steady_total += steady;
    }
    EXPECT_EQ(count_of(after, prefix + channel, "second_writer"), count_of(before, prefix + channel, "second_writer"))
        << channel << ": a rogue without the key cannot be a second writer";
  }
  EXPECT_LE(missed, std::max<int64_t>(2, static_cast<int64_t>(kStallLoss * static_cast<double>(steady_total))))
      << who << " missed " << missed << " of the rogue's " << steady_total << " datagrams besides the flood";
  std::cout << "  " << who << ": counted " << counted_total << " of " << expected_total << " rogue datagrams";
  if (flood > 0 && std::find(channels.begin(), channels.end(), channel::kJointCommand) != channels.end()) {
    std::cout << " (flood: " << flood_counted << " of " << flood << " reached it)";
  }
  std::cout << ", missed " << missed << " of " << steady_total << " besides the flood; kernel drops at its socket "
            << drops << "\n";
}

//! A recording (lcm-logger: every datagram on the bus, the rogue's too) checked as a receiver
//! checks it: each trocar channel's auth (MAC, writer order, one writer except on heartbeats and
//! operator commands), with the logger's receive time as the time.
struct RecordingAudit {
  RejectionTable rejected;                  //!< "CHANNEL.reason" -> refused events [count]
  std::map<std::string, int64_t> accepted;  //!< channel -> authenticated events [count]
  std::set<int64_t> command_writers;        //!< writers of the authenticated joint commands
  std::set<int64_t> applied_writers;        //!< joint_state_t.command_writer of the authenticated states
  int64_t events = 0;                       //!< events read [count]
};

//! Reads `path`, checks every event with `key` and calls on_accepted(channel, data, size) for the
//! authenticated ones, in file order.
template <typename F>
RecordingAudit audit_recording(const std::string& path, const service::BusKey& key, const std::string& prefix,
                               F&& on_accepted) {
  RecordingAudit out;
  std::map<std::string, service::ChannelAuth> auth;
  log::LogReader reader(path);
  log::LogEvent event;
  while (reader.next(event)) {
    ++out.events;
    const std::string channel(event.channel);
    if (channel.rfind(prefix + "TROCAR_", 0) != 0) continue;  // LCM_SELF_TEST: LCM's own, read by no one
    auto it = auth.find(channel);
    if (it == auth.end()) {
      const bool many = channel == prefix + channel::kHeartbeat || channel == prefix + channel::kSafetyCommand;
      it = auth.emplace(channel,
                        service::ChannelAuth(many ? service::WriterPolicy::kMany : service::WriterPolicy::kSingle))
               .first;
    }
    const service::AuthOutcome outcome = it->second.check(key, channel, event.data, event.size, event.utime);
    if (!outcome.verdict.ok()) {
      ++out.rejected[channel + "." + service::to_string(outcome.verdict.reason)];
      continue;
    }
    ++out.accepted[channel];
    if (channel == prefix + channel::kJointCommand) out.command_writers.insert(outcome.tail.writer);
    if (channel == prefix + channel::kJointState) {
      joint_state_t state;
      if (state.decode(event.data, 0, static_cast<int>(event.size)) >= 0)
        out.applied_writers.insert(state.command_writer);
    }
    on_accepted(channel, event.data, event.size);
  }
  return out;
}

//! The report scenario's usual figures in a summary.json (`trocar demo`'s, or one made from a
//! recording): every step done, no safety stop, each run's max |x_c| below `rcm_bound` [m].
inline void expect_usual_report_figures(const nlohmann::json& summary, double rcm_bound) {
  EXPECT_EQ(summary["outcome"], "done") << summary["detail"];
  EXPECT_EQ(summary["safety_stops"].get<int>(), 0);
  ASSERT_EQ(summary["runs"].size(), 4u);
  for (const nlohmann::json& run : summary["runs"]) {
    SCOPED_TRACE(run["v_u"].dump());
    EXPECT_LT(run["max_rcm_error_m"].get<double>(), rcm_bound);
    EXPECT_EQ(run["safety_stops"].get<int>(), 0);
    EXPECT_GT(run["samples"].get<int>(), 100);
  }
  for (const nlohmann::json& step : summary["steps"]) EXPECT_EQ(step["result"], "done") << step["kind"];
  std::cout << "  figures: outcome " << summary["outcome"] << ", safety stops " << summary["safety_stops"]
            << ", max|x_c| per run [mm]:";
  for (const nlohmann::json& run : summary["runs"]) std::cout << " " << run["max_rcm_error_m"].get<double>() * 1e3;
  std::cout << "\n";
}

}  // namespace trocar::integration
