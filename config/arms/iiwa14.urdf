<?xml version="1.0"?>
<!-- KUKA LBR iiwa 14 R820 for trocar, written from KUKA's published dimensions: shoulder 0.36 m above
     the base, elbow 0.42 m and wrist 0.40 m further, flange 0.126 m beyond the wrist (the joints sit
     inside those spans: 0.1575 + 0.2025, 0.2045 + 0.2155, 0.1845 + 0.2155 m; joint 7 at the flange). Every
     link frame is parallel to the base at q = 0; the axes alternate z, y, z, -y, z, y, z as in
     config/arms/iiwa14.yaml. Limits and speeds from the LBR iiwa specification (rad, rad/s).
     The tool: a 30 cm, 5 mm instrument on the flange (iiwa_tool_tip). -->
<robot name="iiwa14">
  <link name="iiwa_link0">
    <collision>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1575"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link1">
    <collision>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2025"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link2">
    <collision>
      <origin xyz="0 0 0.10225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2045"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link3">
    <collision>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2155"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link4">
    <collision>
      <origin xyz="0 0 0.09225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1845"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link5">
    <collision>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2155"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link6">
    <collision>
      <origin xyz="0 0 0.063" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.126"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link7">
  </link>
  <link name="iiwa_tool_tip">
    <collision>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0025" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint1" type="revolute">
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <parent link="iiwa_link0"/>
    <child link="iiwa_link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.4835298641951802" effort="320"/>
  </joint>
  <joint name="iiwa_joint2" type="revolute">
    <origin xyz="0 0 0.2025" rpy="0 0 0"/>
    <parent link="iiwa_link1"/>
    <child link="iiwa_link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.4835298641951802" effort="320"/>
  </joint>
  <joint name="iiwa_joint3" type="revolute">
    <origin xyz="0 0 0.2045" rpy="0 0 0"/>
    <parent link="iiwa_link2"/>
    <child link="iiwa_link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.7453292519943295" effort="176"/>
  </joint>
  <joint name="iiwa_joint4" type="revolute">
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <parent link="iiwa_link3"/>
    <child link="iiwa_link4"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.3089969389957472" effort="176"/>
  </joint>
  <joint name="iiwa_joint5" type="revolute">
    <origin xyz="0 0 0.1845" rpy="0 0 0"/>
    <parent link="iiwa_link4"/>
    <child link="iiwa_link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.2689280275926285" effort="110"/>
  </joint>
  <joint name="iiwa_joint6" type="revolute">
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <parent link="iiwa_link5"/>
    <child link="iiwa_link6"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="2.3561944901923448" effort="40"/>
  </joint>
  <joint name="iiwa_joint7" type="revolute">
    <origin xyz="0 0 0.126" rpy="0 0 0"/>
    <parent link="iiwa_link6"/>
    <child link="iiwa_link7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261909900767" upper="3.0543261909900767" velocity="2.3561944901923448" effort="40"/>
  </joint>
  <joint name="iiwa_tool" type="fixed">
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <parent link="iiwa_link7"/>
    <child link="iiwa_tool_tip"/>
  </joint>
</robot>
