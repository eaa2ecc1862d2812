<?xml version="1.0"?>
<package format="2">
  <name>rr_arm</name>
  <version>0.1.0</version>
  <description>The arms of the rr_arm TVLQR tracking package: the report's 2R, a planar 3R and a spatial 3R.</description>
  <maintainer email="rr_arm@example.invalid">rr_arm developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
