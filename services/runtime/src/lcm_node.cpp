#include "trocar/service/lcm_node.hpp"

#include <poll.h>
#include <spdlog/spdlog.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <new>

#include "trocar/error.hpp"
#include "trocar/service/session_key.hpp"

namespace trocar::service {
namespace {

//! Rejections on one channel are logged at most once per this interval [us].
constexpr int64_t kLogInterval = 1'000'000;

//! LCM subscribes by regex ("^channel$"); trocar subscribes by exact name.
std::string escape_regex(const std::string& channel) {
  std::string out;
  out.reserve(channel.size() * 2);
  for (char c : channel) {
    if (std::strchr("\\.^$|()[]{}*+?", c) != nullptr) out.push_back('\\');
    out.push_back(c);
  }
  return out;
}

}  // namespace

LcmUrl resolve_lcm_url(const std::string& flag) {
  if (!flag.empty()) return {flag, "--lcm-url"};
  const char* env = std::getenv("LCM_DEFAULT_URL");
  if (env != nullptr && env[0] != '\0') return {env, "LCM_DEFAULT_URL"};
  return {kDefaultLcmUrl, "default"};
}

int64_t ChannelStats::rejected_total() const {
  int64_t total = 0;
  for (int i = 1; i < kRejectCount; ++i) total += rejected[static_cast<std::size_t>(i)];
  return total;
}

LcmNode::LcmNode(const std::string& url_flag, const Clock& clock, const std::string& key_flag)
    : LcmNode(url_flag, clock, load_bus_key(key_flag, std::string())) {}  // session: $TROCAR_BUS_SESSION

LcmNode::LcmNode(const std::string& url_flag, const Clock& clock, const BusKey& key)
    : clock_(clock), key_(key), signer_(key) {
  const LcmUrl resolved = resolve_lcm_url(url_flag);
  url_ = resolved.url;
  lcm_ = std::make_unique<lcm::LCM>(url_);
  if (!lcm_->good()) {
    throw Error("lcm: cannot open LCM URL '" + url_ + "' (from " + resolved.source +
                "): expected a working provider URL such as " + kDefaultLcmUrl +
                " or memq:// (for udpm, the multicast group must be routable on this host)");
  }
}

LcmNode::~LcmNode() = default;

ChannelStats& LcmNode::stats_for(const std::string& channel) {
  for (auto& s : stats_) {
    if (s->channel == channel) return *s;
  }
  stats_.push_back(std::make_unique<ChannelStats>());
  stats_.back()->channel = channel;
  return *stats_.back();
}

void LcmNode::attach(const std::string& channel, std::unique_ptr<Subscription> sub) {
  lcm_subscription_t* handle = lcm_subscribe(
      lcm_->getUnderlyingLCM(), escape_regex(channel).c_str(), &LcmNode::on_message, sub.get());
  if (handle == nullptr) throw Error("lcm: cannot subscribe to channel '" + channel + "'");
  subscriptions_.push_back(std::move(sub));
  channels_.push_back(channel);
  if (watch_handle_ != nullptr && channel == watch_channel_) {
    // The service's own subscription feeds the roster now; one check per datagram is enough.
    lcm_unsubscribe(lcm_->getUnderlyingLCM(), watch_handle_);
    watch_handle_ = nullptr;
  }
}

void LcmNode::watch_heartbeats(const std::string& channel) {
  if (watch_handle_ != nullptr) {
    if (channel == watch_channel_) return;
    throw Error("lcm: watch_heartbeats('" + channel + "') after watch_heartbeats('" + watch_channel_ +
                "'): expected one heartbeat channel per node");
  }
  for (const std::string& c : channels_) {
    if (c == channel) return;
  }
  // Owned by subscriptions_ (kept until the node closes), but not listed in channels_.
  subscriptions_.push_back(std::make_unique<WatchSubscription>(*this, stats_for(channel), WriterPolicy::kMany));
  watch_handle_ = lcm_subscribe(lcm_->getUnderlyingLCM(), escape_regex(channel).c_str(), &LcmNode::on_message,
                                subscriptions_.back().get());
  if (watch_handle_ == nullptr) throw Error("lcm: cannot subscribe to channel '" + channel + "'");
  watch_channel_ = channel;
}

std::size_t LcmNode::accept_live_writers() { return roster_.accept_live(clock_.now()); }

void LcmNode::watch_latch(const SafetyLatch& latch) {
  latch_ = &latch;
  latch_releases_ = latch.releases();
  latch_clear_ = latch.accepted_clear();
}

void LcmNode::check_latch() {
  if (latch_ == nullptr) return;
  if (latch_->releases() == latch_releases_ && latch_->accepted_clear() == latch_clear_) return;
  latch_releases_ = latch_->releases();
  latch_clear_ = latch_->accepted_clear();
  accept_live_writers();
}

void LcmNode::on_message(const lcm_recv_buf_t* rbuf, const char* channel, void* user) {
  // C callback: dispatch() is noexcept, so nothing unwinds through LCM.
  static_cast<Subscription*>(user)->dispatch(*rbuf, channel);
}

std::string WriterFault::describe() const {
  std::string out = std::string(channel);
  if (second_live) {
    out += ": second live writer " + writer_name(writer) + " besides the authorised " + writer_name(other);
  } else {
    out += ": writer changed from " + writer_name(other) + " to " + writer_name(writer) +
           " (a restart; accepted only after an operator's clear)";
  }
  if (unlogged > 0) out += " [+" + std::to_string(unlogged) + " more writer faults on this channel not logged]";
  return out;
}

void LcmNode::Subscription::dispatch(const lcm_recv_buf_t& rbuf, const char* channel) noexcept {
  Verdict verdict;
  try {
    const auto* data = static_cast<const uint8_t*>(rbuf.data);
    const int64_t now = node_.clock_.now();
    const AuthOutcome auth = auth_.check(node_.key_, channel, data, rbuf.data_size, now);
    // A second writer at 500 Hz is one fault, reported at most every kFaultInterval (its messages
    // are all counted); a change of writer is reported every time, unless an operator's clear
    // accepted the new writer (a restarted process, accepted once for all its channels).
    const bool second = auth.verdict.reason == Reject::kSecondWriter;
    const bool fault = node_.roster_.is_fault(auth) &&
                       (!second || last_fault_ < 0 || now - last_fault_ >= kFaultInterval);
    if (fault) {
      last_fault_ = now;
      WriterFault f{channel, second, auth.tail.writer, auth.other_writer, now};
      f.log = last_fault_log_ < 0 || now - last_fault_log_ >= kFaultLogInterval;
      if (f.log) {
        f.unlogged = unlogged_faults_;
        unlogged_faults_ = 0;
        last_fault_log_ = now;
      } else {
        ++unlogged_faults_;
      }
      if (node_.fault_handler_) node_.fault_handler_(f);
    }
    if (!auth.verdict.ok()) {
      verdict = auth.verdict;
    } else {
      node_.roster_.heard(auth.tail.writer, now);
      MessageInfo info{channel, rbuf.recv_utime, rbuf.data_size, now, auth.tail.writer, auth.tail.counter, auth.event};
      verdict = process(data, rbuf.data_size, info);
      node_.check_latch();
    }
  } catch (const std::bad_alloc&) {
    verdict = Verdict::reject(Reject::kDecodeException, "decode ran out of memory (%u bytes in)",
                              static_cast<unsigned>(rbuf.data_size));
  } catch (const std::exception& e) {
    verdict = Verdict::reject(Reject::kDecodeException, "decode threw: %s", e.what());
  } catch (...) {
    verdict = Verdict::reject(Reject::kDecodeException, "decode threw a non-std exception");
  }
  try {
    node_.record(stats_, verdict);
  } catch (...) {
    // Logging failed (e.g. out of memory); the counter is already updated.
  }
}

void LcmNode::record(ChannelStats& stats, const Verdict& verdict) {
  if (verdict.ok()) {
    ++stats.accepted;
    return;
  }
  const auto index = static_cast<std::size_t>(verdict.reason);
  ++stats.rejected[index < stats.rejected.size() ? index : 0];
  const int64_t now = clock_.now();
  if (stats.last_log != 0 && now - stats.last_log < kLogInterval) {
    ++stats.unlogged;
    return;
  }
  if (stats.unlogged > 0) {
    spdlog::warn("{}: rejected ({}): {} [+{} more rejections in the last second]", stats.channel,
                 to_string(verdict.reason), verdict.what(), stats.unlogged);
  } else {
    spdlog::warn("{}: rejected ({}): {}", stats.channel, to_string(verdict.reason), verdict.what());
  }
  stats.last_log = now == 0 ? 1 : now;
  stats.unlogged = 0;
}

void LcmNode::count_rejection(std::string_view channel, const Verdict& verdict) {
  if (verdict.ok()) return;
  record(stats_for(std::string(channel)), verdict);
}

bool LcmNode::publish_signed_raw(const std::string& channel, const void* data, std::size_t size) {
  if (buffer_.size() < size) buffer_.resize(size);
  std::memcpy(buffer_.data(), data, size);
  if (!signer_.sign(channel, buffer_.data(), size)) return publish_failed(channel, "too short to sign");
  return publish_raw(channel, buffer_.data(), size);
}

bool LcmNode::publish_raw(const std::string& channel, const void* data, std::size_t size) {
  if (lcm_publish(lcm_->getUnderlyingLCM(), channel.c_str(), data, static_cast<unsigned>(size)) !=
      0) {
    return publish_failed(channel, "lcm_publish failed");
  }
  return true;
}

bool LcmNode::publish_failed(const std::string& channel, const char* what) {
  ++publish_failures_;
  const int64_t now = clock_.now();
  if (last_publish_log_ == 0 || now - last_publish_log_ >= kLogInterval) {
    spdlog::error("{}: publish failed: {} ({} failures so far)", channel, what, publish_failures_);
    last_publish_log_ = now == 0 ? 1 : now;
  }
  return false;
}

int LcmNode::handle_timeout(int timeout_ms) {
  const int r = lcm_handle_timeout(lcm_->getUnderlyingLCM(), timeout_ms);
  if (r < 0 && errno == EINTR) return 0;
  return r;
}

int LcmNode::handle_until(int64_t deadline_ns) {
  const int fd = lcm_get_fileno(lcm_->getUnderlyingLCM());
  int handled = 0;
  for (;;) {
    const int64_t remaining = deadline_ns - monotonic_ns();
    if (remaining <= 0) return handled;
    pollfd pfd{fd, POLLIN, 0};
    timespec timeout{static_cast<time_t>(remaining / 1'000'000'000),
                     static_cast<long>(remaining % 1'000'000'000)};
    const int r = ppoll(&pfd, 1, &timeout, nullptr);
    if (r < 0) return errno == EINTR ? handled : -1;
    if (r == 0) return handled;
    if ((pfd.revents & POLLIN) == 0) return handled > 0 ? handled : -1;
    if (lcm_handle(lcm_->getUnderlyingLCM()) != 0) return -1;
    ++handled;
  }
}

int LcmNode::handle_pending(int max_messages) {
  const int fd = lcm_get_fileno(lcm_->getUnderlyingLCM());
  int handled = 0;
  while (handled < max_messages) {
    pollfd pfd{fd, POLLIN, 0};
    const int r = poll(&pfd, 1, 0);
    if (r <= 0 || (pfd.revents & POLLIN) == 0) return handled;
    if (lcm_handle(lcm_->getUnderlyingLCM()) != 0) return handled;
    ++handled;
  }
  return handled;
}

const ChannelStats* LcmNode::stats(std::string_view channel) const {
  for (const auto& s : stats_) {
    if (s->channel == channel) return s.get();
  }
  return nullptr;
}

int64_t LcmNode::accepted(std::string_view channel) const {
  const ChannelStats* s = stats(channel);
  return s != nullptr ? s->accepted : 0;
}

int64_t LcmNode::rejected(std::string_view channel, Reject reason) const {
  const ChannelStats* s = stats(channel);
  return s != nullptr ? s->rejected[static_cast<std::size_t>(reason)] : 0;
}

int64_t LcmNode::rejected_total() const {
  int64_t total = 0;
  for (const auto& s : stats_) total += s->rejected_total();
  return total;
}

std::string LcmNode::rejection_summary() const {
  std::string out = "rejected=" + std::to_string(rejected_total());
  for (const auto& s : stats_) {
    for (int i = 1; i < kRejectCount; ++i) {
      const int64_t n = s->rejected[static_cast<std::size_t>(i)];
      if (n == 0) continue;
      out += ' ';
      out += s->channel;
      out += '.';
      out += to_string(static_cast<Reject>(i));
      out += '=';
      out += std::to_string(n);
    }
  }
  return out;
}

}  // namespace trocar::service
