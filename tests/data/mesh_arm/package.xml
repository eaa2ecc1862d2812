<?xml version="1.0"?>
<package format="2">
  <name>mesh_arm_description</name>
  <version>0.1.0</version>
  <description>A test arm for rr_arm whose geometry is STL and DAE meshes named by package:// URIs.</description>
  <maintainer email="rr_arm@example.org">rr_arm</maintainer>
  <license>BSD-3-Clause</license>
</package>
