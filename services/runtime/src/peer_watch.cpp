#include "trocar/service/peer_watch.hpp"

#include <algorithm>
#include <cmath>

namespace trocar::service {

PeerEvent PeerWatch::observe(const heartbeat_t& msg, int64_t now) {
  const double period = std::isfinite(msg.period) && msg.period > 0.0 ? msg.period : 1.0;
  const auto deadline = static_cast<int64_t>(std::llround(kHeartbeatMissedPeriods * period * 1e6));
  const bool stopping = msg.state.rfind("stopping", 0) == 0;
  for (Peer& p : peers_) {
    if (p.service == msg.service && p.pid == msg.pid) {
      p.state = msg.state;
      p.seq = msg.seq;
      p.last_seen = now;
      p.deadline_us = deadline;
      p.stopping = stopping;
      return PeerEvent::kKnown;
    }
  }
  const bool other_alive = live_count(msg.service, now) > 0;
  const bool seen_before = std::any_of(peers_.begin(), peers_.end(),
                                       [&](const Peer& p) { return p.service == msg.service; });
  peers_.push_back(Peer{msg.service, msg.pid, msg.state, msg.seq, now, now, deadline, stopping});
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
