<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>twsbr_sim</name>
  <version>0.1.0</version>
  <description>Two-wheeled self-balancing robot plant simulator node</description>
  <maintainer email="twsbr@example.com">twsbr maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>twsbr_common</exec_depend>
  <exec_depend>twsbr_core</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
