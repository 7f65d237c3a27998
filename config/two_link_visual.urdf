<?xml version="1.0"?>
<!-- The paper's two-link robot (Table II) to look at, for the live view's 3D panel: link 1 a
     cylinder of d1 = 0.6 m, link 2 one of d2 = 0.4 m, the payload a sphere at B, the end of link 2
     (models/two_link_equations.py).  No inertias: the dynamic URDF is two_link_table2.urdf.  As
     there, the robot moves in the world x-z plane, q measured from +x towards +z (gravity -z), the
     joint axes -y. -->
<robot name="paper_two_link_visual">
  <material name="link"><color rgba="0.25 0.45 0.8 1"/></material>
  <material name="joint"><color rgba="0.2 0.2 0.2 1"/></material>
  <material name="payload"><color rgba="0.9 0.45 0.1 1"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="joint"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="10000" velocity="3.14159"/>
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.6"/></geometry>
      <material name="link"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="10000" velocity="3.14159"/>
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.1"/></geometry>
      <material name="joint"/>
    </visual>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="0.4"/></geometry>
      <material name="link"/>
    </visual>
  </link>
  <joint name="payload_joint" type="fixed">
    <parent link="link2"/>
    <child link="payload"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
  <link name="payload">
    <visual>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="payload"/>
    </visual>
  </link>
</robot>
