#include "trocar/urdf_model.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"

namespace trocar {
namespace {

constexpr double kTol = 1e-12;  // [m] and [rad]

// Tool poses of `a` and `b` agree to kTol at many random configurations inside a's limits.
void expect_same_fk(const ArmModel& a, const ArmModel& b, int cases) {
  ASSERT_EQ(a.dof(), b.dof());
  const Kinematics ka(a), kb(b);
  std::mt19937 rng(13);
  double worst_p = 0.0, worst_r = 0.0;
  for (int c = 0; c < cases; ++c) {
    const JointVector q = random_q(a, rng);
    const Pose pa = tool_pose(ka, q), pb = tool_pose(kb, q);
    worst_p = std::max(worst_p, (pa.translation() - pb.translation()).norm());
    worst_r = std::max(worst_r, rotation_angle(pa.linear(), pb.linear()));
  }
  EXPECT_LT(worst_p, kTol) << a.source << " vs " << b.source;
  EXPECT_LT(worst_r, kTol) << a.source << " vs " << b.source;
}

TEST(UrdfModel, PandaUrdfHasTheToolPoseOfTheDhFileAtRandomConfigurations) {
  expect_same_fk(load_arm_model(arm_path("panda.yaml")), load_arm_model(arm_path("panda.urdf")), case_count(2000));
}

TEST(UrdfModel, Iiwa14UrdfHasTheToolPoseOfTheDhFileAtRandomConfigurations) {
  expect_same_fk(load_arm_model(arm_path("iiwa14.yaml")), load_arm_model(arm_path("iiwa14.urdf")), case_count(2000));
}

TEST(UrdfModel, ShippedUrdfsKeepTheDhFilesLimitsSpeedsRadiiAndTool) {
  for (const char* name : {"panda", "iiwa14"}) {
    const ArmModel dh = load_arm_model(arm_path(std::string(name) + ".yaml"));
    const ArmModel urdf = load_arm_model(arm_path(std::string(name) + ".urdf"));
    SCOPED_TRACE(name);
    EXPECT_EQ(urdf.name, dh.name);
    ASSERT_EQ(urdf.dof(), dh.dof());
    for (int i = 0; i < dh.dof(); ++i) {
      const auto& u = urdf.joints[static_cast<std::size_t>(i)];
      const auto& d = dh.joints[static_cast<std::size_t>(i)];
      EXPECT_NEAR(u.q_min, d.q_min, kTol) << "joint " << i + 1;
      EXPECT_NEAR(u.q_max, d.q_max, kTol) << "joint " << i + 1;
      EXPECT_NEAR(u.max_velocity, d.max_velocity, kTol) << "joint " << i + 1;
      EXPECT_NEAR(u.link_radius, d.link_radius, kTol) << "joint " << i + 1;
    }
    EXPECT_NEAR(urdf.tool_radius, dh.tool_radius, kTol);
    EXPECT_NEAR(urdf.tool_handle, dh.tool_handle, kTol);
    // The last frame sits at the last joint's child link as in the DH file, so the tool is as long.
    EXPECT_NEAR(urdf.tool_length, dh.tool_length, kTol);
  }
}

// The distance monitor's geometry too: the same capsules (link, radius, ends) at random configurations.
TEST(UrdfModel, ShippedUrdfsGiveTheDhFilesCollisionCapsules) {
  for (const char* name : {"panda", "iiwa14"}) {
    SCOPED_TRACE(name);
    const Kinematics dh(load_arm_model(arm_path(std::string(name) + ".yaml")));
    const Kinematics urdf(load_arm_model(arm_path(std::string(name) + ".urdf")));
    std::mt19937 rng(3);
    for (int c = 0; c < case_count(200); ++c) {
      const JointVector q = random_q(dh.model(), rng);
      ArmFrames fa, fb;
      ASSERT_EQ(dh.forward(q, fa), Status::kOk);
      ASSERT_EQ(urdf.forward(q, fb), Status::kOk);
      ArmCapsules ca, cb;
      dh.capsules(fa, ca);
      urdf.capsules(fb, cb);
      ASSERT_EQ(ca.count, cb.count);
      for (int i = 0; i < ca.count; ++i) {
        const Capsule &a = ca.items[static_cast<std::size_t>(i)], &b = cb.items[static_cast<std::size_t>(i)];
        ASSERT_EQ(a.link, b.link);
        ASSERT_DOUBLE_EQ(a.radius, b.radius);
        ASSERT_LT((a.p0 - b.p0).norm(), kTol);
        ASSERT_LT((a.p1 - b.p1).norm(), kTol);
      }
    }
  }
}

TEST(UrdfModel, ExportedUrdfOfEveryShippedArmLoadsBackWithTheSameToolPose) {
  const auto dir = temp_dir("urdf_model", "export");
  int arms = 0;
  for (const auto& entry : std::filesystem::directory_iterator(arm_path(""))) {
    const std::string file = entry.path().filename().string();
    if (!file.ends_with(".yaml") || file.ends_with(".trocar.yaml")) continue;
    const ArmModel dh = load_arm_model(entry.path().string());
    const UrdfExport out = export_urdf(dh);
    const std::string path = (dir / (dh.name + ".urdf")).string();
    std::ofstream(path) << out.urdf;
    std::ofstream(urdf_side_file_path(path)) << out.side_file;
    const ArmModel back = load_arm_model(path);  // through the .urdf dispatch and the side file
    SCOPED_TRACE(file);
    expect_same_fk(dh, back, case_count(300));
    EXPECT_NEAR(back.tool_radius, dh.tool_radius, kTol);
    EXPECT_NEAR(back.tool_handle, dh.tool_handle, kTol);
    for (int i = 0; i < dh.dof(); ++i) {
      EXPECT_NEAR(back.joints[static_cast<std::size_t>(i)].link_radius,
                  dh.joints[static_cast<std::size_t>(i)].link_radius, kTol);
    }
    ++arms;
  }
  EXPECT_GE(arms, 4);
}

TEST(UrdfModel, ExportedUrdfKeepsAMovedBaseInAWorldLink) {
  ArmModel dh = load_arm_model(arm_path("iiwa14.yaml"));
  dh.base = Eigen::Translation3d(0.3, -0.2, 0.8) * Eigen::AngleAxisd(2.5, Eigen::Vector3d(1, 2, 3).normalized());
  const UrdfExport out = export_urdf(dh);
  EXPECT_NE(out.urdf.find("<link name=\"world\"/>"), std::string::npos);
  expect_same_fk(dh, parse_urdf_arm_model(out.urdf, parse_urdf_side_file(out.side_file, "side"), "moved.urdf"),
                 case_count(300));
}

// ---- general chains: the converted model against the URDF's own transforms ------------------------

struct RandomJoint {
  Eigen::Vector3d xyz, rpy, axis;
};

Pose urdf_origin(const RandomJoint& j) {
  Pose p = Pose::Identity();
  p.linear() =
      (Eigen::AngleAxisd(j.rpy.z(), Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(j.rpy.y(), Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(j.rpy.x(), Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  p.translation() = j.xyz;
  return p;
}

std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

std::string vec(const Eigen::Vector3d& v) { return num(v.x()) + " " + num(v.y()) + " " + num(v.z()); }

// A URDF of revolute `joints` (link_0 .. link_n, 5 cm cylinders), a fixed flange at `flange` and a tool
// 0.2 m along the last axis.
std::string chain_urdf(const std::vector<RandomJoint>& joints, const RandomJoint& flange, const std::string& tip_xyz) {
  std::string s = "<robot name='chain'>\n";
  const std::size_t n = joints.size();
  for (std::size_t k = 0; k <= n + 1; ++k) {
    s += "<link name='link_" + std::to_string(k) +
         "'><collision><geometry><cylinder radius='0.05' length='0.1'/></geometry></collision></link>\n";
  }
  s += "<link name='tip'><collision><geometry><cylinder radius='0.003' length='0.2'/></geometry></collision></link>\n";
  for (std::size_t k = 0; k < n; ++k) {
    s += "<joint name='j" + std::to_string(k + 1) + "' type='revolute'><origin xyz='" + vec(joints[k].xyz) + "' rpy='" +
         vec(joints[k].rpy) + "'/><parent link='link_" + std::to_string(k) + "'/><child link='link_" +
         std::to_string(k + 1) + "'/><axis xyz='" + vec(joints[k].axis) +
         "'/><limit lower='-3' upper='3' velocity='2' effort='1'/></joint>\n";
  }
  s += "<joint name='flange' type='fixed'><origin xyz='" + vec(flange.xyz) + "' rpy='" + vec(flange.rpy) +
       "'/><parent link='link_" + std::to_string(n) + "'/><child link='link_" + std::to_string(n + 1) + "'/></joint>\n";
  s += "<joint name='tool' type='fixed'><origin xyz='" + tip_xyz + "'/><parent link='link_" + std::to_string(n + 1) +
       "'/><child link='tip'/></joint>\n</robot>\n";
  return s;
}

TEST(UrdfModel, GeneralChainsWithParallelIntersectingAndSkewAxesConvertExactly) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d axes[] = {Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitY(), -Eigen::Vector3d::UnitX()};
  const int chains = case_count(60);
  for (int c = 0; c < chains; ++c) {
    // Mix joint kinds: 0 = parallel to the previous axis, 1 = intersecting it, 2 = anything.
    std::vector<RandomJoint> joints(6);
    for (std::size_t k = 0; k < joints.size(); ++k) {
      RandomJoint& j = joints[k];
      const int kind = static_cast<int>(rng() % 3);
      const Eigen::Vector3d r1(u(rng), u(rng), u(rng)), r2(u(rng), u(rng), u(rng)), r3(u(rng), u(rng), u(rng));
      j.axis = kind == 2 ? Eigen::Vector3d(3.0 * r1) : axes[rng() % 3];
      j.xyz = kind == 1 ? Eigen::Vector3d::Zero().eval() : Eigen::Vector3d(0.3 * r2);
      j.rpy = kind == 0 ? Eigen::Vector3d::Zero().eval() : Eigen::Vector3d(3.0 * r3);
    }
    // The flange sits on the last axis with its z along it, turned about it by 0.4 rad.
    RandomJoint flange;
    const Eigen::Vector3d a = joints.back().axis.normalized();
    const Eigen::Matrix3d r = (Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), a) *
                               Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
    flange.xyz = 0.1 * a;
    const Eigen::Vector3d ypr = r.eulerAngles(2, 1, 0);
    flange.rpy = Eigen::Vector3d(ypr[2], ypr[1], ypr[0]);
    const ArmModel model = parse_urdf_arm_model(chain_urdf(joints, flange, "0 0 0.2"), {}, "chain");
    ASSERT_EQ(model.dof(), 6);
    EXPECT_NEAR(model.tool_length, 0.3, kTol);  // flange 0.1 + tool 0.2 from the last joint's link
    const Kinematics kin(model);
    for (int t = 0; t < 20; ++t) {
      const JointVector q = random_q(model, rng);
      Pose expected = Pose::Identity();
      for (std::size_t k = 0; k < joints.size(); ++k) {
        expected = expected * urdf_origin(joints[k]) *
                   Pose(Eigen::AngleAxisd(q[static_cast<Eigen::Index>(k)], joints[k].axis.normalized()));
      }
      expected = expected * urdf_origin(flange) * Pose(Eigen::Translation3d(0, 0, 0.2));
      const Pose got = tool_pose(kin, q);
      ASSERT_LT((got.translation() - expected.translation()).norm(), kTol) << "chain " << c;
      ASSERT_LT(rotation_angle(got.linear(), expected.linear()), kTol) << "chain " << c;
    }
  }
}

// ---- side file and refusals -----------------------------------------------------------------------

constexpr const char* kTwoJoints = R"(<robot name="two">
  <link name="base"/>
  <link name="upper"><collision><geometry><mesh filename="upper.stl"/></geometry></collision></link>
  <link name="lower"/>
  <link name="tip"/>
  <joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit velocity="1.5" effort="1"/></joint>
  <joint name="elbow" type="revolute"><origin xyz="0 0 0.3" rpy="1.5707963267948966 0 0"/><parent link="upper"/><child link="lower"/>
    <axis xyz="0 0 2"/><limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
  <joint name="tool" type="fixed"><origin xyz="0 0 0.25"/><parent link="lower"/><child link="tip"/></joint>
</robot>)";

constexpr const char* kTwoJointsSide = R"(
base_link: base
tip_link: tip
link_radius: {base: 0.04, upper: 0.03}
joints: {shoulder: {limits: [-2, 2.5]}}
tool: {radius: 0.002, handle: 0.2}
)";

TEST(UrdfModel, SideFileGivesRadiiToolAndContinuousLimitsOfAnUnmodifiedVendorUrdf) {
  const ArmModel m =
      parse_urdf_arm_model(kTwoJoints, parse_urdf_side_file(kTwoJointsSide, "two.trocar.yaml"), "two.urdf");
  ASSERT_EQ(m.dof(), 2);
  EXPECT_EQ(m.name, "two");
  EXPECT_DOUBLE_EQ(m.joints[0].link_radius, 0.04);
  EXPECT_DOUBLE_EQ(m.joints[1].link_radius, 0.03);
  EXPECT_DOUBLE_EQ(m.joints[0].q_min, -2.0);
  EXPECT_DOUBLE_EQ(m.joints[0].q_max, 2.5);
  EXPECT_DOUBLE_EQ(m.joints[0].max_velocity, 1.5);
  EXPECT_DOUBLE_EQ(m.joints[1].max_velocity, 2.0);
  EXPECT_DOUBLE_EQ(m.tool_radius, 0.002);
  EXPECT_DOUBLE_EQ(m.tool_handle, 0.2);
  EXPECT_NEAR(m.tool_length, 0.25, kTol);
}

TEST(UrdfModel, ContinuousJointGetsOneTurnWithoutASideFileLimit) {
  UrdfArmOptions options = parse_urdf_side_file(kTwoJointsSide, "side");
  options.joints.clear();
  const ArmModel m = parse_urdf_arm_model(kTwoJoints, options, "two.urdf");
  EXPECT_DOUBLE_EQ(m.joints[0].q_min, -std::numbers::pi);
  EXPECT_DOUBLE_EQ(m.joints[0].q_max, std::numbers::pi);
}

TEST(UrdfModel, CapsuleRadiusIsReadThoughUrdfdomDropsTheElement) {
  std::string urdf = kTwoJoints;
  urdf.replace(urdf.find("<mesh filename=\"upper.stl\"/>"), 28, "<capsule radius=\"0.033\" length=\"0.2\"/>");
  UrdfArmOptions options = parse_urdf_side_file(kTwoJointsSide, "side");
  options.link_radius.erase("upper");
  EXPECT_DOUBLE_EQ(parse_urdf_arm_model(urdf, options, "two.urdf").joints[1].link_radius, 0.033);
}

// The message of loading `urdf` (kTwoJoints edited) with the side file.
std::string refusal(const std::string& urdf, UrdfArmOptions options = parse_urdf_side_file(kTwoJointsSide, "side")) {
  return thrown_message<ConfigError>([&] { parse_urdf_arm_model(urdf, options, "two.urdf"); });
}

std::string edited(const std::string& from, const std::string& to) {
  std::string urdf = kTwoJoints;
  const auto at = urdf.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return urdf.replace(at, from.size(), to);
}

#define EXPECT_HAS(message, part) EXPECT_NE((message).find(part), std::string::npos) << (message)

TEST(UrdfModel, PrismaticJointIsRefusedNamingTheJoint) {
  const std::string m = refusal(edited(R"(name="elbow" type="revolute")", R"(name="elbow" type="prismatic")"));
  EXPECT_HAS(m, "prismatic joint 'elbow': trocar's arm model has revolute joints only");
}

TEST(UrdfModel, RevoluteJointWithoutLimitIsRefusedNamingTheJoint) {
  const std::string m = refusal(edited(R"(<limit lower="-1" upper="1" velocity="2" effort="1"/>)", ""));
  EXPECT_HAS(m, "joint 'elbow': revolute joint has no <limit>");
}

TEST(UrdfModel, LinkWithTwoParentsIsRefusedNamingBothJoints) {
  const std::string m =
      refusal(edited(R"(<parent link="lower"/><child link="tip"/>)", R"(<parent link="lower"/><child link="upper"/>)"));
  EXPECT_HAS(m, "link 'upper': has two parents: joint 'shoulder' from 'base' and joint 'tool' from 'lower'");
}

TEST(UrdfModel, CycleIsRefusedNamingItsLinks) {
  // base is then a child of tip, and base..tip a loop with no root.
  const std::string m = refusal(edited(
      "</robot>", R"(<joint name="back" type="fixed"><parent link="tip"/><child link="base"/></joint></robot>)"));
  EXPECT_HAS(m, "is in a cycle");
  EXPECT_HAS(m, "tip <- base");
}

TEST(UrdfModel, TipNotBelowTheBaseIsRefused) {
  UrdfArmOptions options = parse_urdf_side_file(kTwoJointsSide, "side");
  options.base_link = "lower";
  options.tip_link = "upper";
  EXPECT_HAS(refusal(kTwoJoints, options), "tip_link: 'upper' is not below base link 'lower'");
}

TEST(UrdfModel, UnknownLinkNameIsRefusedListingTheLinks) {
  UrdfArmOptions options = parse_urdf_side_file(kTwoJointsSide, "side");
  options.tip_link = "flange";
  EXPECT_HAS(refusal(kTwoJoints, options), "tip_link: unknown link 'flange' (links: base, upper, lower, tip)");
}

TEST(UrdfModel, ZeroAxisIsRefusedNamingTheJoint) {
  EXPECT_HAS(refusal(edited(R"(<axis xyz="0 0 2"/>)", R"(<axis xyz="0 0 0"/>)")),
             "joint 'elbow': axis (0, 0, 0) is zero");
}

TEST(UrdfModel, OffAxisToolIsRefusedNamingTheJointAndTheOffset) {
  const std::string m = refusal(edited(R"(<origin xyz="0 0 0.25"/>)", R"(<origin xyz="0.01 0 0.25"/>)"));
  EXPECT_HAS(m, "tip_link 'tip': is 0.01 m off the axis of joint 'elbow' (offset (0.01, ");
}

TEST(UrdfModel, LinkWithoutRadiusIsRefusedNamingTheLinkAndTheJoint) {
  UrdfArmOptions options = parse_urdf_side_file(kTwoJointsSide, "side");
  options.link_radius.erase("upper");
  EXPECT_HAS(refusal(kTwoJoints, options), "link 'upper': carries joint 'elbow' but has no collision cylinder");
}

}  // namespace
}  // namespace trocar
