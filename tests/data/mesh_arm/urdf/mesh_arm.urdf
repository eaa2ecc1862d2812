<?xml version="1.0"?>
<!--
  A spatial 3R arm whose visual and collision geometry are meshes of another
  package (STL, binary and ASCII, and DAE), as models from ROS packages come:
  joint1 turns about +z; joint2 and joint3 pitch about +y, 0.3 m up and
  0.3 m along the upper arm; the forearm is 0.25 m long, with `tool0` at its
  end. A test model of rr_arm.
-->
<robot name="mesh_arm">
  <link name="base"/>
  <link name="column">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.001"/></inertial>
    <visual><geometry><mesh filename="package://mesh_arm_description/meshes/column.dae"/></geometry></visual>
    <collision><geometry><mesh filename="package://mesh_arm_description/meshes/column.dae"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/><child link="column"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="30" velocity="5"/>
  </joint>
  <link name="upper_arm">
    <inertial><origin xyz="0.15 0 0"/><mass value="1"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/></inertial>
    <visual><geometry><mesh filename="package://mesh_arm_description/meshes/upper_arm.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://mesh_arm_description/meshes/upper_arm.stl"/></geometry></collision>
  </link>
  <joint name="joint2" type="revolute">
    <origin xyz="0 0 0.3"/>
    <parent link="column"/><child link="upper_arm"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="30" velocity="5"/>
  </joint>
  <link name="forearm">
    <inertial><origin xyz="0.125 0 0"/><mass value="0.8"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
    <visual><geometry><mesh filename="../meshes/forearm.stl"/></geometry></visual>
    <collision><geometry><mesh filename="../meshes/forearm.stl"/></geometry></collision>
  </link>
  <joint name="joint3" type="revolute">
    <origin xyz="0.3 0 0"/>
    <parent link="upper_arm"/><child link="forearm"/><axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="30" velocity="5"/>
  </joint>
  <link name="tool0"/>
  <joint name="tool0_joint" type="fixed">
    <origin xyz="0.25 0 0"/>
    <parent link="forearm"/><child link="tool0"/>
  </joint>
</robot>
