<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gt_bringup</name>
  <version>0.1.0</version>
  <description>The whole gt graph: simulator, online identification, outer loop, optional recorder (launch and graph file).</description>
  <maintainer email="gt-maintainers@example.com">gt maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- every key is imported by this package's code or launch files, or started by its graph file (tests/test_package_deps.py);
       *-pip keys: ros2_ws/rosdep.yaml -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>gt_control</exec_depend>
  <exec_depend>gt_ident</exec_depend>
  <exec_depend>gt_plant</exec_depend>
  <exec_depend>gt_sim</exec_depend>
  <exec_depend>gt_unit</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
