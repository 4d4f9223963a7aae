#pragma once

// Byte transports between trocar-bridge and the firmware: one interface, two implementations —
// TermiosTransport (plain termios: pseudo-terminals of trocar-firmware-sim, and any tty) and
// SerialPortTransport (libserialport: real USB serial devices, port discovery by VID/PID; it cannot
// open ptys, ARCHITECTURE §4). Non-blocking; read/write never throw and never allocate.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

namespace trocar::bridge {

//! Outcome of a transport operation.
enum class IoStatus {
  kOk,      //!< done (possibly 0 bytes: nothing pending / nothing accepted)
  kHangup,  //!< the port vanished: EOF, POLLHUP, EIO, ENXIO, device removed; close and reopen later
  kError,   //!< another failure; treated like a hang-up by the bridge
};

//! Name of an IoStatus: "ok", "hangup", "error".
const char* to_string(IoStatus status);

//! A byte stream to the firmware that can be opened, lost and reopened.
class Transport {
 public:
  virtual ~Transport() = default;

  //! Opens the port (resolving "auto" again on every call). Returns false with `error` set
  //! (naming the port and the reason) when it cannot be opened now; never throws.
  virtual bool open(std::string& error) = 0;
  //! Closes the port; a no-op when closed.
  virtual void close() = 0;
  //! True between a successful open() and close().
  virtual bool is_open() const = 0;
  //! The file descriptor to poll for input, -1 when closed or not pollable.
  virtual int poll_fd() const = 0;
  //! Reads what is pending (never blocks) into `out`; `n` = bytes read.
  virtual IoStatus read(std::span<std::uint8_t> out, std::size_t& n) = 0;
  //! Writes all of `bytes` (waits at most a few ms for room); kHangup when the port vanished.
  virtual IoStatus write(std::span<const std::uint8_t> bytes) = 0;
  //! The port in use or requested, e.g. "/dev/ttyACM0", for status messages.
  virtual const std::string& port() const = 0;
  //! True while the open port is a pseudo-terminal (the simulated firmware's, never a real arm's).
  virtual bool pseudo_terminal() const = 0;
};

//! Serial line over plain termios: raw 8N1, no flow control, `baud` (a standard rate; ptys ignore
//! it), opened as open_serial_port() says (exclusive, no hang-up on close, so an Uno is not reset
//! by a reopen). Hang-up detection: poll() POLLHUP/POLLERR/POLLNVAL, read() returning 0 (EOF) or
//! failing with EIO/ENXIO/ENODEV, write() failing with EIO/ENXIO/ENODEV/EPIPE.
class TermiosTransport final : public Transport {
 public:
  //! A transport for `path` (a tty, a pty slave or a symlink to one, e.g. trocar-firmware-sim's
  //! --pty-link) at `baud` [baud]. Opens nothing yet.
  TermiosTransport(std::string path, int baud);
  ~TermiosTransport() override;
  TermiosTransport(const TermiosTransport&) = delete;
  TermiosTransport& operator=(const TermiosTransport&) = delete;

  bool open(std::string& error) override;
  void close() override;
  bool is_open() const override { return fd_ >= 0; }
  int poll_fd() const override { return fd_; }
  IoStatus read(std::span<std::uint8_t> out, std::size_t& n) override;
  IoStatus write(std::span<const std::uint8_t> bytes) override;
  const std::string& port() const override { return path_; }
  bool pseudo_terminal() const override;

 private:
  std::string path_;
  int baud_;
  int fd_ = -1;
};

//! True when `baud` is a rate termios supports here (9600 ... 4000000).
bool is_supported_baud(int baud);

//! Opens `path` (O_RDWR, O_NOCTTY, O_NONBLOCK) and takes an exclusive flock() on it, so a second
//! trocar-bridge or `trocar calibrate` on the same port is refused, root included (TIOCEXCL alone
//! does not stop root). Touches no termios setting and no modem line before the lock is held.
//! Returns the descriptor, or -1 with `error` naming the port and the reason ("... is in use ...").
int open_serial_port(const std::string& path, std::string& error);

//! Clears HUPCL on an open serial descriptor (termios belong to the port, not the descriptor), so
//! the last close of the port does not drop DTR: an Uno's auto-reset fires on DTR, and with HUPCL
//! every reopen (a reconnect, a failed open retried) would reset the board. False when it cannot.
bool clear_hupcl(int fd);

//! On an open serial descriptor: clears HUPCL (clear_hupcl()) and on a real tty sets TIOCEXCL, so
//! other programs (a serial monitor, avrdude) cannot open it while we hold it. Not on a
//! pseudo-terminal: there the flag outlives a killed holder (the master keeps the tty), and the next
//! bridge could never open it again; the flock() covers our own processes. DTR itself is never
//! pulsed. Returns false with `error` set when the settings cannot be applied.
bool keep_dtr_and_exclude(int fd, const std::string& path, std::string& error);

//! True when `fd` is the slave side of a Unix98 pseudo-terminal (/dev/pts/N).
bool is_pseudo_terminal(int fd);
//! True when `path` (or what a symlink there points to) is the slave side of a Unix98
//! pseudo-terminal; opens nothing (an open would raise DTR on a real port).
bool is_pseudo_terminal_path(const std::string& path);

}  // namespace trocar::bridge
