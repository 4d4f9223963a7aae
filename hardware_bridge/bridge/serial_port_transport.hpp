#pragma once

// Real serial devices through libserialport: port listing, finding the Arduino by USB VID/PID, baud
// rate. libserialport cannot open pseudo-terminals (it needs /sys/class/tty and TIOCMGET,
// ARCHITECTURE §4): use TermiosTransport for those.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "transport.hpp"

struct sp_port;

namespace trocar::bridge {

//! One serial port as libserialport sees it.
struct PortInfo {
  std::string name;         //!< device, e.g. "/dev/ttyACM0"
  std::string description;  //!< libserialport's description, e.g. "Arduino Uno"
  bool usb = false;         //!< true for a USB device (then vid, pid are valid)
  int vid = -1;             //!< USB vendor id
  int pid = -1;             //!< USB product id
  std::string serial;       //!< USB serial number, empty if none
};

//! A USB vendor id with an optional product id (-1 = any product).
struct UsbId {
  int vid = -1;  //!< vendor id
  int pid = -1;  //!< product id, -1 = any
};

//! Vendor ids tried by `--port auto` when no --usb-id is given: Arduino SA (0x2341), Arduino.org
//! (0x2a03), and the CH340 (0x1a86) and FTDI (0x0403) bridges of common clones.
std::vector<UsbId> default_arduino_ids();

//! Parses "2341" or "2341:0043" (hex); nullopt when malformed.
std::optional<UsbId> parse_usb_id(const std::string& text);

//! Every serial port libserialport finds (empty when none or on error).
std::vector<PortInfo> list_ports();

//! The first port matching one of `ids` (in the order of `ids`), nullopt when none.
std::optional<PortInfo> find_port(const std::vector<PortInfo>& ports, const std::vector<UsbId>& ids);

//! A serial device opened through libserialport, 8N1, no flow control. `port` is a device path or
//! "auto": find_port() over list_ports() with `ids` on every open(), so a board that comes back
//! under another name (ttyACM1) is found again.
class SerialPortTransport final : public Transport {
 public:
  //! A transport for `port` (path or "auto") at `baud` [baud]; opens nothing yet.
  SerialPortTransport(std::string port, int baud, std::vector<UsbId> ids);
  ~SerialPortTransport() override;
  SerialPortTransport(const SerialPortTransport&) = delete;
  SerialPortTransport& operator=(const SerialPortTransport&) = delete;

  bool open(std::string& error) override;
  void close() override;
  bool is_open() const override { return port_ != nullptr; }
  int poll_fd() const override { return fd_; }
  IoStatus read(std::span<std::uint8_t> out, std::size_t& n) override;
  IoStatus write(std::span<const std::uint8_t> bytes) override;
  const std::string& port() const override { return current_; }

 private:
  std::string requested_;
  std::string current_;
  int baud_;
  std::vector<UsbId> ids_;
  sp_port* port_ = nullptr;
  int fd_ = -1;
};

}  // namespace trocar::bridge
