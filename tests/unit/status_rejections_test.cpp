// `trocar status` and authenticated writers: every service's writer id, its rejected inputs by
// channel and reason (heartbeat_t.rejections), and what the listener itself dropped (a key-less
// sender's datagrams). Driven through memq:// with a manual clock and a fixed key.
#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "status.hpp"
#include "trocar/error.hpp"
#include "trocar/service/bus_auth.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/lcm_node.hpp"

namespace trocar {
namespace {

constexpr int64_t kSecond = 1'000'000;  // [us]

service::BusKey key_of(uint8_t fill) {
  std::array<uint8_t, service::kKeySize> bytes{};
  bytes.fill(fill);
  return service::BusKey::from_bytes(bytes);
}

class StatusRejectionsTest : public ::testing::Test {
 protected:
  StatusRejectionsTest() : node_("memq://", clock_, key_of(0x5a)), monitor_(node_, SystemChannels{}, clock_) {}

  //! A heartbeat of `service`, signed as `writer` with the system key.
  void heartbeat(int64_t writer, const std::string& service, const std::string& state, const std::string& rejections) {
    service::BusSigner signer(node_.key(), writer);
    heartbeat_t msg{};
    msg.utime = clock_.wall_utime();
    msg.seq = 0;
    msg.service = service;
    msg.pid = 100 + static_cast<int32_t>(monitor_.heartbeats().size());
    msg.state = state;
    msg.rejections = rejections;
    msg.period = 0.5;
    ASSERT_TRUE(service::signed_publish(node_.lcm(), signer, "TROCAR_HEARTBEAT", msg));
    node_.handle_pending();
  }
  static const ServiceRow& row(const StatusReport& report, const std::string& name) {
    for (const ServiceRow& r : report.services) {
      if (r.name == name) return r;
    }
    throw Error("no row " + name);
  }

  service::ManualClock clock_{10 * kSecond};
  service::LcmNode node_;
  SystemMonitor monitor_;
};

TEST_F(StatusRejectionsTest, EachServiceRowNamesItsWriterIdAndItsRejectionsByChannelAndReason) {
  heartbeat(0x0123456789abcdef, "arm_sim", "running; motion=holding", "rejected=0");
  heartbeat(0x7fedcba987654321, "rcm_controller", "running; mode=HOLD",
            "rejected=7 TROCAR_JOINT_STATE.unsigned=4 TROCAR_JOINT_STATE.bad_mac=2 TROCAR_SAFETY.second_writer=1");
  heartbeat(0x1111111111111111, "distance_monitor", "running", "rejected=0");
  const StatusReport report = build_status_report(monitor_, {});
  EXPECT_TRUE(report.all_alive);
  EXPECT_EQ(row(report, "arm_sim").writer, "0123456789abcdef");
  const ServiceRow& controller = row(report, "rcm_controller");
  EXPECT_EQ(controller.writer, "7fedcba987654321");
  EXPECT_EQ(controller.rejected, "7");
  ASSERT_EQ(controller.rejections.size(), 3U);
  EXPECT_EQ(controller.rejections[2].channel, "TROCAR_SAFETY");
  EXPECT_EQ(controller.rejections[2].reason, "second_writer");
  EXPECT_EQ(controller.rejections[2].count, 1);
  EXPECT_EQ(controller.details, "mode=HOLD");

  const std::string text = format_status(report);
  EXPECT_NE(text.find("WRITER"), std::string::npos) << text;
  EXPECT_NE(text.find("7fedcba987654321"), std::string::npos) << text;
  EXPECT_NE(text.find("rcm_controller    TROCAR_JOINT_STATE unsigned=4 bad_mac=2, TROCAR_SAFETY second_writer=1"),
            std::string::npos)
      << text;
  EXPECT_EQ(text.find("arm_sim           TROCAR"), std::string::npos) << "no line for a service without rejections";
}

TEST_F(StatusRejectionsTest, TheListenersOwnRejectionsShowAKeylessSendersDatagrams) {
  heartbeat(0x0123456789abcdef, "arm_sim", "running", "rejected=0");
  safety_t forged{};
  forged.utime = clock_.wall_utime();
  forged.state = safety_t::STATE_OK;
  forged.source = "distance_monitor";
  std::vector<uint8_t> bytes(static_cast<std::size_t>(forged.getEncodedSize()));
  forged.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  node_.publish_raw("TROCAR_SAFETY", bytes.data(), bytes.size());  // no tail at all: unsigned
  service::BusSigner other_key(key_of(0x33), 0x0123456789abcdef);  // claims arm_sim's writer id
  ASSERT_TRUE(service::signed_publish(node_.lcm(), other_key, "TROCAR_SAFETY", forged));
  ASSERT_TRUE(service::signed_publish(node_.lcm(), other_key, "TROCAR_SAFETY", forged));
  node_.handle_pending();
  EXPECT_FALSE(monitor_.safety().has_value()) << "nothing forged is shown as the safety verdict";

  const StatusReport report = build_status_report(monitor_, {});
  EXPECT_EQ(report.listener.total, 3);
  EXPECT_EQ(report.listener.describe(), "TROCAR_SAFETY unsigned=1 bad_mac=2");
  EXPECT_EQ(report.listener_writer, service::writer_name(node_.writer()));
  const std::string text = format_status(report);
  EXPECT_NE(text.find("(trocar status)   TROCAR_SAFETY unsigned=1 bad_mac=2 (writer " + report.listener_writer + ")"),
            std::string::npos)
      << text;

  const nlohmann::json j = nlohmann::json::parse(status_json(report));
  EXPECT_EQ(j["listener"]["rejected"], 3);
  EXPECT_EQ(j["listener"]["rejections"]["TROCAR_SAFETY"]["bad_mac"], 2);
  EXPECT_EQ(j["services"][0]["writer"], "0123456789abcdef");
  EXPECT_TRUE(j["services"][1]["writer"].is_null()) << "distance_monitor was not heard";
}

TEST_F(StatusRejectionsTest, NothingRejectedAnywhereSaysNone) {
  heartbeat(0x0123456789abcdef, "arm_sim", "running", "rejected=0");
  const std::string text = format_status(build_status_report(monitor_, {}));
  EXPECT_NE(text.find("rejected inputs by channel and reason: none"), std::string::npos) << text;
}

TEST_F(StatusRejectionsTest, ACraftedRejectionsFieldNeitherThrowsNorShowsNonsense) {
  heartbeat(0x0123456789abcdef, "arm_sim", "running; TROCAR_X.bogus=3 note=x",
            "rejected=99999999999999999999999 TROCAR_X.bad_mac=1e3 TROCAR_X.replayed=2 .unsigned=1");
  const StatusReport report = build_status_report(monitor_, {});
  const ServiceRow& arm = row(report, "arm_sim");
  EXPECT_EQ(arm.rejected, "-") << "a total that does not fit an int64 is not shown";
  ASSERT_EQ(arm.rejections.size(), 1U);
  EXPECT_EQ(arm.rejections[0].reason, "replayed");
  EXPECT_EQ(arm.details, "TROCAR_X.bogus=3 note=x") << "an unknown reason is an ordinary detail";
  EXPECT_NO_THROW(status_json(report));
}

TEST(RejectionItems, OnlyChannelDotKnownReasonEqualsCountIsACounter) {
  EXPECT_TRUE(is_rejection_item("TROCAR_SAFETY.bad_mac=4"));
  EXPECT_TRUE(is_rejection_item("LAB2_TROCAR_JOINT_COMMAND.second_writer=12"));
  EXPECT_FALSE(is_rejection_item("mode=HOLD"));
  EXPECT_FALSE(is_rejection_item("TROCAR_SAFETY.bogus=4"));
  EXPECT_FALSE(is_rejection_item("TROCAR_SAFETY.bad_mac="));
  EXPECT_FALSE(is_rejection_item("TROCAR_SAFETY.bad_mac=-1"));
  const Rejections r = Rejections::parse("rejected=5 A.unsigned=2 A.bad_mac=1 B.replayed=2");
  EXPECT_EQ(r.total, 5);
  EXPECT_EQ(r.describe(), "A unsigned=2 bad_mac=1, B replayed=2");
}

}  // namespace
}  // namespace trocar
