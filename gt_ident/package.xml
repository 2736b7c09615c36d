<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gt_ident</name>
  <version>0.1.0</version>
  <description>Online closed-loop Hammerstein and COBRA identification, valve health, recording, replay and segmented subspace identification.</description>
  <maintainer email="gt-maintainers@example.com">gt maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- every key is imported by this package's code or launch files (tests/test_package_deps.py);
       *-pip keys: ros2_ws/rosdep.yaml -->
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>gt_interfaces</exec_depend>
  <exec_depend>gt_ros</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>gt_sim</exec_depend>
  <exec_depend>gt_unit</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-bokeh-pip</exec_depend>
  <exec_depend>python3-control-pip</exec_depend>
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-lz4-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-slycot-pip</exec_depend>
  <exec_depend>python3-tornado</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-zstandard-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
