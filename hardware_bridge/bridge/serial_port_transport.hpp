#pragma once

// Real serial devices through libserialport: port listing, finding the Arduino by USB VID/PID, baud
// rate. libserialport cannot open pseudo-terminals (it needs /sys/class/tty and TIOCMGET,
// ARCHITECTURE §4): use TermiosTransport for those.

#include <cstdint>
#include <iosfwd>
#include <memory>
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

//! The ids for --port auto from a --usb-id flag: default_arduino_ids() when `flag` is empty.
//! @throw trocar::InvalidArgument when `flag` does not parse.
std::vector<UsbId> usb_ids_from_flag(const std::string& flag);

//! Every serial port libserialport finds (empty when none or on error).
std::vector<PortInfo> list_ports();

//! Prints list_ports() one per line (name, description, USB id and serial), or that there are none.
void print_ports(std::ostream& out);

//! The first port matching one of `ids` (in the order of `ids`), nullopt when none.
std::optional<PortInfo> find_port(const std::vector<PortInfo>& ports, const std::vector<UsbId>& ids);

//! A serial device opened through libserialport, 8N1, no flow control. `port` is a device path or
//! "auto": find_port() over list_ports() with `ids` on every open(), so a board that comes back
//! under another name (ttyACM1) is found again. Exclusive and without hang-up on close as
//! TermiosTransport: the lock is taken (open_serial_port()) before libserialport touches the line
//! settings, and HUPCL, which sp_open() sets, is cleared again before any close (a failed open too).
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
  bool pseudo_terminal() const override { return false; }  // libserialport cannot open one

 private:
  std::string requested_;
  std::string current_;
  int baud_;
  std::vector<UsbId> ids_;
  sp_port* port_ = nullptr;
  int fd_ = -1;
  int lock_fd_ = -1;  // holds the flock() while the port is open
};

//! The transport for `port` as trocar-bridge and `trocar calibrate` choose it: `transport` is
//! "serialport" (libserialport), "termios", or "auto" = serialport for port "auto" and
//! /dev/ttyACM*, /dev/ttyUSB*, termios otherwise (pseudo-terminals). `ids` serve --port auto.
//! @throw trocar::InvalidArgument for port "auto" with the termios transport, or a `baud` that is
//! not a standard rate (termios would take B0, which hangs up the line: DTR drops, an Uno resets).
std::unique_ptr<Transport> make_transport(const std::string& port, const std::string& transport, int baud,
                                          std::vector<UsbId> ids);

//! --auto-arm arms without an operator's clear, so it is for the simulated firmware's
//! pseudo-terminal only (trocar-firmware-sim --pty-link). Opens nothing.
//! @throw trocar::ConfigError naming the port unless `link` is a termios transport whose port is
//! (a link to) an existing pseudo-terminal.
void check_auto_arm_port(const Transport& link);

}  // namespace trocar::bridge
