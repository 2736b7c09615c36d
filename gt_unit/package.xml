<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gt_unit</name>
  <version>0.1.0</version>
  <description>One unit as gt knows it: its profile (signals, units, K(q), valve map, identification defaults), the signal units, and how a live node reads the unit's topics. No ROS, no algorithm.</description>
  <maintainer email="gt-maintainers@example.com">gt maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- every key is imported by this package's code (tests/test_package_deps.py) -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
