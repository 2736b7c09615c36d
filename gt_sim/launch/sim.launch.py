"""ros2 launch gt_sim sim.launch.py — the simulator alone (it owns /clock: use_sim_time is always false).

Arguments: ``namespace``, ``params_file``.
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "namespace": ("/gt", "namespace of the node and its topics"),
    "params_file": ("", "extra parameter file, applied after the package defaults"),
}


def _node(context):
    arg = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    files = [str(Path(get_package_share_directory("gt_sim")) / "config" / "sim.yaml")]
    if arg.get("params_file"):
        files.append(arg["params_file"])
    inline = {"use_sim_time": False}
    return [Node(package="gt_sim", executable="sim_node", name="sim", namespace=arg["namespace"],
                 parameters=[*files, inline], output="screen")]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(k, default_value=v, description=d) for k, (v, d) in ARGUMENTS.items()),
        OpaqueFunction(function=_node),
    ])
