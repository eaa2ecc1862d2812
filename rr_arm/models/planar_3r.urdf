<?xml version="1.0"?>
<!--
  A planar 3R arm: three revolute joints about +z, link i along its own +x
  axis, lengths 0.4, 0.35 and 0.25 m, the end-effector link `ee` at the end of
  link3. With a task of x and y it is redundant (3 joints, 2 coordinates).
  rr_arm welds `base` to the world. Links are uniform rods of 2 kg/m; each
  joint has limits and a torque actuator. Generated for rr_arm; standard URDF.
-->
<robot name="planar_3r">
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
  <link name="link1">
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
      <material name="link1_blue"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0"/>
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="30" velocity="5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.175 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="0.007145833333333331" iyz="0" izz="0.007145833333333331"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.023"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.175 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.013" length="0.35"/></geometry>
      <material name="link2_orange"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <origin xyz="0.4 0 0"/>
    <parent link="link1"/>
    <child link="link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="30" velocity="5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.125 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="0.0026041666666666665" iyz="0" izz="0.0026041666666666665"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.020999999999999998"/></geometry>
      <material name="joint_grey"/>
    </visual>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.011" length="0.25"/></geometry>
      <material name="link3_purple"/>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <origin xyz="0.35 0 0"/>
    <parent link="link2"/>
    <child link="link3"/>
    <axis xyz="0 0 1"/>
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
    <origin xyz="0.25 0 0"/>
    <parent link="link3"/>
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
