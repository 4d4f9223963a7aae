#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <functional>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "trocar/service/bus_auth.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/decode_guard.hpp"
#include "trocar/service/safety_latch.hpp"
#include "trocar/service/validation.hpp"

namespace trocar::service {

//! trocar's default LCM URL: multicast that stays on this host.
inline constexpr const char* kDefaultLcmUrl = "udpm://239.255.76.67:7667?ttl=0";

//! An LCM URL and where it came from.
struct LcmUrl {
  std::string url;     //!< the URL passed to lcm_create
  std::string source;  //!< "--lcm-url", "LCM_DEFAULT_URL" or "default"
};

//! The URL to use: `flag` when not empty, else $LCM_DEFAULT_URL when set and not empty, else
//! kDefaultLcmUrl.
LcmUrl resolve_lcm_url(const std::string& flag);

//! What a handler gets to know about a received message besides its content.
struct MessageInfo {
  std::string_view channel;                //!< channel it arrived on
  int64_t recv_utime = 0;                  //!< LCM's receive time (wall clock, for logs) [us]
  std::size_t size = 0;                    //!< encoded size [bytes]
  int64_t recv_time = 0;                   //!< receive time on the node's monotonic clock [us]
  int64_t writer = 0;                      //!< auth.writer, checked by its MAC [-]
  int64_t counter = 0;                     //!< auth.counter, above the writer's last one [-]
  WriterEvent event = WriterEvent::kSame;  //!< first or changed writer of a kSingle channel
};

//! A second live writer on a one-writer channel (the message was dropped), or a new writer that
//! replaced a silent one (the message is passed on): services that hold a latch stop on both.
struct WriterFault {
  std::string_view channel;  //!< where
  bool second_live = false;  //!< true: two live writers; false: the writer changed (a restart)
  int64_t writer = 0;        //!< the new or second writer
  int64_t other = 0;         //!< the authorised (or previous) writer
  int64_t now = 0;           //!< monotonic receive time [us]
  //! True when this fault should be logged: at most one per channel per second (kFaultLogInterval),
  //! every fault still latches and is counted.
  bool log = true;
  int64_t unlogged = 0;      //!< faults on this channel reported but not logged since the last logged one [count]
  //! "TROCAR_JOINT_COMMAND: second live writer 3f2a.. besides 9b1c.." (names both writers), with
  //! " [+N more writer faults on this channel not logged]" when unlogged > 0.
  std::string describe() const;
};

//! The writer rule of a message type: heartbeats (every service) and operator commands (every
//! CLI invocation is a new writer) have many writers; every other channel has one.
template <typename T>
constexpr WriterPolicy default_writer_policy() {
  if constexpr (std::is_same_v<T, heartbeat_t> || std::is_same_v<T, safety_command_t>) {
    return WriterPolicy::kMany;
  } else {
    return WriterPolicy::kSingle;
  }
}

//! Per-channel input counters kept by LcmNode.
struct ChannelStats {
  std::string channel;                           //!< channel name
  int64_t accepted = 0;                          //!< messages the handler accepted [count]
  std::array<int64_t, kRejectCount> rejected{};  //!< dropped messages by Reject value [count]
  int64_t last_log = 0;                          //!< monotonic time of the last rejection log [us]
  int64_t unlogged = 0;                          //!< rejections since then not logged [count]

  //! Sum of every rejected[] counter [count].
  int64_t rejected_total() const;
};

//! Owns an lcm::LCM and makes its input safe: typed subscriptions that decode inside try/catch,
//! check length fields first (DecodeGuard), count every dropped message per channel and reason,
//! and log rejections at most once per second per channel. Nothing thrown by decoding or by a
//! handler reaches LCM's C dispatch.
class LcmNode {
 public:
  //! Handler of a decoded message; returns Verdict::accept() or the reason it was dropped.
  template <typename T>
  using Handler = std::function<Verdict(const T& msg, const MessageInfo& info)>;

  //! Called for every WriterFault, before the message's handler (if it is passed on).
  using WriterFaultHandler = std::function<void(const WriterFault&)>;

  //! Opens LCM on resolve_lcm_url(url_flag) with load_bus_key(key_flag, ""): the system key at
  //! resolve_key_path(key_flag), or the key of the session in $TROCAR_BUS_SESSION;
  //! `clock` gives receive times and times the rejection-log throttle.
  //! @throw trocar::Error naming the URL and its source when LCM cannot be opened, or
  //! trocar::ConfigError when the key file is missing or readable by others.
  LcmNode(const std::string& url_flag, const Clock& clock, const std::string& key_flag = "");
  //! Opens LCM on resolve_lcm_url(url_flag) with `key`.
  LcmNode(const std::string& url_flag, const Clock& clock, const BusKey& key);
  //! Unsubscribes everything and closes LCM.
  ~LcmNode();
  LcmNode(const LcmNode&) = delete;
  LcmNode& operator=(const LcmNode&) = delete;

  //! The URL in use.
  const std::string& url() const { return url_; }
  //! The underlying LCM instance (for tests and raw use).
  lcm::LCM& lcm() { return *lcm_; }

  //! Subscribes to exactly `channel` (regex characters are escaped). Each datagram's auth tail is
  //! checked (MAC, writer order, `policy`), then DecodeGuard<T>, then it is decoded into a message
  //! reused across calls and passed to `handler`; a failure at any stage is counted under that
  //! channel. Set-up time only (allocates).
  template <typename T>
  void subscribe(const std::string& channel, Handler<T> handler,
                 WriterPolicy policy = default_writer_policy<T>()) {
    auto sub = std::make_unique<TypedSubscription<T>>(*this, stats_for(channel),
                                                      std::move(handler), policy);
    attach(channel, std::move(sub));
  }

  //! Who hears about writer faults (one handler per node; replaces the previous one).
  void on_writer_fault(WriterFaultHandler handler) { fault_handler_ = std::move(handler); }

  //! Hears every writer on `channel` (the heartbeat channel, WriterPolicy::kMany) even when the
  //! service does not subscribe to it, so that accept_live_writers() knows each live process
  //! before it writes anything else; its messages are checked and counted under `channel` like
  //! any other. A no-op when something already subscribed to `channel`. Set-up time only.
  void watch_heartbeats(const std::string& channel);
  //! Every writer heard within the live window (on any channel, heartbeats included) becomes
  //! accepted: its first message after replacing a silent writer (WriterEvent::kChanged) is no
  //! writer fault. Call when an operator's clear is accepted (or use watch_latch()). Returns how
  //! many writers were accepted [count].
  std::size_t accept_live_writers();
  //! accept_live_writers() whenever `latch` (which must outlive this node) is released or, as the
  //! authority, accepts a clear: checked after each message's handler, so the writers live at
  //! that moment are the accepted ones.
  void watch_latch(const SafetyLatch& latch);
  //! The writers heard and accepted.
  const WriterRoster& writers() const { return roster_; }

  //! Encodes `msg` into a reused buffer, signs it (auth tail) and publishes it; false (counted,
  //! logged) on failure. msg.auth is ignored: the tail is written over the encoding.
  template <typename T>
  bool publish(const std::string& channel, const T& msg) {
    const int size = msg.getEncodedSize();
    if (size < 0) return publish_failed(channel, "getEncodedSize failed");
    if (buffer_.size() < static_cast<std::size_t>(size))
      buffer_.resize(static_cast<std::size_t>(size));
    if (msg.encode(buffer_.data(), 0, size) != size)
      return publish_failed(channel, "encode failed");
    if (!signer_.sign(channel, buffer_.data(), static_cast<std::size_t>(size)))
      return publish_failed(channel, "too short to sign");
    return publish_raw(channel, buffer_.data(), static_cast<std::size_t>(size));
  }

  //! Copies `data[0..size)`, writes a valid auth tail over its last kAuthTailSize bytes and
  //! publishes it (tests of what a key holder's malformed message does).
  bool publish_signed_raw(const std::string& channel, const void* data, std::size_t size);

  //! Publishes raw bytes as they are (unsigned: receivers drop them); false on failure.
  bool publish_raw(const std::string& channel, const void* data, std::size_t size);

  //! This process's writer id on the bus.
  int64_t writer() const { return signer_.writer(); }
  //! The key in use (the system key, or the run's session key).
  const BusKey& key() const { return key_; }

  //! Waits up to `timeout_ms` [ms] for one message and dispatches it: > 0 handled, 0 timed out
  //! or interrupted by a signal, < 0 LCM error.
  int handle_timeout(int timeout_ms);
  //! Dispatches messages until the CLOCK_MONOTONIC time `deadline_ns` [ns] (see monotonic_ns());
  //! returns early when a signal interrupts the wait. Returns the number dispatched, < 0 on error.
  int handle_until(int64_t deadline_ns);
  //! Dispatches messages already waiting, at most `max_messages`, without blocking; returns how
  //! many.
  int handle_pending(int max_messages = 1000);

  //! Counters of `channel`, or nullptr when nothing subscribed to it.
  const ChannelStats* stats(std::string_view channel) const;
  //! Messages `channel`'s handlers accepted [count].
  int64_t accepted(std::string_view channel) const;
  //! Messages dropped on `channel` for `reason` [count].
  int64_t rejected(std::string_view channel, Reject reason) const;
  //! Messages dropped on every channel for any reason [count].
  int64_t rejected_total() const;
  //! Failed publish calls [count].
  int64_t publish_failures() const { return publish_failures_; }
  //! "rejected=<total>" followed by " <CHANNEL>.<reason>=<n>" for every nonzero counter.
  std::string rejection_summary() const;

  //! Counts a rejection that the service found outside a handler (e.g. a stale input when used).
  void count_rejection(std::string_view channel, const Verdict& verdict);

 private:
  class Subscription {
   public:
    Subscription(LcmNode& node, ChannelStats& stats, WriterPolicy policy)
        : node_(node), stats_(stats), auth_(policy) {}
    virtual ~Subscription() = default;
    Subscription(const Subscription&) = delete;
    Subscription& operator=(const Subscription&) = delete;
    //! Decodes and handles one datagram; never throws.
    void dispatch(const lcm_recv_buf_t& rbuf, const char* channel) noexcept;

   protected:
    //! Guard, decode and handle; may throw (dispatch catches).
    virtual Verdict process(const uint8_t* data, std::size_t size, const MessageInfo& info) = 0;

   private:
    //! A continuing second writer is reported to on_writer_fault at most this often [us].
    static constexpr int64_t kFaultInterval = 100'000;
    //! Writer faults on one channel are marked for logging (WriterFault::log) at most this often [us].
    static constexpr int64_t kFaultLogInterval = 1'000'000;
    LcmNode& node_;
    ChannelStats& stats_;
    ChannelAuth auth_;
    int64_t last_fault_ = -1;
    int64_t last_fault_log_ = -1;
    int64_t unlogged_faults_ = 0;
  };

  //! watch_heartbeats(): checks, counts and feeds the roster; nothing to decode.
  class WatchSubscription final : public Subscription {
   public:
    using Subscription::Subscription;

   protected:
    Verdict process(const uint8_t*, std::size_t, const MessageInfo&) override { return Verdict::accept(); }
  };

  template <typename T>
  class TypedSubscription final : public Subscription {
   public:
    TypedSubscription(LcmNode& node, ChannelStats& stats, Handler<T> handler,
                      WriterPolicy policy)
        : Subscription(node, stats, policy), handler_(std::move(handler)) {}

   protected:
    Verdict process(const uint8_t* data, std::size_t size, const MessageInfo& info) override {
      Verdict v = DecodeGuard<T>::check(data, size);
      if (!v.ok()) return v;
      if (msg_.decode(data, 0, static_cast<int>(size)) < 0) {
        return Verdict::reject(Reject::kUndecodable,
                               "%zu bytes do not decode as %s (garbage, truncated or another type)",
                               size, T::getTypeName());
      }
      try {
        return handler_(msg_, info);
      } catch (const std::exception& e) {
        return Verdict::reject(Reject::kHandlerException, "handler threw: %s", e.what());
      } catch (...) {
        return Verdict::reject(Reject::kHandlerException, "handler threw a non-std exception");
      }
    }

   private:
    Handler<T> handler_;
    T msg_{};
  };

  static void on_message(const lcm_recv_buf_t* rbuf, const char* channel, void* user);
  ChannelStats& stats_for(const std::string& channel);
  void attach(const std::string& channel, std::unique_ptr<Subscription> sub);
  //! After a handler: accept_live_writers() when the watched latch released or accepted a clear.
  void check_latch();
  void record(ChannelStats& stats, const Verdict& verdict);
  bool publish_failed(const std::string& channel, const char* what);

  const Clock& clock_;
  BusKey key_;
  BusSigner signer_;
  WriterFaultHandler fault_handler_;
  WriterRoster roster_;
  const SafetyLatch* latch_ = nullptr;
  int64_t latch_releases_ = 0;
  ClearId latch_clear_{};
  std::vector<std::string> channels_;  // channels subscribed by the service
  std::string watch_channel_;           // watch_heartbeats(), while nothing else subscribes to it
  lcm_subscription_t* watch_handle_ = nullptr;
  std::string url_;
  std::unique_ptr<lcm::LCM> lcm_;
  std::vector<std::unique_ptr<ChannelStats>> stats_;
  std::vector<std::unique_ptr<Subscription>> subscriptions_;
  std::vector<uint8_t> buffer_;
  int64_t publish_failures_ = 0;
  int64_t last_publish_log_ = 0;
};

//! Encodes `msg`, signs it with `signer` and publishes it on a plain lcm::LCM (tests and tools
//! that do not own an LcmNode); false when encoding or publishing fails. Allocates.
template <typename T>
bool signed_publish(lcm::LCM& lcm, BusSigner& signer, const std::string& channel, const T& msg) {
  const int size = msg.getEncodedSize();
  if (size <= 0) return false;
  std::vector<uint8_t> bytes(static_cast<std::size_t>(size));
  if (msg.encode(bytes.data(), 0, size) != size) return false;
  if (!signer.sign(channel, bytes.data(), bytes.size())) return false;
  return lcm.publish(channel, bytes.data(), static_cast<unsigned>(size)) == 0;
}

}  // namespace trocar::service
