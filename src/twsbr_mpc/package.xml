<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>twsbr_mpc</name>
  <version>0.1.0</version>
  <description>Constrained linear MPC baseline of twsbr: condensed MPC on the upright linearization with the wheel torque limits as box constraints, solved by ProxQP (proxsuite, a pip dependency in setup.py)</description>
  <maintainer email="twsbr@example.com">twsbr maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>twsbr_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
