<?xml version="1.0"?>
<!-- Makes this folder a ROS package named aeroinspect, so that roslaunch finds the node
     (aeroinspect_node) and $(find aeroinspect) the launch and RViz files. Point
     ROS_PACKAGE_PATH at it: export ROS_PACKAGE_PATH=$(aeroinspect-ros-path):$ROS_PACKAGE_PATH
     (see the README). The node itself is the pip-installed aeroinspect. -->
<package format="2">
  <name>aeroinspect</name>
  <version>0.1.0</version>
  <description>Visual odometry, low-light enhancement and corrosion detection for drones
    inspecting dark confined assets; publishes the pose MAVROS forwards to the autopilot.</description>
  <maintainer email="maintainers@aeroinspect.invalid">aeroinspect maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>rospy</exec_depend>
  <exec_depend>message_filters</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
</package>
