// Supervisor: start, liveness, start-up failure reports, stop order and escalation, run-dir round
// trip, orphan-free destruction. Children are /bin/sleep and /bin/sh scripts; every wait has a
// generous timeout and nothing asserts how long anything took.
#include "trocar/launch/supervisor.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>

#include "launch_test_support.hpp"
#include "trocar/error.hpp"

namespace trocar::launch::test {
namespace {

namespace fs = std::filesystem;

class SupervisorTest : public TempDirTest {
 protected:
  SupervisorTest() : TempDirTest("trocar-supervisor-test") {}
  void SetUp() override {
    TempDirTest::SetUp();
    run_dir_ = (base_ / "run").string();
  }
  //! A shell script that prints "ready" once its TERM trap is installed.
  static ServiceSpec script(const std::string& name, const std::string& body) {
    return spec(name, "/bin/sh", {"-c", body});
  }
  bool log_says(const Supervisor& s, const std::string& name, const std::string& text) {
    for (const ServiceRecord& r : s.services()) {
      if (r.name == name) return read_file(r.log_path).find(text) != std::string::npos;
    }
    return false;
  }

  std::string run_dir_;
};

TEST_F(SupervisorTest, StartedProcessIsAliveRecordedAndStoppedBySigterm) {
  Supervisor supervisor(run_dir_);
  const pid_t pid = supervisor.start(spec("sleeper", "/bin/sleep", {"60"}));
  ASSERT_GT(pid, 0);
  EXPECT_TRUE(supervisor.alive("sleeper"));
  EXPECT_EQ(getpgid(pid), pid) << "the service leads its own process group (setsid)";
  EXPECT_EQ(getsid(pid), pid);

  const std::vector<ServiceRecord> records = Supervisor::read_run_dir(run_dir_);
  ASSERT_EQ(records.size(), 1U);
  EXPECT_EQ(records[0].name, "sleeper");
  EXPECT_EQ(records[0].pid, pid);
  EXPECT_EQ(records[0].executable, "/bin/sleep");
  EXPECT_EQ(records[0].args, std::vector<std::string>{"60"});
  EXPECT_EQ(records[0].log_path, (fs::path(run_dir_) / "logs" / "sleeper.log").string());
  EXPECT_GT(records[0].start_utime, 0);
  EXPECT_FALSE(records[0].start_time.empty());
  EXPECT_TRUE(Supervisor::record_alive(records[0]));

  const std::vector<ServiceExit> exits = supervisor.stop_all(kWaitTimeout);
  ASSERT_EQ(exits.size(), 1U);
  EXPECT_TRUE(exits[0].was_running);
  EXPECT_FALSE(exits[0].exited);
  EXPECT_EQ(exits[0].signal, SIGTERM);
  EXPECT_FALSE(exits[0].killed);
  EXPECT_NE(exits[0].describe().find("killed by SIGTERM"), std::string::npos) << exits[0].describe();
  EXPECT_FALSE(Supervisor::record_alive(records[0]));
  EXPECT_FALSE(fs::exists(fs::path(run_dir_) / "services.json"));
  EXPECT_TRUE(supervisor.services().empty());
}

TEST_F(SupervisorTest, OutputGoesToTheLogAndStdinIsEmpty) {
  Supervisor supervisor(run_dir_);
  supervisor.start(script("talker", "echo out; echo err >&2; read line || echo stdin-eof; sleep 60"));
  ASSERT_TRUE(wait_until([&] { return log_says(supervisor, "talker", "stdin-eof"); }));
  const std::string log = read_file(supervisor.services()[0].log_path);
  EXPECT_NE(log.find("out"), std::string::npos);
  EXPECT_NE(log.find("err"), std::string::npos);
}

TEST_F(SupervisorTest, ProcessIgnoringSigtermIsKilledAfterTheTimeout) {
  Supervisor supervisor(run_dir_);
  supervisor.start(script("stubborn", "trap '' TERM; echo ready; while :; do sleep 0.05; done"));
  ASSERT_TRUE(wait_until([&] { return log_says(supervisor, "stubborn", "ready"); }));
  const std::vector<ServiceExit> exits = supervisor.stop_all(0.3);
  ASSERT_EQ(exits.size(), 1U);
  EXPECT_TRUE(exits[0].killed);
  EXPECT_EQ(exits[0].signal, SIGKILL);
  EXPECT_NE(exits[0].describe().find("killed by SIGKILL after the timeout"), std::string::npos) << exits[0].describe();
}

TEST_F(SupervisorTest, StopAllStopsInReverseStartOrder) {
  const std::string order = (base_ / "order").string();
  Supervisor supervisor(run_dir_);
  for (const char* name : {"first", "second", "third"}) {
    supervisor.start(script(name, std::string("trap 'echo ") + name + " >> " + order +
                                      "; exit 0' TERM; echo ready; while :; do sleep 0.05; done"));
  }
  for (const char* name : {"first", "second", "third"}) {
    ASSERT_TRUE(wait_until([&] { return log_says(supervisor, name, "ready"); })) << name;
  }
  const std::vector<ServiceExit> exits = supervisor.stop_all(kWaitTimeout);
  ASSERT_EQ(exits.size(), 3U);
  EXPECT_EQ(exits[0].name, "third");
  EXPECT_EQ(exits[2].name, "first");
  for (const ServiceExit& e : exits) {
    EXPECT_TRUE(e.exited) << e.name << ": " << e.describe();
    EXPECT_EQ(e.code, 0) << e.name;
  }
  EXPECT_EQ(read_file(order), "third\nsecond\nfirst\n");
}

TEST_F(SupervisorTest, ProcessDyingAtStartUpIsReportedWithTheTailOfItsLog) {
  Supervisor supervisor(run_dir_);
  supervisor.start(spec("good", "/bin/sleep", {"60"}));
  supervisor.start(script("broken", "echo 'trocar-x: joint 3 limit min 2.1 > max 1.9'; exit 2"));
  ASSERT_TRUE(wait_until([&] { return !supervisor.alive("broken"); }));
  const std::string what = thrown_message<Error>([&] { supervisor.check_running(); }, "check_running did not throw");
  EXPECT_NE(what.find("service broken"), std::string::npos) << what;
  EXPECT_NE(what.find("exited with code 2"), std::string::npos) << what;
  EXPECT_NE(what.find("joint 3 limit min 2.1 > max 1.9"), std::string::npos) << what;
  EXPECT_NE(what.find("broken.log"), std::string::npos) << what;
  const auto status = supervisor.exit_status("broken");
  ASSERT_TRUE(status.has_value());
  EXPECT_TRUE(status->exited);
  EXPECT_EQ(status->code, 2);
  EXPECT_FALSE(supervisor.exit_status("good").has_value());

  const std::vector<ServiceExit> exits = supervisor.stop_all(kWaitTimeout);
  ASSERT_EQ(exits.size(), 2U);
  EXPECT_EQ(exits[0].name, "broken");
  EXPECT_FALSE(exits[0].was_running);
  EXPECT_NE(exits[0].describe().find("had already ended: exited with code 2"), std::string::npos)
      << exits[0].describe();
  EXPECT_TRUE(exits[1].was_running);
}

TEST_F(SupervisorTest, MissingExecutablesAndBadNamesAreRefusedByName) {
  Supervisor supervisor(run_dir_);
  const auto start_ghost = [&](const char* executable) { supervisor.start(spec("ghost", executable, {})); };
  std::string what = thrown_message<Error>([&] { start_ghost("/nonexistent/trocar-ghost"); }, "start did not throw");
  EXPECT_NE(what.find("/nonexistent/trocar-ghost"), std::string::npos) << what;
  what = thrown_message<Error>([&] { start_ghost("trocar-no-such-executable"); }, "start did not throw");
  EXPECT_NE(what.find("trocar-no-such-executable' for service ghost not found on $PATH"), std::string::npos) << what;
  EXPECT_THROW(supervisor.start(spec("bad name", "/bin/sleep", {"1"})), Error);
  EXPECT_THROW(supervisor.start(spec("", "/bin/sleep", {"1"})), Error);
  supervisor.start(spec("once", "sleep", {"60"}));  // a bare name is looked up on $PATH
  EXPECT_THROW(supervisor.start(spec("once", "/bin/sleep", {"60"})), Error);
  EXPECT_THROW(supervisor.alive("never-started"), Error);
  EXPECT_EQ(supervisor.services().size(), 1U);
}

TEST_F(SupervisorTest, DestructorLeavesNoOrphans) {
  pid_t pid = -1;
  {
    Supervisor supervisor(run_dir_);
    pid = supervisor.start(spec("sleeper", "/bin/sleep", {"60"}));
    ASSERT_EQ(kill(pid, 0), 0);
  }
  EXPECT_EQ(kill(pid, 0), -1) << "the destructor stopped and reaped the child";
  EXPECT_EQ(errno, ESRCH);
}

TEST_F(SupervisorTest, DetachedServicesSurviveAndBlockTheRunDirUntilStoppedFromOutside) {
  pid_t pid = -1;
  {
    Supervisor supervisor(run_dir_);
    pid = supervisor.start(spec("sleeper", "/bin/sleep", {"60"}));
    EXPECT_THROW(Supervisor second(run_dir_), Error) << "the run dir is locked while a supervisor uses it";
    supervisor.detach();
  }
  ASSERT_EQ(kill(pid, 0), 0) << "a detached service outlives its supervisor";
  const std::string what =
      thrown_message<Error>([&] { Supervisor again(run_dir_); }, "a run dir with live services was accepted");
  EXPECT_NE(what.find("has running services: sleeper (pid " + std::to_string(pid)), std::string::npos) << what;
  const std::vector<ServiceExit> exits = Supervisor::stop_run_dir(run_dir_, kWaitTimeout);
  ASSERT_EQ(exits.size(), 1U);
  EXPECT_TRUE(exits[0].gone);
  EXPECT_TRUE(exits[0].was_running);
  EXPECT_FALSE(exits[0].status_known);
  EXPECT_NE(exits[0].describe().find("stopped after SIGTERM"), std::string::npos) << exits[0].describe();
  EXPECT_FALSE(fs::exists(fs::path(run_dir_) / "services.json"));
  int wstatus = 0;
  EXPECT_EQ(waitpid(pid, &wstatus, 0), pid);  // it was this test's child: reap the zombie
  EXPECT_TRUE(WIFSIGNALED(wstatus));
  Supervisor fresh(run_dir_);  // usable again
  EXPECT_TRUE(fresh.services().empty());
}

TEST_F(SupervisorTest, RunDirRoundTripAndCorruptFiles) {
  EXPECT_TRUE(Supervisor::read_run_dir(run_dir_).empty()) << "no services.json: nothing recorded";
  {
    Supervisor supervisor(run_dir_);
    supervisor.start(spec("a", "/bin/sleep", {"60"}));
    supervisor.start(spec("b", "/bin/sh", {"-c", "sleep 60"}));
    const std::vector<ServiceRecord> live = supervisor.services();
    const std::vector<ServiceRecord> read = Supervisor::read_run_dir(run_dir_);
    ASSERT_EQ(read.size(), 2U);
    for (std::size_t i = 0; i < read.size(); ++i) {
      EXPECT_EQ(read[i].name, live[i].name);
      EXPECT_EQ(read[i].pid, live[i].pid);
      EXPECT_EQ(read[i].executable, live[i].executable);
      EXPECT_EQ(read[i].args, live[i].args);
      EXPECT_EQ(read[i].start_utime, live[i].start_utime);
      EXPECT_EQ(read[i].log_path, live[i].log_path);
      EXPECT_EQ(read[i].proc_start_ticks, live[i].proc_start_ticks);
    }
    ServiceRecord reused = read[0];
    reused.proc_start_ticks += 1;  // same pid, another start time: a reused pid is not ours
    EXPECT_FALSE(Supervisor::record_alive(reused));
  }
  std::ofstream(fs::path(run_dir_) / "services.json") << "{ not json";
  const std::string what =
      thrown_message<Error>([&] { Supervisor::read_run_dir(run_dir_); }, "a corrupt services.json was accepted");
  EXPECT_NE(what.find("services.json is not a valid services file"), std::string::npos) << what;
}

TEST_F(SupervisorTest, RecordsTheBusItsServicesWereStartedOnForOtherTrocarProcesses) {
  EXPECT_FALSE(Supervisor::read_run_bus(run_dir_).has_value()) << "no services.json: no bus";
  Supervisor supervisor(run_dir_);
  supervisor.set_bus({"udpm://239.255.76.67:23999?ttl=0", "ARM2_", "00112233445566778899aabbccddeeff"});
  supervisor.start(spec("sleeper", "/bin/sleep", {"60"}));
  const std::optional<RunBus> bus = Supervisor::read_run_bus(run_dir_);
  ASSERT_TRUE(bus.has_value());
  EXPECT_EQ(bus->lcm_url, "udpm://239.255.76.67:23999?ttl=0");
  EXPECT_EQ(bus->channel_prefix, "ARM2_");
  EXPECT_EQ(bus->session, "00112233445566778899aabbccddeeff") << "the run's bus session, for status and safety";
  supervisor.stop_all(kWaitTimeout);
  EXPECT_FALSE(Supervisor::read_run_bus(run_dir_).has_value()) << "stopped: services.json is gone";
}

TEST_F(SupervisorTest, ServiceMarkedDieWithParentEndsWhenItsSupervisorIsKilled) {
  // A supervisor in a forked process starts two sleepers, one marked die_with_parent, and is
  // then killed with SIGKILL: no destructor runs, yet the marked one must end.
  const std::array<pid_t, 2> pids = pids_of_a_killed_parent([this] {
    auto* supervisor = new Supervisor(run_dir_);  // never destroyed: its process is killed
    ServiceSpec bound = spec("bound", "/bin/sleep", {"60"});
    bound.die_with_parent = true;
    return std::array<pid_t, 2>{supervisor->start(bound), supervisor->start(spec("free", "/bin/sleep", {"60"}))};
  });
  ASSERT_GT(pids[0], 0);
  ASSERT_GT(pids[1], 0);
  EXPECT_TRUE(wait_until([&] { return ended(pids[0]); })) << "the die_with_parent service outlived its supervisor";
  EXPECT_FALSE(ended(pids[1])) << "a detachable service (`trocar up`) must survive";
  kill(pids[1], SIGKILL);
}

TEST_F(SupervisorTest, RunDirThatCannotBeCreatedIsNamed) {
  std::ofstream(base_ / "file") << "x";
  const std::string what = thrown_message<Error>([&] { Supervisor supervisor((base_ / "file" / "run").string()); },
                                                 "constructor did not throw");
  EXPECT_NE(what.find("cannot create run dir"), std::string::npos) << what;
}

TEST(ExecutableDir, IsTheDirectoryOfTheRunningBinary) {
  const std::string dir = executable_dir();
  EXPECT_TRUE(fs::exists(fs::path(dir) / "supervisor_test"));
  EXPECT_EQ(find_on_path("sh").empty(), false);
  EXPECT_TRUE(find_on_path("trocar-no-such-executable").empty());
}

}  // namespace
}  // namespace trocar::launch::test
