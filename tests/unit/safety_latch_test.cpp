// The stop latch's rules, on the latch alone (no LCM): a stop latches; only a clear the monitor
// accepted — named in its verdict and received by the follower after it latched — releases it; a
// silent or restarted monitor and an operator's stop latch directly.

#include "trocar/service/safety_latch.hpp"

#include <gtest/gtest.h>

#include <string>

namespace trocar::service {
namespace {

constexpr int64_t kMs = 1000;

safety_t verdict(int8_t state, int64_t seq, ClearId named = {}, bool latched = false,
                 int8_t cause = safety_t::CAUSE_NONE) {
  safety_t msg{};
  msg.seq = seq;
  msg.state = state;
  msg.latched = latched;
  msg.cause = state == safety_t::STATE_STOP && cause == safety_t::CAUSE_NONE ? safety_t::CAUSE_CLEARANCE : cause;
  msg.reason = state == safety_t::STATE_STOP ? "link 4 clearance 0.001 m < 0.002 m" : "";
  msg.source = "distance_monitor";
  msg.clear_utime = named.utime;
  msg.clear_seq = named.seq;
  return msg;
}

safety_command_t command(int8_t request, int64_t utime, int64_t seq) {
  safety_command_t cmd{};
  cmd.utime = utime;
  cmd.seq = seq;
  cmd.request = request;
  cmd.who = "test";
  cmd.reason = "unit test";
  return cmd;
}

safety_command_t clear(int64_t utime, int64_t seq) { return command(safety_command_t::REQUEST_CLEAR, utime, seq); }

// A follower that saw a fresh OK from its monitor, then a STOP at t = 100 ms (latched).
SafetyLatch latched_follower(int64_t& monitor_seq) {
  SafetyLatch latch;
  monitor_seq = 0;
  latch.follower_verdict(verdict(safety_t::STATE_OK, monitor_seq++), 0);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_STOP, monitor_seq++, {}, true), 100 * kMs),
            LatchEvent::kLatched);
  return latch;
}

TEST(SafetyLatch, MonitorStopLatchesWithTheMonitorsCauseAndReason) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  EXPECT_TRUE(latch.latched());
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_CLEARANCE);
  EXPECT_NE(std::string(latch.reason()).find("link 4 clearance"), std::string::npos);
  EXPECT_EQ(latch.latched_at(), 100 * kMs);
  EXPECT_FALSE(latch.allows_motion(110 * kMs));
}

TEST(SafetyLatch, OkAfterTheStopWithoutAnAcceptedClearReleasesNothing) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  // The cause went away, but nobody cleared: the monitor itself is still latched and says so; a
  // monitor that lost its latch (bug, replay) says OK naming no clear. Neither releases.
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++), 200 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, ClearAcceptedByTheMonitorAndNamedInItsOkReleases) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId id{5'000, 3};
  EXPECT_EQ(latch.follower_command(clear(id.utime, id.seq), 150 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched()) << "a clear alone must not release: the monitor may refuse it";
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, id), 160 * kMs), LatchEvent::kReleased);
  EXPECT_FALSE(latch.latched());
  EXPECT_TRUE(latch.allows_motion(170 * kMs));
  EXPECT_EQ(latch.releases(), 1);
}

TEST(SafetyLatch, ClearTheMonitorRefusedReleasesNothingWhateverArrivesAfter) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId refused{5'000, 3};
  latch.follower_command(clear(refused.utime, refused.seq), 150 * kMs);
  // The monitor refused it (cause persists): it stays latched and names the clear it accepted
  // before the stop, or none.
  const ClearId older{1'000, 1};
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_STOP, seq++, older, true), 160 * kMs),
            LatchEvent::kNone);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, older), 170 * kMs), LatchEvent::kIgnored);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, {}), 180 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, ClearReceivedBeforeTheLatchDoesNotReleaseIt) {
  SafetyLatch latch;
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), 0);
  const ClearId early{5'000, 3};
  latch.follower_command(clear(early.utime, early.seq), 50 * kMs);  // not latched: nothing to remember
  latch.follower_verdict(verdict(safety_t::STATE_STOP, 1, {}, true), 100 * kMs);
  // A monitor verdict that names the early clear (it accepted it before the new stop) is no
  // operator decision about this stop.
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 2, early), 200 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, OkNamingTheClearBeforeTheFollowerSawTheClearReleasesOnTheNextOk) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId id{5'000, 3};
  // Datagrams can arrive in any order: the monitor's OK first...
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, id), 150 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
  // ...then the clear itself, then the monitor's next OK, which still names it.
  latch.follower_command(clear(id.utime, id.seq), 151 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, id), 160 * kMs), LatchEvent::kReleased);
}

TEST(SafetyLatch, LatchedVerdictNamingTheClearDoesNotRelease) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId id{5'000, 3};
  latch.follower_command(clear(id.utime, id.seq), 150 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_WARN, seq++, id, true), 160 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, RestartedMonitorIsALatchedStopAndItsOkReleasesNothing) {
  SafetyLatch latch;
  for (int64_t s = 0; s < 10; ++s) latch.follower_verdict(verdict(safety_t::STATE_OK, s), s * 100 * kMs);
  EXPECT_FALSE(latch.latched());
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 0), 1100 * kMs), LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1), 1200 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
  // The operator clears; the new monitor accepts (nothing persists) and names it: released.
  latch.follower_command(clear(9'000, 0), 1300 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 2, {9'000, 0}), 1310 * kMs), LatchEvent::kReleased);
}

TEST(SafetyLatch, ClearRefusedByTheOldMonitorIsForgottenWhenTheMonitorRestarts) {
  int64_t seq = 5;
  SafetyLatch latch = latched_follower(seq);
  const ClearId refused{5'000, 3};
  latch.follower_command(clear(refused.utime, refused.seq), 150 * kMs);  // the old monitor refuses it
  // The monitor restarts (seq back to 0) while the follower is latched; the new one accepts the
  // re-sent clear and names it. That clear was judged by a monitor that knew nothing of the stop.
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_WARN, 0), 200 * kMs), LatchEvent::kNone);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1, refused), 210 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
  // A clear sent after the restart, accepted by the new monitor, releases.
  latch.follower_command(clear(6'000, 4), 220 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 2, {6'000, 4}), 230 * kMs), LatchEvent::kReleased);
}

TEST(SafetyLatch, SilentMonitorIsALatchedStopOnlyOnceItWasSeen) {
  SafetyLatch latch(MonitorWatchConfig{500 * kMs, true});
  EXPECT_EQ(latch.follower_update(10'000 * kMs), LatchEvent::kNone) << "no monitor yet is not a fault";
  EXPECT_FALSE(latch.allows_motion(10'000 * kMs)) << "but no motion without a monitor";
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), 10'000 * kMs);
  EXPECT_TRUE(latch.allows_motion(10'100 * kMs));
  EXPECT_EQ(latch.follower_update(10'500 * kMs), LatchEvent::kNone);
  EXPECT_EQ(latch.follower_update(10'501 * kMs), LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_MONITOR_LOST);
  // The monitor comes back (same writer, next seq): still latched until a clear it accepted.
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1), 11'000 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, SilenceIsALatchedStopEvenWhenTheNextVerdictArrivesBeforeAnyUpdate) {
  SafetyLatch latch(MonitorWatchConfig{200 * kMs, true});
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), 0);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1), 400 * kMs), LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_FALSE(latch.allows_motion(400 * kMs));
}

TEST(SafetyLatch, OperatorStopLatchesTheFollowerDirectly) {
  SafetyLatch latch;
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), 0);
  EXPECT_EQ(latch.follower_command(command(safety_command_t::REQUEST_STOP, 1, 0), 10 * kMs), LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_OPERATOR);
  EXPECT_NE(std::string(latch.reason()).find("operator stop from 'test'"), std::string::npos);
}

TEST(SafetyLatch, FirstCauseIsKeptWhileLatched) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  EXPECT_EQ(latch.follower_command(command(safety_command_t::REQUEST_STOP, 1, 0), 150 * kMs), LatchEvent::kNone);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_CLEARANCE);
  EXPECT_EQ(latch.latched_at(), 100 * kMs);
  EXPECT_EQ(latch.latches(), 1);
}

TEST(SafetyLatch, ClearMemoryKeepsTheNewestClears) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  for (int64_t i = 0; i < 20; ++i) latch.follower_command(clear(1'000 + i, i), (150 + i) * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, {1'000, 0}), 200 * kMs), LatchEvent::kIgnored);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, {1'019, 19}), 210 * kMs),
            LatchEvent::kReleased);
}

TEST(SafetyLatch, MonitorNotEvaluatingRefusesMotionWithoutLatching) {
  SafetyLatch latch;
  latch.follower_verdict(verdict(safety_t::STATE_WARN, 0, {}, false, safety_t::CAUSE_STALE_INPUT), 0);
  EXPECT_FALSE(latch.latched());
  ASSERT_NE(latch.motion_refusal(1), nullptr);
  EXPECT_NE(std::string(latch.motion_refusal(1)).find("not evaluating"), std::string::npos);
}

TEST(SafetyLatchAuthority, ClearIsRefusedWhileTheCausePersistsAndAcceptedAfter) {
  SafetyLatch latch;
  latch.latch(safety_t::CAUSE_CLEARANCE, "link 3 too close", 0);
  EXPECT_EQ(latch.authority_command(clear(100, 0), true, 10 * kMs), LatchEvent::kRefused);
  EXPECT_TRUE(latch.latched());
  EXPECT_FALSE(latch.accepted_clear().valid()) << "a refused clear is never named";
  EXPECT_EQ(latch.clears_refused(), 1);
  EXPECT_EQ(latch.authority_command(clear(200, 1), false, 20 * kMs), LatchEvent::kReleased);
  EXPECT_FALSE(latch.latched());
  EXPECT_EQ(latch.accepted_clear(), (ClearId{200, 1}));
}

TEST(SafetyLatchAuthority, ClearWithNothingLatchedIsAcceptedSoARestartedMonitorCanNameIt) {
  SafetyLatch latch;
  EXPECT_EQ(latch.authority_command(clear(300, 4), false, 0), LatchEvent::kNone);
  EXPECT_EQ(latch.accepted_clear(), (ClearId{300, 4}));
}

TEST(SafetyLatchAuthority, OperatorStopLatchesAndAClearReleasesIt) {
  SafetyLatch latch;
  EXPECT_EQ(latch.authority_command(command(safety_command_t::REQUEST_STOP, 100, 0), false, 0), LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_OPERATOR);
  EXPECT_EQ(latch.authority_command(clear(200, 1), false, 10 * kMs), LatchEvent::kReleased);
}

TEST(SafetyCommandGate, StopIsAcceptedWhateverClockSentTheCommandsBefore) {
  SafetyCommandGate gate;
  const int64_t now = 1'700'000'000'000'000;
  // A clear from a host 0.5 s ahead, then a stop from a correct clock 0.1 s later.
  EXPECT_TRUE(gate.admit(clear(now + 500 * kMs, 7), now).ok());
  const Verdict v = gate.admit(command(safety_command_t::REQUEST_STOP, now + 100 * kMs, 0), now + 100 * kMs);
  EXPECT_TRUE(v.ok()) << v.what();
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_STOP, now + 100 * kMs, 0), now + 110 * kMs).ok())
      << "a repeated stop is still a stop";
}

TEST(SafetyCommandGate, ClearIsAppliedOnceAndOldOrFarFutureCommandsAreStale) {
  SafetyCommandGate gate;
  const int64_t now = 1'700'000'000'000'000;
  EXPECT_TRUE(gate.admit(clear(now, 1), now).ok());
  const Verdict replay = gate.admit(clear(now, 1), now + 10 * kMs);
  EXPECT_EQ(replay.reason, Reject::kOutOfOrder);
  EXPECT_NE(std::string(replay.what()).find("already applied"), std::string::npos) << replay.what();
  EXPECT_TRUE(gate.admit(clear(now - 5 * kMs, 0), now).ok()) << "another writer's earlier clear is no replay";
  EXPECT_EQ(gate.admit(clear(now - 1001 * kMs, 2), now).reason, Reject::kStale);
  EXPECT_EQ(gate.admit(clear(now + 1001 * kMs, 2), now).reason, Reject::kOutOfRange);
  EXPECT_EQ(gate.admit(clear(now, -1), now).reason, Reject::kOutOfRange);
  EXPECT_EQ(gate.admit(command(safety_command_t::REQUEST_STOP, now - 1001 * kMs, 2), now).reason, Reject::kStale);
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_STOP, now + 3'600'000 * kMs, 2), now).ok())
      << "a stop from a clock far ahead still stops";
  safety_command_t bad = clear(now, 3);
  bad.request = 9;
  EXPECT_EQ(gate.admit(bad, now).reason, Reject::kOutOfRange);
}

TEST(SafetyCommandGate, FloodOfDistinctClearsIsRefusedAndSlotsFreeAsClearsAge) {
  SafetyCommandGate gate;
  const int64_t now = 1'700'000'000'000'000;
  for (int64_t i = 0; i < static_cast<int64_t>(SafetyCommandGate::kMemory); ++i) {
    ASSERT_TRUE(gate.admit(clear(now, i), now).ok()) << i;
  }
  const Verdict flood = gate.admit(clear(now, 1000), now);
  EXPECT_EQ(flood.reason, Reject::kOutOfRange);
  EXPECT_NE(std::string(flood.what()).find("flood"), std::string::npos) << flood.what();
  EXPECT_TRUE(gate.admit(clear(now + 1100 * kMs, 1000), now + 1100 * kMs).ok()) << "the old ones aged out";
}

TEST(SafetyLatch, CauseNamesCoverEveryCause) {
  for (int8_t c = safety_t::CAUSE_NONE; c <= safety_t::CAUSE_INCISION; ++c) {
    EXPECT_STRNE(safety_cause_name(c), "unknown") << int(c);
  }
  EXPECT_STREQ(safety_cause_name(safety_t::CAUSE_MONITOR_LOST), "monitor_lost");
}

}  // namespace
}  // namespace trocar::service
