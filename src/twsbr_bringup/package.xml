<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>twsbr_bringup</name>
  <version>0.1.0</version>
  <description>Launcher (twsbr-launch) and reset CLI (twsbr-reset) of the twsbr graph</description>
  <maintainer email="twsbr@example.com">twsbr maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>twsbr_common</exec_depend>
  <exec_depend>twsbr_controller</exec_depend>
  <exec_depend>twsbr_core</exec_depend>
  <exec_depend>twsbr_mujoco</exec_depend>
  <exec_depend>twsbr_observer</exec_depend>
  <exec_depend>twsbr_offline</exec_depend>
  <exec_depend>twsbr_reference</exec_depend>
  <exec_depend>twsbr_ros2_control</exec_depend>
  <exec_depend>twsbr_sim</exec_depend>
  <exec_depend>twsbr_tools</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
