<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gt_plant</name>
  <version>0.1.0</version>
  <description>A real unit's control system over OPC UA: the bridge node (signals in, a secured, bounded and watchdogged command path out, verdicts and alarms exported), application-instance certificates and trust lists.</description>
  <maintainer email="gt-maintainers@example.com">gt maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- every key is imported by this package's code or launch files (tests/test_package_deps.py);
       *-pip keys: ros2_ws/rosdep.yaml -->
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>gt_interfaces</exec_depend>
  <exec_depend>gt_ros</exec_depend>
  <exec_depend>gt_unit</exec_depend>
  <exec_depend>python3-asyncua-pip</exec_depend>
  <exec_depend>python3-cryptography-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
