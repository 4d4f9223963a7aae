// `trocar teleop --device spacemouse` as a real process over LCM, its libspnav talking to a FAKE
// spacenavd in this test: a Unix socket named by $SPNAV_SOCKET (libspnav's first choice, so no
// real daemon at /var/run/spnav.sock is ever touched) speaking spacenavd's protocol as libspnav
// expects it: the protocol-1 handshake (int32 REQ_TAG | REQ_CHANGE_PROTO | version, answered with
// the version), then 8 x int32 event packets (UEV_MOTION x y z rx ry rz period, UEV_PRESS /
// UEV_RELEASE bnum). The fake then goes away (HOLD, v_u 0) and comes back as an old protocol-0
// daemon (no answer: libspnav waits 300 ms and sends the sensitivity 1.0 as a float).
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"
#include "trocar/tool_motion_t.hpp"

namespace trocar::integration {
namespace {

constexpr int32_t kReqTag = 0x7faa0000;  // spacenavd / libspnav proto.h
constexpr int32_t kReqChangeProto = 0x5500;
constexpr int32_t kUevMotion = 0, kUevPress = 1, kUevRelease = 2;
constexpr double kTimeout = 30.0;  // [s] for anything the test waits for (a shared, noisy machine)

//! A spacenavd stand-in on a Unix socket: one client at a time, non-blocking, serviced by pump().
class FakeSpacenavd {
 public:
  explicit FakeSpacenavd(std::string path) : path_(std::move(path)) {}
  ~FakeSpacenavd() { stop(); }
  FakeSpacenavd(const FakeSpacenavd&) = delete;
  FakeSpacenavd& operator=(const FakeSpacenavd&) = delete;

  //! Listens at the path; `protocol` 1 answers the handshake, 0 is a daemon older than it.
  void listen(int protocol) {
    protocol_ = protocol;
    handshake_ = false;
    sensitivity_ = 0.0f;
    listener_ = ::socket(AF_UNIX, SOCK_STREAM, 0);
    ASSERT_GE(listener_, 0) << std::strerror(errno);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path_.c_str(), sizeof addr.sun_path - 1);
    ::unlink(path_.c_str());
    ASSERT_EQ(::bind(listener_, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0) << std::strerror(errno);
    ASSERT_EQ(::listen(listener_, 4), 0) << std::strerror(errno);
  }
  //! The daemon goes away: the client's connection and the socket file with it.
  void stop() {
    if (client_ >= 0) ::close(client_);
    if (listener_ >= 0) ::close(listener_);
    client_ = listener_ = -1;
    ::unlink(path_.c_str());
  }
  //! Accepts a client, reads what it sent and answers as spacenavd does (never blocks).
  void service() {
    if (listener_ >= 0 && client_ < 0) {
      pollfd p{listener_, POLLIN, 0};
      if (::poll(&p, 1, 0) > 0) client_ = ::accept(listener_, nullptr, nullptr);
    }
    if (client_ < 0) return;
    pollfd p{client_, POLLIN, 0};
    while (::poll(&p, 1, 0) > 0) {
      int32_t word = 0;  // protocol 0 and the handshake: one int32 (or float) at a time
      const ssize_t n = ::recv(client_, &word, sizeof word, MSG_WAITALL);
      if (n <= 0) {  // the client left
        ::close(client_);
        client_ = -1;
        return;
      }
      if ((word & ~0xff) == (kReqTag | kReqChangeProto)) {
        handshake_ = true;
        requested_version_ = word & 0xff;
        if (protocol_ >= 1) {
          const int32_t reply = kReqTag | kReqChangeProto | std::min(requested_version_, 1);
          EXPECT_EQ(::write(client_, &reply, sizeof reply), static_cast<ssize_t>(sizeof reply));
        }
      } else {
        std::memcpy(&sensitivity_, &word, sizeof word);  // protocol 0: a float sensitivity
      }
    }
  }
  void motion(const std::array<int32_t, 6>& counts) {
    send({kUevMotion, counts[0], counts[1], counts[2], counts[3], counts[4], counts[5], 16});
  }
  void button(int32_t number, bool press) { send({press ? kUevPress : kUevRelease, number, 0, 0, 0, 0, 0, 0}); }

  bool connected() const { return client_ >= 0; }
  bool handshake() const { return handshake_; }
  int requested_version() const { return requested_version_; }
  float sensitivity() const { return sensitivity_; }

 private:
  void send(const std::array<int32_t, 8>& packet) {
    ASSERT_GE(client_, 0) << "no client to send to";
    EXPECT_EQ(::write(client_, packet.data(), sizeof packet), static_cast<ssize_t>(sizeof packet));
  }

  std::string path_;
  int listener_ = -1;
  int client_ = -1;
  int protocol_ = 1;
  bool handshake_ = false;
  int requested_version_ = -1;
  float sensitivity_ = 0.0f;
};

struct Received {
  std::vector<tool_motion_t> motions;
  std::vector<controller_request_t> requests;
};

bool nonzero(const tool_motion_t& m) {
  return m.insertion_speed != 0.0 || m.angular_velocity[0] != 0.0 || m.angular_velocity[1] != 0.0 ||
         m.angular_velocity[2] != 0.0;
}

class SpaceMouseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    url_ = udpm_url(unique_port());
    node_ = std::make_unique<service::LcmNode>(url_, clock_, system_key());
    node_->subscribe<tool_motion_t>("TROCAR_TOOL_MOTION", [this](const tool_motion_t& m, const service::MessageInfo&) {
      got_.motions.push_back(m);
      return service::Verdict::accept();
    });
    node_->subscribe<controller_request_t>("TROCAR_CONTROLLER_REQUEST",
                                           [this](const controller_request_t& r, const service::MessageInfo&) {
                                             got_.requests.push_back(r);
                                             return service::Verdict::accept();
                                           });
  }
  void TearDown() override {
    if (HasFailure() && teleop_) std::cerr << "--- teleop log ---\n" << teleop_->log() << "\n";
  }
  //! Services LCM and the fake for `seconds` [s], or until `done` is true.
  bool pump(double seconds, const std::function<bool()>& done = nullptr) {
    const double end = monotonic_s() + seconds;
    while (monotonic_s() < end) {
      node_->handle_timeout(5);
      fake_->service();
      if (done && done()) return true;
      if (teleop_ && !teleop_->running()) return done ? done() : true;
    }
    return done ? done() : true;
  }
  //! The device "at work": a motion event every 20 ms for `seconds` (spacenavd streams while off rest).
  void stream(const std::array<int32_t, 6>& counts, double seconds) {
    const double end = monotonic_s() + seconds;
    while (monotonic_s() < end) {
      fake_->motion(counts);
      pump(0.02);
    }
  }

  TempDir base_{"spacemouse"};
  std::string url_;
  service::SystemClock clock_;
  std::unique_ptr<service::LcmNode> node_;
  std::unique_ptr<FakeSpacenavd> fake_;
  std::unique_ptr<ChildProcess> teleop_;
  Received got_;
};

TEST_F(SpaceMouseTest, TeleopMapsTheFakeDaemonsEventsHoldsOnButtonAndDisconnectAndReconnects) {
#ifndef TROCAR_HAVE_SPNAV
  GTEST_SKIP() << "trocar built without libspnav (package libspnav-dev): no --device spacemouse";
#endif
  const std::string config = (base_.path() / "spacemouse.yaml").string();
  std::ofstream(config) << "full_scale: 350\n"
                           "insertion: {axis: z, sign: 1, deadband: 0, scale: 0.007}\n"
                           "about_a: {axis: rx, sign: -1, deadband: 50, scale: 0.3}\n"
                           "about_o: {axis: ry, sign: 1, deadband: 0, scale: 0.35}\n"
                           "about_n: {axis: rz, sign: 1, deadband: 0, scale: 0.35}\n"
                           "max_insertion_speed: 0.01\nmax_angular_rate: 0.3\nhold_button: 0\nrcm_button: 1\n"
                           "timeout: 2\ndecay: 0\n";  // a long timeout: zeros before it come from the hold
  const std::string socket = (base_.path() / "spnav.sock").string();
  fake_ = std::make_unique<FakeSpacenavd>(socket);
  fake_->listen(1);
  teleop_ = std::make_unique<ChildProcess>(
      TROCAR_EXE,
      std::vector<std::string>{"teleop", "--device", "spacemouse", "--spacemouse-config", config, "--lcm-url", url_,
                               "--run-dir", (base_.path() / "no-run").string(), "--reconnect", "0.3"},
      (base_.path() / "teleop.log").string(), std::vector<std::string>{"SPNAV_SOCKET=" + socket});
  ASSERT_TRUE(pump(kTimeout, [&] { return fake_->handshake(); })) << teleop_->log();
  EXPECT_EQ(fake_->requested_version(), 1) << "libspnav 1.0 asks for protocol 1";
  ASSERT_TRUE(pump(kTimeout, [&] { return teleop_->log().find("protocol 1") != std::string::npos; })) << teleop_->log();

  // Mapped motion: z 175 of 350 -> 0.0035 m/s; rx 200 (150 past the deadband of 50, of 300) -> -0.15
  // rad/s with sign -1; ry -100 -> -0.1 rad/s. First the cap at rest: it arms the mapping.
  fake_->motion({0, 0, 0, 0, 0, 0});
  stream({0, 0, 175, 200, -100, 0}, 0.5);
  ASSERT_TRUE(pump(kTimeout, [&] { return !got_.motions.empty() && nonzero(got_.motions.back()); })) << teleop_->log();
  const tool_motion_t moving = got_.motions.back();
  EXPECT_NEAR(moving.insertion_speed, 0.0035, 1e-12);
  EXPECT_NEAR(moving.angular_velocity[0], -0.15, 1e-12);
  EXPECT_NEAR(moving.angular_velocity[1], -0.1, 1e-12);
  EXPECT_EQ(moving.angular_velocity[2], 0.0);

  // No event for the timeout (2 s): the motion falls to 0 by itself.
  std::size_t seen = got_.motions.size();
  ASSERT_TRUE(pump(kTimeout, [&] { return got_.motions.size() > seen && !nonzero(got_.motions.back()); }))
      << "motion never stopped without events\n"
      << teleop_->log();

  // Buttons: 1 requests RCM, 0 HOLD.
  fake_->button(1, true);
  fake_->button(1, false);
  ASSERT_TRUE(pump(kTimeout, [&] { return !got_.requests.empty(); })) << teleop_->log();
  EXPECT_EQ(got_.requests.back().mode, controller_request_t::MODE_RCM);
  fake_->button(0, true);
  ASSERT_TRUE(pump(kTimeout, [&] { return got_.requests.size() >= 2; })) << teleop_->log();
  EXPECT_EQ(got_.requests.back().mode, controller_request_t::MODE_HOLD);
  EXPECT_EQ(got_.requests.back().who, "trocar-cli:teleop");

  // Moving again (rest first: the hold disarmed the cap), then the daemon goes away mid-motion.
  fake_->motion({0, 0, 0, 0, 0, 0});
  stream({0, 0, -350, 0, 0, 0}, 0.4);
  ASSERT_TRUE(pump(kTimeout, [&] { return !got_.motions.empty() && got_.motions.back().insertion_speed < 0.0; }))
      << teleop_->log();
  EXPECT_NEAR(got_.motions.back().insertion_speed, -0.007, 1e-12);
  fake_->stop();
  const std::size_t requests = got_.requests.size();
  ASSERT_TRUE(pump(kTimeout, [&] { return got_.requests.size() > requests; })) << "no HOLD on disconnect\n"
                                                                               << teleop_->log();
  EXPECT_EQ(got_.requests.back().mode, controller_request_t::MODE_HOLD);
  seen = got_.motions.size();
  ASSERT_TRUE(pump(kTimeout, [&] { return got_.motions.size() > seen; })) << teleop_->log();
  EXPECT_FALSE(nonzero(got_.motions[seen])) << "the first motion after the HOLD is 0, long before the 2 s timeout";
  EXPECT_NE(teleop_->log().find("spacenavd closed the connection"), std::string::npos) << teleop_->log();

  // Back as an old protocol-0 spacenavd: libspnav times out on the handshake and sends sensitivity 1.
  fake_->listen(0);
  ASSERT_TRUE(pump(kTimeout, [&] { return fake_->sensitivity() == 1.0f; })) << teleop_->log();
  ASSERT_TRUE(pump(kTimeout, [&] { return teleop_->log().find("connected again (protocol 0)") != std::string::npos; }))
      << teleop_->log();
  stream({0, 0, -350, 0, 0, 0}, 0.3);
  EXPECT_TRUE(got_.motions.empty() || !nonzero(got_.motions.back())) << "a cap pushed at reconnect moves nothing";
  fake_->motion({0, 0, 0, 0, 0, 0});
  stream({0, 0, 350, 0, 0, 0}, 0.3);
  ASSERT_TRUE(pump(kTimeout, [&] { return !got_.motions.empty() && got_.motions.back().insertion_speed > 0.0; }))
      << teleop_->log();
  EXPECT_NEAR(got_.motions.back().insertion_speed, 0.007, 1e-12);

  const ExitStatus status = teleop_->stop(SIGTERM, 10.0);
  for (int i = 0; i < 30; ++i) node_->handle_timeout(10);  // what is still in flight
  EXPECT_TRUE(status.exited && status.code == 0) << teleop_->log();
  ASSERT_FALSE(got_.motions.empty());
  EXPECT_FALSE(nonzero(got_.motions.back())) << "teleop leaves with v_u = 0";
}

}  // namespace
}  // namespace trocar::integration
