<?xml version="1.0"?>
<!--
  The 2R planar arm of the TVLQR report: two revolute joints about z, links
  along their own x axes in the world x-y plane, and the end-effector link `ee`
  at the tip of link2. rr_arm welds `base` to the world in code, so the plant
  has exactly two positions (theta1, theta2) and the file is standard URDF.

  The nominal link lengths are 0.5 m each. rr_arm.arm.arm_urdf() rewrites the
  marked lengths (joint2's origin, the `ee` joint, each link's visual and
  inertial) for other lengths, so this file stays the one description of the
  arm. Inertias: 1 kg per link, a uniform rod of the link's length about its
  centre (m L^2 / 12 about the y and z axes, ~0 about the rod's own axis),
  centre of mass at mid-link: realistic enough for a light arm, and what the
  dynamic variant (rr_arm.dynamic_arm) simulates.

  Joint limits: joint1 may turn a full turn either way (the analytic inverse
  kinematics puts the shoulder angle in (-2 pi, pi]); joint2 within (-pi, pi).
  The efforts (N m) are well above what the report's motions need.
-->
<robot name="rr_arm">
  <material name="base_grey"><color rgba="0.35 0.35 0.35 1"/></material>
  <material name="link1_blue"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="link2_orange"><color rgba="0.90 0.50 0.10 1"/></material>
  <material name="ee_red"><color rgba="0.80 0.10 0.10 1"/></material>

  <link name="base">
    <visual>
      <geometry><cylinder radius="0.04" length="0.02"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0208333" iyz="0" izz="0.0208333"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.5"/></geometry>
      <material name="link1_blue"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0208333" iyz="0" izz="0.0208333"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="base_grey"/>
    </visual>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.012" length="0.5"/></geometry>
      <material name="link2_orange"/>
    </visual>
    <visual>
      <origin xyz="0.5 0 0"/>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="ee_red"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <origin xyz="0.5 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="50" velocity="10"/>
  </joint>

  <!-- The tracked point: the origin of `ee`, at the tip of link2. -->
  <link name="ee"/>
  <joint name="ee_joint" type="fixed">
    <origin xyz="0.5 0 0"/>
    <parent link="link2"/>
    <child link="ee"/>
  </joint>

  <!-- A torque actuator per joint, for the dynamic arm's inverse-dynamics
       controller; the kinematic arm does not use them. -->
  <transmission name="joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint1_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint2_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
