<?xml version="1.0"?>
<!-- Franka Emika Panda for trocar, written from Franka's published kinematics (joint origins of the
     modified-DH frames: d1 0.333, d3 0.316, a4 0.0825, a5 -0.0825, d5 0.384, a7 0.088, flange 0.107 m).
     Limits and speeds from Franka's robot specification, as config/arms/panda.yaml. Collision
     cylinders: trocar's link radii (a link's cylinder is the capsule radius of the joint it carries).
     The tool: a 25 cm, 5 mm instrument on the flange (panda_tool_tip). -->
<robot name="panda">
  <link name="panda_link0">
    <collision>
      <origin xyz="0 0 0.1665" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.333"/></geometry>
    </collision>
  </link>
  <link name="panda_link1">
    <collision><geometry><sphere radius="0.06"/></geometry></collision>
  </link>
  <link name="panda_link2">
    <collision>
      <origin xyz="0 -0.158 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.06" length="0.316"/></geometry>
    </collision>
  </link>
  <link name="panda_link3">
    <collision>
      <origin xyz="0.04125 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.055" length="0.0825"/></geometry>
    </collision>
  </link>
  <link name="panda_link4">
    <collision>
      <origin xyz="-0.04125 0.192 0" rpy="-1.359169518 -1.570796327 0"/>
      <geometry><cylinder radius="0.055" length="0.3927623327"/></geometry>
    </collision>
  </link>
  <link name="panda_link5">
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <link name="panda_link6">
    <collision>
      <origin xyz="0.044 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.045" length="0.088"/></geometry>
    </collision>
  </link>
  <link name="panda_link7">
  </link>
  <link name="panda_link8">
  </link>
  <link name="panda_tool_tip">
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0025" length="0.25"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
  </joint>
  <joint name="panda_tool" type="fixed">
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
    <parent link="panda_link8"/>
    <child link="panda_tool_tip"/>
  </joint>
</robot>
