// Issue 10, several hosts: network namespaces stand in for machines on a lab's robot network. A
// namespace "switch" holds a bridge; each host namespace has one veth link to it (eth0, a /24
// address, lo up, a multicast route 224.0.0.0/4 on eth0), and LCM runs with ttl=1:
//  - "arm":     trocar-arm-sim, or trocar-firmware-sim + trocar-bridge (the computer at the arm);
//  - "control": lcm-logger, trocar-distance-monitor, trocar-rcm-controller, trocar-planner (the
//               workstation), and the test's own key-holding node;
//  - "rogue":   trocar_test_rogue without the key: forged commands and OKs, future-dated and
//               replayed datagrams, unicast commands to the arm host's address and unicast
//               commands and OKs to the workstation's, and a flood.
// The report scenario runs across them with its usual figures (the demo's observer, live; and the
// runs' figures from the recording, each event checked as a receiver checks it), nothing the
// rogue sent is applied, and every datagram is counted by every receiver that subscribes to its
// channel.
//
// Needs root and `ip netns` (it runs as root here and in CI); elsewhere it skips and says why.
// Namespaces are named trocar-mh-<pid>-<host> and removed at the end, also on failure; ones left
// by a test process that was killed are removed by the next run.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <signal.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "process.hpp"
#include "rogue_audit.hpp"
#include "scenario_observer.hpp"
#include "system_support.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/launch/launcher.hpp"
#include "trocar/launch/process.hpp"
#include "trocar/launch/supervisor.hpp"
#include "trocar/launch/system.hpp"
#include "trocar/run_summary.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/logging.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

const std::string kSource = TROCAR_SOURCE_DIR;
constexpr const char* kPrefix = "trocar-mh-";  // namespace names: trocar-mh-<pid>-<host>
constexpr double kRcmTol = 1e-3;               // max |x_c| of every run across hosts (one host: < 0.5 mm) [m]
constexpr const char* kSubnet = "10.77.0.";    // inside the namespaces only: no clash with the host's

std::string log_path(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::string(TROCAR_TEST_LOG_DIR) + "/multihost_" + info->name() + "_" + what + ".log";
}

//! iproute2's `ip` ($PATH may lack /usr/sbin), empty when missing.
const std::string& ip_path() {
  static const std::string path = [] {
    for (const char* candidate : {"ip", "/usr/sbin/ip", "/sbin/ip"}) {
      if (std::string p = launch::find_on_path(candidate); !p.empty()) return p;
    }
    return std::string();
  }();
  return path;
}

//! Runs `ip args...` to its end; false (and its output in `out`) when it failed.
bool ip(const std::vector<std::string>& args, std::string* out = nullptr) {
  const std::string& path = ip_path();
  if (path.empty()) {
    if (out != nullptr) *out = "`ip` not found (package iproute2)";
    return false;
  }
  ChildProcess child(path, args, log_path("ip"));
  const ExitStatus s = child.wait(10.0);
  if (out != nullptr) *out = child.log();
  return s.exited && s.code == 0;
}

//! Namespaces of test processes that no longer run (killed before their clean-up).
void remove_stale_namespaces() {
  std::string list;
  if (!ip({"netns", "list"}, &list)) return;
  std::istringstream in(list);
  std::string line;
  while (std::getline(in, line)) {
    const std::string name = line.substr(0, line.find(' '));
    if (name.rfind(kPrefix, 0) != 0) continue;
    const pid_t owner = static_cast<pid_t>(std::atoi(name.c_str() + std::strlen(kPrefix)));
    if (owner > 0 && owner != getpid() && ::kill(owner, 0) != 0 && errno == ESRCH) ip({"netns", "del", name});
  }
}

//! Network namespaces ("hosts") and the veth links between them. Every namespace it made is
//! removed (with its links) when it is destroyed, also when a step failed half-way.
class NetworkLab {
 public:
  //! Why the lab cannot be made here, nullopt when it can.
  static std::optional<std::string> unavailable() {
    if (::geteuid() != 0) return "not root: network namespaces need CAP_SYS_ADMIN (run as root, as CI does)";
    std::string out;
    const std::string probe = kPrefix + std::to_string(getpid()) + "-probe";
    if (!ip({"netns", "add", probe}, &out)) return "`ip netns add` failed: " + out;
    ip({"netns", "del", probe});
    return std::nullopt;
  }

  NetworkLab() : base_(kPrefix + std::to_string(getpid()) + "-") { remove_stale_namespaces(); }
  ~NetworkLab() {
    for (auto it = namespaces_.rbegin(); it != namespaces_.rend(); ++it) ip({"netns", "del", *it});
  }
  NetworkLab(const NetworkLab&) = delete;
  NetworkLab& operator=(const NetworkLab&) = delete;

  //! A new namespace for `host`, lo up.
  void add(const std::string& host) {
    run({"netns", "add", ns(host)});
    namespaces_.push_back(ns(host));
    run({"-n", ns(host), "link", "set", "lo", "up"});
  }
  //! A veth link from `a`'s interface `if_a` to `b`'s `if_b`, both up.
  void link(const std::string& a, const std::string& if_a, const std::string& b, const std::string& if_b) {
    run({"-n", ns(a), "link", "add", if_a, "type", "veth", "peer", "name", if_b, "netns", ns(b)});
    run({"-n", ns(a), "link", "set", if_a, "up"});
    run({"-n", ns(b), "link", "set", if_b, "up"});
  }
  //! `address` (a /24) on `host`'s `interface`, and the multicast route 224.0.0.0/4 through it
  //! when `multicast`: LCM joins the group and sends to it on the interface the route names.
  void configure(const std::string& host, const std::string& interface, const std::string& address, bool multicast) {
    run({"-n", ns(host), "addr", "add", address + "/24", "dev", interface});
    if (multicast) run({"-n", ns(host), "route", "add", "224.0.0.0/4", "dev", interface});
    addresses_[host + "/" + interface] = address;
  }
  //! `ip args...` (e.g. {"-n", lab.ns("x"), "route", ...}). @throw std::runtime_error when it fails.
  void run(const std::vector<std::string>& args) const {
    std::string out;
    if (!ip(args, &out)) {
      std::string command = "ip";
      for (const std::string& a : args) command += " " + a;
      throw std::runtime_error(command + " failed: " + out);
    }
  }

  std::string ns(const std::string& host) const { return base_ + host; }
  //! The address of `host`'s interface `interface`.
  const std::string& address(const std::string& host, const std::string& interface = "eth0") const {
    return addresses_.at(host + "/" + interface);
  }

 private:
  std::string base_;
  std::vector<std::string> namespaces_;
  std::map<std::string, std::string> addresses_;
};

//! `hosts` on one switch: a "switch" namespace with a bridge, each host's eth0 linked to a port
//! of it, with the address <subnet><1, 2, ...> and the multicast route.
void join_switch(NetworkLab& lab, const std::vector<std::string>& hosts) {
  lab.add("switch");
  const std::string sw = lab.ns("switch");
  lab.run({"-n", sw, "link", "add", "br0", "type", "bridge"});
  // Without IGMP snooping the bridge floods multicast to every port, as a plain switch does.
  lab.run({"-n", sw, "link", "set", "br0", "type", "bridge", "mcast_snooping", "0"});
  lab.run({"-n", sw, "link", "set", "br0", "up"});
  int index = 0;
  for (const std::string& host : hosts) {
    lab.add(host);
    const std::string port = "v" + std::to_string(++index);
    lab.link(host, "eth0", "switch", port);
    lab.configure(host, "eth0", kSubnet + std::to_string(index), true);
    lab.run({"-n", sw, "link", "set", port, "master", "br0"});
  }
}

//! The calling thread in namespace `ns` until destroyed: sockets made meanwhile belong to it.
class InNamespace {
 public:
  explicit InNamespace(const std::string& ns) {
    home_ = ::open("/proc/thread-self/ns/net", O_RDONLY | O_CLOEXEC);
    const int fd = ::open(("/run/netns/" + ns).c_str(), O_RDONLY | O_CLOEXEC);
    const bool ok = home_ >= 0 && fd >= 0 && ::setns(fd, CLONE_NEWNET) == 0;
    if (fd >= 0) ::close(fd);
    if (!ok) throw std::runtime_error("cannot enter network namespace " + ns + ": " + std::strerror(errno));
  }
  ~InNamespace() {
    if (::setns(home_, CLONE_NEWNET) != 0) std::abort();  // a test thread left in another network
    ::close(home_);
  }
  InNamespace(const InNamespace&) = delete;
  InNamespace& operator=(const InNamespace&) = delete;

 private:
  int home_ = -1;
};

//! The host each service of describe_system() runs on: the arm's on "arm", the rest on "control".
std::string host_of(const std::string& service) {
  return service == launch::kArmSimName || service == launch::kBridgeName || service == launch::kFirmwareSimName
             ? "arm"
             : "control";
}

//! `service` started as `ip netns exec <ns> <executable> <args>` (ip execs it: same pid).
launch::ServiceLaunch in_namespace(launch::ServiceLaunch service, const std::string& ns) {
  std::vector<std::string> args = {"netns", "exec", ns, service.spec.executable};
  args.insert(args.end(), service.spec.args.begin(), service.spec.args.end());
  service.spec.executable = ip_path();
  service.spec.args = std::move(args);
  return service;
}

//! summary.json of the recording at `path`: its authenticated joint states, incisions, verdicts and
//! scenario statuses up to the scenario's end fed to the demo's observer.
nlohmann::json summary_from_recording(const launch::SystemDescription& system, const std::string& path,
                                      RecordingAudit& audit) {
  service::SystemClock clock;
  service::LcmNode sink("memq://", clock, system_key());  // the observer's subscriptions; nothing comes
  ScenarioObserver observer(system.arm, system.scenario.incision, sink);
  audit = audit_recording(path, system_key(), "", [&](const std::string& channel, const uint8_t* data, uint32_t size) {
    // Up to the scenario's end, as the demo observes: the shutdown after it is a stop of its own.
    if (observer.finished()) return;
    const int n = static_cast<int>(size);
    if (channel == channel::kJointState) {
      joint_state_t m;
      if (m.decode(data, 0, n) >= 0) observer.add_joint_state(m);
    } else if (channel == channel::kIncision) {
      incision_t m;
      if (m.decode(data, 0, n) >= 0) observer.add_incision(m);
    } else if (channel == channel::kSafety) {
      safety_t m;
      if (m.decode(data, 0, n) >= 0) observer.add_safety(m);
    } else if (channel == channel::kScenarioStatus) {
      scenario_status_t m;
      if (m.decode(data, 0, n) >= 0) observer.add_scenario_status(m);
    }
  });
  return nlohmann::json::parse(summary_json(to_summary(observer.observed(), system.arm.name, path)));
}

//! The whole run on `backend`: the lab, the system across it, the rogue, the checks.
void run_across_namespaces(launch::ArmBackend backend) {
  service::init_logging("multihost_test", "error");  // not every rogue datagram the test's node refuses
  const RealtimeThread realtime;                     // the auditing node keeps up with the bus
  const double t0 = monotonic_s();
  TempDir dir("multihost");
  NetworkLab lab;
  join_switch(lab, {"arm", "control", "rogue"});
  const int port = unique_port();
  const std::string url = "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=1";

  launch::SystemConfig config;
  config.scenario = kSource + "/config/scenarios/report.yaml";
  config.bin_dir = fs::path(TROCAR_ARM_SIM_EXE).parent_path().string();
  config.lcm_url = url;
  config.recording = (dir.path() / "run.lcm").string();
  config.die_with_parent = true;
  config.backend = backend;
  config.calibration = kSource + "/config/calibration/lab_arm.yaml";
  config.run_dir = (dir.path() / "run").string();  // the firmware simulator's pty link
  const launch::SystemDescription described = launch::describe_system(config);
  const std::string arm_service =
      backend == launch::ArmBackend::kFirmwareSim ? launch::kBridgeName : launch::kArmSimName;
  launch::SystemDescription system = described;
  for (launch::ServiceLaunch& s : system.services) s = in_namespace(s, lab.ns(host_of(s.spec.name)));

  // Started one after the other, each once a node on "control" hears it ready (the arm's
  // heartbeats cross the switch).
  launch::Supervisor supervisor((dir.path() / "run").string());
  service::SystemClock clock;
  {
    std::unique_ptr<service::LcmNode> start_node;
    std::unique_ptr<launch::BusWatch> watch;
    {
      InNamespace control(lab.ns("control"));
      start_node = std::make_unique<service::LcmNode>(url, clock, system_key());
      watch = std::make_unique<launch::BusWatch>(*start_node, "", clock);
    }
    launch::LaunchSettings settings;
    settings.on_ready = [&](const launch::ServiceLaunch& s, const launch::ServiceRecord& r, double seconds) {
      std::cout << "  " << s.spec.name << " (pid " << r.pid << ") on " << host_of(s.spec.name) << ": ready after "
                << seconds << " s\n";
    };
    ASSERT_NO_THROW(launch::start_system(system, supervisor, *start_node, *watch, settings));
  }
  // The auditing node, opened last on "control": the newest socket there takes the unicast datagrams.
  // (LCM makes its receive socket at the first subscription.)
  // Before it, the demo's observer on a node of its own: the scenario's figures as `trocar demo`
  // measures them live.
  std::unique_ptr<service::LcmNode> observer_node, node;
  std::unique_ptr<ScenarioObserver> observer;
  std::unique_ptr<BusAudit> auditor;
  {
    InNamespace control(lab.ns("control"));
    observer_node = std::make_unique<service::LcmNode>(url, clock, system_key());
    observer = std::make_unique<ScenarioObserver>(described.arm, described.scenario.incision, *observer_node);
    node = std::make_unique<service::LcmNode>(url, clock, system_key());
    auditor = std::make_unique<BusAudit>(*node);
  }
  BusAudit& audit = *auditor;
  audit.also_handle(*observer_node);
  const std::vector<std::string> services = {arm_service, "distance_monitor", "rcm_controller", "planner"};
  ASSERT_TRUE(audit.fresh_heartbeats(services, 1, 5.0));
  std::map<std::string, RejectionTable> before;
  std::map<std::string, int64_t> drops_before;
  for (const std::string& s : services) {
    before[s] = parse_rejections(audit.heartbeat(s)->rejections);
    drops_before[s] = udp_drops(audit.heartbeat(s)->pid, port, audit.heartbeat(s)->pid);
  }
  const pid_t control_pid = audit.heartbeat("rcm_controller")->pid;
  const RejectionTable own_before = audit.rejections();
  const int64_t own_drops_before = udp_drops(getpid(), port, control_pid);

  // The rogue on its own host, without the key. Its flood is 2000 forged commands: sent as fast as
  // the rogue's veth takes them, 5000 once kept the kernel dropping at the controller's socket for
  // over 0.2 s (3509 drops) and with them ten 50 Hz joint states of the firmware in a row; the
  // controller then held on stale input, as it must, and the scenario stopped. The flood is here to
  // show that forged commands move nothing and are counted, not to bound a denial of service.
  const fs::path report_path = dir.path() / "rogue.json";
  const std::string arm_dest = lab.address("arm") + ":" + std::to_string(port);
  const std::string control_dest = lab.address("control") + ":" + std::to_string(port);
  ChildProcess rogue(ip_path(),
                     {"netns", "exec", lab.ns("rogue"), TROCAR_TEST_ROGUE_EXE, "--lcm-url", url, "--seed", "17",
                      "--capture", "2", "--duration", "14", "--unicast", arm_dest + "/commands," + control_dest,
                      "--flood", "2000", "--out", report_path.string()},
                     log_path("rogue"), {"TROCAR_KEY_FILE="});
  while (rogue.running() && monotonic_s() - t0 < 300.0) audit.pump(0.05);
  const ExitStatus rogue_exit = rogue.wait(5.0);
  ASSERT_TRUE(rogue_exit.exited && rogue_exit.code == 0) << rogue.log();
  const RogueReport report = RogueReport::read(report_path);
  std::cout << "rogue (namespace " << lab.ns("rogue") << ") sent " << report.total() << " datagrams:\n"
            << report.describe();
  EXPECT_GT(report.json["captured"].value(channel::kJointCommand, 0), 0) << "the rogue heard the bus across the switch";
  ASSERT_TRUE(audit.fresh_heartbeats(services, 2, 5.0)) << "a service went silent during the attack";
  EXPECT_FALSE(audit.scenario_finished()) << "the attack outlasted the scenario: the counts below miss a part";

  for (const std::string& s : services) {
    const HeartbeatSeen* h = audit.heartbeat(s);
    RejectionTable unicast;  // the arm's socket is the only one on its host: it took every unicast command
    if (s == arm_service) {
      unicast[std::string(channel::kJointCommand) + ".unsigned"] =
          report.unicast(channel::kJointCommand, "unsigned", {arm_dest});
    }
    expect_every_datagram_counted(s + " on " + host_of(s), before[s], parse_rejections(h->rejections),
                                  service_subscriptions().at(s), report,
                                  udp_drops(h->pid, port, h->pid) - drops_before[s], unicast);
  }
  {
    RejectionTable unicast;
    for (const char* c : {channel::kJointCommand, channel::kSafety}) {
      unicast[std::string(c) + ".unsigned"] = report.unicast(c, "unsigned", {control_dest});
    }
    expect_every_datagram_counted("the test's node on control (newest socket)", own_before, audit.rejections(),
                                  {channel::kHeartbeat, channel::kJointState, channel::kJointCommand, channel::kSafety},
                                  report, udp_drops(getpid(), port, control_pid) - own_drops_before, unicast);
  }

  ASSERT_TRUE(audit.pump_until([&] { return audit.scenario_finished(); }, 180.0)) << "the scenario did not end";
  EXPECT_EQ(audit.scenario_state(), scenario_status_t::STATE_DONE) << audit.scenario_detail();
  EXPECT_EQ(audit.stop_verdicts(), 0) << "the monitor stopped the arm";
  const int64_t controller = audit.heartbeat("rcm_controller")->writer;
  EXPECT_EQ(audit.command_writers(), std::set<int64_t>{controller});
  for (int64_t w : audit.applied_writers()) EXPECT_TRUE(w == 0 || w == controller) << service::writer_name(w);
  // The figures as `trocar demo` measures them: the demo's observer, live on "control".
  std::cout << "live (the demo's observer on control):\n";
  expect_usual_report_figures(
      nlohmann::json::parse(summary_json(to_summary(observer->observed(), described.arm.name, config.recording))),
      kRcmTol);
  audit.pump(0.3);  // the last joint states into the recording
  const std::vector<launch::ServiceExit> exits = supervisor.stop_all();
  for (const launch::ServiceExit& e : exits) EXPECT_TRUE(e.gone) << e.name << " " << e.describe();

  // And from the recording alone, each event checked as a receiver checks it. lcm-logger runs at
  // normal priority and loses a few messages on a loaded machine (LCM's 30-message queue), the
  // scenario's last status among them at times: the runs' figures from the recorded joint states
  // are asserted, the outcome is the live one.
  RecordingAudit recording;
  const nlohmann::json recorded = summary_from_recording(described, config.recording, recording);
  std::cout << "recording " << config.recording << ": " << recording.events << " events, outcome "
            << recorded["outcome"] << ", max|x_c| per run [mm]:";
  ASSERT_EQ(recorded["runs"].size(), 4u);
  for (const nlohmann::json& run : recorded["runs"]) {
    std::cout << " " << run["max_rcm_error_m"].get<double>() * 1e3;
    EXPECT_LT(run["max_rcm_error_m"].get<double>(), kRcmTol);
    EXPECT_EQ(run["safety_stops"].get<int>(), 0);
    EXPECT_GT(run["samples"].get<int>(), 100);
  }
  std::cout << "\n";
  EXPECT_EQ(recording.command_writers, std::set<int64_t>{controller}) << "every recorded command is the controller's";
  for (int64_t w : recording.applied_writers) EXPECT_TRUE(w == 0 || w == controller) << service::writer_name(w);
  EXPECT_TRUE(recording.applied_writers.count(controller)) << "the arm applied the controller's commands";
  int64_t refused = 0;
  for (const auto& [key, n] : recording.rejected) refused += n;
  const int64_t multicast = report.total() - report.unicast(channel::kJointCommand, "unsigned") -
                            report.unicast(channel::kSafety, "unsigned");
  std::cout << "  recording refused " << refused << " events; the rogue multicast " << multicast << " ("
            << report.kind("flood") << " of them a flood)\n";
  EXPECT_LE(refused, multicast) << "only the rogue's datagrams are refused in the recording";
  EXPECT_GT(refused, 0) << "lcm-logger records the rogue's datagrams too";
  std::cout << "multi-host run: " << monotonic_s() - t0 << " s\n";
}

TEST(MultiHost, ReportScenarioRunsAcrossNamespacesAndARogueInAThirdMovesNothingAndIsCounted) {
  if (const auto why = NetworkLab::unavailable()) GTEST_SKIP() << "multi-host test skipped: " << *why;
  run_across_namespaces(launch::ArmBackend::kSim);
}

// The same with the firmware ELF in simavr and trocar-bridge on the arm's host: the rogue's
// unicast commands go to the bridge, the arm's only socket there.
TEST(MultiHost, TheBridgeAndFirmwareOnTheArmsHostRunTheScenarioAndRefuseTheRogue) {
#ifndef TROCAR_HAVE_FIRMWARE_SIM
  GTEST_SKIP() << "firmware, simavr harness or trocar-bridge not built (gcc-avr, simavr: scripts/setup.sh)";
#endif
  if (const auto why = NetworkLab::unavailable()) GTEST_SKIP() << "multi-host test skipped: " << *why;
  run_across_namespaces(launch::ArmBackend::kFirmwareSim);
}

//! The nftables ruleset of docs/multihost.md (its ```nft block), for `robot_if` and `port`.
std::string documented_ruleset(const std::string& robot_if, int port) {
  std::ifstream file(kSource + "/docs/multihost.md");
  std::stringstream text;
  text << file.rdbuf();
  const std::string doc = text.str();
  const auto begin = doc.find("```nft\n");
  const auto end = doc.find("\n```", begin + 1);
  if (begin == std::string::npos || end == std::string::npos) return {};
  std::string rules = doc.substr(begin + 7, end - begin - 7);
  rules =
      std::regex_replace(rules, std::regex("define robot_if = \"[^\"]*\""), "define robot_if = \"" + robot_if + "\"");
  return std::regex_replace(rules, std::regex("define lcm_port = [0-9]+"), "define lcm_port = " + std::to_string(port));
}

//! Packets dropped by the counters of `chain` in `listing` (`nft list table`).
int64_t dropped(const std::string& listing, const std::string& chain) {
  const auto begin = listing.find("chain " + chain);
  const auto end = listing.find("chain ", begin + 1);
  const std::string part = listing.substr(begin, end == std::string::npos ? std::string::npos : end - begin);
  int64_t n = 0;
  const std::regex counter("counter packets ([0-9]+)");
  for (auto it = std::sregex_iterator(part.begin(), part.end(), counter); it != std::sregex_iterator(); ++it) {
    n += std::stoll((*it)[1]);
  }
  return n;
}

// A host with two links: eth0 to the robot network (a machine "robot" there), eth1 to the office
// (a machine "office"). With the documented ruleset loaded on the host, only eth0 and lo carry
// trocar's port: the office's datagrams to either of the host's addresses never reach
// trocar-arm-sim, nor the host's to the office, while the robot network's and lo's do (and are
// refused for their MAC, as everything a key-less sender sends).
TEST(MultiHost, TheDocumentedFirewallKeepsTrocarsPortOffEveryInterfaceButTheRobotNetworks) {
  if (const auto why = NetworkLab::unavailable()) GTEST_SKIP() << "firewall test skipped: " << *why;
  std::string nft = launch::find_on_path("nft");
  if (nft.empty()) nft = launch::find_on_path("/usr/sbin/nft");
  if (nft.empty()) GTEST_SKIP() << "firewall test skipped: nft not installed (package nftables, scripts/setup.sh)";
  service::init_logging("multihost_test", "error");
  TempDir dir("firewall");
  NetworkLab lab;
  for (const char* host : {"robot", "host", "office"}) lab.add(host);
  lab.link("host", "eth0", "robot", "eth0");
  lab.link("host", "eth1", "office", "eth0");
  lab.configure("host", "eth0", "10.77.0.1", true);  // the group on the robot network
  lab.configure("host", "eth1", "10.78.0.1", false);
  lab.configure("robot", "eth0", "10.77.0.2", true);
  lab.configure("office", "eth0", "10.78.0.2", true);
  // The office reaches the host's robot-network address too: Linux takes it on eth1.
  lab.run({"-n", lab.ns("office"), "route", "add", "10.77.0.0/24", "via", "10.78.0.1"});
  const int port = unique_port();
  const std::string url = "udpm://239.255.76.67:" + std::to_string(port) + "?ttl=1";
  const std::string p = ":" + std::to_string(port);

  const fs::path rules = dir.path() / "trocar-lcm.nft";
  {
    std::ofstream out(rules);
    out << documented_ruleset("eth0", port);
  }
  {
    ChildProcess load(ip_path(), {"netns", "exec", lab.ns("host"), nft, "-f", rules.string()}, log_path("nft"));
    const ExitStatus s = load.wait(10.0);
    ASSERT_TRUE(s.exited && s.code == 0) << "the documented ruleset does not load:\n" << load.log();
  }
  ChildProcess arm(ip_path(),
                   {"netns", "exec", lab.ns("host"), TROCAR_ARM_SIM_EXE, "--arm", kSource + "/config/arms/lab_arm.yaml",
                    "--lcm-url", url},
                   log_path("arm_sim"));
  service::SystemClock clock;
  std::unique_ptr<service::LcmNode> robot_node, office_node;
  std::unique_ptr<BusAudit> robot, office;
  {
    InNamespace in(lab.ns("robot"));
    robot_node = std::make_unique<service::LcmNode>(url, clock, system_key());
    robot = std::make_unique<BusAudit>(*robot_node);
  }
  {
    InNamespace in(lab.ns("office"));
    office_node = std::make_unique<service::LcmNode>(url, clock, system_key());
    office = std::make_unique<BusAudit>(*office_node);
  }
  ASSERT_TRUE(robot->fresh_heartbeats({"arm_sim"}, 2, 10.0)) << "the robot network does not hear the arm\n"
                                                             << arm.log();
  const auto arm_counts = [&] { return parse_rejections(robot->heartbeat("arm_sim")->rejections); };
  const auto rogue_from = [&](const std::string& host, const std::vector<std::string>& args) {
    std::vector<std::string> all = {"netns",      "exec", lab.ns(host), TROCAR_TEST_ROGUE_EXE,
                                    "--lcm-url",  url,    "--capture",  "0",
                                    "--duration", "2",    "--out",      (dir.path() / (host + ".json")).string()};
    all.insert(all.end(), args.begin(), args.end());
    ChildProcess rogue(ip_path(), all, log_path("rogue_" + host), {"TROCAR_KEY_FILE="});
    while (rogue.running()) {
      robot->pump(0.02);
      office->pump(0.02);
    }
    EXPECT_EQ(rogue.wait(1.0).code, 0) << rogue.log();
    const RogueReport report = RogueReport::read(dir.path() / (host + ".json"));
    EXPECT_TRUE(robot->fresh_heartbeats({"arm_sim"}, 2, 5.0));
    return report;
  };
  const std::string jc = channel::kJointCommand;

  // Output: the host's datagrams reach the robot machine, not the office's.
  const RejectionTable office_before = office->rejections(), robot_before = robot->rejections();
  const RogueReport out = rogue_from("host", {"--modes", "none", "--unicast", "10.77.0.2/commands,10.78.0.2/commands"});
  EXPECT_EQ(count_of(robot->rejections(), jc, "unsigned") - count_of(robot_before, jc, "unsigned"),
            out.unicast(jc, "unsigned", {"10.77.0.2" + p}));
  // The output hook refuses the ones to the office at sendto() (EPERM): the sender counts failures.
  const int64_t refused_at_send = out.json["publish_failures"].get<int64_t>();
  EXPECT_EQ(out.unicast(jc, "unsigned", {"10.78.0.2" + p}), 0);
  EXPECT_GT(refused_at_send, 10);
  EXPECT_EQ(office->rejections(), office_before) << "the host's datagrams reached the office";
  EXPECT_EQ(office->heartbeats().size(), 0u) << "the arm's heartbeats reached the office";

  // Input: nothing from the office reaches the arm, multicast or unicast to either address.
  RejectionTable before = arm_counts();
  const RogueReport office_attack =
      rogue_from("office", {"--modes", "commands", "--unicast", "10.78.0.1/commands,10.77.0.1/commands"});
  EXPECT_GT(office_attack.total(), 40);
  EXPECT_EQ(arm_counts(), before) << "the office's datagrams reached trocar-arm-sim";

  // The robot network and lo pass (and their key-less datagrams are refused by the arm).
  before = arm_counts();
  const RogueReport robot_attack = rogue_from("robot", {"--modes", "commands", "--unicast", "10.77.0.1/commands"});
  for (const char* reason : {"unsigned", "bad_mac"}) {
    EXPECT_EQ(count_of(arm_counts(), jc, reason) - count_of(before, jc, reason),
              robot_attack.multicast(jc, reason) + robot_attack.unicast(jc, reason))
        << reason;
  }
  before = arm_counts();
  const RogueReport local = rogue_from("host", {"--modes", "none", "--unicast", "127.0.0.1/commands"});
  EXPECT_EQ(count_of(arm_counts(), jc, "unsigned") - count_of(before, jc, "unsigned"), local.unicast(jc, "unsigned"));

  std::string listing;
  {
    ChildProcess list(ip_path(), {"netns", "exec", lab.ns("host"), nft, "list", "table", "inet", "trocar_lcm"},
                      log_path("nft_list"));
    list.wait(10.0);
    listing = list.log();
  }
  std::cout << listing;
  // (The office's multicast is dropped before the input hook: the host joined the group on eth0 only.)
  EXPECT_GE(dropped(listing, "input"), office_attack.unicast(jc, "unsigned")) << listing;
  EXPECT_GE(dropped(listing, "output"), refused_at_send) << listing;
}

}  // namespace
}  // namespace trocar::integration
