<?xml version="1.0"?>
<package format="2">
  <name>rr_arm</name>
  <version>0.1.0</version>
  <description>The 2R planar arm of the rr_arm TVLQR tracking example.</description>
  <maintainer email="rr_arm@example.invalid">rr_arm developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
