#include "trocar/chaos/serial_relay.hpp"

#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <random>

#include "trocar/error.hpp"
#include "trocar/service/clock.hpp"

namespace trocar::chaos {
namespace {

namespace fs = std::filesystem;

constexpr int kPollMs = 5;

[[noreturn]] void fail(const std::string& what) {
  throw Error("chaos serial relay: " + what + ": " + std::strerror(errno));
}

void make_raw(int fd, const std::string& what) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) fail("tcgetattr " + what);
  ::cfmakeraw(&tio);
  ::cfsetispeed(&tio, B115200);
  ::cfsetospeed(&tio, B115200);
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) fail("tcsetattr " + what);
}

}  // namespace

SerialRelay::SerialRelay(const std::string& device_path, std::string link_path, uint64_t seed)
    : link_path_(std::move(link_path)), seed_(seed) {
  device_fd_ = ::open(device_path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (device_fd_ < 0) fail("open " + device_path);
  try {
    make_raw(device_fd_, device_path);
    open_bridge_side();
  } catch (...) {
    ::close(device_fd_);
    throw;
  }
  thread_ = std::thread([this] { run(); });
}

SerialRelay::~SerialRelay() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  close_bridge_side();
  if (device_fd_ >= 0) ::close(device_fd_);
}

void SerialRelay::open_bridge_side() {
  // /dev/pts/ptmx, not /dev/ptmx: only its ptys can be opened by other processes here (ARCHITECTURE §4).
  const int fd = ::open("/dev/pts/ptmx", O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) fail("open /dev/pts/ptmx");
  char name[128] = {};
  if (::grantpt(fd) != 0 || ::unlockpt(fd) != 0 || ::ptsname_r(fd, name, sizeof name) != 0) {
    ::close(fd);
    fail("grantpt/unlockpt/ptsname");
  }
  make_raw(fd, name);
  // The link is replaced atomically: the bridge never opens a half-made one.
  const std::string tmp = link_path_ + ".tmp";
  std::error_code ec;
  fs::remove(tmp, ec);
  fs::create_symlink(name, tmp, ec);
  if (!ec) fs::rename(tmp, link_path_, ec);
  if (ec) {
    ::close(fd);
    throw Error("chaos serial relay: cannot link " + link_path_ + " to " + name + ": " + ec.message());
  }
  master_fd_ = fd;
  plugged_ = true;
}

void SerialRelay::close_bridge_side() {
  std::error_code ec;
  fs::remove(link_path_, ec);
  if (master_fd_ >= 0) ::close(master_fd_);
  master_fd_ = -1;
  plugged_ = false;
}

void SerialRelay::set_noise(const LineNoise& noise) {
  std::lock_guard<std::mutex> lock(mutex_);
  noise_ = noise;
}

void SerialRelay::unplug() { want_plugged_ = false; }
void SerialRelay::plug() { want_plugged_ = true; }
bool SerialRelay::plugged() const { return plugged_; }

SerialCounts SerialRelay::counts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counts_;
}

std::string SerialRelay::error() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_;
}

void SerialRelay::run() {
  std::mt19937_64 random(seed_);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::uniform_int_distribution<int> bit(0, 7);
  std::array<uint8_t, 512> in{};
  std::array<uint8_t, 512> out{};
  int64_t master_quiet_until = 0;  // a pty master without a client reports POLLHUP at once: not a busy loop
  // Copies what `from` has to `to` (-1: the wire is cut there), with the line noise.
  auto copy = [&](int from, int to) {
    for (int round = 0; round < 16; ++round) {
      const ssize_t n = ::read(from, in.data(), in.size());
      if (n <= 0) return;  // nothing pending (EAGAIN), or no client on a pty master (EIO)
      LineNoise noise;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        noise = noise_;
      }
      std::size_t kept = 0;
      SerialCounts delta;
      for (ssize_t i = 0; i < n; ++i) {
        uint8_t byte = in[static_cast<std::size_t>(i)];
        if (to < 0) {
          ++delta.cut;
          continue;
        }
        if (noise.drop > 0.0 && unit(random) < noise.drop) {
          ++delta.dropped;
          continue;
        }
        if (noise.flip > 0.0 && unit(random) < noise.flip) {
          byte = static_cast<uint8_t>(byte ^ (1u << bit(random)));
          ++delta.flipped;
        }
        out[kept++] = byte;
      }
      // A full buffer on the far side loses the rest, as a UART overrun would.
      if (kept > 0) (void)::write(to, out.data(), kept);
      delta.forwarded = static_cast<int64_t>(kept);
      std::lock_guard<std::mutex> lock(mutex_);
      counts_.forwarded += delta.forwarded;
      counts_.flipped += delta.flipped;
      counts_.dropped += delta.dropped;
      counts_.cut += delta.cut;
    }
  };
  try {
    while (!stop_) {
      if (!want_plugged_ && master_fd_ >= 0) {
        close_bridge_side();
        std::lock_guard<std::mutex> lock(mutex_);
        ++counts_.unplugs;
      } else if (want_plugged_ && master_fd_ < 0) {
        open_bridge_side();
      }
      const int64_t now = service::monotonic_ns() / 1000;
      pollfd fds[2] = {{device_fd_, POLLIN, 0}, {-1, POLLIN, 0}};
      if (master_fd_ >= 0 && now >= master_quiet_until) fds[1].fd = master_fd_;
      if (::poll(fds, 2, kPollMs) < 0 && errno != EINTR) fail("poll");
      if ((fds[0].revents & POLLIN) != 0) copy(device_fd_, master_fd_);
      if ((fds[0].revents & (POLLHUP | POLLERR)) != 0) {
        throw Error("chaos serial relay: the firmware simulator's pty hung up");
      }
      if (fds[1].fd >= 0) {
        if ((fds[1].revents & POLLIN) != 0) {
          copy(master_fd_, device_fd_);
        } else if ((fds[1].revents & POLLHUP) != 0) {
          master_quiet_until = now + kPollMs * 1000;  // no bridge on it (yet, or between reconnects)
        }
      }
    }
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> lock(mutex_);
    error_ = e.what();
  }
}

}  // namespace trocar::chaos
