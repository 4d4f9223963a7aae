// TermiosTransport on a pseudo-terminal pair: bytes both ways, and the hang-up when the master side
// (the simulator) goes away is reported as kHangup, not as "no data".
#include "transport.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <stdlib.h>
#include <unistd.h>

#include <array>
#include <chrono>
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

IoStatus read_until_data_or_status(TermiosTransport& t, std::array<std::uint8_t, 64>& buf, std::size_t& n) {
  for (int i = 0; i < 200; ++i) {
    const IoStatus s = t.read(buf, n);
    if (s != IoStatus::kOk || n > 0) return s;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return IoStatus::kOk;
}

TEST(TermiosTransport, CarriesBytesBothWaysOnAPseudoTerminal) {
  PtyMaster master;
  ASSERT_FALSE(master.slave.empty());
  TermiosTransport t(master.slave, 115200);
  std::string error;
  ASSERT_TRUE(t.open(error)) << error;
  const std::uint8_t out[3] = {1, 0, 2};
  ASSERT_EQ(t.write(out), IoStatus::kOk);
  std::uint8_t got[8] = {};
  pollfd pfd{master.fd, POLLIN, 0};
  ASSERT_EQ(::poll(&pfd, 1, 1000), 1);
  EXPECT_EQ(::read(master.fd, got, sizeof(got)), 3);
  EXPECT_EQ(got[2], 2);
  const std::uint8_t in[2] = {9, 8};
  ASSERT_EQ(::write(master.fd, in, 2), 2);
  std::array<std::uint8_t, 64> buf{};
  std::size_t n = 0;
  EXPECT_EQ(read_until_data_or_status(t, buf, n), IoStatus::kOk);
  EXPECT_EQ(n, 2u);
  n = 0;
  EXPECT_EQ(t.read(buf, n), IoStatus::kOk);  // nothing pending is not a hang-up
  EXPECT_EQ(n, 0u);
}

TEST(TermiosTransport, ReportsAHangupWhenTheMasterCloses) {
  PtyMaster master;
  ASSERT_FALSE(master.slave.empty());
  TermiosTransport t(master.slave, 115200);
  std::string error;
  ASSERT_TRUE(t.open(error)) << error;
  master.close();
  std::array<std::uint8_t, 64> buf{};
  std::size_t n = 0;
  EXPECT_EQ(read_until_data_or_status(t, buf, n), IoStatus::kHangup);
  const std::uint8_t out[1] = {0};
  EXPECT_NE(t.write(out), IoStatus::kOk);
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

}  // namespace
}  // namespace trocar::bridge
