<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>twsbr_offline</name>
  <version>0.1.0</version>
  <description>Offline applications of twsbr: simulation runs, batch and Monte Carlo engine, metrics, figures, paper check, README tables</description>
  <maintainer email="twsbr@example.com">twsbr maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>twsbr_core</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- Optional: progress bars on a terminal. -->
  <exec_depend>python3-tqdm</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
