<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gt_ros</name>
  <version>0.1.0</version>
  <description>The ROS shell every gt node shares: parameter descriptors, signal handling, the node main loop and the quiet console entry point.</description>
  <maintainer email="gt-maintainers@example.com">gt maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- every key is imported by this package's code (tests/test_package_deps.py) -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
