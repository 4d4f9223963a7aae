#pragma once

// Liveness of the services on a bus from their heartbeats: who is alive, who restarted (a new
// pid under the same name), and whether two systems share the bus (two live pids under one name).
// Pure: heartbeats go in with the receiver's monotonic receive time.

#include <cstdint>
#include <string>
#include <vector>

#include "trocar/heartbeat_t.hpp"

namespace trocar::service {

//! A heartbeat missing for this many of its announced periods means its writer is dead [-].
inline constexpr double kHeartbeatMissedPeriods = 3.0;

//! What PeerWatch knows of one writer (service name + pid).
struct Peer {
  std::string service;       //!< heartbeat_t.service
  int32_t pid = -1;          //!< heartbeat_t.pid
  std::string state;         //!< last heartbeat_t.state
  int64_t seq = -1;          //!< last heartbeat_t.seq
  int64_t first_seen = 0;    //!< monotonic receive time of its first heartbeat [us]
  int64_t last_seen = 0;     //!< monotonic receive time of its last heartbeat [us]
  int64_t deadline_us = 0;   //!< silent for longer than this = dead (missed periods x period) [us]
  bool stopping = false;     //!< its last state began with "stopping"
  int64_t writer = 0;        //!< auth.writer of its last heartbeat (the id writer faults name) [-]

  //! Alive at monotonic `now` [us]: heard within its deadline and not stopping.
  bool alive(int64_t now) const { return !stopping && now - last_seen <= deadline_us; }
};

//! What one heartbeat told PeerWatch.
enum class PeerEvent : int8_t {
  kKnown,      //!< a writer already known
  kNew,        //!< first heartbeat of this service
  kRestarted,  //!< this service under a new pid while the old one is gone
  kDuplicate,  //!< a second live pid under a service name already alive: two writers
};

//! Heartbeat bookkeeping for every service on a bus.
class PeerWatch {
 public:
  //! Records a heartbeat received at monotonic `now` [us].
  PeerEvent observe(const heartbeat_t& msg, int64_t now);
  //! The newest writer of `service` alive at `now`, or nullptr.
  const Peer* alive(const std::string& service, int64_t now) const;
  //! Every live writer at `now` [count], all services.
  int live_count(int64_t now) const;
  //! Live writers of `service` at `now` [count]; more than one means two systems share the bus.
  int live_count(const std::string& service, int64_t now) const;
  //! Every writer ever seen, oldest first.
  const std::vector<Peer>& peers() const { return peers_; }
  //! Forgets writers silent for longer than `age` [us] at `now`.
  void forget_older_than(int64_t age, int64_t now);

 private:
  std::vector<Peer> peers_;
};

}  // namespace trocar::service
