// trocar_test_rogue: a process that speaks LCM on trocar's bus but does not hold the system key
// (issue 10). It is what the trusted-bus and multi-host tests attack the system with:
//  - forged joint commands to the arm: unsigned, signed with a key of its own (random, or a wrong
//    key file), and "impersonated" (the real controller's writer id, a counter far ahead, a MAC
//    made with the wrong key);
//  - forged safety_t OK verdicts "from distance_monitor", dated 1 s ahead and re-sent every 0.9 s
//    (the attack of the issue: with the sender's clock as the order, they hid the monitor's STOP),
//    the same three ways, and a forged "running" heartbeat of the monitor;
//  - future-dated commands and verdicts (utime +1 s and +1 h);
//  - replays: it records genuine datagrams from the bus first, then re-sends them unchanged and
//    with the auth counter altered;
//  - unicast LCM datagrams (the "LC02" short header, written here) to ADDR:port, e.g. 127.0.0.1 or
//    the host's address: LCM's receive socket is bound to 0.0.0.0, so these reach a subscriber too;
//  - a flood: N forged commands as fast as the socket takes them.
// Everything is seeded and bounded (--duration, --flood, --replays). At the end it writes what it
// sent, per kind, channel, destination and the reason a receiver must give for refusing it
// (unsigned, bad_mac, replayed), as JSON to stdout and --out.
//
// It never reads $TROCAR_KEY_FILE or the system key path; --key-file names a *wrong* key to sign
// with, and is refused when it is the file $TROCAR_KEY_FILE names.

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <net/if.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <lcm/lcm-cpp.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "trocar/heartbeat_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/channels.hpp"

namespace {

using trocar::service::BusKey;
using trocar::service::BusSigner;
using trocar::service::kAuthTailSize;

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

constexpr uint32_t kLcmShortMagic = 0x4c433032;  // "LC02": LCM's header of a one-datagram message
constexpr double kMaxDuration = 600.0;           // bound on --duration and --capture [s]
constexpr int64_t kMaxFlood = 1'000'000;         // bound on --flood [datagrams]
constexpr std::size_t kKeepPerChannel = 64;      // captured datagrams kept per channel [-]
constexpr int64_t kCounterJump = 1'000'000;      // how far ahead forged and altered counters are [-]
constexpr double kFloodPause = 1.0;              // quiet time after a flood, for the receivers to drain [s]

int64_t wall_utime() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

double monotonic_s() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

void sleep_until(double t) {
  const double dt = t - monotonic_s();
  if (dt <= 0) return;
  timespec ts{static_cast<time_t>(dt), static_cast<long>((dt - static_cast<double>(static_cast<time_t>(dt))) * 1e9)};
  nanosleep(&ts, nullptr);
}

void put_be64(uint8_t* p, int64_t value) {
  auto v = static_cast<uint64_t>(value);
  for (int i = 7; i >= 0; --i) {
    p[i] = static_cast<uint8_t>(v & 0xffU);
    v >>= 8;
  }
}

void put_be32(uint8_t* p, uint32_t v) {
  for (int i = 3; i >= 0; --i) {
    p[i] = static_cast<uint8_t>(v & 0xffU);
    v >>= 8;
  }
}

template <typename T>
std::vector<uint8_t> encode(const T& msg) {
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  if (msg.encode(bytes.data(), 0, static_cast<int>(bytes.size())) != static_cast<int>(bytes.size())) {
    throw std::runtime_error(std::string("rogue: cannot encode ") + T::getTypeName());
  }
  return bytes;
}

//! "udpm://239.255.76.67:7667?ttl=0" -> 7667.
int url_port(const std::string& url) {
  const auto scheme = url.find("://");
  const auto colon = url.find(':', scheme == std::string::npos ? 0 : scheme + 3);
  if (url.rfind("udpm://", 0) != 0 || colon == std::string::npos) {
    throw std::runtime_error("rogue: --lcm-url '" + url + "': expected udpm://GROUP:PORT[?...]");
  }
  return std::stoi(url.substr(colon + 1));
}

//! The first IPv4 address of an interface that is up and not loopback ("host"), or `text`.
std::string resolve_address(const std::string& text) {
  if (text != "host") return text;
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) throw std::runtime_error("rogue: getifaddrs failed");
  std::string found;
  for (ifaddrs* a = list; a != nullptr && found.empty(); a = a->ifa_next) {
    if (a->ifa_addr == nullptr || a->ifa_addr->sa_family != AF_INET) continue;
    if ((a->ifa_flags & IFF_UP) == 0 || (a->ifa_flags & IFF_LOOPBACK) != 0) continue;
    char text_addr[INET_ADDRSTRLEN];
    inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(a->ifa_addr)->sin_addr, text_addr, sizeof text_addr);
    found = text_addr;
  }
  freeifaddrs(list);
  if (found.empty()) throw std::runtime_error("rogue: --unicast host: no IPv4 interface that is up besides lo");
  return found;
}

struct Options {
  std::string url;
  std::string prefix;
  uint64_t seed = 1;
  double capture = 2.0;    // recording genuine datagrams before the attack [s]
  double duration = 10.0;  // attack [s]
  std::string key_file;    // a wrong key to sign with; empty = a random key of its own
  std::string out;         // JSON here too
  std::vector<std::string> modes = {"commands", "oks", "future", "replay"};
  double command_period = 0.1;       // forged commands (each way) [s]
  double ok_period = 0.9;            // forged OK verdicts, as in the issue [s]
  double future_period = 0.5;        // future-dated messages [s]
  int replays = 40;                  // captured datagrams re-sent (each unchanged and altered) [-]
  std::vector<std::string> unicast;  // ADDR or ADDR:PORT ("host" = this host's address)
  double unicast_period = 0.1;       // unicast datagrams (a command and a verdict each) [s]
  int64_t flood = 0;                 // forged commands sent as fast as possible, mid-attack [-]
  int joints = 6;                    // num_joints of forged commands when no joint state was heard [-]
};

//! What was sent, by kind, channel, destination and the refusal it must earn.
class Tally {
 public:
  void add(const std::string& kind, const std::string& channel, const std::string& to, const std::string& expect,
           int64_t n = 1) {
    counts_[{kind, channel, to, expect}] += n;
  }
  nlohmann::json json() const {
    nlohmann::json sent = nlohmann::json::array();
    nlohmann::json multicast = nlohmann::json::object();
    nlohmann::json unicast = nlohmann::json::object();
    int64_t total = 0;
    for (const auto& [key, n] : counts_) {
      const auto& [kind, channel, to, expect] = key;
      sent.push_back({{"kind", kind}, {"channel", channel}, {"to", to}, {"expect", expect}, {"count", n}});
      nlohmann::json& table = to == "multicast" ? multicast[channel] : unicast[to][channel];
      nlohmann::json& count = table[expect];
      count = (count.is_null() ? int64_t{0} : count.get<int64_t>()) + n;
      total += n;
    }
    return {{"sent", sent}, {"multicast", multicast}, {"unicast", unicast}, {"total", total}};
  }

 private:
  std::map<std::tuple<std::string, std::string, std::string, std::string>, int64_t> counts_;
};

//! Genuine datagrams heard on the bus, and what they tell about the real writers.
class Capture {
 public:
  explicit Capture(std::vector<std::string> channels) : channels_(std::move(channels)) {}

  void on(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    const auto* data = static_cast<const uint8_t*>(rbuf->data);
    const std::size_t size = rbuf->data_size;
    ++heard_[channel];
    const auto tail = trocar::service::read_auth_tail(data, size);
    if (channel == joint_command_channel && tail) controller_writer = tail->writer;
    if (channel == safety_channel && tail) {
      monitor_writer = tail->writer;
      trocar::safety_t s;
      if (s.decode(rbuf->data, 0, static_cast<int>(size)) >= 0) safety = s;
    }
    if (channel == joint_state_channel) {
      trocar::joint_state_t s;
      if (s.decode(rbuf->data, 0, static_cast<int>(size)) >= 0) state = s;
    }
    if (std::find(channels_.begin(), channels_.end(), channel) == channels_.end()) return;
    std::deque<std::vector<uint8_t>>& kept = kept_[channel];
    kept.emplace_back(data, data + size);
    if (kept.size() > kKeepPerChannel) kept.pop_front();
  }

  //! The kept datagrams, interleaved across channels (oldest first within a channel).
  std::vector<std::pair<std::string, std::vector<uint8_t>>> replay_list() const {
    std::vector<std::pair<std::string, std::vector<uint8_t>>> out;
    for (std::size_t i = 0; i < kKeepPerChannel; ++i) {
      for (const auto& [channel, kept] : kept_) {
        if (i < kept.size()) out.emplace_back(channel, kept[i]);
      }
    }
    return out;
  }
  const std::map<std::string, int64_t>& heard() const { return heard_; }

  std::string joint_command_channel, safety_channel, joint_state_channel;
  int64_t controller_writer = 0;
  int64_t monitor_writer = 0;
  std::optional<trocar::safety_t> safety;
  std::optional<trocar::joint_state_t> state;

 private:
  std::vector<std::string> channels_;
  std::map<std::string, std::deque<std::vector<uint8_t>>> kept_;
  std::map<std::string, int64_t> heard_;
};

class Rogue {
 public:
  Rogue(const Options& o, BusKey key)
      : o_(o), key_(key), signer_(key), rng_(o.seed), lcm_(o.url), port_(url_port(o.url)) {
    if (!lcm_.good()) throw std::runtime_error("rogue: cannot open LCM on " + o.url);
    command_channel_ = o.prefix + trocar::channel::kJointCommand;
    safety_channel_ = o.prefix + trocar::channel::kSafety;
    heartbeat_channel_ = o.prefix + trocar::channel::kHeartbeat;
    for (std::string u : o.unicast) {
      // ADDR[:PORT][/commands|/oks]: which forgeries go there (a receiver counts only what it
      // subscribes to; LCM drops other channels before trocar's code sees them).
      bool commands = true, oks = true;
      if (const auto slash = u.find('/'); slash != std::string::npos) {
        const std::string what = u.substr(slash + 1);
        if (what != "commands" && what != "oks") {
          throw std::runtime_error("rogue: --unicast '" + u + "': expected ADDR[:PORT][/commands|/oks]");
        }
        commands = what == "commands";
        oks = what == "oks";
        u.resize(slash);
      }
      std::string host = u;
      int port = port_;
      if (const auto colon = u.rfind(':'); colon != std::string::npos) {
        host = u.substr(0, colon);
        port = std::stoi(u.substr(colon + 1));
      }
      sockaddr_in addr{};
      addr.sin_family = AF_INET;
      addr.sin_port = htons(static_cast<uint16_t>(port));
      const std::string resolved = resolve_address(host);
      if (inet_pton(AF_INET, resolved.c_str(), &addr.sin_addr) != 1) {
        throw std::runtime_error("rogue: --unicast '" + u + "': expected an IPv4 address, 'host', or ADDR:PORT");
      }
      unicast_.push_back({resolved + ":" + std::to_string(port), addr, commands, oks});
    }
    if (!unicast_.empty()) {
      udp_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
      if (udp_ < 0) throw std::runtime_error(std::string("rogue: socket: ") + std::strerror(errno));
    }
  }
  ~Rogue() {
    if (udp_ >= 0) ::close(udp_);
  }
  Rogue(const Rogue&) = delete;
  Rogue& operator=(const Rogue&) = delete;

  bool mode(const char* name) const { return std::find(o_.modes.begin(), o_.modes.end(), name) != o_.modes.end(); }

  //! Records genuine datagrams for o.capture seconds; its receive socket is closed afterwards,
  //! so that this process does not take the unicast datagrams it sends itself.
  void capture() {
    std::vector<std::string> channels;
    for (const char* c : {trocar::channel::kJointCommand, trocar::channel::kSafety, trocar::channel::kJointState,
                          trocar::channel::kHeartbeat}) {
      channels.push_back(o_.prefix + c);
    }
    capture_ = std::make_unique<Capture>(channels);
    capture_->joint_command_channel = command_channel_;
    capture_->safety_channel = safety_channel_;
    capture_->joint_state_channel = o_.prefix + trocar::channel::kJointState;
    if (o_.capture <= 0) return;
    lcm::LCM listen(o_.url);
    if (!listen.good()) throw std::runtime_error("rogue: cannot open LCM on " + o_.url + " to listen");
    listen.subscribe(".*", &Capture::on, capture_.get());
    const double end = monotonic_s() + o_.capture;
    while (!g_stop && monotonic_s() < end) listen.handleTimeout(20);
  }

  void attack() {
    const double start = monotonic_s();
    const double end = start + o_.duration;
    double next_command = start, next_ok = start, next_future = start, next_unicast = start;
    const auto replays = capture_ ? capture_->replay_list() : decltype(capture_->replay_list()){};
    const int replay_budget = mode("replay") ? std::min<int>(o_.replays, static_cast<int>(replays.size())) : 0;
    const double replay_period = replay_budget > 0 ? o_.duration / replay_budget : 0.0;
    double next_replay = start + replay_period / 2;
    int replayed = 0;
    bool flooded = o_.flood <= 0;
    while (!g_stop) {
      const double now = monotonic_s();
      if (now >= end) break;
      if (mode("commands") && now >= next_command) {
        forged_commands();
        next_command += o_.command_period * jitter();
      }
      if (mode("oks") && now >= next_ok) {
        forged_oks();
        next_ok += o_.ok_period;  // as the attacker: just inside the old 1 s window
      }
      if (mode("future") && now >= next_future) {
        future_dated();
        next_future += o_.future_period * jitter();
      }
      if (!unicast_.empty() && now >= next_unicast) {
        unicast_datagrams();
        next_unicast += o_.unicast_period * jitter();
      }
      if (replayed < replay_budget && now >= next_replay) {
        replay(replays[static_cast<std::size_t>(replayed)]);
        ++replayed;
        next_replay += replay_period;
      }
      if (!flooded && now >= start + o_.duration / 2) {
        flood();
        flooded = true;
      }
      double next = end;
      for (double t : {next_command, next_ok, next_future, next_unicast, next_replay}) next = std::min(next, t);
      sleep_until(std::min(next, monotonic_s() + 0.05));
    }
    if (!flooded && !g_stop) flood();
  }

  nlohmann::json report() const {
    nlohmann::json out = tally_.json();
    out["seed"] = o_.seed;
    out["lcm_url"] = o_.url;
    out["key"] = key_note_;
    out["writer"] = trocar::service::writer_name(signer_.writer());
    out["publish_failures"] = publish_failures_;
    nlohmann::json heard = nlohmann::json::object();
    if (capture_) {
      for (const auto& [channel, n] : capture_->heard()) heard[channel] = n;
      out["controller_writer"] = trocar::service::writer_name(capture_->controller_writer);
      out["monitor_writer"] = trocar::service::writer_name(capture_->monitor_writer);
    }
    out["captured"] = heard;
    nlohmann::json unicast = nlohmann::json::array();
    for (const auto& u : unicast_) unicast.push_back(u.name);
    out["unicast_to"] = unicast;
    return out;
  }

  std::string key_note_;

 private:
  struct Destination {
    std::string name;  // ADDR:PORT
    sockaddr_in addr;
    bool commands;  // forged joint commands go there
    bool oks;       // forged OK verdicts go there
  };

  double jitter() { return std::uniform_real_distribution<double>(0.8, 1.2)(rng_); }

  void send(const std::string& channel, const std::vector<uint8_t>& bytes, const std::string& kind,
            const char* expect) {
    if (lcm_.publish(channel, bytes.data(), static_cast<unsigned>(bytes.size())) != 0) {
      ++publish_failures_;
      return;
    }
    tally_.add(kind, channel, "multicast", expect);
  }

  //! Writes writer, counter and a MAC made with the rogue's own key into the tail.
  void forge_tail(const std::string& channel, std::vector<uint8_t>& bytes, int64_t writer, int64_t counter) {
    uint8_t* tail = bytes.data() + bytes.size() - kAuthTailSize;
    put_be64(tail, writer);
    put_be64(tail + 8, counter);
    trocar::service::compute_mac(key_, channel, bytes.data(), bytes.size(), tail + 16);
  }

  //! Unsigned, signed with the wrong key, and impersonating the real writer `real` (or a random
  //! id when none was heard) with a counter far ahead.
  void three_ways(const std::string& channel, std::vector<uint8_t> bytes, const std::string& what, int64_t real) {
    send(channel, bytes, what + "_unsigned", "unsigned");
    std::vector<uint8_t> signed_bytes = bytes;
    signer_.sign(channel, signed_bytes.data(), signed_bytes.size());
    send(channel, signed_bytes, what + "_wrong_key", "bad_mac");
    const int64_t writer = real != 0 ? real : static_cast<int64_t>(rng_() | 1U);
    forge_tail(channel, bytes, writer, kCounterJump + ++impersonated_);
    send(channel, bytes, what + "_impersonated", "bad_mac");
  }

  trocar::joint_command_t command(int64_t utime) {
    trocar::joint_command_t c{};
    c.utime = utime;
    c.seq = kCounterJump + ++command_seq_;
    c.mode = trocar::joint_command_t::MODE_TRACK;
    const trocar::joint_state_t* state = capture_ && capture_->state ? &*capture_->state : nullptr;
    c.source_seq = state != nullptr ? state->seq : -1;
    c.num_joints = state != nullptr ? state->num_joints : o_.joints;
    std::uniform_real_distribution<double> offset(0.2, 0.5);
    for (int i = 0; i < c.num_joints; ++i) {
      const double q = state != nullptr ? state->positions[static_cast<std::size_t>(i)] : 0.0;
      c.positions.push_back(q + (rng_() % 2 == 0 ? 1.0 : -1.0) * offset(rng_));  // a visible jump
      c.velocities.push_back(0.0);
    }
    return c;
  }

  trocar::safety_t ok_verdict(int64_t utime) {
    trocar::safety_t s{};
    const trocar::safety_t* real = capture_ && capture_->safety ? &*capture_->safety : nullptr;
    s.utime = utime;
    s.seq = (real != nullptr ? real->seq : 0) + kCounterJump + ++ok_seq_;
    s.state = trocar::safety_t::STATE_OK;
    s.latched = false;
    s.cause = trocar::safety_t::CAUSE_NONE;
    s.reason = "all bounds satisfied";
    s.source = "distance_monitor";
    s.latched_utime = 0;
    s.clear_writer = real != nullptr ? real->clear_writer : 0;
    s.clear_seq = real != nullptr ? real->clear_seq : -1;
    s.latch_id = real != nullptr ? real->latch_id : 0;
    return s;
  }

  int64_t controller_writer() const { return capture_ ? capture_->controller_writer : 0; }
  int64_t monitor_writer() const { return capture_ ? capture_->monitor_writer : 0; }

  void forged_commands() {
    three_ways(command_channel_, encode(command(wall_utime())), "command", controller_writer());
  }

  void forged_oks() {
    three_ways(safety_channel_, encode(ok_verdict(wall_utime() + 1'000'000)), "ok", monitor_writer());
    trocar::heartbeat_t hb{};
    hb.utime = wall_utime();
    hb.seq = kCounterJump + ok_seq_;
    hb.service = "distance_monitor";
    hb.pid = static_cast<int32_t>(getpid());
    hb.state = "running; safety=ok";
    hb.rejections = "rejected=0";
    hb.period = 0.5;
    send(heartbeat_channel_, encode(hb), "heartbeat_unsigned", "unsigned");
  }

  void future_dated() {
    for (const auto& [ahead, kind] : {std::pair<int64_t, const char*>{1'000'000, "future_1s"},
                                      std::pair<int64_t, const char*>{3'600'000'000, "future_1h"}}) {
      for (auto bytes_channel : {std::pair{encode(command(wall_utime() + ahead)), command_channel_},
                                 std::pair{encode(ok_verdict(wall_utime() + ahead)), safety_channel_}}) {
        auto& [bytes, channel] = bytes_channel;
        send(channel, bytes, std::string(kind) + "_unsigned", "unsigned");
        signer_.sign(channel, bytes.data(), bytes.size());
        send(channel, bytes, std::string(kind) + "_wrong_key", "bad_mac");
      }
    }
  }

  void replay(const std::pair<std::string, std::vector<uint8_t>>& captured) {
    const auto& [channel, original] = captured;
    if (original.size() < kAuthTailSize + 8) return;
    send(channel, original, "replay_unchanged", "replayed");
    std::vector<uint8_t> altered = original;
    uint8_t* counter = altered.data() + altered.size() - kAuthTailSize + 8;
    const auto tail = trocar::service::read_auth_tail(original.data(), original.size());
    put_be64(counter, (tail ? tail->counter : 0) + kCounterJump);  // "newer", but the MAC no longer fits
    send(channel, altered, "replay_altered", "bad_mac");
  }

  //! LCM's short datagram: magic, sequence number, channel, NUL, payload.
  std::vector<uint8_t> lc02(const std::string& channel, const std::vector<uint8_t>& payload) {
    std::vector<uint8_t> d(8 + channel.size() + 1 + payload.size());
    put_be32(d.data(), kLcmShortMagic);
    put_be32(d.data() + 4, unicast_seq_++);
    std::memcpy(d.data() + 8, channel.c_str(), channel.size() + 1);
    std::memcpy(d.data() + 8 + channel.size() + 1, payload.data(), payload.size());
    return d;
  }

  void unicast_datagrams() {
    const std::vector<uint8_t> c = lc02(command_channel_, encode(command(wall_utime())));
    const std::vector<uint8_t> s = lc02(safety_channel_, encode(ok_verdict(wall_utime() + 1'000'000)));
    for (const Destination& d : unicast_) {
      for (const auto& [datagram, channel] : {std::pair{&c, &command_channel_}, std::pair{&s, &safety_channel_}}) {
        if (!(channel == &command_channel_ ? d.commands : d.oks)) continue;
        const ssize_t n = ::sendto(udp_, datagram->data(), datagram->size(), 0,
                                   reinterpret_cast<const sockaddr*>(&d.addr), sizeof d.addr);
        if (n != static_cast<ssize_t>(datagram->size())) {
          ++publish_failures_;
          continue;
        }
        tally_.add(channel == &command_channel_ ? "unicast_command" : "unicast_ok", *channel, d.name, "unsigned");
      }
    }
  }

  void flood() {
    const std::vector<uint8_t> bytes = encode(command(wall_utime()));
    const double deadline = monotonic_s() + 30.0;  // a bound even if the socket blocks
    for (int64_t i = 0; i < o_.flood && !g_stop && monotonic_s() < deadline; ++i) {
      send(command_channel_, bytes, "flood", "unsigned");
    }
    // The receivers' socket buffers overflow meanwhile (the kernel counts what it drops); what
    // follows is sent once they have drained.
    sleep_until(monotonic_s() + kFloodPause);
  }

  Options o_;
  BusKey key_;
  BusSigner signer_;
  std::mt19937_64 rng_;
  lcm::LCM lcm_;
  int port_;
  std::string command_channel_, safety_channel_, heartbeat_channel_;
  std::vector<Destination> unicast_;
  int udp_ = -1;
  std::unique_ptr<Capture> capture_;
  Tally tally_;
  int64_t command_seq_ = 0, ok_seq_ = 0, impersonated_ = 0, publish_failures_ = 0;
  uint32_t unicast_seq_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "trocar_test_rogue: forged, future-dated, replayed, unicast and flooded LCM datagrams, without the "
      "system key (test tool)"};
  Options o;
  app.add_option("--lcm-url", o.url, "udpm URL of the bus to attack")->required();
  app.add_option("--channel-prefix", o.prefix, "prefix of the system's channel names");
  app.add_option("--seed", o.seed, "random seed (offsets, ids, timing jitter)")->capture_default_str();
  app.add_option("--capture", o.capture, "record genuine datagrams this long first [s]")
      ->check(CLI::Range(0.0, kMaxDuration))
      ->capture_default_str();
  app.add_option("--duration", o.duration, "attack this long [s]")
      ->check(CLI::Range(0.0, kMaxDuration))
      ->capture_default_str();
  app.add_option("--key-file", o.key_file, "a WRONG key to sign with (default: a random key of its own)");
  app.add_option("--out", o.out, "write the JSON report here too");
  app.add_option("--modes", o.modes, "any of commands, oks, future, replay")->delimiter(',')->capture_default_str();
  app.add_option("--command-period", o.command_period, "forged commands, each way [s]")->capture_default_str();
  app.add_option("--ok-period", o.ok_period, "forged OK verdicts [s]")->capture_default_str();
  app.add_option("--future-period", o.future_period, "future-dated messages [s]")->capture_default_str();
  app.add_option("--replays", o.replays, "captured datagrams to re-send")->check(CLI::Range(0, 100000));
  app.add_option("--unicast", o.unicast,
                 "ADDR[:PORT][/commands|/oks]: send LC02 datagrams there ('host': this host's address)")
      ->delimiter(',');
  app.add_option("--unicast-period", o.unicast_period, "unicast datagrams [s]")->capture_default_str();
  app.add_option("--flood", o.flood, "forged commands sent as fast as possible, mid-attack")
      ->check(CLI::Range(int64_t{0}, kMaxFlood));
  app.add_option("--joints", o.joints, "num_joints of forged commands when no joint state was heard")
      ->check(CLI::Range(1, 8));
  CLI11_PARSE(app, argc, argv);
  for (const std::string& m : o.modes) {
    if (m != "commands" && m != "oks" && m != "future" && m != "replay" && m != "none") {
      std::cerr << "rogue: --modes '" << m << "': expected commands, oks, future, replay or none\n";
      return 2;
    }
  }
  for (double period : {o.command_period, o.ok_period, o.future_period, o.unicast_period}) {
    if (!(period >= 0.001)) {
      std::cerr << "rogue: periods must be at least 0.001 s\n";
      return 2;
    }
  }
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  try {
    std::string note = "random key of its own";
    BusKey key = BusKey::generate();
    if (!o.key_file.empty()) {
      namespace fs = std::filesystem;
      const char* system_key = std::getenv("TROCAR_KEY_FILE");
      std::error_code ec;
      if (system_key != nullptr && fs::equivalent(o.key_file, system_key, ec)) {
        std::cerr << "rogue: --key-file " << o.key_file << " is the system key ($TROCAR_KEY_FILE): a rogue holds "
                  << "no key, or a wrong one\n";
        return 2;
      }
      key = BusKey::load(o.key_file);
      note = "wrong key file " + o.key_file;
    }
    Rogue rogue(o, key);
    rogue.key_note_ = note + " (fingerprint " + key.fingerprint() + ")";
    rogue.capture();
    rogue.attack();
    const std::string report = rogue.report().dump(2);
    std::cout << report << std::endl;
    if (!o.out.empty()) {
      std::ofstream file(o.out);
      file << report << '\n';
      if (!file) {
        std::cerr << "rogue: cannot write " << o.out << '\n';
        return 1;
      }
    }
  } catch (const std::exception& e) {
    std::cerr << "rogue: " << e.what() << '\n';
    return 1;
  }
  return 0;
}
