// trocar view's core (tools/view): messages with receive times in, the page's JSON out. Links no
// liblcm: the view's decisions (what is drawn, how often the page hears) are tested here.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/service/arm_announcement.hpp"
#include "trocar/view/view_state.hpp"

namespace trocar::view {
namespace {

using nlohmann::json;

arm_model_t two_link() {
  ArmModel model;
  model.name = "two_link";
  model.joints = {JointModel{0.3, 0.0, 0.1, 0.0, -1.0, 1.0, 1.0, 0.02},
                  JointModel{0.2, 0.5, 0.0, 0.1, -2.0, 2.0, 1.0, 0.015}};
  model.tool_length = 0.1;
  model.tool_radius = 0.003;
  model.tool_handle = 0.1;
  return service::arm_model_message(model);
}

joint_state_t state(int64_t seq, double q0, double q1) {
  joint_state_t js{};
  js.seq = seq;
  js.utime = 1'700'000'000'000'000 + seq;
  js.num_joints = 2;
  js.names = {"j1", "j2"};
  js.positions = {q0, q1};
  js.velocities = {0.0, 0.0};
  return js;
}

TEST(ViewState, UpdatesReachThePageAtMostAtTheRateAndTheLatestStateWins) {
  ViewState view(ViewConfig{50.0});
  ASSERT_TRUE(view.on_arm_model(two_link(), 0).ok());
  int updates = 0;
  int64_t last_seq = -1;
  for (int64_t i = 0; i < 1000; ++i) {  // 1 s of joint states at 1 kHz
    const int64_t now = i * 1000;
    ASSERT_TRUE(view.on_joint_state(state(i, 1e-3 * static_cast<double>(i), 0.0), now).ok());
    if (auto u = view.take_update(now)) {
      ++updates;
      last_seq = json::parse(*u)["js"]["seq"].get<int64_t>();
      EXPECT_EQ(last_seq, i) << "the update carries the state of the moment it is taken";
    }
  }
  EXPECT_GE(updates, 49);
  EXPECT_LE(updates, 51);
  // The states after the last update taken are not lost: the next one carries the newest.
  const auto pending = view.take_update(2'000'000);
  ASSERT_TRUE(pending.has_value());
  EXPECT_EQ(json::parse(*pending)["js"]["seq"].get<int64_t>(), 999);
  EXPECT_FALSE(view.take_update(3'000'000).has_value()) << "nothing changed since: no update";
}

TEST(ViewState, NothingChangedMeansNoUpdateEvenWhenTheRateAllowsOne) {
  ViewState view;
  EXPECT_FALSE(view.take_update(0).has_value());
  ASSERT_TRUE(view.on_joint_state(state(1, 0.1, 0.2), 0).ok());
  EXPECT_TRUE(view.take_update(10).has_value());
  EXPECT_FALSE(view.take_update(1'000'000).has_value());
}

TEST(ViewState, JointAnglesReachThePageBitForBitForItsOwnForwardKinematics) {
  ViewState view;
  const double q0 = 0.123456789012345678, q1 = -1.98765432109876543;
  ASSERT_TRUE(view.on_joint_state(state(7, q0, q1), 5).ok());
  const json u = json::parse(view.update_json(5));
  EXPECT_EQ(u["js"]["q"][0].get<double>(), q0);
  EXPECT_EQ(u["js"]["q"][1].get<double>(), q1);
  EXPECT_EQ(u["js"]["utime"].get<int64_t>(), state(7, q0, q1).utime);
}

TEST(ViewState, TheAnnouncedModelIsWhatThePageDrawsAndOnlyAChangeBumpsItsVersion) {
  ViewState view;
  EXPECT_EQ(json::parse(view.model_json())["arm"], nullptr);
  ASSERT_TRUE(view.on_arm_model(two_link(), 0).ok());
  EXPECT_EQ(view.model_version(), 1);
  ASSERT_TRUE(view.on_arm_model(two_link(), 1'000'000).ok());
  EXPECT_EQ(view.model_version(), 1) << "the 1 Hz repetition of the same model is no change";
  arm_model_t other = two_link();
  other.link_radius[1] = 0.05;
  ASSERT_TRUE(view.on_arm_model(other, 2'000'000).ok());
  EXPECT_EQ(view.model_version(), 2);
  const json m = json::parse(view.model_json());
  EXPECT_EQ(m["arm"]["name"], "two_link");
  ASSERT_EQ(m["arm"]["joints"].size(), 2u);
  EXPECT_EQ(m["arm"]["joints"][1]["link_radius"].get<double>(), 0.05);
  EXPECT_EQ(m["arm"]["joints"][1]["theta_offset"].get<double>(), 0.1);
  EXPECT_EQ(m["arm"]["tool_radius"].get<double>(), 0.003);
  EXPECT_EQ(m["arm"]["convention"], "standard");
}

TEST(ViewState, BadInputIsRejectedAndLeavesTheLastGoodStateDrawn) {
  ViewState view;
  ASSERT_TRUE(view.on_arm_model(two_link(), 0).ok());
  ASSERT_TRUE(view.on_joint_state(state(1, 0.1, 0.2), 1).ok());
  joint_state_t three = state(2, 0.1, 0.2);
  three.num_joints = 3;
  three.positions.push_back(0.0);
  EXPECT_EQ(view.on_joint_state(three, 2).reason, service::Reject::kSizeMismatch);
  EXPECT_NE(std::string(view.on_joint_state(three, 2).what()).find("two_link"), std::string::npos);
  EXPECT_EQ(view.on_joint_state(state(3, std::nan(""), 0.0), 3).reason, service::Reject::kNonFinite);
  arm_model_t bad = two_link();
  bad.q_min[0] = 2.0;
  EXPECT_EQ(view.on_arm_model(bad, 4).reason, service::Reject::kOutOfRange);
  EXPECT_EQ(json::parse(view.update_json(5))["js"]["seq"].get<int64_t>(), 1);
  EXPECT_EQ(view.model_version(), 1);
}

TEST(ViewState, BannerPlotsAndClosestPointsComeFromTheirMessages) {
  ViewState view;
  safety_t s{};
  s.state = safety_t::STATE_STOP;
  s.latched = true;
  s.cause = safety_t::CAUSE_CLEARANCE;
  s.reason = "link 4 clearance 0.0012 m < 0.002 m";
  s.source = "distance_monitor";
  ASSERT_TRUE(view.on_safety(s, 10).ok());
  scenario_status_t st{};
  st.scenario = "report";
  st.state = scenario_status_t::STATE_RUNNING;
  st.step_index = 2;
  st.num_steps = 5;
  st.step_kind = "insert";
  st.run_index = 0;
  ASSERT_TRUE(view.on_scenario_status(st, 20).ok());
  rcm_status_t r{};
  r.mode = rcm_status_t::MODE_RCM;
  r.x_c_norm = 1.5e-4;
  ASSERT_TRUE(view.on_rcm_status(r, 30).ok());
  clearance_t c{};
  c.min_clearance = 0.012;
  c.min_link = 3;
  c.arm_point[0] = 0.1;
  c.ring_point[2] = 0.2;
  ASSERT_TRUE(view.on_clearance(c, 40).ok());
  tissue_t t{};
  t.in_contact = true;
  t.lateral_force_norm = 0.8;
  ASSERT_TRUE(view.on_tissue(t, 50).ok());
  const json u = json::parse(view.update_json(1'000'010));
  EXPECT_DOUBLE_EQ(u["t"].get<double>(), 1.0) << "seconds since the first message";
  EXPECT_EQ(u["safety"]["state"], "STOP");
  EXPECT_EQ(u["safety"]["reason"], s.reason);
  EXPECT_EQ(u["step"]["kind"], "insert");
  EXPECT_EQ(u["step"]["index"], 2);
  EXPECT_EQ(u["step"]["state"], "RUNNING");
  EXPECT_EQ(u["rcm"]["mode"], "RCM");
  EXPECT_EQ(u["rcm"]["x_c_norm"].get<double>(), 1.5e-4);
  EXPECT_EQ(u["clearance"]["arm_point"][0].get<double>(), 0.1);
  EXPECT_EQ(u["clearance"]["ring_point"][2].get<double>(), 0.2);
  EXPECT_EQ(u["wall"]["force"].get<double>(), 0.8);
  EXPECT_EQ(u["ring"], nullptr) << "no incision heard yet";
  EXPECT_EQ(view.step_index(), 2);
}

TEST(ViewState, AnUpdateRateOutsideItsRangeIsAConfigError) {
  EXPECT_THROW(ViewState(ViewConfig{0.0}), ConfigError);
  EXPECT_THROW(ViewState(ViewConfig{std::numeric_limits<double>::quiet_NaN()}), ConfigError);
}

}  // namespace
}  // namespace trocar::view
