<?xml version="1.0"?>
<package format="2">
  <name>vertinav_bebop</name>
  <version>0.1.0</version>
  <description>Fly a vertinav D3QN policy on a Parrot Bebop 2 through bebop_autonomy (see docs/deploy.md).</description>
  <maintainer email="vertinav@example.com">vertinav</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>bebop_driver</exec_depend>
</package>
