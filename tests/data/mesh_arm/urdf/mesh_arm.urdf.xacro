<?xml version="1.0"?>
<!--
  mesh_arm.urdf as a xacro file of the kind ROS packages ship: a macro for
  each pitching link, $(find …) for the meshes, and the arm hung from a link
  named `world` (rr_arm's base_frame: world). A test model of rr_arm.
-->
<robot name="mesh_arm_xacro" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="upper_length" value="0.3"/>
  <xacro:macro name="pitch_link" params="name parent mesh x length mass">
    <link name="${name}">
      <inertial><origin xyz="${length / 2} 0 0"/><mass value="${mass}"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
      <visual><geometry><mesh filename="file://$(find mesh_arm_description)/meshes/${mesh}"/></geometry></visual>
    </link>
    <joint name="${name}_joint" type="revolute">
      <origin xyz="${x} 0 ${0.3 if parent == 'column' else 0}"/>
      <parent link="${parent}"/><child link="${name}"/><axis xyz="0 1 0"/>
      <limit lower="-2.0" upper="2.0" effort="30" velocity="5"/>
    </joint>
  </xacro:macro>
  <link name="world"/>
  <link name="column">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.001"/></inertial>
    <visual><geometry><mesh filename="package://mesh_arm_description/meshes/column.dae"/></geometry></visual>
  </link>
  <joint name="column_joint" type="revolute">
    <parent link="world"/><child link="column"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="30" velocity="5"/>
  </joint>
  <xacro:pitch_link name="upper_arm" parent="column" mesh="upper_arm.stl" x="0" length="${upper_length}" mass="1"/>
  <xacro:pitch_link name="forearm" parent="upper_arm" mesh="forearm.stl" x="${upper_length}" length="0.25" mass="0.8"/>
  <link name="tool0"/>
  <joint name="tool0_joint" type="fixed">
    <origin xyz="0.25 0 0"/>
    <parent link="forearm"/><child link="tool0"/>
  </joint>
</robot>
