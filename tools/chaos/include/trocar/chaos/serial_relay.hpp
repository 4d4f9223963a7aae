#pragma once

// A serial line between trocar-bridge and trocar-firmware-sim that can be made noisy and be
// unplugged: the relay opens the simulator's pseudo-terminal as its client, offers a pty of its
// own to the bridge (a symlink at `link_path`, the bridge's --port) and copies bytes both ways.
// Line noise flips a bit of a byte or drops it, with per-byte probabilities and a seeded random
// generator; unplugging closes the bridge's side (the bridge reads a hang-up) and removes the
// link, plugging back in offers a new pty at the same link.

#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

namespace trocar::chaos {

//! Per-byte line noise, each probability in [0, 1].
struct LineNoise {
  double flip = 0.0;  //!< one random bit of the byte is inverted [-]
  double drop = 0.0;  //!< the byte is lost [-]
};

//! What the serial relay did [bytes, except unplugs].
struct SerialCounts {
  int64_t forwarded = 0;  //!< bytes passed on (either way)
  int64_t flipped = 0;    //!< bytes passed on with one bit inverted
  int64_t dropped = 0;    //!< bytes lost to noise
  int64_t cut = 0;        //!< bytes lost while unplugged
  int64_t unplugs = 0;    //!< times the bridge's side was closed
};

//! The relay: one thread, started by the constructor, stopped by the destructor.
class SerialRelay {
 public:
  //! Opens `device_path` (the simulator's pty link), offers a pty at `link_path`; `seed` seeds
  //! the noise.
  //! @throw trocar::Error when either cannot be opened or made.
  SerialRelay(const std::string& device_path, std::string link_path, uint64_t seed);
  ~SerialRelay();
  SerialRelay(const SerialRelay&) = delete;
  SerialRelay& operator=(const SerialRelay&) = delete;

  //! Line noise from now on, both directions (thread-safe).
  void set_noise(const LineNoise& noise);
  //! Pulls the plug: the bridge's pty is closed and the link removed (thread-safe).
  void unplug();
  //! Plugs back in: a new pty at the link (thread-safe; no-op when plugged).
  void plug();
  //! True while plugged in.
  bool plugged() const;
  //! What was done so far (thread-safe).
  SerialCounts counts() const;
  //! Why the relay thread stopped early ("" while it runs).
  std::string error() const;
  //! The bridge's port.
  const std::string& link_path() const { return link_path_; }

 private:
  void run();
  void open_bridge_side();   // relay thread (and the constructor)
  void close_bridge_side();  // relay thread

  std::string link_path_;
  int device_fd_ = -1;
  int master_fd_ = -1;  // the bridge's side; only the relay thread touches it after construction
  std::atomic<bool> want_plugged_{true};
  std::atomic<bool> plugged_{false};
  mutable std::mutex mutex_;
  LineNoise noise_;
  SerialCounts counts_;
  uint64_t seed_;
  std::string error_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace trocar::chaos
