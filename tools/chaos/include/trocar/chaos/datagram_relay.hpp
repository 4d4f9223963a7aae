#pragma once

// A relay between two LCM udpm buses (same host, ttl=0): every datagram sent to bus A's group and
// port is sent again to bus B's, and back, as raw bytes. trocar's messages are signed by their
// writer (auth_t: writer, counter, MAC over the channel and the encoding), so the relay needs no
// key and changes nothing a receiver checks: it only decides, per datagram and with a seeded
// random generator, to drop it, send it twice, hold it back behind the next one, or delay it.
// `trocar chaos` puts the arm on bus B and the rest of the system on bus A.

#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace trocar::chaos {

//! A direction through the relay.
enum class Direction : int8_t {
  kAtoB = 0,  //!< from bus A (controller, monitor, planner) to bus B (the arm)
  kBtoA = 1,  //!< from bus B to bus A
};

//! Per-datagram fault probabilities of one direction, each in [0, 1].
struct DatagramFaults {
  double loss = 0.0;         //!< the datagram is dropped [-]
  double duplicate = 0.0;    //!< it is sent twice [-]
  double reorder = 0.0;      //!< it is held back and sent after the next datagram [-]
  double delay = 0.0;        //!< it is sent late [-]
  double delay_min = 0.005;  //!< shortest delay [s]
  double delay_max = 0.030;  //!< longest delay (uniform in between; unequal delays reorder) [s]
};

//! What the relay did in one direction [datagrams].
struct DatagramCounts {
  int64_t received = 0;    //!< datagrams heard on the source bus (the relay's own excluded)
  int64_t forwarded = 0;   //!< copies sent on the destination bus (duplicates included)
  int64_t lost = 0;        //!< dropped
  int64_t duplicated = 0;  //!< sent twice
  int64_t reordered = 0;   //!< held back behind a later datagram
  int64_t delayed = 0;     //!< sent late
  int64_t spared = 0;      //!< of a spared channel: forwarded unfaulted

  //! Datagrams a fault touched: one per lost, duplicated, reordered or delayed datagram.
  int64_t faulted() const { return lost + duplicated + reordered + delayed; }
  DatagramCounts& operator+=(const DatagramCounts& other);
};

//! The relay: one thread, started by the constructor, stopped by the destructor.
class DatagramRelay {
 public:
  //! Relays between the udpm URLs `url_a` and `url_b` (group and port of each, e.g.
  //! "udpm://239.255.76.67:7667?ttl=0"); `seed` seeds the fault decisions. Datagrams of the
  //! channels in `spared` are always forwarded unfaulted (and not counted).
  //! @throw trocar::Error when a URL is not udpm://group:port or a socket cannot be set up.
  DatagramRelay(const std::string& url_a, const std::string& url_b, uint64_t seed,
                std::vector<std::string> spared = {});
  ~DatagramRelay();
  DatagramRelay(const DatagramRelay&) = delete;
  DatagramRelay& operator=(const DatagramRelay&) = delete;

  //! Sets the fault probabilities of `direction` from now on (thread-safe).
  void set_faults(Direction direction, const DatagramFaults& faults);
  //! The fault probabilities of `direction` in use.
  DatagramFaults faults(Direction direction) const;
  //! What was done in `direction` so far (thread-safe).
  DatagramCounts counts(Direction direction) const;
  //! Both directions added up.
  DatagramCounts total() const;
  //! Why the relay thread stopped early ("" while it runs).
  std::string error() const;

 private:
  struct Impl;
  void run();

  Impl* impl_;
  mutable std::mutex mutex_;
  std::array<DatagramFaults, 2> faults_{};
  std::array<DatagramCounts, 2> counts_{};
  std::string error_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

//! Group address and port of a udpm URL ("udpm://239.255.76.67:7667?ttl=0" -> {"239.255.76.67", 7667}).
struct UdpmAddress {
  std::string group;  //!< dotted IPv4 multicast group
  int port = 0;       //!< UDP port
};
//! @throw trocar::ConfigError when `url` is not udpm://a.b.c.d:port[?options].
UdpmAddress parse_udpm_url(const std::string& url);

}  // namespace trocar::chaos
