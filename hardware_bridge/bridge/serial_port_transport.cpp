#include "serial_port_transport.hpp"

#include <libserialport.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <ostream>

#include "trocar/error.hpp"

namespace trocar::bridge {
namespace {

std::string last_error() {
  char* msg = sp_last_error_message();
  std::string out = msg != nullptr ? msg : "unknown error";
  sp_free_error_message(msg);
  return out;
}

}  // namespace

std::vector<UsbId> default_arduino_ids() { return {{0x2341, -1}, {0x2a03, -1}, {0x1a86, -1}, {0x0403, -1}}; }

std::optional<UsbId> parse_usb_id(const std::string& text) {
  auto hex = [](const std::string& s) -> std::optional<int> {
    if (s.empty() || s.size() > 4) return std::nullopt;
    char* end = nullptr;
    const long v = std::strtol(s.c_str(), &end, 16);
    if (end == nullptr || *end != '\0' || v < 0) return std::nullopt;
    return static_cast<int>(v);
  };
  const auto colon = text.find(':');
  const auto vid = hex(text.substr(0, colon));
  if (!vid) return std::nullopt;
  UsbId id{*vid, -1};
  if (colon != std::string::npos) {
    const auto pid = hex(text.substr(colon + 1));
    if (!pid) return std::nullopt;
    id.pid = *pid;
  }
  return id;
}

std::vector<UsbId> usb_ids_from_flag(const std::string& flag) {
  if (flag.empty()) return default_arduino_ids();
  const auto id = parse_usb_id(flag);
  if (!id) throw InvalidArgument("--usb-id '" + flag + "': expected VID or VID:PID in hex, e.g. 2341:0043");
  return {*id};
}

std::vector<PortInfo> list_ports() {
  std::vector<PortInfo> out;
  sp_port** ports = nullptr;
  if (sp_list_ports(&ports) != SP_OK) return out;
  for (sp_port** p = ports; *p != nullptr; ++p) {
    PortInfo info;
    const char* name = sp_get_port_name(*p);
    info.name = name != nullptr ? name : "";
    const char* description = sp_get_port_description(*p);
    info.description = description != nullptr ? description : "";
    if (sp_get_port_transport(*p) == SP_TRANSPORT_USB) {
      info.usb = true;
      sp_get_port_usb_vid_pid(*p, &info.vid, &info.pid);
      const char* serial = sp_get_port_usb_serial(*p);
      info.serial = serial != nullptr ? serial : "";
    }
    out.push_back(std::move(info));
  }
  sp_free_port_list(ports);
  return out;
}

void print_ports(std::ostream& out) {
  const auto ports = list_ports();
  if (ports.empty()) out << "no serial ports found (pseudo-terminals are not listed)\n";
  for (const PortInfo& p : ports) {
    char line[256];
    std::snprintf(line, sizeof line, "%-20s %-32s", p.name.c_str(), p.description.c_str());
    out << line;
    if (p.usb) {
      std::snprintf(line, sizeof line, " usb %04x:%04x %s", p.vid, p.pid, p.serial.c_str());
      out << line;
    }
    out << '\n';
  }
}

std::optional<PortInfo> find_port(const std::vector<PortInfo>& ports, const std::vector<UsbId>& ids) {
  for (const UsbId& id : ids) {
    for (const PortInfo& p : ports) {
      if (p.usb && p.vid == id.vid && (id.pid < 0 || p.pid == id.pid)) return p;
    }
  }
  return std::nullopt;
}

SerialPortTransport::SerialPortTransport(std::string port, int baud, std::vector<UsbId> ids)
    : requested_(std::move(port)), current_(requested_), baud_(baud), ids_(std::move(ids)) {}

SerialPortTransport::~SerialPortTransport() { close(); }

bool SerialPortTransport::open(std::string& error) {
  close();
  std::string name = requested_;
  if (requested_ == "auto") {
    const auto found = find_port(list_ports(), ids_);
    if (!found) {
      error = "port auto: no USB serial port with a matching vendor/product id (see --list-ports, --usb-id)";
      return false;
    }
    name = found->name;
  }
  current_ = name;
  const int lock_fd = open_serial_port(name, error);
  if (lock_fd < 0) return false;
  // Every way out of here closes the port. With HUPCL the last close drops DTR and the next open
  // resets an Uno, and sp_open() sets HUPCL (libserialport 0.1.1): clear it first, and again
  // through lock_fd (the settings belong to the port) after libserialport had the port.
  clear_hupcl(lock_fd);
  sp_port* port = nullptr;
  const auto fail = [&](const std::string& why) {
    if (port != nullptr) {
      sp_close(port);  // not the last close: lock_fd still holds the port
      sp_free_port(port);
    }
    clear_hupcl(lock_fd);
    ::close(lock_fd);
    error = why;
    return false;
  };
  if (sp_get_port_by_name(name.c_str(), &port) != SP_OK) {
    port = nullptr;
    return fail("libserialport: no port " + name + ": " + last_error());
  }
  if (sp_open(port, SP_MODE_READ_WRITE) != SP_OK) {
    const std::string why = "libserialport: cannot open " + name + ": " + last_error();
    sp_free_port(port);  // sp_open() closed what it opened
    port = nullptr;
    return fail(why);
  }
  const bool configured = sp_set_baudrate(port, baud_) == SP_OK && sp_set_bits(port, 8) == SP_OK &&
                          sp_set_parity(port, SP_PARITY_NONE) == SP_OK && sp_set_stopbits(port, 1) == SP_OK &&
                          sp_set_flowcontrol(port, SP_FLOWCONTROL_NONE) == SP_OK;
  int fd = -1;
  if (!configured || sp_get_port_handle(port, &fd) != SP_OK || fd < 0) {
    return fail("libserialport: cannot configure " + name + " for " + std::to_string(baud_) +
                " baud 8N1: " + last_error());
  }
  if (!keep_dtr_and_exclude(fd, name, error)) return fail(error);
  sp_flush(port, SP_BUF_BOTH);
  port_ = port;
  fd_ = fd;
  lock_fd_ = lock_fd;
  return true;
}

void SerialPortTransport::close() {
  if (port_ != nullptr) {
    if (fd_ >= 0 && !is_pseudo_terminal(fd_)) ::ioctl(fd_, TIOCNXCL);
    sp_close(port_);
    sp_free_port(port_);
  }
  if (lock_fd_ >= 0) {
    clear_hupcl(lock_fd_);  // the last close: it must not drop DTR
    ::close(lock_fd_);
  }
  port_ = nullptr;
  fd_ = -1;
  lock_fd_ = -1;
}

IoStatus SerialPortTransport::read(std::span<std::uint8_t> out, std::size_t& n) {
  n = 0;
  if (port_ == nullptr) return IoStatus::kHangup;
  bool hangup = false;
  if (fd_ >= 0) {
    pollfd pfd{fd_, POLLIN, 0};
    if (::poll(&pfd, 1, 0) > 0) {
      if ((pfd.revents & POLLNVAL) != 0) return IoStatus::kHangup;
      hangup = (pfd.revents & (POLLHUP | POLLERR)) != 0;
      if ((pfd.revents & POLLIN) == 0) return hangup ? IoStatus::kHangup : IoStatus::kOk;
    } else {
      return IoStatus::kOk;
    }
  }
  const sp_return got = sp_nonblocking_read(port_, out.data(), out.size());
  if (got > 0) {
    n = static_cast<std::size_t>(got);
    return IoStatus::kOk;
  }
  // Readable with nothing to read is EOF; a USB device unplugged fails the read (EIO).
  if (got == 0) return fd_ >= 0 || hangup ? IoStatus::kHangup : IoStatus::kOk;
  return IoStatus::kHangup;
}

IoStatus SerialPortTransport::write(std::span<const std::uint8_t> bytes) {
  if (port_ == nullptr) return IoStatus::kHangup;
  const sp_return put = sp_blocking_write(port_, bytes.data(), bytes.size(), 20);
  if (put < 0) return IoStatus::kHangup;
  return static_cast<std::size_t>(put) == bytes.size() ? IoStatus::kOk : IoStatus::kError;
}

std::unique_ptr<Transport> make_transport(const std::string& port, const std::string& transport, int baud,
                                          std::vector<UsbId> ids) {
  if (!is_supported_baud(baud)) {
    throw InvalidArgument("--baud " + std::to_string(baud) + ": expected a standard rate 9600 .. 4000000");
  }
  const bool usb_name = port == "auto" || port.starts_with("/dev/ttyACM") || port.starts_with("/dev/ttyUSB");
  const bool serialport = transport == "serialport" || (transport == "auto" && usb_name);
  if (port == "auto" && !serialport) {
    throw InvalidArgument("--port auto needs --transport serialport (USB discovery)");
  }
  if (serialport) return std::make_unique<SerialPortTransport>(port, baud, std::move(ids));
  return std::make_unique<TermiosTransport>(port, baud);
}

void check_auto_arm_port(const Transport& link) {
  const std::string& port = link.port();
  const char* why = nullptr;
  if (dynamic_cast<const SerialPortTransport*>(&link) != nullptr) {
    why = "a real serial device (libserialport transport)";
  } else if (::access(port.c_str(), F_OK) != 0) {
    why = "it does not exist";
  } else if (!is_pseudo_terminal_path(port)) {
    why = "not a /dev/pts device";
  }
  if (why == nullptr) return;
  throw ConfigError("bridge: --auto-arm refused: port " + port + " is not a pseudo-terminal (" + why +
                    "): it arms without an operator's clear and is for the simulated firmware only "
                    "(trocar-firmware-sim --pty-link); on a real arm, arm with `trocar safety clear`");
}

}  // namespace trocar::bridge
