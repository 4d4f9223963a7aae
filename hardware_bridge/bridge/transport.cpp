#include "transport.hpp"

#include "trocar/types.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace trocar::bridge {
namespace {

speed_t to_speed(int baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 500000: return B500000;
    case 921600: return B921600;
    case 1000000: return B1000000;
    case 2000000: return B2000000;
    case 4000000: return B4000000;
    default: return B0;
  }
}

bool is_hangup_errno(int e) { return e == EIO || e == ENXIO || e == ENODEV || e == EPIPE || e == EBADF; }

bool is_pty_slave(const struct stat& st) {
  if (!S_ISCHR(st.st_mode)) return false;
  const unsigned m = major(st.st_rdev);
  return m >= 136 && m <= 143;  // UNIX98_PTY_SLAVE_MAJOR .. + 7
}

}  // namespace

const char* to_string(IoStatus status) {
  static constexpr const char* kNames[] = {"ok", "hangup", "error"};  // enum order
  return trocar::name_in(kNames, status);
}

bool is_supported_baud(int baud) { return to_speed(baud) != B0; }

int open_serial_port(const std::string& path, std::string& error) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    error = errno == EBUSY ? "serial port " + path + " is in use by another process (opened exclusively): refused"
                           : "cannot open " + path + ": " + std::strerror(errno);
    return -1;
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int e = errno;
    ::close(fd);  // not the last close of the port: the holder's line settings stay as they are
    error = e == EWOULDBLOCK ? "serial port " + path +
                                   " is in use by another process (a trocar-bridge or trocar calibrate holds it): "
                                   "refused"
                             : "cannot lock " + path + ": " + std::strerror(e);
    return -1;
  }
  return fd;
}

bool is_pseudo_terminal(int fd) {
  struct stat st {};
  return ::fstat(fd, &st) == 0 && is_pty_slave(st);
}

bool is_pseudo_terminal_path(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && is_pty_slave(st);
}

bool clear_hupcl(int fd) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) return false;
  if ((tio.c_cflag & HUPCL) == 0) return true;
  tio.c_cflag &= ~static_cast<tcflag_t>(HUPCL);
  return ::tcsetattr(fd, TCSANOW, &tio) == 0;
}

bool keep_dtr_and_exclude(int fd, const std::string& path, std::string& error) {
  if (!clear_hupcl(fd)) {
    error = "cannot clear HUPCL on " + path + " (" + std::strerror(errno) + ")";
    return false;
  }
  if (!is_pseudo_terminal(fd) && ::ioctl(fd, TIOCEXCL) != 0) {
    error = "cannot open " + path + " exclusively (TIOCEXCL: " + std::strerror(errno) + ")";
    return false;
  }
  return true;
}

TermiosTransport::TermiosTransport(std::string path, int baud) : path_(std::move(path)), baud_(baud) {}

TermiosTransport::~TermiosTransport() { close(); }

bool TermiosTransport::pseudo_terminal() const { return fd_ >= 0 && is_pseudo_terminal(fd_); }

bool TermiosTransport::open(std::string& error) {
  close();
  const int fd = open_serial_port(path_, error);
  if (fd < 0) return false;
  clear_hupcl(fd);  // first, so that no close below drops DTR
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) {
    error = path_ + " is not a terminal (tcgetattr: " + std::strerror(errno) + ")";
    ::close(fd);
    return false;
  }
  ::cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~static_cast<tcflag_t>(CRTSCTS | CSTOPB | HUPCL);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  const speed_t speed = to_speed(baud_);
  ::cfsetispeed(&tio, speed);
  ::cfsetospeed(&tio, speed);
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) {
    error = "cannot configure " + path_ + " (tcsetattr: " + std::strerror(errno) + ")";
    ::close(fd);
    return false;
  }
  if (!keep_dtr_and_exclude(fd, path_, error)) {
    ::close(fd);
    return false;
  }
  ::tcflush(fd, TCIOFLUSH);
  fd_ = fd;
  return true;
}

void TermiosTransport::close() {
  if (fd_ >= 0) {
    if (!is_pseudo_terminal(fd_)) ::ioctl(fd_, TIOCNXCL);  // others may open it again; the flock goes with the close
    ::close(fd_);
  }
  fd_ = -1;
}

IoStatus TermiosTransport::read(std::span<std::uint8_t> out, std::size_t& n) {
  n = 0;
  if (fd_ < 0) return IoStatus::kHangup;
  pollfd pfd{fd_, POLLIN, 0};
  const int ready = ::poll(&pfd, 1, 0);
  if (ready < 0) return errno == EINTR ? IoStatus::kOk : IoStatus::kError;
  if (ready == 0) return IoStatus::kOk;
  if ((pfd.revents & POLLNVAL) != 0) return IoStatus::kHangup;
  // Data still pending beside a hang-up is read first; the next call reports the hang-up.
  const ssize_t got = ::read(fd_, out.data(), out.size());
  if (got > 0) {
    n = static_cast<std::size_t>(got);
    return IoStatus::kOk;
  }
  if (got == 0) return IoStatus::kHangup;  // readable but nothing: EOF (VMIN = 0 never returns 0 otherwise)
  if (errno == EAGAIN || errno == EINTR) {
    return (pfd.revents & (POLLHUP | POLLERR)) != 0 ? IoStatus::kHangup : IoStatus::kOk;
  }
  return is_hangup_errno(errno) ? IoStatus::kHangup : IoStatus::kError;
}

IoStatus TermiosTransport::write(std::span<const std::uint8_t> bytes) {
  if (fd_ < 0) return IoStatus::kHangup;
  std::size_t done = 0;
  int waits = 0;
  while (done < bytes.size()) {
    const ssize_t put = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (put > 0) {
      done += static_cast<std::size_t>(put);
      continue;
    }
    if (put < 0 && (errno == EAGAIN || errno == EINTR)) {
      if (++waits > 20) return IoStatus::kError;  // 20 ms without room: the line is stuck
      pollfd pfd{fd_, POLLOUT, 0};
      ::poll(&pfd, 1, 1);
      if ((pfd.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0) return IoStatus::kHangup;
      continue;
    }
    return put < 0 && !is_hangup_errno(errno) ? IoStatus::kError : IoStatus::kHangup;
  }
  return IoStatus::kOk;
}

}  // namespace trocar::bridge
