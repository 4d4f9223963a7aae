// The `trocar` system subcommands end to end: `up --no-planner` on a unique port and run dir,
// `status`, `safety stop` / `safety clear`, `teleop` with keys piped in, `down`; `up` refusing a
// bus where another system runs; `status --run-dir` on the bus recorded there; `up
// --arm-backend firmware-sim`; and `safety stop|clear` against stand-in participants of the stop
// latch (a monitor that drops a request, a controller that never latches or never releases).
// Timeouts are generous and nothing asserts how long anything took (shared, noisy machine).
#include <gtest/gtest.h>
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/launch/supervisor.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/tool_motion_t.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;
using launch::ServiceRecord;
using launch::Supervisor;

constexpr double kCommandTimeout = 60.0;  // [s] for any one `trocar` invocation
constexpr int32_t kMonitorPid = 5000;     // pids the stand-ins announce in their heartbeats
constexpr int32_t kControllerPid = 5001;

//! Stand-in participants of the stop latch on one URL: a distance monitor (safety_t at 10 Hz)
//! and, when `controller`, an rcm_controller (rcm_status_t at 20 Hz), both with heartbeats, all
//! signed with the system key by one writer.
struct FakeLatch {
  // The monitor:
  int stops_to_drop = 0;  //!< REQUEST_STOPs it ignores before latching on the next
  bool monitor_latched = false;
  bool accepts_clear = true;  //!< false: a clear is refused (the cause persists)
  // The controller:
  bool controller = true;
  bool controller_latches = true;   //!< latches on an operator's REQUEST_STOP
  bool controller_releases = true;  //!< releases on a monitor verdict naming a clear it saw
  bool controller_latched = false;

  int64_t stops = 0, clears = 0;  // requests received [count]
  int64_t misdirected_clears = 0;  // clears that did not name this monitor and its latch [count]
  int64_t clear_writer = 0, clear_seq = -1, controller_clear_seq = -1;
  int64_t latch_id = 0;  // latches the monitor set [count]

  explicit FakeLatch(const std::string& url) : lcm_(url) {
    lcm_.subscribe("TROCAR_SAFETY_COMMAND", &FakeLatch::on_command, this);
  }
  void on_command(const lcm::ReceiveBuffer*, const std::string&, const safety_command_t* msg) {
    if (msg->request == safety_command_t::REQUEST_STOP) {
      ++stops;
      if (stops > stops_to_drop && !monitor_latched) {
        monitor_latched = true;
        ++latch_id;
      }
      if (controller_latches) controller_latched = true;
    } else {
      ++clears;
      if (msg->target_writer != writer_.id() || msg->target_latch != latch_id) ++misdirected_clears;
      controller_clear_seq = msg->seq;  // the controller remembers the clear it received
      if (accepts_clear) {
        monitor_latched = false;
        clear_writer = msg->auth.writer;
        clear_seq = msg->seq;
      }
    }
  }
  //! Runs the participants until `child` ends.
  void serve(ChildProcess& child) {
    double next_safety = 0.0, next_status = 0.0, next_heartbeat = 0.0;
    while (child.running()) {
      lcm_.handleTimeout(5);
      const double now = monotonic_s();
      if (now >= next_heartbeat) {
        heartbeat("distance_monitor", kMonitorPid);
        if (controller) heartbeat("rcm_controller", kControllerPid);
        next_heartbeat = now + 0.5;
      }
      if (now >= next_safety) {
        safety_t s{};
        s.utime = wall_utime();
        s.seq = seq_++;
        s.state = monitor_latched ? safety_t::STATE_STOP : safety_t::STATE_OK;
        s.latched = monitor_latched;
        s.cause = monitor_latched ? safety_t::CAUSE_OPERATOR : safety_t::CAUSE_NONE;
        s.reason = monitor_latched ? "operator stop" : "";
        s.source = "distance_monitor";
        s.clear_writer = clear_writer;
        s.clear_seq = clear_seq;
        s.latch_id = latch_id;
        writer_.publish("TROCAR_SAFETY", s);
        // A follower releases on a verdict naming the clear it saw itself.
        if (controller_releases && !monitor_latched && clear_seq >= 0 && clear_seq == controller_clear_seq) {
          controller_latched = false;
        }
        next_safety = now + 0.1;
      }
      if (controller && now >= next_status) {
        rcm_status_t r{};
        r.utime = wall_utime();
        r.seq = seq_++;
        r.mode = rcm_status_t::MODE_HOLD;
        r.safety_state = monitor_latched ? safety_t::STATE_STOP : safety_t::STATE_OK;
        r.stop_latched = controller_latched;
        r.stop_cause = controller_latched ? safety_t::CAUSE_OPERATOR : safety_t::CAUSE_NONE;
        r.stop_reason = controller_latched ? "operator stop" : "";
        writer_.publish("TROCAR_RCM_STATUS", r);
        next_status = now + 0.05;
      }
    }
  }

 private:
  void heartbeat(const char* service, int32_t pid) {
    heartbeat_t hb{};
    hb.utime = wall_utime();
    hb.seq = seq_++;
    hb.service = service;
    hb.pid = pid;
    hb.state = "running";
    hb.period = 0.5;
    writer_.publish("TROCAR_HEARTBEAT", hb);
  }

  lcm::LCM lcm_;
  TestWriter writer_{lcm_};
  int64_t seq_ = 0;
};

class SystemCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    run_dir_ = (base_.path() / "run").string();
    url_ = udpm_url(unique_port());
  }
  void TearDown() override {
    // Whatever failed above, leave no service behind.
    try {
      Supervisor::stop_run_dir(run_dir_, 2.0);
    } catch (...) {
    }
    if (HasFailure()) std::cerr << "service logs in " << run_dir_ << "/logs\n";
  }
  //! Runs `trocar args...` to its end; output in <base>/<label>.log.
  ExitStatus trocar(const std::string& label, const std::vector<std::string>& args, std::string& output,
                    const std::vector<std::string>& env = {}) {
    ChildProcess child(TROCAR_EXE, args, (base_.path() / (label + ".log")).string(), env);
    const ExitStatus status = child.wait(kCommandTimeout);
    output = child.log();
    return status;
  }
  //! Runs `trocar safety args... --lcm-url URL` against the stand-ins in `fake`.
  ExitStatus safety(FakeLatch& fake, const std::string& label, std::vector<std::string> args, std::string& output) {
    args.insert(args.begin(), "safety");
    args.insert(args.end(), {"--lcm-url", url_});
    ChildProcess child(TROCAR_EXE, args, (base_.path() / (label + ".log")).string());
    fake.serve(child);
    const ExitStatus status = child.wait(kCommandTimeout);
    output = child.log();
    return status;
  }

  TempDir base_{"system-cli"};
  std::string run_dir_;
  std::string url_;
};

TEST_F(SystemCliTest, UpStatusSafetyTeleopDown) {
  std::string out;
  ExitStatus s = trocar("up", {"up", "--no-planner", "--lcm-url", url_, "--run-dir", run_dir_}, out);
  ASSERT_TRUE(s.exited) << out;
  ASSERT_EQ(s.code, 0) << out;
  EXPECT_NE(out.find("all services running"), std::string::npos) << out;
  const std::vector<ServiceRecord> records = Supervisor::read_run_dir(run_dir_);
  ASSERT_EQ(records.size(), 3U) << out;
  for (const ServiceRecord& r : records) {
    EXPECT_TRUE(Supervisor::record_alive(r)) << r.name << " should outlive `trocar up`";
    EXPECT_NE(out.find(r.name), std::string::npos) << out;
    EXPECT_NE(out.find("pid " + std::to_string(r.pid)), std::string::npos) << out;
  }

  s = trocar("up-again", {"up", "--no-planner", "--lcm-url", url_, "--run-dir", run_dir_}, out);
  EXPECT_TRUE(s.exited && s.code == 2) << out;
  EXPECT_NE(out.find("has running services"), std::string::npos) << out;

  s = trocar("status", {"status", "--lcm-url", url_, "--run-dir", run_dir_, "--listen", "3"}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  for (const char* name : {"arm_sim", "distance_monitor", "rcm_controller"}) {
    EXPECT_NE(out.find(name), std::string::npos) << out;
  }
  EXPECT_NE(out.find("all expected services alive"), std::string::npos) << out;
  EXPECT_NE(out.find("controller  mode HOLD"), std::string::npos) << out;

  s = trocar("safety-stop", {"safety", "stop", "--lcm-url", url_, "--run-dir", run_dir_, "--reason", "system_cli_test"}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  EXPECT_NE(out.find("stop latched"), std::string::npos) << out;
  EXPECT_NE(out.find("system_cli_test"), std::string::npos) << out;
  EXPECT_NE(out.find("rcm_controller (pid " + std::to_string(records[2].pid) + "): stop latched"), std::string::npos)
      << "the controller shows its own latch\n"
      << out;

  s = trocar("safety-clear", {"safety", "clear", "--lcm-url", url_, "--run-dir", run_dir_, "--who", "system_cli_test"}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  EXPECT_NE(out.find("cleared"), std::string::npos) << out;
  EXPECT_NE(out.find("distance_monitor (pid " + std::to_string(records[1].pid) + ") accepted the clear"),
            std::string::npos)
      << out;

  {
    // Listen to the tool motion channel while teleop gets keys through a pipe.
    service::SystemClock clock;
    service::LcmNode node(url_, clock, run_key(run_dir_));  // the run's session: teleop signs with it
    std::vector<tool_motion_t> motions;
    node.subscribe<tool_motion_t>("TROCAR_TOOL_MOTION", [&](const tool_motion_t& msg, const service::MessageInfo&) {
      motions.push_back(msg);
      return service::Verdict::accept();
    });
    const std::string command = "(echo w; sleep 1; echo i; sleep 1; echo q) | '" + std::string(TROCAR_EXE) +
                                "' teleop --lcm-url '" + url_ + "' --run-dir '" + run_dir_ + "'";
    ChildProcess teleop("/bin/sh", {"-c", command}, (base_.path() / "teleop.log").string());
    const double end = monotonic_s() + kCommandTimeout;
    while (teleop.running() && monotonic_s() < end) node.handle_timeout(50);
    for (int i = 0; i < 20; ++i) node.handle_timeout(20);  // what is still in flight
    const ExitStatus t = teleop.wait(5.0);
    EXPECT_TRUE(t.exited && t.code == 0) << teleop.log();
    bool inserting = false;
    bool rotating = false;
    for (const tool_motion_t& m : motions) {
      inserting = inserting || m.insertion_speed == 0.005;
      rotating = rotating || m.angular_velocity[0] == 0.1;
    }
    EXPECT_TRUE(inserting) << motions.size() << " tool_motion_t received\n" << teleop.log();
    EXPECT_TRUE(rotating) << teleop.log();
    ASSERT_FALSE(motions.empty());
    EXPECT_EQ(motions.back().insertion_speed, 0.0) << "teleop leaves with v_u = 0";
    EXPECT_EQ(motions.back().angular_velocity[0], 0.0);
    for (std::size_t i = 1; i < motions.size(); ++i) EXPECT_GT(motions[i].seq, motions[i - 1].seq);
  }

  s = trocar("down", {"down", "--run-dir", run_dir_}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  for (const ServiceRecord& r : records) {
    EXPECT_FALSE(Supervisor::record_alive(r)) << r.name << " (pid " << r.pid << ") survived `trocar down`";
    EXPECT_NE(out.find(r.name), std::string::npos) << out;
  }
  EXPECT_FALSE(fs::exists(fs::path(run_dir_) / "services.json"));

  s = trocar("status-after", {"status", "--lcm-url", url_, "--run-dir", run_dir_, "--listen", "1"}, out);
  EXPECT_TRUE(s.exited && s.code == 1) << out;
}

TEST_F(SystemCliTest, UpNamesAServiceThatDiesAtStartUpAndStopsTheOthers) {
  // Stand-ins beside a fake `--bin-dir`: the arm sim fails at once, the others would run forever.
  const fs::path bin = base_.path() / "bin";
  fs::create_directories(bin);
  auto script = [&](const char* name, const std::string& body) {
    std::ofstream(bin / name) << "#!/bin/sh\n" << body << "\n";
    fs::permissions(bin / name, fs::perms::owner_all);
  };
  script("trocar-arm-sim", "echo 'trocar-arm-sim: --initial-rad: joint 2 outside its limits'; exit 2");
  script("trocar-distance-monitor", "exec sleep 60");
  script("trocar-rcm-controller", "exec sleep 60");
  std::string out;
  const ExitStatus s = trocar(
      "up-dies", {"up", "--no-planner", "--lcm-url", url_, "--run-dir", run_dir_, "--bin-dir", bin.string()}, out);
  EXPECT_TRUE(s.exited && s.code == 1) << out;
  EXPECT_NE(out.find("service arm_sim"), std::string::npos) << out;
  EXPECT_NE(out.find("exited with code 2"), std::string::npos) << out;
  EXPECT_NE(out.find("joint 2 outside its limits"), std::string::npos) << "the tail of its log\n" << out;
  EXPECT_NE(out.find("stopping what was started"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(fs::path(run_dir_) / "services.json")) << "everything it started was stopped";
}

TEST_F(SystemCliTest, UpRefusesToStartWhenAnotherSystemsHeartbeatsAreOnItsUrlAndNamesThem) {
  FakeLatch other(url_);  // "another system": a monitor and a controller already on the URL
  ChildProcess up(TROCAR_EXE, {"up", "--no-planner", "--lcm-url", url_, "--run-dir", run_dir_},
                  (base_.path() / "up-beside.log").string());
  other.serve(up);
  const ExitStatus s = up.wait(kCommandTimeout);
  const std::string out = up.log();
  EXPECT_TRUE(s.exited && s.code == 2) << out;
  EXPECT_NE(out.find("another trocar system is on " + url_), std::string::npos) << out;
  EXPECT_NE(out.find("distance_monitor (pid 5000)"), std::string::npos) << out;
  EXPECT_NE(out.find("rcm_controller (pid 5001)"), std::string::npos) << out;
  EXPECT_TRUE(Supervisor::read_run_dir(run_dir_).empty()) << "nothing was started";
}

TEST_F(SystemCliTest, StatusOfARunDirListensOnTheBusItsSystemWasStartedOn) {
  std::string out;
  ExitStatus s = trocar(
      "up-prefixed", {"up", "--no-planner", "--lcm-url", url_, "--channel-prefix", "CLI_", "--run-dir", run_dir_}, out);
  ASSERT_TRUE(s.exited && s.code == 0) << out;
  // Neither the URL nor the prefix on the command line; $LCM_DEFAULT_URL names another bus.
  const std::string elsewhere = "LCM_DEFAULT_URL=" + udpm_url(unique_port());
  s = trocar("status-run-dir", {"status", "--run-dir", run_dir_, "--listen", "3"}, out, {elsewhere});
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  EXPECT_NE(out.find("on " + url_ + " (channel prefix CLI_)"), std::string::npos) << out;
  EXPECT_NE(out.find("all expected services alive"), std::string::npos) << out;
  EXPECT_NE(out.find("controller  mode HOLD"), std::string::npos) << out;
  s = trocar("down-prefixed", {"down", "--run-dir", run_dir_}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
}

TEST_F(SystemCliTest, UpStartsTheFirmwareBackendThroughTheBridge) {
#ifndef TROCAR_HAVE_FIRMWARE_SIM
  GTEST_SKIP() << "firmware, simavr harness or trocar-bridge not built (gcc-avr, simavr: scripts/setup.sh)";
#endif
  std::string out;
  ExitStatus s =
      trocar("up-firmware",
             {"up", "--no-planner", "--arm-backend", "firmware-sim", "--lcm-url", url_, "--run-dir", run_dir_}, out);
  ASSERT_TRUE(s.exited && s.code == 0) << out;
  std::vector<std::string> names;
  for (const ServiceRecord& r : Supervisor::read_run_dir(run_dir_)) names.push_back(r.name);
  EXPECT_EQ(names, (std::vector<std::string>{"firmware_sim", "bridge", "distance_monitor", "rcm_controller"}));
  s = trocar("status-firmware", {"status", "--run-dir", run_dir_, "--listen", "3"}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  EXPECT_NE(out.find("bridge      armed, link connected"), std::string::npos) << out;
  s = trocar("down-firmware", {"down", "--run-dir", run_dir_}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
}

TEST_F(SystemCliTest, SafetyStopRepeatsTheRequestUntilTheMonitorShowsTheStopLatched) {
  FakeLatch fake(url_);
  fake.stops_to_drop = 2;  // two requests lost (or ignored): only the third one latches
  std::string out;
  const ExitStatus s = safety(fake, "stop-repeated", {"stop", "--reason", "lost requests"}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  EXPECT_GE(fake.stops, 3) << out;
  EXPECT_NE(out.find("stop latched"), std::string::npos) << out;
  EXPECT_NE(out.find("rcm_controller (pid 5001): stop latched"), std::string::npos) << out;
}

TEST_F(SystemCliTest, SafetyStopNamesTheControllerThatDoesNotShowItsStopLatched) {
  FakeLatch fake(url_);
  fake.controller_latches = false;
  std::string out;
  const ExitStatus s = safety(fake, "stop-unlatched", {"stop", "--timeout", "1.5"}, out);
  EXPECT_TRUE(s.exited && s.code == 1) << out;
  EXPECT_NE(out.find("stop NOT latched"), std::string::npos) << out;
  EXPECT_NE(out.find("by: rcm_controller (pid 5001) (its TROCAR_RCM_STATUS says not latched)"), std::string::npos)
      << out;
  EXPECT_GT(fake.stops, 2) << "repeated while the controller did not latch";
}

TEST_F(SystemCliTest, SafetyClearReportsWhetherTheMonitorAcceptedItAndTheControllerReleased) {
  struct Case {
    const char* label;
    bool accepts_clear;        // the monitor's answer
    bool controller_releases;  // the controller's
    std::vector<std::string> args;
    int code;
    std::vector<std::string> output;  // each in `trocar safety`'s output
  };
  const std::vector<Case> cases = {
      {"clear-accepted",
       true,
       true,
       {"clear"},
       0,
       {"cleared (was STOP (latched), cause operator", "distance_monitor (pid 5000) accepted the clear",
        "rcm_controller (pid 5001): released its stop"}},
      {"clear-refused",
       false,
       true,
       {"clear", "--timeout", "1.5"},
       1,
       {"clear refused by distance_monitor (pid 5000)"}},
      {"clear-not-released",
       true,
       false,
       {"clear", "--timeout", "1.5"},
       1,
       {"distance_monitor (pid 5000) accepted the clear",
        "rcm_controller (pid 5001): STILL LATCHED, stop latched, cause operator"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.label);
    FakeLatch fake(url_);
    fake.monitor_latched = fake.controller_latched = true;
    fake.latch_id = 3;
    fake.accepts_clear = c.accepts_clear;
    fake.controller_releases = c.controller_releases;
    std::string out;
    const ExitStatus s = safety(fake, c.label, c.args, out);
    EXPECT_TRUE(s.exited && s.code == c.code) << out;
    for (const std::string& text : c.output) EXPECT_NE(out.find(text), std::string::npos) << out;
    EXPECT_EQ(fake.clears, 1) << "a clear is one deliberate request, never repeated";
    EXPECT_EQ(fake.misdirected_clears, 0) << "the clear names the monitor's writer and latch it saw";
  }
}

}  // namespace
}  // namespace trocar::integration
