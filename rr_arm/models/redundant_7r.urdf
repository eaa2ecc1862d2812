<?xml version="1.0"?>
<!--
  A redundant 7R arm in the shoulder-elbow-wrist layout of collaborative arms.
  Its axes alternate +z (joint1, 3, 5, 7: turns about the links) and +y
  (joint2, 4, 6: pitches); the shoulder joint2 is 0.34 m above the base, the
  elbow joint4 0.4 m above it, the wrist joint6 0.4 m above that, and the
  flange frame `tool0` 0.126 m past the wrist. At theta = 0 the arm stands
  straight up along +z; a positive pitch leans it toward +x. rr_arm welds
  `base` to the world. Links are uniform cylinders; each joint has position,
  velocity and effort limits. Made for rr_arm; standard URDF.
-->
<robot name="redundant_7r">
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
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.17"/>
      <mass value="5.1"/>
      <inertia ixx="0.05372" ixy="0" ixz="0" iyy="0.05372" iyz="0" izz="0.00918"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.084"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.17" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.34"/></geometry>
      <material name="link1"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.17" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.34"/></geometry>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0"/>
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="176" velocity="1.7"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.1"/>
      <mass value="2.5"/>
      <inertia ixx="0.00989583" ixy="0" ixz="0" iyy="0.00989583" iyz="0" izz="0.003125"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
      <material name="link2"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <origin xyz="0 0 0.34"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="176" velocity="1.7"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.1"/>
      <mass value="2.5"/>
      <inertia ixx="0.00989583" ixy="0" ixz="0" iyy="0.00989583" iyz="0" izz="0.003125"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
      <material name="link3"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <origin xyz="0 0 0.2"/>
    <parent link="link2"/>
    <child link="link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="110" velocity="1.7"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.1"/>
      <mass value="2.25"/>
      <inertia ixx="0.00863906" ixy="0" ixz="0" iyy="0.00863906" iyz="0" izz="0.00227812"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.063"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.2"/></geometry>
      <material name="link4"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint4" type="revolute">
    <origin xyz="0 0 0.2"/>
    <parent link="link3"/>
    <child link="link4"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="110" velocity="2.2"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.1"/>
      <mass value="2"/>
      <inertia ixx="0.00746667" ixy="0" ixz="0" iyy="0.00746667" iyz="0" izz="0.0016"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.056"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.2"/></geometry>
      <material name="link5"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="joint5" type="revolute">
    <origin xyz="0 0 0.2"/>
    <parent link="link4"/>
    <child link="link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="110" velocity="2.4"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="0.875"/>
      <inertia ixx="0.000997135" ixy="0" ixz="0" iyy="0.000997135" iyz="0" izz="0.000535938"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.049"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.1"/></geometry>
      <material name="link6"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint6" type="revolute">
    <origin xyz="0 0 0.2"/>
    <parent link="link5"/>
    <child link="link6"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="40" velocity="3.1"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.01"/>
      <mass value="0.4"/>
      <inertia ixx="0.000103333" ixy="0" ixz="0" iyy="0.000103333" iyz="0" izz="0.00018"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.042"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
      <material name="link7"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
    </collision>
  </link>
  <joint name="joint7" type="revolute">
    <origin xyz="0 0 0.1"/>
    <parent link="link6"/>
    <child link="link7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="40" velocity="3.1"/>
  </joint>
  <link name="tool0">
    <visual>
      <geometry><box size="0.02 0.02 0.02"/></geometry>
      <material name="tool_red"/>
    </visual>
  </link>
  <joint name="tool0_joint" type="fixed">
    <origin xyz="0 0 0.026"/>
    <parent link="link7"/>
    <child link="tool0"/>
  </joint>
</robot>
