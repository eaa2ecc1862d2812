<?xml version="1.0"?>
<!--
  A spatial articulated 3R arm. joint1 turns about +z at the base origin;
  joint2 pitches about +y, 0.3 m above joint1 at the top of the column link;
  the upper arm is 0.4 m along its +x; joint3 pitches about +y at its end; the
  forearm is 0.35 m along its +x, with the end-effector link `ee` at its end.
  At theta = 0 the arm points along +x; a positive theta2 pitches it down.
  rr_arm welds `base` to the world. Links are uniform rods of 2 kg/m; each
  joint has limits and a torque actuator. Generated for rr_arm; standard URDF.
-->
<robot name="spatial_3r">
  <material name="base_grey"><color rgba="0.35 0.35 0.35 1"/></material>
  <material name="joint_grey"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="link1_blue"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="link2_orange"><color rgba="0.90 0.50 0.10 1"/></material>
  <material name="link3_purple"><color rgba="0.55 0.30 0.70 1"/></material>
  <material name="ee_red"><color rgba="0.80 0.10 0.10 1"/></material>
  <link name="base">
    <visual>
      <geometry><cylinder radius="0.04" length="0.02"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>
  <link name="column">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="0.6"/>
      <inertia ixx="0.0045" ixy="0" ixz="0" iyy="0.0045" iyz="0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.3"/></geometry>
      <material name="link1_blue"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0"/>
    <parent link="base"/>
    <child link="column"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="30" velocity="5"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="0.01066666666666667" iyz="0" izz="0.01066666666666667"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.4"/></geometry>
      <material name="link2_orange"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <origin xyz="0 0 0.3"/>
    <parent link="column"/>
    <child link="upper_arm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="30" velocity="5"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.175 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="0.007145833333333331" iyz="0" izz="0.007145833333333331"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.022"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.012" length="0.35"/></geometry>
      <material name="link3_purple"/>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <origin xyz="0.4 0 0"/>
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="30" velocity="5"/>
  </joint>
  <!-- The tracked point: the origin of `ee`. -->
  <link name="ee">
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="ee_red"/>
    </visual>
  </link>
  <joint name="ee_joint" type="fixed">
    <origin xyz="0.35 0 0"/>
    <parent link="forearm"/>
    <child link="ee"/>
  </joint>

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
  <transmission name="joint3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="joint3_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
