"""ros2 launch gt_ident ident.launch.py — the online identification node.

Arguments: ``namespace``, ``use_sim_time``, ``unit_profile``, ``params_file``.
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "namespace": ("/gt", "namespace of the node and its topics"),
    "use_sim_time": ("true", "follow /clock (the simulator's or the player's)"),
    "unit_profile": ("", "unit profile file (empty: the node's default)"),
    "params_file": ("", "extra parameter file, applied after the package defaults"),
}


def _node(context):
    arg = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    files = [str(Path(get_package_share_directory("gt_ident")) / "config" / "ident.yaml")]
    if arg.get("params_file"):
        files.append(arg["params_file"])
    inline = {"use_sim_time": arg["use_sim_time"].strip().lower() in ("true", "1", "yes"), **({"unit_profile": arg["unit_profile"]} if arg["unit_profile"] else {})}
    return [Node(package="gt_ident", executable="ident_node", name="ident", namespace=arg["namespace"],
                 parameters=[*files, inline], output="screen")]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(k, default_value=v, description=d) for k, (v, d) in ARGUMENTS.items()),
        OpaqueFunction(function=_node),
    ])
