# rosdep keys of gt's Python dependencies that the ROS rosdistro index does not define (the keys gt takes
# from rosdistro are listed, dated, in ros2_ws/rosdistro_keys.yaml; tests/test_package_deps.py checks every
# key of every package.xml against the two). All are pip-installed, at the versions of requirements.lock,
# on each platform Jazzy is released for (Ubuntu noble, Debian bookworm, RHEL 9).
# Use: echo "yaml file://$PWD/ros2_ws/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-gt.list
#      rosdep update && rosdep install --from-paths ros2_ws/src --ignore-src -y
python3-control-pip:
  debian: {pip: {packages: [control]}}
  ubuntu: {pip: {packages: [control]}}
  rhel: {pip: {packages: [control]}}
python3-slycot-pip:
  debian: {pip: {packages: [slycot]}}
  ubuntu: {pip: {packages: [slycot]}}
  rhel: {pip: {packages: [slycot]}}
python3-mcap-pip:
  debian: {pip: {packages: [mcap]}}
  ubuntu: {pip: {packages: [mcap]}}
  rhel: {pip: {packages: [mcap]}}
python3-rosbags-pip:
  debian: {pip: {packages: [rosbags]}}
  ubuntu: {pip: {packages: [rosbags]}}
  rhel: {pip: {packages: [rosbags]}}
python3-pyarrow-pip:
  debian: {pip: {packages: [pyarrow]}}
  ubuntu: {pip: {packages: [pyarrow]}}
  rhel: {pip: {packages: [pyarrow]}}
python3-bokeh-pip:
  debian: {pip: {packages: [bokeh]}}
  ubuntu: {pip: {packages: [bokeh]}}
  rhel: {pip: {packages: [bokeh]}}
python3-dask-pip:
  debian: {pip: {packages: [dask]}}
  ubuntu: {pip: {packages: [dask]}}
  rhel: {pip: {packages: [dask]}}
python3-distributed-pip:
  debian: {pip: {packages: [distributed]}}
  ubuntu: {pip: {packages: [distributed]}}
  rhel: {pip: {packages: [distributed]}}
python3-lz4-pip:
  debian: {pip: {packages: [lz4]}}
  ubuntu: {pip: {packages: [lz4]}}
  rhel: {pip: {packages: [lz4]}}
python3-zstandard-pip:
  debian: {pip: {packages: [zstandard]}}
  ubuntu: {pip: {packages: [zstandard]}}
  rhel: {pip: {packages: [zstandard]}}
python3-asyncua-pip:
  debian: {pip: {packages: [asyncua]}}
  ubuntu: {pip: {packages: [asyncua]}}
  rhel: {pip: {packages: [asyncua]}}
python3-cryptography-pip:
  debian: {pip: {packages: [cryptography]}}
  ubuntu: {pip: {packages: [cryptography]}}
  rhel: {pip: {packages: [cryptography]}}
