# The rosdep keys gt's package.xml files take from the ROS rosdistro index (everything else is defined in
# ros2_ws/rosdep.yaml or is a package of this workspace). tests/test_package_deps.py checks every key of
# every package.xml against this list and rosdep.yaml.
# Checked 2026-12-23 against ros/rosdistro at commit 8468e88ccd52 (2026-08-22): ROS packages are released in
# jazzy/distribution.yaml; system keys are in rosdep/python.yaml, each with the platforms of Jazzy's
# release_platforms (ubuntu noble, debian bookworm, rhel 9) it resolves on there.
checked: 2026-12-23
rosdistro_commit: 8468e88ccd52
release_platforms: {ubuntu: [noble], debian: [bookworm], rhel: ["9"]}
ros_packages: [ament_cmake, ament_index_python, builtin_interfaces, diagnostic_msgs, launch, launch_ros,
               rcl_interfaces, rclpy, rosgraph_msgs, rosidl_default_generators, rosidl_default_runtime,
               std_msgs, std_srvs]
system_keys:
  python3-matplotlib: [ubuntu, debian, rhel]
  python3-numpy: [ubuntu, debian, rhel]
  python3-pytest: [ubuntu, debian, rhel]
  python3-scipy: [ubuntu, debian, rhel]
  python3-tornado: [ubuntu, debian, rhel]
  python3-tqdm: [ubuntu, debian, rhel]
  python3-yaml: [ubuntu, debian, rhel]
# Not in rosdistro (so defined in rosdep.yaml as *-pip): python3-zstandard, python3-lz4, python3-dask,
# python3-distributed, python3-asyncua, and python3-control, -slycot, -mcap, -rosbags, -pyarrow, -bokeh;
# python3-cryptography is, but too old on bookworm for asyncua (>= 45), so it is python3-cryptography-pip.
