# rosdep keys of gt's Python dependencies that neither Debian nor the ROS rosdistro index package.
# Use: echo "yaml file://$PWD/ros2_ws/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-gt.list
#      rosdep update && rosdep install --from-paths ros2_ws/src --ignore-src -y
# (versions: ros2_ws/requirements.lock)
python3-control-pip:
  debian: {pip: {packages: [control]}}
  ubuntu: {pip: {packages: [control]}}
python3-slycot-pip:
  debian: {pip: {packages: [slycot]}}
  ubuntu: {pip: {packages: [slycot]}}
python3-mcap-pip:
  debian: {pip: {packages: [mcap]}}
  ubuntu: {pip: {packages: [mcap]}}
python3-rosbags-pip:
  debian: {pip: {packages: [rosbags]}}
  ubuntu: {pip: {packages: [rosbags]}}
python3-pyarrow-pip:
  debian: {pip: {packages: [pyarrow]}}
  ubuntu: {pip: {packages: [pyarrow]}}
python3-bokeh-pip:
  debian: {pip: {packages: [bokeh]}}
  ubuntu: {pip: {packages: [bokeh]}}
