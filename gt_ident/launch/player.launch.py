"""ros2 launch gt_ident player.launch.py — the player (a bag back onto its topics, driving /clock).

Arguments: ``namespace``, ``params_file``, ``bag``.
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
    "bag": ("", "bag folder or .mcap file to play (required)"),
}


def _node(context):
    arg = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    files = [str(Path(get_package_share_directory("gt_ident")) / "config" / "player.yaml")]
    if arg.get("params_file"):
        files.append(arg["params_file"])
    inline = {"use_sim_time": False, "bag": arg["bag"]}
    return [Node(package="gt_ident", executable="player", name="player", namespace=arg["namespace"],
                 parameters=[*files, inline], output="screen")]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(k, default_value=v, description=d) for k, (v, d) in ARGUMENTS.items()),
        OpaqueFunction(function=_node),
    ])
