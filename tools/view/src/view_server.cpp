#include "trocar/view/view_server.hpp"

#include <httplib.h>
#include <sys/socket.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <nlohmann/json.hpp>
#include <ostream>
#include <thread>

#include "trocar/error.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/service/stop_signal.hpp"
#include "trocar/view/page.hpp"

namespace trocar::view {
namespace {

//! The newest frames, shared by every client: a client waits for a seq newer than its own and
//! takes whatever is newest then (the ones in between are skipped, never queued).
class FrameHub {
 public:
  struct Frame {
    int64_t seq = 0;
    int64_t model_version = -1;
    std::shared_ptr<const std::string> update;
    std::shared_ptr<const std::string> model;
  };

  void publish(std::shared_ptr<const std::string> update, std::shared_ptr<const std::string> model,
               int64_t model_version) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++frame_.seq;
      frame_.update = std::move(update);
      if (model) {
        frame_.model = std::move(model);
        frame_.model_version = model_version;
      }
    }
    cv_.notify_all();
  }
  //! The newest frame once its seq is above `seen`, or the current one after `timeout`.
  Frame wait(int64_t seen, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait_for(lock, timeout, [&] { return closed_ || frame_.seq > seen; });
    return frame_;
  }
  void close() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    cv_.notify_all();
  }
  bool closed() {
    std::lock_guard<std::mutex> lock(mutex_);
    return closed_;
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  Frame frame_;
  bool closed_ = false;
};

}  // namespace

struct ViewServer::Impl {
  Impl(ViewServerOptions o, const service::BusKey& key)
      : options(std::move(o)), state(ViewConfig{options.update_rate}), node(options.lcm_url, clock, key) {
    if (options.max_clients < 1 || options.max_clients > 1000) {
      throw ConfigError("view: --max-clients " + std::to_string(options.max_clients) + ": expected 1..1000");
    }
    if (options.port < 0 || options.port > 65535) {
      throw ConfigError("view: --port " + std::to_string(options.port) + ": expected 0..65535");
    }
    subscribe_all();
  }

  template <typename T, typename F>
  void keep(const char* channel, F on) {
    node.subscribe<T>(options.channel_prefix + channel, [this, on](const T& msg, const service::MessageInfo& info) {
      service::Verdict v = service::Verdict::accept();
      {
        std::lock_guard<std::mutex> lock(state_mutex);
        v = (state.*on)(msg, info.recv_time);
        if (v.ok()) ++messages;
      }
      if (v.ok()) state_cv.notify_one();
      return v;
    });
  }

  void subscribe_all() {
    keep<arm_model_t>(channel::kArmModel, &ViewState::on_arm_model);
    keep<joint_state_t>(channel::kJointState, &ViewState::on_joint_state);
    keep<incision_t>(channel::kIncision, &ViewState::on_incision);
    keep<rcm_status_t>(channel::kRcmStatus, &ViewState::on_rcm_status);
    keep<clearance_t>(channel::kClearance, &ViewState::on_clearance);
    keep<safety_t>(channel::kSafety, &ViewState::on_safety);
    keep<scenario_status_t>(channel::kScenarioStatus, &ViewState::on_scenario_status);
    keep<tissue_t>(channel::kTissue, &ViewState::on_tissue);
    keep<hands_on_t>(channel::kHandsOn, &ViewState::on_hands_on);
  }

  void lcm_loop() {
    while (!stopping.load()) {
      if (node.handle_timeout(100) < 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }

  // Makes at most update_rate frames a second: wakes on a message, waits out the rate limit,
  // then takes the latest state.
  void frame_loop() {
    const auto period = std::chrono::microseconds(static_cast<int64_t>(1e6 / options.update_rate));
    int64_t sent_model = -1;
    auto last = std::chrono::steady_clock::now() - period;
    while (!stopping.load()) {
      std::unique_lock<std::mutex> lock(state_mutex);
      state_cv.wait_for(lock, std::chrono::milliseconds(200),
                        [&] { return stopping.load() || state.version() != seen_version; });
      if (stopping.load()) break;
      if (state.version() == seen_version) continue;
      const auto due = last + period;
      if (std::chrono::steady_clock::now() < due) {
        lock.unlock();
        std::this_thread::sleep_until(due);
        lock.lock();
      }
      seen_version = state.version();
      std::optional<std::string> update = state.take_update(clock.now());
      std::shared_ptr<const std::string> model;
      const int64_t model_version = state.model_version();
      if (model_version != sent_model) {
        model = std::make_shared<const std::string>(state.model_json());
        sent_model = model_version;
      }
      lock.unlock();
      last = std::chrono::steady_clock::now();
      if (update) {
        hub.publish(std::make_shared<const std::string>(std::move(*update)), std::move(model), model_version);
        std::lock_guard<std::mutex> s(stats_mutex);
        ++web.frames;
      }
    }
  }

  void routes() {
    page = page_html("null");
    server.new_task_queue = [n = options.max_clients + 8] { return new httplib::ThreadPool(static_cast<size_t>(n)); };
    const auto timeout = std::chrono::microseconds(static_cast<int64_t>(options.write_timeout * 1e6));
    server.set_write_timeout(timeout);
    server.set_keep_alive_timeout(2);
    server.set_tcp_nodelay(true);  // else Nagle and delayed ACKs hold a frame up to 40 ms
    // A small send buffer, so that a client that stops reading blocks its writes within a few
    // frames and the write timeout drops it, instead of the kernel buffering megabytes for it.
    server.set_socket_options([](socket_t sock) {
      int yes = 1;
      ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
      int bytes = 32 * 1024;
      ::setsockopt(sock, SOL_SOCKET, SO_SNDBUF, &bytes, sizeof bytes);
    });
    server.Get("/", [this](const httplib::Request&, httplib::Response& res) {
      res.set_header("Cache-Control", "no-store");
      res.set_content(page, "text/html; charset=utf-8");
    });
    server.Get("/model", [this](const httplib::Request&, httplib::Response& res) {
      std::lock_guard<std::mutex> lock(state_mutex);
      res.set_content(state.model_json(), "application/json");
    });
    server.Get("/state", [this](const httplib::Request&, httplib::Response& res) {
      std::lock_guard<std::mutex> lock(state_mutex);
      res.set_content(state.update_json(clock.now()), "application/json");
    });
    server.Get("/stats", [this](const httplib::Request&, httplib::Response& res) {
      const ViewServerStats s = snapshot();
      const nlohmann::json j = {{"messages", s.messages},
                                {"frames", s.frames},
                                {"clients_now", s.clients_now},
                                {"clients_total", s.clients_total},
                                {"clients_dropped", s.clients_dropped},
                                {"clients_refused", s.clients_refused},
                                {"frames_sent", s.frames_sent},
                                {"frames_skipped", s.frames_skipped}};
      res.set_content(j.dump(), "application/json");
    });
    server.Get("/events", [this](const httplib::Request&, httplib::Response& res) { events(res); });
    server.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
      if (res.status == 404) res.set_content("trocar view: no page " + req.path + "\n", "text/plain");
    });
  }

  void events(httplib::Response& res) {
    {
      std::lock_guard<std::mutex> s(stats_mutex);
      if (web.clients_now >= options.max_clients) {
        ++web.clients_refused;
        res.status = 503;
        res.set_content("trocar view: " + std::to_string(options.max_clients) + " streams open already\n",
                        "text/plain");
        return;
      }
      ++web.clients_now;
      ++web.clients_total;
    }
    res.set_header("Cache-Control", "no-store");
    struct Client {
      int64_t seen = -1;
      int64_t model = -1;
      bool counted_out = false;
    };
    auto client = std::make_shared<Client>();
    auto leave = [this, client](bool dropped) {
      if (client->counted_out) return;
      client->counted_out = true;
      std::lock_guard<std::mutex> s(stats_mutex);
      --web.clients_now;
      if (dropped) ++web.clients_dropped;
    };
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, client, leave](size_t, httplib::DataSink& sink) {
          if (hub.closed()) {
            leave(false);
            sink.done();
            return true;
          }
          const FrameHub::Frame f = hub.wait(client->seen, std::chrono::milliseconds(1000));
          std::string out;
          if (client->seen < 0) out = "retry: 1000\n\n";
          if (f.model && f.model_version != client->model) {
            out += "event: model\ndata: " + *f.model + "\n\n";
            client->model = f.model_version;
          }
          int64_t skipped = 0;
          if (f.update && f.seq > client->seen) {
            out += "event: update\ndata: " + *f.update + "\n\n";
            if (client->seen >= 0) skipped = f.seq - client->seen - 1;
            client->seen = f.seq;
          }
          if (out.empty()) out = ": keep-alive\n\n";
          if (!sink.write(out.data(), out.size())) {
            leave(true);
            return false;
          }
          std::lock_guard<std::mutex> s(stats_mutex);
          if (f.update) ++web.frames_sent;
          web.frames_skipped += skipped;
          return true;
        },
        [leave](bool) { leave(false); });
  }

  ViewServerStats snapshot() {
    ViewServerStats s;
    {
      std::lock_guard<std::mutex> lock(stats_mutex);
      s = web;
    }
    std::lock_guard<std::mutex> lock(state_mutex);
    s.messages = messages;
    return s;
  }

  ViewServerOptions options;
  service::SystemClock clock;
  std::mutex state_mutex;  // state, seen_version, messages
  std::condition_variable state_cv;
  ViewState state;
  int64_t seen_version = 0;
  int64_t messages = 0;
  service::LcmNode node;
  FrameHub hub;
  httplib::Server server;
  std::string page;
  std::atomic<bool> stopping{false};
  std::thread lcm_thread, frame_thread, http_thread;
  std::mutex stats_mutex;  // web
  ViewServerStats web;     // the web side's counters (messages: see above)
};

ViewServer::ViewServer(ViewServerOptions options, const service::BusKey& key)
    : impl_(std::make_unique<Impl>(std::move(options), key)) {}

ViewServer::~ViewServer() { stop(); }

std::string ViewServer::start() {
  Impl& m = *impl_;
  m.routes();
  if (m.options.port == 0) {
    port_ = m.server.bind_to_any_port(m.options.host);
  } else {
    port_ = m.server.bind_to_port(m.options.host, m.options.port) ? m.options.port : -1;
  }
  if (port_ <= 0) {
    throw Error("view: cannot listen on " + m.options.host + ":" + std::to_string(m.options.port) +
                " (in use? try --port 0 for any free port)");
  }
  m.http_thread = std::thread([&m] { m.server.listen_after_bind(); });
  m.lcm_thread = std::thread([&m] { m.lcm_loop(); });
  m.frame_thread = std::thread([&m] { m.frame_loop(); });
  url_ = "http://" + m.options.host + ":" + std::to_string(port_) + "/";
  return url_;
}

void ViewServer::stop() {
  if (!impl_) return;
  Impl& m = *impl_;
  if (m.stopping.exchange(true)) return;
  m.hub.close();
  m.state_cv.notify_all();
  m.server.stop();
  if (m.http_thread.joinable()) m.http_thread.join();
  if (m.lcm_thread.joinable()) m.lcm_thread.join();
  if (m.frame_thread.joinable()) m.frame_thread.join();
}

ViewServerStats ViewServer::stats() const { return impl_->snapshot(); }

int run_view(const ViewServerOptions& options, const service::BusKey& key, std::ostream& out) {
  service::install_stop_handlers();
  ViewServer server(options, key);
  const std::string url = server.start();
  out << "trocar view: " << url << " (read-only; Ctrl-C to stop)" << std::endl;
  while (!service::stop_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const ViewServerStats s = server.stats();
  server.stop();
  out << "trocar view: stopped; " << s.messages << " messages, " << s.frames << " frames, " << s.clients_total
      << " clients (" << s.clients_dropped << " dropped, " << s.clients_refused << " refused), " << s.frames_sent
      << " frames sent, " << s.frames_skipped << " skipped" << std::endl;
  return 0;
}

}  // namespace trocar::view
