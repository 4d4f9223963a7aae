// The stop latch's rules, on the latch alone (no LCM): a stop latches; only a clear the monitor
// accepted — named in its verdict and received by the follower after it latched — releases it; a
// silent or restarted monitor and an operator's stop latch directly.

#include "trocar/service/safety_latch.hpp"

#include <gtest/gtest.h>

#include <string>

#include "trocar/service/bus_auth.hpp"

namespace trocar::service {
namespace {

constexpr int64_t kMs = 1000;
//! auth.writer of the monitor every follower here watches, and of a restarted one [-].
constexpr int64_t kMonitor = 0x4d4f4e0000000001;
constexpr int64_t kRestartedMonitor = 0x4d4f4e0000000002;
//! auth.writer of two operator CLI invocations [-].
constexpr int64_t kOperator = 0x0c11000000000001;
constexpr int64_t kOtherOperator = 0x0c11000000000002;

safety_t verdict(int8_t state, int64_t seq, ClearId named = {}, bool latched = false,
                 int8_t cause = safety_t::CAUSE_NONE) {
  safety_t msg{};
  msg.seq = seq;
  msg.state = state;
  msg.latched = latched;
  msg.cause = state == safety_t::STATE_STOP && cause == safety_t::CAUSE_NONE ? safety_t::CAUSE_CLEARANCE : cause;
  msg.reason = state == safety_t::STATE_STOP ? "link 4 clearance 0.001 m < 0.002 m" : "";
  msg.source = "distance_monitor";
  msg.clear_writer = named.writer;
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

safety_command_t clear(int64_t seq, int64_t target_writer = kMonitor, int64_t target_latch = 0) {
  safety_command_t cmd = command(safety_command_t::REQUEST_CLEAR, 0, seq);
  cmd.target_writer = target_writer;
  cmd.target_latch = target_latch;
  return cmd;
}

// A follower that saw a fresh OK from its monitor, then a STOP at t = 100 ms (latched).
SafetyLatch latched_follower(int64_t& monitor_seq) {
  SafetyLatch latch;
  monitor_seq = 0;
  latch.follower_verdict(verdict(safety_t::STATE_OK, monitor_seq++), kMonitor, 0);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_STOP, monitor_seq++, {}, true), kMonitor, 100 * kMs),
            LatchEvent::kLatched);
  return latch;
}

// The authority (a monitor with writer kMonitor) with a stop latched: latch_id() == 1.
SafetyLatch latched_authority() {
  SafetyLatch latch;
  latch.set_writer(kMonitor);
  latch.latch(safety_t::CAUSE_CLEARANCE, "link 3 too close", 0);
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
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++), kMonitor, 200 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, ClearAcceptedByTheMonitorAndNamedInItsOkReleases) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId id{kOperator, 3};
  EXPECT_EQ(latch.follower_command(clear(id.seq), id.writer, 150 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched()) << "a clear alone must not release: the monitor may refuse it";
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, id), kMonitor, 160 * kMs),
            LatchEvent::kReleased);
  EXPECT_FALSE(latch.latched());
  EXPECT_TRUE(latch.allows_motion(170 * kMs));
  EXPECT_EQ(latch.releases(), 1);
}

TEST(SafetyLatch, VerdictNamingTheSameSeqFromAnotherOperatorReleasesNothing) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  // Two CLI invocations both start at seq 0: a clear is named by (writer, seq), not seq alone.
  latch.follower_command(clear(0), kOperator, 150 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, {kOtherOperator, 0}), kMonitor, 160 * kMs),
            LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, ClearTheMonitorRefusedReleasesNothingWhateverArrivesAfter) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId refused{kOperator, 3};
  latch.follower_command(clear(refused.seq), refused.writer, 150 * kMs);
  // The monitor refused it (cause persists): it stays latched and names the clear it accepted
  // before the stop, or none.
  const ClearId older{kOperator, 1};
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_STOP, seq++, older, true), kMonitor, 160 * kMs),
            LatchEvent::kNone);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, older), kMonitor, 170 * kMs),
            LatchEvent::kIgnored);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, {}), kMonitor, 180 * kMs),
            LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, ClearReceivedBeforeTheLatchDoesNotReleaseIt) {
  SafetyLatch latch;
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), kMonitor, 0);
  const ClearId early{kOperator, 3};
  latch.follower_command(clear(early.seq), early.writer, 50 * kMs);  // not latched: nothing to remember
  latch.follower_verdict(verdict(safety_t::STATE_STOP, 1, {}, true), kMonitor, 100 * kMs);
  // A monitor verdict that names the early clear (it accepted it before the new stop) is no
  // operator decision about this stop.
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 2, early), kMonitor, 200 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, OkNamingTheClearBeforeTheFollowerSawTheClearReleasesOnTheNextOk) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId id{kOperator, 3};
  // Datagrams can arrive in any order: the monitor's OK first...
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, id), kMonitor, 150 * kMs),
            LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
  // ...then the clear itself, then the monitor's next OK, which still names it.
  latch.follower_command(clear(id.seq), id.writer, 151 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, id), kMonitor, 160 * kMs),
            LatchEvent::kReleased);
}

TEST(SafetyLatch, LatchedVerdictNamingTheClearDoesNotRelease) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  const ClearId id{kOperator, 3};
  latch.follower_command(clear(id.seq), id.writer, 150 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_WARN, seq++, id, true), kMonitor, 160 * kMs),
            LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, RestartedMonitorIsALatchedStopAndItsOkReleasesNothing) {
  SafetyLatch latch;
  for (int64_t s = 0; s < 10; ++s) latch.follower_verdict(verdict(safety_t::STATE_OK, s), kMonitor, s * 100 * kMs);
  EXPECT_FALSE(latch.latched());
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 0), kRestartedMonitor, 1000 * kMs),
            LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_NE(std::string(latch.reason()).find("new writer"), std::string::npos) << latch.reason();
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1), kRestartedMonitor, 1100 * kMs),
            LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
  // The operator clears; the new monitor accepts (nothing persists) and names it: released.
  latch.follower_command(clear(0, kRestartedMonitor), kOperator, 1200 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 2, {kOperator, 0}), kRestartedMonitor, 1210 * kMs),
            LatchEvent::kReleased);
}

TEST(SafetyLatch, RestartedMonitorIsANewWriterEvenWhenItsSeqContinuesUpward) {
  // A restart is told by the writer id, not by seq going back: a monitor (or a forger holding the
  // key) that starts at a seq above the old one's is still a new monitor, and a stop.
  SafetyLatch latch;
  for (int64_t s = 0; s < 10; ++s) latch.follower_verdict(verdict(safety_t::STATE_OK, s), kMonitor, s * 100 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1'000'000), kRestartedMonitor, 1000 * kMs),
            LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_FALSE(latch.allows_motion(1000 * kMs));
}

TEST(SafetyLatch, SameMonitorWhoseSeqStartsOverIsNoRestart) {
  // seq order is the FreshnessGate's business; the latch trusts the writer id alone.
  SafetyLatch latch;
  for (int64_t s = 5; s < 10; ++s) latch.follower_verdict(verdict(safety_t::STATE_OK, s), kMonitor, s * 100 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 0), kMonitor, 1000 * kMs), LatchEvent::kNone);
  EXPECT_FALSE(latch.latched());
}

TEST(SafetyLatch, ClearRefusedByTheOldMonitorIsForgottenWhenTheMonitorRestarts) {
  int64_t seq = 5;
  SafetyLatch latch = latched_follower(seq);
  const ClearId refused{kOperator, 3};
  latch.follower_command(clear(refused.seq), refused.writer, 150 * kMs);  // the old monitor refuses it
  // The monitor restarts (a new writer) while the follower is latched; the new one accepts the
  // re-sent clear and names it. That clear was judged by a monitor that knew nothing of the stop.
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_WARN, 0), kRestartedMonitor, 200 * kMs),
            LatchEvent::kNone);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1, refused), kRestartedMonitor, 210 * kMs),
            LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
  // A clear sent after the restart, accepted by the new monitor, releases.
  latch.follower_command(clear(4, kRestartedMonitor), kOperator, 220 * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 2, {kOperator, 4}), kRestartedMonitor, 230 * kMs),
            LatchEvent::kReleased);
}

TEST(SafetyLatch, SilentMonitorIsALatchedStopOnlyOnceItWasSeen) {
  SafetyLatch latch(MonitorWatchConfig{500 * kMs, true});
  EXPECT_EQ(latch.follower_update(10'000 * kMs), LatchEvent::kNone) << "no monitor yet is not a fault";
  EXPECT_FALSE(latch.allows_motion(10'000 * kMs)) << "but no motion without a monitor";
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), kMonitor, 10'000 * kMs);
  EXPECT_TRUE(latch.allows_motion(10'100 * kMs));
  EXPECT_EQ(latch.follower_update(10'500 * kMs), LatchEvent::kNone);
  EXPECT_EQ(latch.follower_update(10'501 * kMs), LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_MONITOR_LOST);
  // The monitor comes back (same writer, next seq): still latched until a clear it accepted.
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1), kMonitor, 11'000 * kMs), LatchEvent::kIgnored);
  EXPECT_TRUE(latch.latched());
}

TEST(SafetyLatch, SilenceIsALatchedStopEvenWhenTheNextVerdictArrivesBeforeAnyUpdate) {
  SafetyLatch latch(MonitorWatchConfig{200 * kMs, true});
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), kMonitor, 0);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, 1), kMonitor, 400 * kMs), LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_MONITOR_LOST);
  EXPECT_FALSE(latch.allows_motion(400 * kMs));
}

TEST(SafetyLatch, OperatorStopLatchesTheFollowerDirectly) {
  SafetyLatch latch;
  latch.follower_verdict(verdict(safety_t::STATE_OK, 0), kMonitor, 0);
  EXPECT_EQ(latch.follower_command(command(safety_command_t::REQUEST_STOP, 1, 0), kOperator, 10 * kMs),
            LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_OPERATOR);
  EXPECT_NE(std::string(latch.reason()).find("operator stop from 'test'"), std::string::npos);
}

TEST(SafetyLatch, FirstCauseIsKeptWhileLatched) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  EXPECT_EQ(latch.follower_command(command(safety_command_t::REQUEST_STOP, 1, 0), kOperator, 150 * kMs),
            LatchEvent::kNone);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_CLEARANCE);
  EXPECT_EQ(latch.latched_at(), 100 * kMs);
  EXPECT_EQ(latch.latches(), 1);
}

TEST(SafetyLatch, ClearMemoryKeepsTheNewestClears) {
  int64_t seq = 0;
  SafetyLatch latch = latched_follower(seq);
  for (int64_t i = 0; i < 20; ++i) latch.follower_command(clear(i), kOperator, (150 + i) * kMs);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, {kOperator, 0}), kMonitor, 200 * kMs),
            LatchEvent::kIgnored);
  EXPECT_EQ(latch.follower_verdict(verdict(safety_t::STATE_OK, seq++, {kOperator, 19}), kMonitor, 210 * kMs),
            LatchEvent::kReleased);
}

TEST(SafetyLatch, MonitorNotEvaluatingRefusesMotionWithoutLatching) {
  SafetyLatch latch;
  latch.follower_verdict(verdict(safety_t::STATE_WARN, 0, {}, false, safety_t::CAUSE_STALE_INPUT), kMonitor, 0);
  EXPECT_FALSE(latch.latched());
  ASSERT_NE(latch.motion_refusal(1), nullptr);
  EXPECT_NE(std::string(latch.motion_refusal(1)).find("not evaluating"), std::string::npos);
}

TEST(SafetyLatchAuthority, ClearIsRefusedWhileTheCausePersistsAndAcceptedAfter) {
  SafetyLatch latch = latched_authority();
  EXPECT_EQ(latch.authority_command(clear(0, kMonitor, 1), kOperator, true, 10 * kMs), LatchEvent::kRefused);
  EXPECT_TRUE(latch.latched());
  EXPECT_FALSE(latch.accepted_clear().valid()) << "a refused clear is never named";
  EXPECT_EQ(latch.clears_refused(), 1);
  EXPECT_NE(std::string(latch.refusal()).find("persists"), std::string::npos) << latch.refusal();
  EXPECT_EQ(latch.authority_command(clear(1, kMonitor, 1), kOperator, false, 20 * kMs), LatchEvent::kReleased);
  EXPECT_FALSE(latch.latched());
  EXPECT_EQ(latch.accepted_clear(), (ClearId{kOperator, 1}));
}

TEST(SafetyLatchAuthority, ClearNamingAnotherMonitorIsRefusedAndSaysWhichItNamed) {
  SafetyLatch latch = latched_authority();
  EXPECT_EQ(latch.authority_command(clear(0, kRestartedMonitor, 1), kOperator, false, 10 * kMs),
            LatchEvent::kRefused);
  EXPECT_TRUE(latch.latched());
  EXPECT_FALSE(latch.accepted_clear().valid());
  const std::string why = latch.refusal();
  EXPECT_NE(why.find(writer_name(kRestartedMonitor)), std::string::npos) << why;
  EXPECT_NE(why.find(writer_name(kMonitor)), std::string::npos) << why;
}

TEST(SafetyLatchAuthority, ReplayedClearNamingAnEarlierLatchIsRefused) {
  SafetyLatch latch = latched_authority();
  ASSERT_EQ(latch.authority_command(clear(0, kMonitor, 1), kOperator, false, 10 * kMs), LatchEvent::kReleased);
  latch.latch(safety_t::CAUSE_CLEARANCE, "link 3 too close again", 20 * kMs);
  ASSERT_EQ(latch.latch_id(), 2);
  // The recorded clear of latch 1, re-sent under a new seq (a new CLI writer), clears nothing.
  EXPECT_EQ(latch.authority_command(clear(7, kMonitor, 1), kOtherOperator, false, 30 * kMs), LatchEvent::kRefused);
  EXPECT_TRUE(latch.latched());
  EXPECT_NE(std::string(latch.refusal()).find("latch 1"), std::string::npos) << latch.refusal();
  EXPECT_EQ(latch.authority_command(clear(8, kMonitor, 2), kOtherOperator, false, 40 * kMs), LatchEvent::kReleased);
  EXPECT_EQ(latch.accepted_clear(), (ClearId{kOtherOperator, 8}));
}

TEST(SafetyLatchAuthority, ClearWithNothingLatchedIsAcceptedSoARestartedMonitorCanNameIt) {
  SafetyLatch latch;
  latch.set_writer(kMonitor);
  EXPECT_EQ(latch.latch_id(), 0);
  EXPECT_EQ(latch.authority_command(clear(4, kMonitor, 0), kOperator, false, 0), LatchEvent::kNone);
  EXPECT_EQ(latch.accepted_clear(), (ClearId{kOperator, 4}));
}

TEST(SafetyLatchAuthority, OperatorStopLatchesAndAClearReleasesIt) {
  SafetyLatch latch;
  latch.set_writer(kMonitor);
  EXPECT_EQ(latch.authority_command(command(safety_command_t::REQUEST_STOP, 100, 0), kOperator, false, 0),
            LatchEvent::kLatched);
  EXPECT_EQ(latch.cause(), safety_t::CAUSE_OPERATOR);
  EXPECT_EQ(latch.latch_id(), 1);
  EXPECT_EQ(latch.authority_command(clear(1, kMonitor, 1), kOperator, false, 10 * kMs), LatchEvent::kReleased);
}

TEST(SafetyCommandGate, StopIsAcceptedWhateverClockSentTheCommandsBefore) {
  SafetyCommandGate gate;
  const int64_t now = 1'000'000 * kMs;
  // A clear from a host 0.5 s ahead, then a stop from a correct clock: utime is for logs only.
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_CLEAR, now + 500 * kMs, 7), kOperator, now).ok());
  const Verdict v = gate.admit(command(safety_command_t::REQUEST_STOP, now, 0), kOtherOperator, now + 100 * kMs);
  EXPECT_TRUE(v.ok()) << v.what();
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_STOP, now, 0), kOtherOperator, now + 110 * kMs).ok())
      << "a repeated stop is still a stop";
}

TEST(SafetyCommandGate, SenderClockIsNotLookedAtOldAndFutureDatedClearsPass) {
  SafetyCommandGate gate;
  const int64_t now = 1'000'000 * kMs;
  // An operator host whose clock is an hour behind or ahead is no reason to refuse its clear
  // (the old gate refused both); ordering and replay are (writer, seq), the receive time is ours.
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_CLEAR, now - 3'600'000 * kMs, 1), kOperator, now).ok());
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_CLEAR, now + 3'600'000 * kMs, 2), kOperator, now).ok());
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_STOP, -5, 3), kOperator, now).ok());
}

TEST(SafetyCommandGate, ClearIsAppliedOncePerWriterAndSeq) {
  SafetyCommandGate gate;
  const int64_t now = 1'000'000 * kMs;
  EXPECT_TRUE(gate.admit(clear(1), kOperator, now).ok());
  const Verdict replay = gate.admit(clear(1), kOperator, now + 10 * kMs);
  EXPECT_EQ(replay.reason, Reject::kOutOfOrder);
  EXPECT_NE(std::string(replay.what()).find("already decided"), std::string::npos) << replay.what();
  EXPECT_TRUE(gate.admit(clear(1), kOtherOperator, now).ok()) << "another writer's seq 1 is no replay";
  EXPECT_TRUE(gate.admit(clear(0), kOperator, now).ok()) << "an earlier seq not applied yet is no replay";
  EXPECT_EQ(gate.admit(clear(-1), kOperator, now).reason, Reject::kOutOfRange);
  safety_command_t bad = clear(3);
  bad.request = 9;
  EXPECT_EQ(gate.admit(bad, kOperator, now).reason, Reject::kOutOfRange);
}

TEST(SafetyCommandGate, FloodOfDistinctClearsIsRefusedAndSlotsFreeAsReceiveTimePasses) {
  SafetyCommandGate gate;
  const int64_t now = 1'000'000 * kMs;
  for (int64_t i = 0; i < static_cast<int64_t>(SafetyCommandGate::kFloodLimit); ++i) {
    ASSERT_TRUE(gate.admit(clear(i), kOperator, now).ok()) << i;
  }
  const Verdict flood = gate.admit(clear(1000), kOperator, now);
  EXPECT_EQ(flood.reason, Reject::kOutOfRange);
  EXPECT_NE(std::string(flood.what()).find("flood"), std::string::npos) << flood.what();
  EXPECT_TRUE(gate.admit(command(safety_command_t::REQUEST_STOP, 0, 1001), kOperator, now).ok())
      << "a flood of clears never blocks a stop";
  EXPECT_TRUE(gate.admit(clear(1000), kOperator, now + 1100 * kMs).ok()) << "the old ones aged out";
  EXPECT_EQ(gate.admit(clear(3), kOperator, now + 1200 * kMs).reason, Reject::kOutOfOrder)
      << "a clear decided once is remembered by count, not by age";
}

TEST(SafetyLatch, CauseNamesCoverEveryCause) {
  for (int8_t c = safety_t::CAUSE_NONE; c <= safety_t::CAUSE_WRITER; ++c) {
    EXPECT_STRNE(safety_cause_name(c), "unknown") << int(c);
  }
  EXPECT_STREQ(safety_cause_name(safety_t::CAUSE_MONITOR_LOST), "monitor_lost");
  EXPECT_STREQ(safety_cause_name(safety_t::CAUSE_WRITER), "writer");
}

}  // namespace
}  // namespace trocar::service
