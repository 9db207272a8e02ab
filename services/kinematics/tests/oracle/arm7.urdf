<?xml version="1.0"?>
<!--
  arm7: a 7-DOF test chain for the pinocchio oracle (not a real robot).
  Exercises: rpy origins, tilted and non-normalized axes, a continuous joint, a prismatic
  joint on a tilted axis, fixed joints inside the chain and at the tip, a fixed sensor frame
  off the path, a side branch that is not on the path, negative axes.
-->
<robot name="arm7">
  <link name="world"/>
  <joint name="mount" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0.1 -0.2 0.5" rpy="0.1 -0.2 0.3"/>
  </joint>
  <link name="base_link"/>

  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="10" velocity="2"/>
  </joint>
  <link name="link1"/>

  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.05 0.02 0.15" rpy="0.3 0.2 -0.1"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-2.0" upper="2.0" effort="10" velocity="2"/>
  </joint>
  <link name="link2"/>

  <joint name="j3" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.3 0 0.05" rpy="-0.5 0 0.25"/>
    <axis xyz="1 0 0"/>
  </joint>
  <link name="link3"/>

  <!-- fixed joint inside the chain -->
  <joint name="link3_ext" type="fixed">
    <parent link="link3"/>
    <child link="link3b"/>
    <origin xyz="0.1 0.05 0" rpy="0 0.7 0"/>
  </joint>
  <link name="link3b"/>

  <!-- side branch, not on the path -->
  <joint name="side" type="revolute">
    <parent link="link3b"/>
    <child link="side_link"/>
    <origin xyz="0 0.1 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="side_link"/>

  <joint name="j4" type="prismatic">
    <parent link="link3b"/>
    <child link="link4"/>
    <origin xyz="0.05 0 0.02" rpy="0.2 -0.3 0.1"/>
    <axis xyz="1 1 0"/>
    <limit lower="-0.1" upper="0.3" effort="10" velocity="0.5"/>
  </joint>
  <link name="link4"/>

  <joint name="j5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.25 -0.03 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="2"/>
  </joint>
  <link name="link5"/>

  <!-- sensor frame off the path -->
  <joint name="sensor5_joint" type="fixed">
    <parent link="link5"/>
    <child link="sensor5"/>
    <origin xyz="0.1 0.02 -0.03" rpy="0.4 0.5 0.6"/>
  </joint>
  <link name="sensor5"/>

  <joint name="j6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.2 0 0.01" rpy="0 -1.2 0.3"/>
    <axis xyz="0.3 -0.4 0.5"/>
    <limit lower="-2.2" upper="2.2" effort="10" velocity="2"/>
  </joint>
  <link name="link6"/>

  <joint name="j7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.12 0.01 -0.02" rpy="0.05 0.1 0.15"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="10" velocity="2"/>
  </joint>
  <link name="link7"/>

  <joint name="ee_joint" type="fixed">
    <parent link="link7"/>
    <child link="ee_link"/>
    <origin xyz="0.08 0 0.03" rpy="0 0.3 -0.2"/>
  </joint>
  <link name="ee_link"/>
</robot>
