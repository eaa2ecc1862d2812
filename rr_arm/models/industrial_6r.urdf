<?xml version="1.0"?>
<!--
  An industrial-style 6R arm with a spherical wrist. joint1 turns about +z at the
  base origin; joint2 (shoulder) and joint3 (elbow) pitch about +y, 0.3 m above
  the base and 0.4 m along the upper arm's +x; the forearm is 0.35 m along +x,
  with joint4 rolling about it 0.15 m from the elbow; joint5 pitches about +y
  and joint6 rolls about +x at the wrist; the flange frame `tool0` is 0.1 m past
  joint5. At theta = 0 the arm is stretched along +x; a positive pitch turns +x
  down. rr_arm welds `base` to the world. Links are uniform cylinders; each
  joint has position, velocity and effort limits. Made for rr_arm; standard URDF.
-->
<robot name="industrial_6r">
  <material name="base_grey"><color rgba="0.35 0.35 0.35 1"/></material>
  <material name="joint_grey"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="tool_red"><color rgba="0.80 0.10 0.10 1"/></material>
  <material name="link1"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="link2"><color rgba="0.90 0.50 0.10 1"/></material>
  <material name="link3"><color rgba="0.55 0.30 0.70 1"/></material>
  <material name="link4"><color rgba="0.20 0.65 0.35 1"/></material>
  <material name="link5"><color rgba="0.85 0.75 0.15 1"/></material>
  <material name="link6"><color rgba="0.30 0.70 0.80 1"/></material>
  <material name="link7"><color rgba="0.70 0.25 0.35 1"/></material>
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.02"/>
      <geometry><cylinder radius="0.08" length="0.04"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>
  <link name="column">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="3.75"/>
      <inertia ixx="0.0304688" ixy="0" ixz="0" iyy="0.0304688" iyz="0" izz="0.0046875"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
      <material name="link1"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0"/>
    <parent link="base"/>
    <child link="column"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="2.5"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.0032" ixy="0" ixz="0" iyy="0.0549333" iyz="0" izz="0.0549333"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.056"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.4"/></geometry>
      <material name="link2"/>
    </visual>
    <collision>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.4"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <origin xyz="0 0 0.3"/>
    <parent link="column"/>
    <child link="upper_arm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="150" velocity="2.5"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.075 0 0"/>
      <mass value="1.312"/>
      <inertia ixx="0.000803906" ixy="0" ixz="0" iyy="0.00286289" iyz="0" izz="0.00286289"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.049"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.15"/></geometry>
      <material name="link3"/>
    </visual>
    <collision>
      <origin xyz="0.075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.15"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <origin xyz="0.4 0 0"/>
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="2.8" effort="80" velocity="3.0"/>
  </joint>
  <link name="forearm_roll">
    <inertial>
      <origin xyz="0.1 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.000675" ixy="0" ixz="0" iyy="0.0053375" iyz="0" izz="0.0053375"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.042"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="link4"/>
    </visual>
    <collision>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <origin xyz="0.15 0 0"/>
    <parent link="forearm"/>
    <child link="forearm_roll"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="30" velocity="4.0"/>
  </joint>
  <link name="wrist">
    <inertial>
      <origin xyz="0.04 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00015625" ixy="0" ixz="0" iyy="0.000344792" iyz="0" izz="0.000344792"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="0.08"/></geometry>
      <material name="link5"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="joint5" type="revolute">
    <origin xyz="0.2 0 0"/>
    <parent link="forearm_roll"/>
    <child link="wrist"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.2" upper="2.2" effort="30" velocity="4.0"/>
  </joint>
  <link name="flange">
    <inertial>
      <origin xyz="0.01 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000125" ixy="0" ixz="0" iyy="7.58333e-05" iyz="0" izz="7.58333e-05"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.01 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="0.02"/></geometry>
      <material name="link6"/>
    </visual>
    <collision>
      <origin xyz="0.01 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="0.02"/></geometry>
    </collision>
  </link>
  <joint name="joint6" type="revolute">
    <origin xyz="0.08 0 0"/>
    <parent link="wrist"/>
    <child link="flange"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="20" velocity="5.0"/>
  </joint>
  <link name="tool0">
    <visual>
      <geometry><box size="0.02 0.02 0.02"/></geometry>
      <material name="tool_red"/>
    </visual>
  </link>
  <joint name="tool0_joint" type="fixed">
    <origin xyz="0.02 0 0"/>
    <parent link="flange"/>
    <child link="tool0"/>
  </joint>
</robot>
