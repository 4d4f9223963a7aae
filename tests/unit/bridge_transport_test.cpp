// TermiosTransport on a pseudo-terminal pair: bytes both ways, the line settings it leaves (no hang-up
// on close, so reopening an Uno's port does not reset it; exclusive), a second open of the same port
// refused, and the hang-up when the master side (the simulator) goes away reported as kHangup, not
// as "no data".
#include "transport.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>
#include <thread>

#include "serial_port_transport.hpp"

namespace trocar::bridge {
namespace {

//! A pty master opened as ARCHITECTURE §4 says (/dev/pts/ptmx), closed by the destructor or close().
struct PtyMaster {
  int fd = -1;
  std::string slave;
  PtyMaster() {
    fd = ::open("/dev/pts/ptmx", O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (fd < 0 || grantpt(fd) != 0 || unlockpt(fd) != 0) return;
    char name[128] = {};
    if (ptsname_r(fd, name, sizeof(name)) == 0) slave = name;
  }
  ~PtyMaster() { close(); }
  void close() {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
};

//! A pty master and a TermiosTransport (115200 baud) opened on its slave side, unless `error` says
//! why not.
struct OpenedPty {
  OpenedPty() : transport(master.slave, 115200) {
    if (master.slave.empty()) {
      error = "no pseudo-terminal from /dev/pts/ptmx";
    } else {
      opened = transport.open(error);
    }
  }
  PtyMaster master;
  TermiosTransport transport;
  std::string error;
  bool opened = false;
};

IoStatus read_until_data_or_status(TermiosTransport& t, std::array<std::uint8_t, 64>& buf, std::size_t& n) {
  for (int i = 0; i < 200; ++i) {
    const IoStatus s = t.read(buf, n);
    if (s != IoStatus::kOk || n > 0) return s;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return IoStatus::kOk;
}

TEST(TermiosTransport, CarriesBytesBothWaysOnAPseudoTerminal) {
  OpenedPty pty;
  ASSERT_TRUE(pty.opened) << pty.error;
  const std::uint8_t out[3] = {1, 0, 2};
  ASSERT_EQ(pty.transport.write(out), IoStatus::kOk);
  std::uint8_t got[8] = {};
  pollfd pfd{pty.master.fd, POLLIN, 0};
  ASSERT_EQ(::poll(&pfd, 1, 1000), 1);
  EXPECT_EQ(::read(pty.master.fd, got, sizeof(got)), 3);
  EXPECT_EQ(got[2], 2);
  const std::uint8_t in[2] = {9, 8};
  ASSERT_EQ(::write(pty.master.fd, in, 2), 2);
  std::array<std::uint8_t, 64> buf{};
  std::size_t n = 0;
  EXPECT_EQ(read_until_data_or_status(pty.transport, buf, n), IoStatus::kOk);
  EXPECT_EQ(n, 2u);
  n = 0;
  EXPECT_EQ(pty.transport.read(buf, n), IoStatus::kOk);  // nothing pending is not a hang-up
  EXPECT_EQ(n, 0u);
}

std::string describe_flags(const termios& tio) {
  char text[200];
  std::snprintf(text, sizeof text, "c_cflag=0%o HUPCL=%d CLOCAL=%d CREAD=%d CRTSCTS=%d CS8=%d ICANON=%d ECHO=%d OPOST=%d",
                static_cast<unsigned>(tio.c_cflag), (tio.c_cflag & HUPCL) != 0, (tio.c_cflag & CLOCAL) != 0,
                (tio.c_cflag & CREAD) != 0, (tio.c_cflag & CRTSCTS) != 0, (tio.c_cflag & CSIZE) == CS8,
                (tio.c_lflag & ICANON) != 0, (tio.c_lflag & ECHO) != 0, (tio.c_oflag & OPOST) != 0);
  return text;
}

// Finding: the port was opened with HUPCL (the pty and tty default), so every close dropped DTR and
// the next open (a reconnect, `trocar calibrate` after the bridge) reset an Uno. DTR itself is never
// touched (a pty has no modem lines to show it).
TEST(TermiosTransport, OpensRawWithoutHangupOnClose) {
  PtyMaster master;
  ASSERT_FALSE(master.slave.empty());
  // A pty starts without HUPCL, a USB serial port (ttyACM, ttyUSB) with it: set it to stand for one.
  // On a pty master, tcgetattr/tcsetattr act on the slave's settings.
  termios before{};
  ASSERT_EQ(::tcgetattr(master.fd, &before), 0);
  before.c_cflag |= HUPCL;
  ASSERT_EQ(::tcsetattr(master.fd, TCSANOW, &before), 0);
  TermiosTransport t(master.slave, 115200);
  std::string error;
  ASSERT_TRUE(t.open(error)) << error;
  termios tio{};
  ASSERT_EQ(::tcgetattr(t.poll_fd(), &tio), 0);
  std::cout << "[ flags    ] " << master.slave << " before open: " << describe_flags(before) << "\n"
            << "[ flags    ] " << master.slave << " after open:  " << describe_flags(tio) << "\n";
  EXPECT_EQ(tio.c_cflag & HUPCL, 0u) << "closing would drop DTR: an Uno resets on the next open";
  EXPECT_NE(tio.c_cflag & CLOCAL, 0u);
  EXPECT_NE(tio.c_cflag & CREAD, 0u);
  EXPECT_EQ(tio.c_cflag & CRTSCTS, 0u);
  EXPECT_EQ(tio.c_cflag & CSIZE, static_cast<tcflag_t>(CS8));
  EXPECT_EQ(tio.c_lflag & (ICANON | ECHO | ISIG), 0u);
  EXPECT_EQ(tio.c_oflag & OPOST, 0u);
  // TIOCEXCL only on real ttys: on a pty slave the flag outlives a killed bridge (the harness keeps
  // the master), and no later bridge could open it; the flock() refuses our own second opener.
  EXPECT_TRUE(is_pseudo_terminal(t.poll_fd()));
  int exclusive = -1;
  ASSERT_EQ(::ioctl(t.poll_fd(), TIOCGEXCL, &exclusive), 0);
  EXPECT_EQ(exclusive, 0);
  t.close();
  termios after{};
  ASSERT_EQ(::tcgetattr(master.fd, &after), 0);
  EXPECT_EQ(after.c_cflag & HUPCL, 0u) << "stays clear after the close, for the next open";
}

// Finding: nothing stopped a second bridge (or `trocar calibrate`) from opening the same port.
TEST(TermiosTransport, ASecondOpenOfTheSamePortIsRefusedNamingThePort) {
  PtyMaster master;
  ASSERT_FALSE(master.slave.empty());
  TermiosTransport first(master.slave, 115200);
  TermiosTransport second(master.slave, 115200);
  std::string error;
  ASSERT_TRUE(first.open(error)) << error;
  EXPECT_FALSE(second.open(error));
  EXPECT_FALSE(second.is_open());
  EXPECT_NE(error.find("serial port " + master.slave + " is in use"), std::string::npos) << error;
  first.close();
  error.clear();
  EXPECT_TRUE(second.open(error)) << error;
}

TEST(TermiosTransport, ReportsAHangupWhenTheMasterCloses) {
  OpenedPty pty;
  ASSERT_TRUE(pty.opened) << pty.error;
  pty.master.close();
  std::array<std::uint8_t, 64> buf{};
  std::size_t n = 0;
  EXPECT_EQ(read_until_data_or_status(pty.transport, buf, n), IoStatus::kHangup);
  const std::uint8_t out[1] = {0};
  EXPECT_NE(pty.transport.write(out), IoStatus::kOk);
}

TEST(TermiosTransport, OpeningAVanishedPathFailsWithItsName) {
  TermiosTransport t("/tmp/trocar-no-such-pty", 115200);
  std::string error;
  EXPECT_FALSE(t.open(error));
  EXPECT_NE(error.find("/tmp/trocar-no-such-pty"), std::string::npos) << error;
  EXPECT_FALSE(t.is_open());
}

TEST(SerialPortTransport, ParsesUsbIdsAndFindsTheFirstMatchingPort) {
  const auto id = parse_usb_id("2341:0043");
  ASSERT_TRUE(id);
  EXPECT_EQ(id->vid, 0x2341);
  EXPECT_EQ(id->pid, 0x43);
  EXPECT_EQ(parse_usb_id("1a86")->pid, -1);
  EXPECT_FALSE(parse_usb_id("xyz"));
  EXPECT_FALSE(parse_usb_id("2341:"));
  std::vector<PortInfo> ports = {{"/dev/ttyS0", "serial", false, -1, -1, ""},
                                 {"/dev/ttyUSB0", "CH340", true, 0x1a86, 0x7523, ""},
                                 {"/dev/ttyACM0", "Arduino Uno", true, 0x2341, 0x0043, "85"}};
  EXPECT_EQ(find_port(ports, default_arduino_ids())->name, "/dev/ttyACM0");  // Arduino SA before clones
  EXPECT_EQ(find_port(ports, {{0x1a86, -1}})->name, "/dev/ttyUSB0");
  EXPECT_FALSE(find_port(ports, {{0x2341, 0x0042}}));
  SerialPortTransport t("auto", 115200, {{0x9999, 0x9999}});
  std::string error;
  EXPECT_FALSE(t.open(error));
  EXPECT_NE(error.find("auto"), std::string::npos) << error;
}

// Finding: when libserialport failed after the port was open, the port was closed with HUPCL set
// (a USB serial port starts with it, sp_open() sets it): the close dropped DTR and the next open
// reset an Uno. libserialport cannot open a pty (ARCHITECTURE §4), which makes one the failure path.
TEST(SerialPortTransport, AFailedOpenLeavesThePortWithoutHangupOnClose) {
  PtyMaster master;
  ASSERT_FALSE(master.slave.empty());
  termios before{};
  ASSERT_EQ(::tcgetattr(master.fd, &before), 0);
  before.c_cflag |= HUPCL;  // as a ttyACM starts (on a master, the slave's settings)
  ASSERT_EQ(::tcsetattr(master.fd, TCSANOW, &before), 0);
  SerialPortTransport t(master.slave, 115200, {});
  std::string error;
  ASSERT_FALSE(t.open(error)) << "libserialport opened a pty";
  EXPECT_FALSE(t.is_open());
  EXPECT_NE(error.find(master.slave), std::string::npos) << error;
  termios after{};
  ASSERT_EQ(::tcgetattr(master.fd, &after), 0);
  std::cout << "[ flags    ] " << master.slave << " after the failed open (" << error << "): " << describe_flags(after)
            << "\n";
  EXPECT_EQ(after.c_cflag & HUPCL, 0u) << "the close dropped DTR: an Uno resets on the next open";
}

}  // namespace
}  // namespace trocar::bridge
