<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vbs_uno</name>
  <version>0.1.0</version>
  <description>The Arduino Uno unit of the VBS: its firmware, the contract of that firmware (board facts, line protocol, frames, codec, C header) and the simavr harness that runs it. Standard library only.</description>
  <maintainer email="vbs@example.org">VBS developers</maintainer>
  <license>Apache-2.0</license>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
