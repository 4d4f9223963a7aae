#include "trocar/service/peer_watch.hpp"

#include <algorithm>
#include <cmath>

namespace trocar::service {
namespace {

constexpr double kMaxPeriod = 60.0;            // longest heartbeat period believed [s]
constexpr int64_t kForgetAfter = 600'000'000;  // a writer silent this long is forgotten [us]
constexpr std::size_t kMaxPeers = 256;         // writers remembered at most [-]

}  // namespace

PeerEvent PeerWatch::observe(const heartbeat_t& msg, int64_t now) {
  // A period from the wire is clamped so that a crafted value neither overflows nor keeps a
  // writer "alive" for hours.
  const double period = std::isfinite(msg.period) && msg.period > 0.0 ? std::clamp(msg.period, 1e-3, kMaxPeriod) : 1.0;
  const auto deadline = static_cast<int64_t>(std::llround(kHeartbeatMissedPeriods * period * 1e6));
  const bool stopping = msg.state.rfind("stopping", 0) == 0;
  for (Peer& p : peers_) {
    if (p.service == msg.service && p.pid == msg.pid) {
      p.state = msg.state;
      p.seq = msg.seq;
      p.last_seen = now;
      p.deadline_us = deadline;
      p.stopping = stopping;
      p.writer = msg.auth.writer;
      return PeerEvent::kKnown;
    }
  }
  // Writers dead for long are forgotten, so restart loops and stray writers cannot grow the table
  // without bound (and with it the scans of every heartbeat).
  forget_older_than(kForgetAfter, now);
  if (peers_.size() >= kMaxPeers) peers_.erase(peers_.begin());
  const bool other_alive = live_count(msg.service, now) > 0;
  const bool seen_before = std::any_of(peers_.begin(), peers_.end(),
                                       [&](const Peer& p) { return p.service == msg.service; });
  peers_.push_back(Peer{msg.service, msg.pid, msg.state, msg.seq, now, now, deadline, stopping, msg.auth.writer});
  if (other_alive) return PeerEvent::kDuplicate;
  return seen_before ? PeerEvent::kRestarted : PeerEvent::kNew;
}

const Peer* PeerWatch::alive(const std::string& service, int64_t now) const {
  const Peer* best = nullptr;
  for (const Peer& p : peers_) {
    if (p.service == service && p.alive(now) && (best == nullptr || p.last_seen >= best->last_seen)) best = &p;
  }
  return best;
}

int PeerWatch::live_count(int64_t now) const {
  return static_cast<int>(std::count_if(peers_.begin(), peers_.end(), [&](const Peer& p) { return p.alive(now); }));
}

int PeerWatch::live_count(const std::string& service, int64_t now) const {
  return static_cast<int>(std::count_if(peers_.begin(), peers_.end(),
                                        [&](const Peer& p) { return p.service == service && p.alive(now); }));
}

void PeerWatch::forget_older_than(int64_t age, int64_t now) {
  std::erase_if(peers_, [&](const Peer& p) { return now - p.last_seen > age; });
}

}  // namespace trocar::service
