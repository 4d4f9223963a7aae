#include "trocar/service/heartbeat.hpp"

#include <unistd.h>

#include <cmath>
#include <utility>

#include "trocar/error.hpp"

namespace trocar::service {

HeartbeatPublisher::HeartbeatPublisher(LcmNode& node, std::string channel, std::string service,
                                       double rate_hz, const Clock& clock)
    : node_(node), clock_(clock), channel_(std::move(channel)) {
  if (!std::isfinite(rate_hz) || rate_hz <= 0.0 || rate_hz > 1000.0) {
    throw InvalidArgument("heartbeat: rate " + std::to_string(rate_hz) +
                          " Hz: expected a finite value in (0, 1000] Hz");
  }
  period_s_ = 1.0 / rate_hz;
  period_us_ = static_cast<int64_t>(std::llround(period_s_ * 1e6));
  msg_.service = std::move(service);
  msg_.pid = static_cast<int32_t>(getpid());
  msg_.period = period_s_;
  msg_.seq = 0;
}

bool HeartbeatPublisher::due() const { return !sent_ || clock_.now() - last_ >= period_us_; }

bool HeartbeatPublisher::publish(std::string_view state) {
  const int64_t now = clock_.now();
  // Keep the phase when on time; re-anchor after a stall (no burst) or an early, forced publish.
  const int64_t since = now - last_;
  last_ = (sent_ && since >= period_us_ && since < 2 * period_us_) ? last_ + period_us_ : now;
  sent_ = true;
  msg_.utime = clock_.wall_utime();
  msg_.state.assign(state.data(), state.size());
  msg_.rejections = node_.rejection_summary();
  const bool ok = node_.publish(channel_, msg_);
  ++msg_.seq;
  return ok;
}

}  // namespace trocar::service
