// The `trocar` system subcommands end to end: `up --no-planner` on a unique port and run dir,
// `status`, `safety stop` / `safety clear`, `teleop` with keys piped in, `down`. Timeouts are
// generous and nothing asserts how long anything took (shared, noisy machine).
#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "process.hpp"
#include "supervisor.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/tool_motion_t.hpp"

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;

constexpr double kCommandTimeout = 60.0;  // [s] for any one `trocar` invocation

class SystemCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char pattern[] = "/tmp/trocar-system-cli-XXXXXX";
    ASSERT_NE(mkdtemp(pattern), nullptr);
    base_ = pattern;
    run_dir_ = (base_ / "run").string();
    url_ = udpm_url(unique_port());
  }
  void TearDown() override {
    // Whatever failed above, leave no service behind.
    try {
      Supervisor::stop_run_dir(run_dir_, 2.0);
    } catch (...) {
    }
    if (!HasFailure()) {
      std::error_code ec;
      fs::remove_all(base_, ec);
    } else {
      std::cerr << "kept " << base_ << " (service logs in run/logs)\n";
    }
  }
  //! Runs `trocar args...` to its end; output in <base>/<label>.log.
  ExitStatus trocar(const std::string& label, const std::vector<std::string>& args, std::string& output) {
    ChildProcess child(TROCAR_EXE, args, (base_ / (label + ".log")).string());
    const ExitStatus status = child.wait(kCommandTimeout);
    output = child.log();
    return status;
  }

  fs::path base_;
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

  s = trocar("safety-stop", {"safety", "stop", "--lcm-url", url_, "--reason", "system_cli_test"}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  EXPECT_NE(out.find("stop latched"), std::string::npos) << out;
  EXPECT_NE(out.find("system_cli_test"), std::string::npos) << out;

  s = trocar("safety-clear", {"safety", "clear", "--lcm-url", url_, "--who", "system_cli_test"}, out);
  EXPECT_TRUE(s.exited && s.code == 0) << out;
  EXPECT_NE(out.find("cleared"), std::string::npos) << out;

  {
    // Listen to the tool motion channel while teleop gets keys through a pipe.
    service::SystemClock clock;
    service::LcmNode node(url_, clock);
    std::vector<tool_motion_t> motions;
    node.subscribe<tool_motion_t>("TROCAR_TOOL_MOTION", [&](const tool_motion_t& msg, const service::MessageInfo&) {
      motions.push_back(msg);
      return service::Verdict::accept();
    });
    const std::string command = "(echo w; sleep 1; echo i; sleep 1; echo q) | '" + std::string(TROCAR_EXE) +
                                "' teleop --lcm-url '" + url_ + "'";
    ChildProcess teleop("/bin/sh", {"-c", command}, (base_ / "teleop.log").string());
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
  const fs::path bin = base_ / "bin";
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

}  // namespace
}  // namespace trocar::integration
