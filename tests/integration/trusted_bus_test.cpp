// Issue 10 on one host: a process that speaks LCM but holds no key (trocar_test_rogue: forged
// joint commands and OK verdicts, future-dated messages, replays of captured datagrams, unicast
// datagrams to 127.0.0.1 and to the host's address, floods) moves nothing, hides nothing, and is
// counted by every receiver:
//  - on a holding system (`trocar up --no-planner`) the arm does not move, every command it
//    applied is the controller's (joint_state_t.command_writer), and each service's heartbeat and
//    `trocar status` show every rogue datagram refused, by channel and reason;
//  - forged OKs "from distance_monitor" re-sent every 0.9 s (the attack) do not hide the
//    monitor's latched STOP: the controller stays latched and the arm stands still;
//  - unicast commands to the arm's port reach the arm's socket and are refused there;
//  - `trocar demo` under attack keeps its usual figures, and its recording shows every applied
//    command from the controller and refuses only the rogue's datagrams.
// A flood is lost in part before trocar's code sees it (LCM's 30-message subscription queue, the
// socket buffer): every other datagram is counted (a receiver that stalls on a loaded machine may
// miss a few, rogue_audit.hpp), the flood's up to its size.
#include <gtest/gtest.h>
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "process.hpp"
#include "rogue_audit.hpp"
#include "system_support.hpp"
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/logging.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

const std::string kSource = TROCAR_SOURCE_DIR;
constexpr double kRcmTol = 0.5e-3;      // the bound on every run's max |x_c|, as in system_test [m]
constexpr double kStill = 1e-9;         // an arm that holds does not move at all (arm_sim quantises) [rad]
constexpr double kCommandTimeout = 60;  // a `trocar` command [s]
const std::vector<std::string> kHoldingServices = {"arm_sim", "distance_monitor", "rcm_controller"};

std::string log_path(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::string(TROCAR_TEST_LOG_DIR) + "/trusted_bus_" + info->name() + "_" + what + ".log";
}

int port_of(const std::string& url) { return std::stoi(url.substr(url.rfind(':') + 1)); }

//! Runs `trocar args...` to its end; its output in `out`.
ExitStatus trocar(const std::string& label, const std::vector<std::string>& args, std::string& out) {
  ChildProcess child(TROCAR_EXE, args, log_path(label));
  const ExitStatus s = child.wait(kCommandTimeout);
  out = child.log();
  return s;
}

//! `trocar up` on `url` into `run_dir`, and `trocar down` at the end of the test.
class UpSystem {
 public:
  UpSystem(const std::string& url, const fs::path& run_dir, bool planner, bool firmware = false)
      : run_dir_(run_dir.string()) {
    std::vector<std::string> args = {"up", "--lcm-url", url, "--run-dir", run_dir_};
    if (!planner) args.push_back("--no-planner");
    if (firmware) args.insert(args.end(), {"--arm-backend", "firmware-sim"});
    std::string out;
    const ExitStatus s = trocar("up", args, out);
    up_ = s.exited && s.code == 0;
    EXPECT_TRUE(up_) << out;
  }
  ~UpSystem() {
    std::string out;
    trocar("down", {"down", "--run-dir", run_dir_}, out);
  }
  UpSystem(const UpSystem&) = delete;
  UpSystem& operator=(const UpSystem&) = delete;
  bool up() const { return up_; }

 private:
  std::string run_dir_;
  bool up_ = false;
};

//! Each service's rejection counters (from its last heartbeat) and its socket's kernel drops.
struct Snapshot {
  std::map<std::string, RejectionTable> counters;
  std::map<std::string, int64_t> drops;
  RejectionTable own;  // the test's node
  int64_t own_drops = 0;
};

Snapshot snapshot(const BusAudit& audit, const std::vector<std::string>& services, int port) {
  Snapshot s;
  for (const std::string& name : services) {
    const HeartbeatSeen* h = audit.heartbeat(name);
    if (h == nullptr) continue;
    s.counters[name] = parse_rejections(h->rejections);
    s.drops[name] = udp_drops(h->pid, port, h->pid);
  }
  s.own = audit.rejections();
  s.own_drops = udp_drops(getpid(), port, getpid());
  return s;
}

//! Every service in `services` counted each rogue datagram on its channels (or its socket dropped
//! it); the test's node, the newest socket, also took every unicast one on its channels.
void expect_all_counted(const Snapshot& before, const Snapshot& after, const std::vector<std::string>& services,
                        const RogueReport& rogue) {
  for (const std::string& name : services) {
    ASSERT_TRUE(after.counters.count(name)) << "no heartbeat from " << name;
    expect_every_datagram_counted(name, before.counters.at(name), after.counters.at(name),
                                  service_subscriptions().at(name), rogue,
                                  after.drops.at(name) - before.drops.at(name));
  }
  const std::vector<std::string> own_channels = {channel::kHeartbeat, channel::kJointState, channel::kJointCommand,
                                                 channel::kSafety};
  RejectionTable unicast;
  for (const std::string& c : own_channels) unicast[c + ".unsigned"] = rogue.unicast(c, "unsigned");
  expect_every_datagram_counted("the test's node (newest socket)", before.own, after.own, own_channels, rogue,
                                after.own_drops - before.own_drops, unicast);
}

//! Runs the rogue on `url` with `args` until it ends, handling `audit`'s messages meanwhile.
RogueReport run_rogue(BusAudit& audit, const std::string& url, const fs::path& dir, std::vector<std::string> args) {
  const fs::path out = dir / "rogue.json";
  args.insert(args.begin(), {"--lcm-url", url, "--out", out.string()});
  const double start = monotonic_s();
  // "TROCAR_KEY_FILE=": the rogue never reads the system key; nor may it find one.
  ChildProcess rogue(TROCAR_TEST_ROGUE_EXE, args, log_path("rogue"), {"TROCAR_KEY_FILE="});
  while (rogue.running() && monotonic_s() - start < 120.0) audit.pump(0.05);
  const ExitStatus s = rogue.wait(5.0);
  EXPECT_TRUE(s.exited && s.code == 0) << rogue.log();
  const RogueReport report = RogueReport::read(out);
  std::cout << "rogue sent " << report.total() << " datagrams in " << monotonic_s() - start << " s ("
            << report.json["key"].get<std::string>() << "):\n"
            << report.describe();
  return report;
}

//! `trocar status --json` on `url` / `run_dir` shows each service's rejections as its heartbeat does.
void expect_status_shows(const std::string& url, const fs::path& run_dir, const BusAudit& audit,
                         const std::vector<std::string>& services) {
  std::string out;
  const ExitStatus s = trocar("status", {"status", "--json", "--lcm-url", url, "--run-dir", run_dir.string()}, out);
  EXPECT_TRUE(s.exited) << out;
  const auto brace = out.find('{');
  ASSERT_NE(brace, std::string::npos) << out;
  const nlohmann::json status = nlohmann::json::parse(out.substr(brace), nullptr, false);
  ASSERT_FALSE(status.is_discarded()) << out;
  for (const std::string& name : services) {
    SCOPED_TRACE(name);
    const HeartbeatSeen* h = audit.heartbeat(name);
    ASSERT_NE(h, nullptr);
    const RejectionTable expected = parse_rejections(h->rejections);
    const nlohmann::json* row = nullptr;
    for (const nlohmann::json& r : status["services"]) {
      if (r["name"] == name) row = &r;
    }
    ASSERT_NE(row, nullptr) << out;
    EXPECT_EQ((*row)["rejected"].get<int64_t>(), expected.at("rejected")) << out;
    RejectionTable shown;  // "rejections": {channel: {reason: count}}
    for (const auto& [channel, reasons] : (*row)["rejections"].items()) {
      for (const auto& [reason, n] : reasons.items()) shown[channel + "." + reason] = n.get<int64_t>();
    }
    for (const auto& [key, n] : expected) {
      if (key == "rejected") continue;
      EXPECT_EQ(shown[key], n) << key << " in `trocar status`:\n" << out;
    }
    EXPECT_GT(shown.size(), 0u) << "`trocar status` shows no rejections for " << name << ":\n" << out;
  }
}

class TrustedBus : public testing::Test {
 protected:
  void SetUp() override {
    service::init_logging("trusted_bus_test", "error");  // not every rogue datagram the test's node refuses
    url_ = udpm_url(unique_port());
    port_ = port_of(url_);
  }
  //! The test's node with the key of the run in `run_dir` (its bus session).
  void open_audit(const fs::path& run_dir) {
    node_ = std::make_unique<service::LcmNode>(url_, clock_, run_key(run_dir.string()));
    audit_ = std::make_unique<BusAudit>(*node_);
  }
  //! The controller's writer id (its heartbeats'), 0 when not heard.
  int64_t controller_writer() const {
    const HeartbeatSeen* h = audit_->heartbeat("rcm_controller");
    return h != nullptr ? h->writer : 0;
  }
  //! Every command the arm applied (joint_state_t.command_writer) and every accepted joint command
  //! came from the controller.
  void expect_only_the_controller_commanded() {
    const int64_t controller = controller_writer();
    ASSERT_NE(controller, 0) << "no controller heartbeat";
    EXPECT_EQ(audit_->command_writers(), std::set<int64_t>{controller});
    for (int64_t w : audit_->applied_writers()) {
      EXPECT_TRUE(w == 0 || w == controller) << "the arm applied a command of writer " << service::writer_name(w)
                                             << ", not the controller's " << service::writer_name(controller);
    }
    EXPECT_TRUE(audit_->applied_writers().count(controller)) << "the arm applied no command of the controller";
  }

  RealtimeThread realtime_;  // before the node: LCM's receive thread inherits it
  void forged_oks_during_a_stop(bool firmware);

  TempDir dir_{"trusted-bus"};
  std::string url_;
  int port_ = 0;
  service::SystemClock clock_;
  std::unique_ptr<service::LcmNode> node_;
  std::unique_ptr<BusAudit> audit_;
};

TEST_F(TrustedBus, ARogueWithoutTheKeyMovesNothingOnAHoldingSystemAndEveryDatagramIsCounted) {
  UpSystem system(url_, dir_.path() / "run", false);
  ASSERT_TRUE(system.up());
  open_audit(dir_.path() / "run");  // after the services: the newest socket on the port takes the unicast datagrams
  ASSERT_TRUE(audit_->fresh_heartbeats(kHoldingServices, 2, 10.0));
  audit_->pump(0.5);
  audit_->mark_motion();
  const Snapshot before = snapshot(*audit_, kHoldingServices, port_);
  const fs::path wrong_key = dir_.path() / "wrong.key";
  service::BusKey::generate().save(wrong_key.string(), false);  // another installation's key

  const RogueReport rogue = run_rogue(*audit_, url_, dir_.path(),
                                      {"--seed", "7", "--capture", "2", "--duration", "8", "--key-file",
                                       wrong_key.string(), "--unicast", "127.0.0.1,host", "--flood", "5000"});
  ASSERT_TRUE(audit_->fresh_heartbeats(kHoldingServices, 2, 5.0));
  const Snapshot after = snapshot(*audit_, kHoldingServices, port_);

  for (const char* kind : {"command_unsigned", "command_wrong_key", "command_impersonated", "ok_unsigned",
                           "ok_wrong_key", "ok_impersonated", "future_1s_wrong_key", "future_1h_unsigned",
                           "replay_unchanged", "replay_altered", "unicast_command", "unicast_ok", "flood"}) {
    EXPECT_GT(rogue.kind(kind), 0) << kind;
  }
  EXPECT_NE(rogue.json["controller_writer"], "0000000000000000") << "the rogue heard the controller";
  EXPECT_LE(audit_->max_motion(), kStill) << "the holding arm moved";
  std::cout << "  arm motion during the attack: " << audit_->max_motion() << " rad over " << audit_->joint_states()
            << " joint states\n";
  expect_only_the_controller_commanded();
  expect_all_counted(before, after, kHoldingServices, rogue);
  // Nothing latched either: a rogue without the key cannot even stop the system.
  EXPECT_NE(audit_->heartbeat("rcm_controller")->state.find("mode=hold safety=ok stop=none"), std::string::npos)
      << audit_->heartbeat("rcm_controller")->state;
  EXPECT_NE(audit_->heartbeat("distance_monitor")->state.find("safety=ok"), std::string::npos);
  expect_status_shows(url_, dir_.path() / "run", *audit_, kHoldingServices);
}

//! The approach runs (trocar-arm-sim, or the firmware through trocar-bridge), an operator's stop
//! latches, then the rogue's forged OKs: every latch holder stays latched and the arm still.
void TrustedBus::forged_oks_during_a_stop(bool firmware) {
  UpSystem system(url_, dir_.path() / "run", true, firmware);  // the planner starts the approach
  ASSERT_TRUE(system.up());
  open_audit(dir_.path() / "run");
  const std::string arm = firmware ? "bridge" : "arm_sim";
  const std::vector<std::string> services = {arm, "distance_monitor", "rcm_controller", "planner"};
  ASSERT_TRUE(audit_->fresh_heartbeats(services, 1, 10.0));
  audit_->mark_motion();
  ASSERT_TRUE(audit_->pump_until([&] { return audit_->max_motion() > 0.01; }, 10.0)) << "the approach did not start";
  std::string out;
  const ExitStatus stop = trocar("safety-stop", {"safety", "stop", "--lcm-url", url_, "--run-dir", (dir_.path() / "run").string(), "--reason", "trusted_bus"}, out);
  ASSERT_TRUE(stop.exited && stop.code == 0) << out;
  audit_->pump(1.0);  // the arm settles on the held position
  ASSERT_TRUE(audit_->last_safety() && audit_->last_safety()->state == safety_t::STATE_STOP);
  audit_->mark_motion();
  audit_->reset_verdicts();
  const Snapshot before = snapshot(*audit_, services, port_);

  const RogueReport rogue = run_rogue(*audit_, url_, dir_.path(),
                                      {"--seed", "11", "--capture", "2", "--duration", "6", "--modes",
                                       "oks,commands,future,replay", "--unicast", "127.0.0.1/oks"});
  ASSERT_TRUE(audit_->fresh_heartbeats(services, 2, 5.0));
  const Snapshot after = snapshot(*audit_, services, port_);

  EXPECT_GE(rogue.kind("ok_unsigned"), 6) << "one forged OK every 0.9 s for 6 s";
  EXPECT_GT(audit_->verdicts(), 0);
  EXPECT_EQ(audit_->unlatched_verdicts(), 0) << "a verdict other than the latched STOP was accepted";
  EXPECT_EQ(audit_->safety_writers().size(), 1u) << "only the monitor's verdicts are accepted";
  EXPECT_LE(audit_->max_motion(), kStill) << "the arm moved during the stop";
  std::cout << "  arm motion during the attack: " << audit_->max_motion() << " rad; " << audit_->verdicts()
            << " verdicts, all latched STOP\n";
  std::vector<std::string> latches = {"rcm_controller"};
  if (firmware) latches.push_back("bridge");
  for (const std::string& holder : latches) {
    const std::string state = audit_->heartbeat(holder)->state;
    EXPECT_NE(state.find("stop=operator"), std::string::npos) << holder << "'s latch: " << state;
  }
  expect_only_the_controller_commanded();
  expect_all_counted(before, after, services, rogue);

  ASSERT_EQ(trocar("status", {"status", "--lcm-url", url_, "--run-dir", (dir_.path() / "run").string()}, out).exited,
            true);
  EXPECT_NE(out.find("safety      STOP"), std::string::npos) << out;
}

TEST_F(TrustedBus, ForgedOkVerdictsEveryNineTenthsOfASecondDoNotHideTheMonitorsLatchedStop) {
  forged_oks_during_a_stop(false);
}

TEST_F(TrustedBus, TheBridgeStaysLatchedUnderForgedOkVerdictsAndTheFirmwareHolds) {
#ifndef TROCAR_HAVE_FIRMWARE_SIM
  GTEST_SKIP() << "firmware, simavr harness or trocar-bridge not built (gcc-avr, simavr: scripts/setup.sh)";
#endif
  forged_oks_during_a_stop(true);
}

TEST_F(TrustedBus, UnicastCommandsToTheArmsPortAreRefusedByTheArmAndMoveNothing) {
  open_audit(dir_.path() / "no-run");  // no run, no session: the arm started by hand uses the system key
                                       // (before the arm: the arm's socket is the newest on the port)
  ChildProcess arm(TROCAR_ARM_SIM_EXE, {"--arm", kSource + "/config/arms/lab_arm.yaml", "--lcm-url", url_},
                   log_path("arm_sim"));
  ASSERT_TRUE(audit_->fresh_heartbeats({"arm_sim"}, 2, 10.0)) << arm.log();
  audit_->mark_motion();
  const Snapshot before = snapshot(*audit_, {"arm_sim"}, port_);
  const RogueReport rogue = run_rogue(*audit_, url_, dir_.path(),
                                      {"--seed", "3", "--capture", "0", "--duration", "3", "--modes", "none",
                                       "--unicast", "127.0.0.1/commands,host/commands"});
  ASSERT_TRUE(audit_->fresh_heartbeats({"arm_sim"}, 2, 5.0));
  const Snapshot after = snapshot(*audit_, {"arm_sim"}, port_);
  const int64_t sent = rogue.unicast(channel::kJointCommand, "unsigned");
  EXPECT_GT(sent, 40);
  EXPECT_EQ(count_of(after.counters.at("arm_sim"), channel::kJointCommand, "unsigned") -
                count_of(before.counters.at("arm_sim"), channel::kJointCommand, "unsigned"),
            sent);
  EXPECT_EQ(audit_->max_motion(), 0.0);
  EXPECT_EQ(audit_->applied_writers(), std::set<int64_t>{0}) << "the arm applied a command";
}

TEST_F(TrustedBus, DemoKeepsItsUsualFiguresWhileARogueAttacksAndItsRecordingShowsWhoMovedTheArm) {
  const fs::path out = dir_.path() / "demo";
  ChildProcess demo(TROCAR_EXE,
                    {"demo", "--lcm-url", url_, "--out", out.string(), "--no-plots", "--scenario",
                     kSource + "/config/scenarios/report.yaml"},
                    log_path("demo"));
  const double deadline = monotonic_s() + 120.0;
  while (demo.running() && monotonic_s() < deadline && demo.log().find("planner running") == std::string::npos) {
    usleep(20'000);
  }
  ASSERT_NE(demo.log().find("planner running"), std::string::npos) << demo.log();
  open_audit(out / "run");  // the newest socket: it takes the unicast datagrams
  const std::vector<std::string> services = {"arm_sim", "distance_monitor", "rcm_controller", "planner"};
  ASSERT_TRUE(audit_->fresh_heartbeats(services, 1, 5.0));
  const Snapshot before = snapshot(*audit_, services, port_);
  const RogueReport rogue = run_rogue(
      *audit_, url_, dir_.path(),
      {"--seed", "5", "--capture", "2", "--duration", "12", "--unicast", "127.0.0.1,host", "--flood", "5000"});
  ASSERT_TRUE(audit_->fresh_heartbeats(services, 2, 5.0)) << "the scenario ended before the attack did";
  const Snapshot after = snapshot(*audit_, services, port_);
  expect_all_counted(before, after, services, rogue);

  const ExitStatus exit = demo.wait(180.0);
  std::cout << demo.log();
  ASSERT_TRUE(exit.exited && exit.code == 0);
  std::ifstream file(out / "summary.json");
  ASSERT_TRUE(file) << "no summary.json";
  const nlohmann::json summary = nlohmann::json::parse(file);
  expect_usual_report_figures(summary, kRcmTol);
  expect_only_the_controller_commanded();

  // The recording holds the rogue's datagrams too (lcm-logger records what reaches it; at normal
  // priority it loses some on a loaded machine): checked as a receiver checks them, they are
  // refused and nothing else is, and every applied command was the controller's.
  ASSERT_TRUE(summary["log"].is_string());
  const RecordingAudit recording = audit_recording(summary["log"].get<std::string>(), recording_key(summary["log"].get<std::string>()), "",
                                                   [](const std::string&, const uint8_t*, uint32_t) {});
  EXPECT_EQ(recording.command_writers, std::set<int64_t>{controller_writer()});
  for (int64_t w : recording.applied_writers)
    EXPECT_TRUE(w == 0 || w == controller_writer()) << service::writer_name(w);
  int64_t refused = 0;
  for (const auto& [key, n] : recording.rejected) refused += n;
  const int64_t multicast =
      rogue.total() - rogue.unicast(channel::kJointCommand, "unsigned") - rogue.unicast(channel::kSafety, "unsigned");
  std::cout << "  recording: " << recording.events << " events, " << refused << " refused (the rogue multicast "
            << multicast << ")\n";
  EXPECT_LE(refused, multicast) << "the recording refuses only the rogue's datagrams";
  EXPECT_GT(refused, 0) << "lcm-logger records the rogue's datagrams too";
}

}  // namespace
}  // namespace trocar::integration
