<?xml version="1.0"?>
<!-- The paper's two-link robot (Appendix I, Table II) as a rigid-body URDF, for the urdf model's
     cross-check against two_link.py.  Table II is a lumped set: b3 != b5 needs a rotor inertia
     (armature) of b5 - b3 = 99 kg m^2 on joint2, which URDF cannot express (give it as the
     controller's `armature` parameter: [0.0, 99]); b4 = m2 l1 lc2 with g2 = m2 lc2 g puts joint2
     at l1 = 0.3 m (the paper's d1 = 0.6 m is its length for FK and the payload, eq. 71-72).
     Chosen freely (Table II fixes only the products): m2 = 10 kg, lc2 = 1 m, lc1 = 0.3 m.
     The robot moves in the world x-z plane; q is measured from +x towards +z (gravity -z),
     so the paper's y is the world z and the joint axes are -y. -->
<robot name="paper_two_link">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="10000" velocity="3.14159"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="94.99490316004076"/>
      <inertia ixx="109.05045871559633" ixy="0" ixz="0" iyy="109.05045871559633" iyz="0" izz="109.05045871559633"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.30000000000000004 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="10000" velocity="3.14159"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.9999999999999998 0 0" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="3.0000000000000036" ixy="0" ixz="0" iyy="3.0000000000000036" iyz="0" izz="3.0000000000000036"/>
    </inertial>
  </link>
</robot>
