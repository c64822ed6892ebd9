<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>twsbr_foxglove</name>
  <version>0.1.0</version>
  <description>Live view of the twsbr graph: Foxglove WebSocket bridge (foxglove-sdk) and the same scene as visualization_msgs/MarkerArray for RViz</description>
  <maintainer email="twsbr@example.com">twsbr maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>twsbr_common</exec_depend>
  <exec_depend>twsbr_core</exec_depend>
  <exec_depend>twsbr_offline</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip only (no rosdep key): foxglove-sdk; see setup.py install_requires. -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
