<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vbs_bringup</name>
  <version>0.1.0</version>
  <description>Launcher, parameter profiles, missions, MCAP recorder, replay and analysis of the VBS graph; the in-process closed loop (sim + driver + control).</description>
  <maintainer email="vbs@example.org">VBS developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>vbs_interfaces</exec_depend>
  <exec_depend>vbs_uno</exec_depend>
  <exec_depend>vbs_sim</exec_depend>
  <exec_depend>vbs_drivers</exec_depend>
  <exec_depend>vbs_control</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
