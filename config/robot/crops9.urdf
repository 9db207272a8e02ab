<?xml version="1.0"?>
<!--
  crops9: a stand-in for the 9-DOF CROPS agricultural manipulator (Schuetz et al.).
  The real CROPS parameters are not published; this model is of the same kind:
  one vertical prismatic lift (joint1) followed by eight revolute joints (joint2..joint9),
  reach ~1.3 m from the shoulder, the tactile module on link 4 (frame tactile_link4 at the
  centre of link 4 = the paper's contact point r_p). See README.md beside this file.
  Link frames: at q = 0 the arm points along +x of base_link, z is up.
-->
<robot name="crops9">
  <material name="rail"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="arm"><color rgba="0.9 0.5 0.1 1"/></material>
  <material name="cover"><color rgba="0.1 0.4 0.9 1"/></material>

  <!-- Base: platform and the vertical rail of the lift. -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.8" rpy="0 0 0"/>
      <geometry><box size="0.16 0.16 1.6"/></geometry>
      <material name="rail"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.8" rpy="0 0 0"/>
      <geometry><box size="0.16 0.16 1.6"/></geometry>
    </collision>
  </link>

  <!-- joint1: prismatic lift along base z. -->
  <joint name="joint1" type="prismatic">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.0" effort="800" velocity="0.5"/>
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.24 0.2 0.16"/></geometry>
      <material name="rail"/>
    </visual>
    <collision>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.24 0.2 0.16"/></geometry>
    </collision>
  </link>

  <!-- joint2: shoulder yaw about the vertical. -->
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.15 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="150" velocity="1.5"/>
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.15"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.15"/></geometry>
    </collision>
  </link>

  <!-- joint3: shoulder pitch. -->
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9" upper="1.9" effort="150" velocity="1.5"/>
  </joint>
  <link name="link3">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry><box size="0.30 0.09 0.09"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry><box size="0.30 0.09 0.09"/></geometry>
    </collision>
  </link>

  <!-- joint4: elbow pitch. Link 4 carries the tactile module. -->
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="2.4" effort="100" velocity="1.5"/>
  </joint>
  <link name="link4">
    <visual>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <geometry><box size="0.35 0.12 0.12"/></geometry>
      <material name="cover"/>
    </visual>
    <collision>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <geometry><box size="0.35 0.12 0.12"/></geometry>
    </collision>
  </link>

  <!-- tactile_link4: centre of link 4, the contact point r_p (axes = link4 axes). -->
  <joint name="tactile_joint4" type="fixed">
    <parent link="link4"/>
    <child link="tactile_link4"/>
    <origin xyz="0.175 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tactile_link4"/>

  <!-- joint5: roll about link 4's axis. -->
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.9" upper="2.9" effort="60" velocity="2.0"/>
  </joint>
  <link name="link5">
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.10"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.10"/></geometry>
    </collision>
  </link>

  <!-- joint6: pitch. -->
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="2.2" effort="60" velocity="2.0"/>
  </joint>
  <link name="link6">
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.08 0.08"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.08 0.08"/></geometry>
    </collision>
  </link>

  <!-- tactile_link6: centre of link 6, the frame of a second tactile module (the two-contact
       scene of config/experiments/elastic_band/two_contacts/; axes = link6 axes). -->
  <joint name="tactile_joint6" type="fixed">
    <parent link="link6"/>
    <child link="tactile_link6"/>
    <origin xyz="0.125 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tactile_link6"/>

  <!-- joint7: roll. -->
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.9" upper="2.9" effort="30" velocity="2.0"/>
  </joint>
  <link name="link7">
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.10"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.10"/></geometry>
    </collision>
  </link>

  <!-- joint8: wrist pitch. -->
  <joint name="joint8" type="revolute">
    <parent link="link7"/>
    <child link="link8"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="2.2" effort="30" velocity="2.0"/>
  </joint>
  <link name="link8">
    <visual>
      <origin xyz="0.075 0 0" rpy="0 0 0"/>
      <geometry><box size="0.15 0.07 0.07"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.075 0 0" rpy="0 0 0"/>
      <geometry><box size="0.15 0.07 0.07"/></geometry>
    </collision>
  </link>

  <!-- joint9: wrist yaw. -->
  <joint name="joint9" type="revolute">
    <parent link="link8"/>
    <child link="link9"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="20" velocity="2.0"/>
  </joint>
  <link name="link9">
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.10"/></geometry>
      <material name="arm"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.10"/></geometry>
    </collision>
  </link>

  <!-- tool0: end-effector point (task-space position w of eq. (8)). -->
  <joint name="tool_joint" type="fixed">
    <parent link="link9"/>
    <child link="tool0"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
