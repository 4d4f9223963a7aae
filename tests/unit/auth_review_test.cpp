// Review R1 of the authenticated bus (issue 10): each test states what a certifier expects of the
// bus, the latch or the key file, and drives the scenario that breaks it. "HOLE" tests failed on
// the code reviewed (4a125a8); they are kept as regression tests once the code is fixed.
//
// The rogue in these tests holds no key. What it does have is what any host on the bus (or any
// copy of a recording) has: signed datagrams of this run, captured as they went by, and signed
// datagrams of other runs made with the same system key (lcm-logger files).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "arm_sim.hpp"
#include "trocar/error.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/safety_latch.hpp"

namespace trocar::service {
namespace {

namespace fs = std::filesystem;

constexpr int64_t kMs = 1000;       // [us]
constexpr int64_t kS = 1'000'000;   // [us]
constexpr const char* kSafetyCommand = "TROCAR_SAFETY_COMMAND";
constexpr const char* kPlan = "TROCAR_PLAN";
//! auth.writer of this run's monitor, its operator's CLI and its planner [-].
constexpr int64_t kMonitor = 0x4d4f4e0000000001;
constexpr int64_t kOperator = 0x0c11000000000001;
constexpr int64_t kPlanner = 0x504c4e0000000001;
//! auth.writer of writers of other runs (recorded with the same system key) [-].
constexpr int64_t kOtherRun = 0x0717000000000000;

BusKey system_key() {
  std::array<uint8_t, kKeySize> bytes{};
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<uint8_t>(0x40 + i);
  return BusKey::from_bytes(bytes);
}

template <typename T>
std::vector<uint8_t> signed_bytes(BusSigner& signer, const std::string& channel, const T& msg) {
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  EXPECT_EQ(msg.encode(bytes.data(), 0, static_cast<int>(bytes.size())), static_cast<int>(bytes.size()));
  EXPECT_TRUE(signer.sign(channel, bytes.data(), bytes.size()));
  return bytes;
}

safety_command_t clear_command(int64_t seq, int64_t target_writer, int64_t target_latch) {
  safety_command_t cmd{};
  cmd.seq = seq;
  cmd.request = safety_command_t::REQUEST_CLEAR;
  cmd.who = "trocar-cli:operator";
  cmd.reason = "";
  cmd.target_writer = target_writer;
  cmd.target_latch = target_latch;
  return cmd;
}

safety_t monitor_verdict(int64_t seq, ClearId named, bool latched = false) {
  safety_t msg{};
  msg.seq = seq;
  msg.state = latched ? safety_t::STATE_STOP : safety_t::STATE_OK;
  msg.cause = latched ? safety_t::CAUSE_CLEARANCE : safety_t::CAUSE_NONE;
  msg.latched = latched;
  msg.source = "distance_monitor";
  msg.clear_writer = named.writer;
  msg.clear_seq = named.seq;
  return msg;
}

//! One receiver's path for safety_command_t, as LcmNode and the cores chain it: the channel's
//! ChannelAuth (kMany), then SafetyCommandGate, then the latch (follower or authority).
struct SafetyCommandInput {
  explicit SafetyCommandInput(const BusKey& k) : key(k) {}
  const BusKey& key;
  ChannelAuth auth{WriterPolicy::kMany};
  SafetyCommandGate gate;

  //! The decoded command when the datagram passes the bus and the gate, with its writer.
  bool admit(const std::vector<uint8_t>& bytes, int64_t now, safety_command_t& cmd, int64_t& writer) {
    const AuthOutcome out = auth.check(key, kSafetyCommand, bytes.data(), bytes.size(), now);
    if (!out.verdict.ok()) return false;
    if (cmd.decode(bytes.data(), 0, static_cast<int>(bytes.size())) < 0) return false;
    writer = out.tail.writer;
    return gate.admit(cmd, writer, now).ok();
  }
};

//! Signed safety_command_t clears of `count` CLI invocations of other runs, each naming that
//! run's monitor (what a directory of recordings holds).
std::vector<std::vector<uint8_t>> other_runs_clears(const BusKey& key, int count) {
  std::vector<std::vector<uint8_t>> out;
  for (int i = 0; i < count; ++i) {
    BusSigner cli(key, kOtherRun + i + 1);
    out.push_back(signed_bytes(cli, kSafetyCommand, clear_command(0, kOtherRun + 0x1000 + i, 3)));
  }
  return out;
}

// --- the followers' release -----------------------------------------------------------------------

// HOLE. A follower (controller, bridge) latched on a fault of its own — a restarted planner, a
// link fault — while the monitor is not latched and names, as every verdict does, the clear it
// accepted last. The rogue pushes that clear's writer out of the follower's kMany table (32
// writers + 16 retired) and out of the gate's memory with clears of other runs, then replays the
// captured clear: the follower takes it as a new clear, the monitor's next verdict names it, and
// the follower releases without any operator action.
TEST(AuthReviewFollower, AReplayedOldAcceptedClearDoesNotReleaseALatchSetAfterIt) {
  const BusKey key = system_key();
  SafetyCommandInput input(key);
  SafetyLatch latch;
  int64_t monitor_seq = 0;
  ClearId named{};  // what the monitor's verdicts name
  int64_t t = 0;
  auto monitor_tick = [&] { return latch.follower_verdict(monitor_verdict(monitor_seq++, named), kMonitor, t); };
  auto deliver = [&](const std::vector<uint8_t>& bytes) {
    safety_command_t cmd{};
    int64_t writer = 0;
    if (input.admit(bytes, t, cmd, writer)) latch.follower_command(cmd, writer, t);
  };

  monitor_tick();
  // Earlier in the run: a fault of the follower, cleared by the operator; the monitor names it.
  latch.latch(safety_t::CAUSE_WRITER, "TROCAR_PLAN: writer changed", t += 10 * kMs);
  BusSigner cli(key, kOperator);
  const std::vector<uint8_t> captured = signed_bytes(cli, kSafetyCommand, clear_command(0, kMonitor, 0));
  deliver(captured);
  named = ClearId{kOperator, 0};
  t += 10 * kMs;
  ASSERT_EQ(monitor_tick(), LatchEvent::kReleased);

  // Now the follower latches again on its own; nobody has cleared it.
  t += 100 * kMs;
  ASSERT_EQ(latch.latch(safety_t::CAUSE_WRITER, "TROCAR_PLAN: writer changed (planner restarted)", t),
            LatchEvent::kLatched);
  // The rogue: clears of other runs under the flood limit, the monitor's verdicts going on.
  const int64_t rogue_start = t + kS;
  int next = 0;
  const std::vector<std::vector<uint8_t>> flush = other_runs_clears(key, 56);
  for (t += 100 * kMs; t < rogue_start + 56 * 20 * kMs + 1200 * kMs; t += 20 * kMs) {
    if (t >= rogue_start && next < static_cast<int>(flush.size())) deliver(flush[static_cast<std::size_t>(next++)]);
    if (t % (100 * kMs) == 0) monitor_tick();
  }
  deliver(captured);  // the clear of before the latch, replayed
  for (int i = 0; i < 3; ++i) {
    t += 100 * kMs;
    monitor_tick();
  }
  EXPECT_TRUE(latch.latched()) << "a keyless replay of an old accepted clear released the follower's own stop";
}

// WEAKNESS. A second fault of the follower while it is latched (here a rejected incision after a
// writer fault) is released by an operator's clear sent before it: the operator cleared what they
// saw, not the fault that came after.
TEST(AuthReviewFollower, AFaultWhileLatchedIsNotReleasedByAClearReceivedBeforeIt) {
  SafetyLatch latch;
  latch.follower_verdict(monitor_verdict(0, {}), kMonitor, 0);
  ASSERT_EQ(latch.latch(safety_t::CAUSE_WRITER, "TROCAR_TOOL_MOTION: writer changed", 10 * kMs),
            LatchEvent::kLatched);
  ASSERT_EQ(latch.follower_command(clear_command(0, kMonitor, 0), kOperator, 20 * kMs), LatchEvent::kIgnored);
  latch.latch(safety_t::CAUSE_INCISION, "incision seq 9 rejected with the tool at the incision", 25 * kMs);
  latch.follower_verdict(monitor_verdict(1, {kOperator, 0}), kMonitor, 30 * kMs);
  EXPECT_TRUE(latch.latched()) << "the incision fault at 25 ms was released by the clear received at 20 ms";
}

// --- the monitor's clear --------------------------------------------------------------------------

// HOLE. The operator's clear of the current latch was refused (the cause persisted), and the
// operator decided to stay stopped. Later the cause goes away. The rogue flushes the clear's
// writer and (writer, seq) out of the monitor's memory with other runs' clears (misdirected:
// refused, harmless) and replays the refused clear: it still names this monitor and this latch, so
// the monitor accepts it and releases. One decision per clear: a refused clear stays refused.
TEST(AuthReviewMonitor, AClearThatWasRefusedIsNotAcceptedWhenReplayedAfterTheCauseWentAway) {
  const BusKey key = system_key();
  SafetyCommandInput input(key);
  SafetyLatch latch;
  latch.set_writer(kMonitor);
  latch.latch(safety_t::CAUSE_CLEARANCE, "link 4 clearance 0.001 m < 0.002 m", 0);
  bool cause_persists = true;
  int64_t t = 0;
  auto deliver = [&](const std::vector<uint8_t>& bytes) {
    safety_command_t cmd{};
    int64_t writer = 0;
    if (!input.admit(bytes, t, cmd, writer)) return LatchEvent::kNone;
    // As MonitorCore::apply_clear: a misdirected clear is refused before anything is judged.
    const bool refused = !latch.names_this_latch(cmd) || cause_persists;
    return latch.authority_command(cmd, writer, refused, t);
  };

  BusSigner cli(key, kOperator);
  const std::vector<uint8_t> refused_clear =
      signed_bytes(cli, kSafetyCommand, clear_command(0, kMonitor, latch.latch_id()));
  ASSERT_EQ(deliver(refused_clear), LatchEvent::kRefused);
  cause_persists = false;  // the arm was moved away by hand; nobody asked for motion again
  t = kS;
  for (const std::vector<uint8_t>& other : other_runs_clears(key, 56)) {
    EXPECT_EQ(deliver(other), LatchEvent::kRefused);  // they name other monitors
    t += 20 * kMs;
  }
  t += 1200 * kMs;
  deliver(refused_clear);
  EXPECT_TRUE(latch.latched()) << "a keyless replay of a refused clear released the monitor's latch";
}

// --- one authorised writer --------------------------------------------------------------------------

// HOLE. plan_t, controller_request_t, tool_motion_t (idle) and incision_t (1 Hz) are quiet for
// more than the 1 s live window in normal operation. A signed datagram of a writer never heard
// here (another run's planner, from a recording) then "replaces" the live planner: it is
// authorised (a latched stop, released by the operator's next clear, which reads as a restart),
// and the real planner, still running, is retired: every later plan of it is dropped as
// "replayed", with no fault. Likewise `trocar teleop` after the planner: the planner can never
// command this controller again. A retired writer whose counter goes on above its last one is
// alive, not replayed: two live writers, a fault naming both.
TEST(AuthReviewSingleWriter, AReplacedWriterThatGoesOnWithNewerCountersIsASecondLiveWriterNotAReplay) {
  const BusKey key = system_key();
  ChannelAuth auth;  // kSingle, 1 s live window
  BusSigner planner(key, kPlanner);
  BusSigner recorded_planner(key, kOtherRun + 1);
  plan_t plan{};
  const std::vector<uint8_t> first = signed_bytes(planner, kPlan, plan);
  ASSERT_EQ(auth.check(key, kPlan, first.data(), first.size(), 0).event, WriterEvent::kFirst);
  const std::vector<uint8_t> replayed = signed_bytes(recorded_planner, kPlan, plan);
  ASSERT_EQ(auth.check(key, kPlan, replayed.data(), replayed.size(), 3 * kS).event, WriterEvent::kChanged);
  const std::vector<uint8_t> next = signed_bytes(planner, kPlan, plan);  // the live planner's next plan
  const AuthOutcome out = auth.check(key, kPlan, next.data(), next.size(), 4 * kS);
  EXPECT_EQ(out.verdict.reason, Reject::kSecondWriter)
      << "the live planner was silently locked out: " << out.verdict.what();
}

// --- the simulated arm ------------------------------------------------------------------------------

//! A MODE_HOLD (0) command to `q` [rad].
joint_command_t joint_command(const JointVector& q, int64_t seq) {
  joint_command_t msg{};
  msg.seq = seq;
  msg.positions.assign(q.data(), q.data() + q.size());
  msg.velocities.assign(msg.positions.size(), 0.0);
  msg.num_joints = static_cast<int32_t>(msg.positions.size());
  return msg;
}

// HOLE (simulated arm). arm_sim has no latch and no writer-fault handler: after 1 s without
// commands (a controller restarting, SIGSTOPped, or killed by the chaos run), any other writer's
// commands move the arm at once — a new controller, or a keyless rogue replaying another run's
// recorded JOINT_COMMAND stream — and the live controller, once back, is retired ("replayed").
// Issue 10: a writer that restarted is accepted only after an operator's accepted clear.
TEST(AuthReviewArmSim, ANewCommandWriterAfterASilenceDoesNotMoveTheArmWithoutAClear) {
  ManualClock clock(0);
  ServiceOptions options;
  options.lcm_url = "memq://";
  ArmSimConfig config;
  config.quantum = 0.0;
  ArmSimNode node(load_arm_model(std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml"), config, options,
                  clock);
  const JointVector start = node.sim().positions();
  int64_t seq = 0;
  int64_t t = 0;
  for (; t <= 200 * kMs; t += 2 * kMs) {  // this run's controller holds the arm
    clock.set(t);
    if (t % (10 * kMs) == 0) node.node().publish("TROCAR_JOINT_COMMAND", joint_command(start, seq++));
    node.node().handle_pending();
    node.tick();
  }
  JointVector goal = start;
  goal[0] += 10.0 * std::numbers::pi / 180.0;
  BusSigner other(node.node().key(), kOtherRun + 7);  // the replayed recording's controller
  for (t = 1700 * kMs; t <= 3 * kS; t += 2 * kMs) {
    clock.set(t);
    if (t % (10 * kMs) == 0) signed_publish(node.node().lcm(), other, "TROCAR_JOINT_COMMAND", joint_command(goal, seq++));
    node.node().handle_pending();
    node.tick();
  }
  EXPECT_NEAR(node.sim().positions()[0], start[0], 1e-9)
      << "the simulated arm followed writer " << writer_name(other.writer()) << " with no clear";
}

// --- the key file -----------------------------------------------------------------------------------

std::string read_text(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// WEAKNESS. BusKey::save opens its temporary file "<path>.tmp.<pid>" with O_CREAT|O_TRUNC but
// without O_EXCL/O_NOFOLLOW: a symlink planted there (a shared or group-writable directory) is
// followed — the target is truncated, chmod'ed 0600 and gets the key — and the rename then makes
// the key path itself that symlink.
TEST(AuthReviewKeyFile, SaveDoesNotFollowASymlinkPlantedAtItsTemporaryName) {
  char pattern[] = "/tmp/trocar_auth_review_XXXXXX";
  ASSERT_NE(::mkdtemp(pattern), nullptr);
  const fs::path dir = pattern;
  const fs::path victim = dir / "notes.txt";
  { std::ofstream(victim) << "precious\n"; }
  const fs::path key_path = dir / "bus.key";
  const fs::path tmp = key_path.string() + ".tmp." + std::to_string(::getpid());
  ASSERT_EQ(::symlink(victim.c_str(), tmp.c_str()), 0);
  try {
    BusKey::generate().save(key_path.string(), false);
  } catch (const ConfigError&) {
    // Refusing is a correct answer; writing through the link is not.
  }
  EXPECT_EQ(read_text(victim), "precious\n") << "the key was written into the symlink's target";
  struct stat st {};
  if (::lstat(key_path.c_str(), &st) == 0) {
    EXPECT_FALSE(S_ISLNK(st.st_mode)) << "the key path became the planted symlink";
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace trocar::service
