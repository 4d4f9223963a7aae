#pragma once

// The live node of `trocar view` (docs/view.md): subscribes read-only to what the page draws (it
// never publishes), feeds a ViewState, and serves the page and a Server-Sent Events stream on
// 127.0.0.1. Three kinds of thread, so that nothing on the web side can slow the bus side:
//   - the LCM thread decodes and hands each message to the ViewState under a short mutex;
//   - the frame thread turns the state into at most update_rate frames a second (latest wins);
//   - the HTTP threads (one per connection) each wait for the newest frame and write it; a client
//     that stops reading blocks only its own thread until the write timeout drops it, and it
//     skips the frames it was too slow for.

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "trocar/service/bus_auth.hpp"
#include "trocar/view/view_state.hpp"

namespace trocar::view {

//! Where the view listens and what it reads.
struct ViewServerOptions {
  std::string lcm_url;             //!< LCM URL ("" = $LCM_DEFAULT_URL or trocar's default)
  std::string channel_prefix;      //!< prefix of every channel name, as the services were given
  std::string host = "127.0.0.1";  //!< address served (loopback only by default)
  int port = 8765;                 //!< TCP port, 0 = any free one
  double update_rate = 50.0;       //!< most frames a second per client [Hz]
  int max_clients = 100;           //!< event streams served at once; more get 503 [count]
  double write_timeout = 2.0;      //!< a client that takes longer to accept a frame is dropped [s]
};

//! Counters of the web side, for tests and the shutdown log.
struct ViewServerStats {
  int64_t messages = 0;         //!< bus messages accepted by the ViewState [count]
  int64_t frames = 0;           //!< frames made by the frame thread [count]
  int64_t clients_now = 0;      //!< event streams open [count]
  int64_t clients_total = 0;    //!< event streams opened so far [count]
  int64_t clients_dropped = 0;  //!< event streams ended by a failed or timed-out write [count]
  int64_t clients_refused = 0;  //!< event streams refused (max_clients) [count]
  int64_t frames_sent = 0;      //!< frames written to clients [count]
  int64_t frames_skipped = 0;   //!< frames a slow client never got (it got a newer one) [count]
};

//! The live view: start() opens LCM and the port and starts the threads, stop() ends them.
class ViewServer {
 public:
  //! @throw trocar::Error when LCM cannot be opened; ConfigError on bad options.
  ViewServer(ViewServerOptions options, const service::BusKey& key);
  ~ViewServer();
  ViewServer(const ViewServer&) = delete;
  ViewServer& operator=(const ViewServer&) = delete;

  //! Binds the port and starts the threads; returns the page's URL.
  //! @throw trocar::Error naming host and port when the port cannot be bound.
  std::string start();
  //! Ends the streams and joins every thread (idempotent).
  void stop();
  //! The page's URL ("" before start()).
  const std::string& url() const { return url_; }
  //! The port bound.
  int port() const { return port_; }
  //! A snapshot of the counters.
  ViewServerStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string url_;
  int port_ = 0;
};

//! `trocar view`: serves until SIGINT/SIGTERM, printing the URL and, at the end, the counters.
int run_view(const ViewServerOptions& options, const service::BusKey& key, std::ostream& out);

}  // namespace trocar::view
