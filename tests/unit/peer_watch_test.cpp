// Heartbeat liveness: alive within three periods, a new pid is a restart, two live pids under one
// name are two systems on one bus.

#include "trocar/service/peer_watch.hpp"

#include <gtest/gtest.h>

namespace trocar::service {
namespace {

constexpr int64_t kMs = 1000;

heartbeat_t beat(const char* service, int32_t pid, int64_t seq, const char* state = "running", double period = 0.5) {
  heartbeat_t msg{};
  msg.seq = seq;
  msg.service = service;
  msg.pid = pid;
  msg.state = state;
  msg.period = period;
  return msg;
}

TEST(PeerWatch, PeerIsAliveForThreeOfItsPeriods) {
  PeerWatch watch;
  EXPECT_EQ(watch.observe(beat("rcm_controller", 10, 0), 0), PeerEvent::kNew);
  EXPECT_NE(watch.alive("rcm_controller", 1500 * kMs), nullptr);
  EXPECT_EQ(watch.alive("rcm_controller", 1501 * kMs), nullptr);
  EXPECT_EQ(watch.observe(beat("rcm_controller", 10, 1), 1000 * kMs), PeerEvent::kKnown);
  EXPECT_NE(watch.alive("rcm_controller", 2400 * kMs), nullptr);
}

TEST(PeerWatch, NewPidAfterTheOldOneIsGoneIsARestart) {
  PeerWatch watch;
  watch.observe(beat("distance_monitor", 10, 0), 0);
  EXPECT_EQ(watch.observe(beat("distance_monitor", 11, 0), 5000 * kMs), PeerEvent::kRestarted);
  EXPECT_EQ(watch.alive("distance_monitor", 5000 * kMs)->pid, 11);
}

TEST(PeerWatch, SecondLivePidUnderOneNameIsADuplicate) {
  PeerWatch watch;
  watch.observe(beat("rcm_controller", 10, 5), 0);
  EXPECT_EQ(watch.observe(beat("rcm_controller", 20, 0), 100 * kMs), PeerEvent::kDuplicate);
  EXPECT_EQ(watch.live_count("rcm_controller", 200 * kMs), 2);
  EXPECT_EQ(watch.live_count(200 * kMs), 2);
}

TEST(PeerWatch, EachPeerKeepsTheWriterIdOfItsLastHeartbeat) {
  PeerWatch watch;
  heartbeat_t first = beat("rcm_controller", 10, 0);
  first.auth.writer = 0x0a01;
  heartbeat_t second = beat("rcm_controller", 20, 0);
  second.auth.writer = 0x0b02;
  watch.observe(first, 0);
  ASSERT_EQ(watch.observe(second, 100 * kMs), PeerEvent::kDuplicate);
  ASSERT_EQ(watch.peers().size(), 2u);
  EXPECT_EQ(watch.peers()[0].writer, 0x0a01);  // the ids a writer fault names
  EXPECT_EQ(watch.peers()[1].writer, 0x0b02);
}

TEST(PeerWatch, StoppingPeerIsNotAlive) {
  PeerWatch watch;
  watch.observe(beat("planner", 10, 0), 0);
  watch.observe(beat("planner", 10, 1, "stopping"), 10 * kMs);
  EXPECT_EQ(watch.alive("planner", 20 * kMs), nullptr);
}

TEST(PeerWatch, ForgetDropsSilentPeers) {
  PeerWatch watch;
  watch.observe(beat("planner", 10, 0), 0);
  watch.observe(beat("arm_sim", 11, 0), 9000 * kMs);
  watch.forget_older_than(5000 * kMs, 10'000 * kMs);
  ASSERT_EQ(watch.peers().size(), 1u);
  EXPECT_EQ(watch.peers()[0].service, "arm_sim");
}

TEST(PeerWatch, RestartLoopsDoNotGrowTheTableWithoutBound) {
  PeerWatch watch;
  for (int32_t pid = 1; pid <= 5000; ++pid) watch.observe(beat("arm_sim", pid, 0), pid * 2000 * kMs);
  EXPECT_LE(watch.peers().size(), 301u);
  EXPECT_EQ(watch.alive("arm_sim", 5000 * 2000 * kMs)->pid, 5000);
}

TEST(PeerWatch, HugePeriodIsClampedNotOverflowed) {
  PeerWatch watch;
  watch.observe(beat("planner", 1, 0, "running", 1e300), 0);
  EXPECT_NE(watch.alive("planner", 100'000 * kMs), nullptr);
  EXPECT_EQ(watch.alive("planner", 200'000 * kMs), nullptr) << "at most 3 x 60 s";
}

}  // namespace
}  // namespace trocar::service
