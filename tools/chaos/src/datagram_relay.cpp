#include "trocar/chaos/datagram_relay.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <deque>
#include <random>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/service/clock.hpp"

namespace trocar::chaos {
namespace {

constexpr std::size_t kMaxDatagram = 65536;
constexpr int64_t kHoldTimeout = 50'000;  // a held-back datagram goes out after this without a successor [us]
constexpr int kSocketBuffer = 4 << 20;    // receive buffer: the relay must not be the one that loses [bytes]

int64_t now_us() { return service::monotonic_ns() / 1000; }

[[noreturn]] void fail(const std::string& what) { throw Error("chaos relay: " + what + ": " + std::strerror(errno)); }

int receive_socket(const UdpmAddress& bus) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) fail("socket");
  const int one = 1;
  // As LCM's own receive sockets: every subscriber of the port gets every multicast datagram.
  if (::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) != 0) fail("SO_REUSEADDR");
  if (::setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &kSocketBuffer, sizeof kSocketBuffer) != 0) {
    (void)::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &kSocketBuffer, sizeof kSocketBuffer);
  }
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_ANY);
  addr.sin_port = htons(static_cast<uint16_t>(bus.port));
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) fail("bind port " + std::to_string(bus.port));
  ip_mreq mreq{};
  ::inet_pton(AF_INET, bus.group.c_str(), &mreq.imr_multiaddr);
  mreq.imr_interface.s_addr = htonl(INADDR_ANY);
  if (::setsockopt(fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) != 0) fail("join " + bus.group);
  return fd;
}

}  // namespace

DatagramCounts& DatagramCounts::operator+=(const DatagramCounts& other) {
  received += other.received;
  forwarded += other.forwarded;
  lost += other.lost;
  duplicated += other.duplicated;
  reordered += other.reordered;
  delayed += other.delayed;
  spared += other.spared;
  return *this;
}

UdpmAddress parse_udpm_url(const std::string& url) {
  const std::string scheme = "udpm://";
  UdpmAddress out;
  const std::size_t colon = url.find(':', scheme.size());
  if (url.rfind(scheme, 0) == 0 && colon != std::string::npos) {
    out.group = url.substr(scheme.size(), colon - scheme.size());
    const std::size_t end = url.find('?', colon);
    try {
      out.port = std::stoi(url.substr(colon + 1, end == std::string::npos ? std::string::npos : end - colon - 1));
    } catch (const std::exception&) {
      out.port = 0;
    }
  }
  in_addr group{};
  if (out.port <= 0 || out.port > 65535 || ::inet_pton(AF_INET, out.group.c_str(), &group) != 1 ||
      !IN_MULTICAST(ntohl(group.s_addr))) {
    throw ConfigError("chaos relay: LCM URL '" + url + "': expected udpm://<IPv4 multicast group>:<port>[?options]");
  }
  return out;
}

struct DatagramRelay::Impl {
  struct Pending {
    int64_t due = 0;  // monotonic [us]
    Direction direction = Direction::kAtoB;
    std::vector<uint8_t> bytes;
  };

  std::array<UdpmAddress, 2> bus;  // [0] = A, [1] = B
  std::array<int, 2> receive{-1, -1};
  int send = -1;
  uint16_t send_port = 0;  // network order: datagrams from it are the relay's own
  std::array<sockaddr_in, 2> destination{};
  std::mt19937_64 random;
  std::deque<Pending> delayed;               // sorted by due time
  std::array<std::vector<uint8_t>, 2> held;  // per direction, empty = none
  std::array<int64_t, 2> held_since{0, 0};
  std::vector<std::string> spared;

  ~Impl() {
    for (int fd : receive) {
      if (fd >= 0) ::close(fd);
    }
    if (send >= 0) ::close(send);
  }
};

DatagramRelay::DatagramRelay(const std::string& url_a, const std::string& url_b, uint64_t seed,
                             std::vector<std::string> spared)
    : impl_(new Impl) {
  impl_->spared = std::move(spared);
  try {
    impl_->bus = {parse_udpm_url(url_a), parse_udpm_url(url_b)};
    if (impl_->bus[0].port == impl_->bus[1].port) {
      throw ConfigError("chaos relay: buses A (" + url_a + ") and B (" + url_b + ") share a port: expected two ports");
    }
    impl_->random.seed(seed);
    for (int i = 0; i < 2; ++i) impl_->receive[i] = receive_socket(impl_->bus[i]);
    impl_->send = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (impl_->send < 0) fail("socket");
    const unsigned char ttl = 0;  // as the services' ttl=0: this host only
    const unsigned char loop = 1;
    if (::setsockopt(impl_->send, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl) != 0) fail("IP_MULTICAST_TTL");
    if (::setsockopt(impl_->send, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop) != 0) fail("IP_MULTICAST_LOOP");
    sockaddr_in self{};
    self.sin_family = AF_INET;
    self.sin_addr.s_addr = htonl(INADDR_ANY);
    socklen_t length = sizeof self;
    if (::bind(impl_->send, reinterpret_cast<sockaddr*>(&self), sizeof self) != 0 ||
        ::getsockname(impl_->send, reinterpret_cast<sockaddr*>(&self), &length) != 0) {
      fail("bind the sending socket");
    }
    impl_->send_port = self.sin_port;
    for (int i = 0; i < 2; ++i) {
      sockaddr_in& d = impl_->destination[i];
      d.sin_family = AF_INET;
      d.sin_port = htons(static_cast<uint16_t>(impl_->bus[i].port));
      ::inet_pton(AF_INET, impl_->bus[i].group.c_str(), &d.sin_addr);
    }
  } catch (...) {
    delete impl_;
    throw;
  }
  thread_ = std::thread([this] { run(); });
}

DatagramRelay::~DatagramRelay() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  delete impl_;
}

void DatagramRelay::set_faults(Direction direction, const DatagramFaults& faults) {
  std::lock_guard<std::mutex> lock(mutex_);
  faults_[static_cast<std::size_t>(direction)] = faults;
}

DatagramFaults DatagramRelay::faults(Direction direction) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return faults_[static_cast<std::size_t>(direction)];
}

DatagramCounts DatagramRelay::counts(Direction direction) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counts_[static_cast<std::size_t>(direction)];
}

DatagramCounts DatagramRelay::total() const {
  std::lock_guard<std::mutex> lock(mutex_);
  DatagramCounts sum = counts_[0];
  sum += counts_[1];
  return sum;
}

std::string DatagramRelay::error() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_;
}

void DatagramRelay::run() {
  Impl& s = *impl_;
  std::vector<uint8_t> buffer(kMaxDatagram);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  // Destination of a datagram that came in on `from`.
  auto emit = [&](std::size_t from, const uint8_t* data, std::size_t size) {
    const sockaddr_in& to = s.destination[1 - from];
    (void)::sendto(s.send, data, size, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
    std::lock_guard<std::mutex> lock(mutex_);
    ++counts_[from].forwarded;
  };
  auto count = [&](std::size_t from, int64_t DatagramCounts::*field) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++(counts_[from].*field);
  };
  // A short LCM datagram: "LC02", a sequence number, the channel name and a NUL, the payload.
  auto spared = [&](const uint8_t* data, std::size_t size) {
    if (s.spared.empty() || size < 9 || std::memcmp(data, "LC02", 4) != 0) return false;
    const auto* name = reinterpret_cast<const char*>(data + 8);
    const std::size_t length = strnlen(name, size - 8);
    return std::any_of(s.spared.begin(), s.spared.end(), [&](const std::string& c) {
      return c.size() == length && c.compare(0, length, name, length) == 0;
    });
  };
  auto handle = [&](std::size_t from, const uint8_t* data, std::size_t size, int64_t now) {
    count(from, &DatagramCounts::received);
    if (spared(data, size)) {
      count(from, &DatagramCounts::spared);
      emit(from, data, size);
      return;
    }
    DatagramFaults f;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      f = faults_[from];
    }
    if (unit(s.random) < f.loss) {
      count(from, &DatagramCounts::lost);
      return;
    }
    if (unit(s.random) < f.delay) {
      count(from, &DatagramCounts::delayed);
      std::uniform_real_distribution<double> lag(f.delay_min, std::max(f.delay_min, f.delay_max));
      Impl::Pending p{now + static_cast<int64_t>(lag(s.random) * 1e6), static_cast<Direction>(from),
                      std::vector<uint8_t>(data, data + size)};
      const auto at = std::upper_bound(s.delayed.begin(), s.delayed.end(), p.due,
                                       [](int64_t due, const Impl::Pending& q) { return due < q.due; });
      s.delayed.insert(at, std::move(p));
      return;
    }
    if (s.held[from].empty() && unit(s.random) < f.reorder) {
      count(from, &DatagramCounts::reordered);
      s.held[from].assign(data, data + size);
      s.held_since[from] = now;
      return;
    }
    emit(from, data, size);
    if (!s.held[from].empty()) {  // the held one goes out behind its successor
      emit(from, s.held[from].data(), s.held[from].size());
      s.held[from].clear();
    }
    if (unit(s.random) < f.duplicate) {
      count(from, &DatagramCounts::duplicated);
      emit(from, data, size);
    }
  };

  try {
    while (!stop_) {
      int64_t now = now_us();
      int64_t wake = now + 20'000;  // re-check stop_ at least this often
      if (!s.delayed.empty()) wake = std::min(wake, s.delayed.front().due);
      for (std::size_t d = 0; d < 2; ++d) {
        if (!s.held[d].empty()) wake = std::min(wake, s.held_since[d] + kHoldTimeout);
      }
      pollfd fds[2] = {{s.receive[0], POLLIN, 0}, {s.receive[1], POLLIN, 0}};
      const int timeout_ms = static_cast<int>(std::max<int64_t>(0, (wake - now + 999) / 1000));
      if (::poll(fds, 2, timeout_ms) < 0 && errno != EINTR) fail("poll");
      for (std::size_t from = 0; from < 2; ++from) {
        if ((fds[from].revents & POLLIN) == 0) continue;
        for (int n = 0; n < 256; ++n) {
          sockaddr_in source{};
          socklen_t length = sizeof source;
          const ssize_t got = ::recvfrom(s.receive[from], buffer.data(), buffer.size(), MSG_DONTWAIT,
                                         reinterpret_cast<sockaddr*>(&source), &length);
          if (got < 0) break;                            // EAGAIN: drained
          if (source.sin_port == s.send_port) continue;  // the relay's own copy on this bus
          handle(from, buffer.data(), static_cast<std::size_t>(got), now_us());
        }
      }
      now = now_us();
      while (!s.delayed.empty() && s.delayed.front().due <= now) {
        const Impl::Pending& p = s.delayed.front();
        emit(static_cast<std::size_t>(p.direction), p.bytes.data(), p.bytes.size());
        s.delayed.pop_front();
      }
      for (std::size_t d = 0; d < 2; ++d) {
        if (!s.held[d].empty() && now - s.held_since[d] >= kHoldTimeout) {
          emit(d, s.held[d].data(), s.held[d].size());
          s.held[d].clear();
        }
      }
    }
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> lock(mutex_);
    error_ = e.what();
  }
}

}  // namespace trocar::chaos
