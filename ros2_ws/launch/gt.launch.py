"""ros2 launch gt_sim gt.launch.py [graph:=gt.graph.yaml] — the gt graph on a regular ROS 2 install.

Reads the same graph description as the project's own launcher (ros2_ws/tools/launcher.py), so both
start exactly the same nodes with the same parameter files.
"""
from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    share = Path(get_package_share_directory("gt_sim"))
    graph_file = Path(LaunchConfiguration("graph").perform(context))
    if not graph_file.is_absolute():
        graph_file = share / "launch" / graph_file
    graph = yaml.safe_load(graph_file.read_text())
    ns = graph.get("namespace", "/gt")
    sim_time = bool(graph.get("use_sim_time", True))
    actions = []
    for n in graph["nodes"]:
        params = [str(share / "config" / p) for p in n.get("params") or ()]
        params.append({"use_sim_time": sim_time, **(n.get("parameters") or {})})
        actions.append(
            Node(
                package=n["package"],
                executable=n["executable"],
                name=n["name"],
                namespace=ns,
                parameters=params,
                arguments=[str(a) for a in n.get("args") or ()],
                output="screen",
            )
        )
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("graph", default_value="gt.graph.yaml", description="graph description file"),
        OpaqueFunction(function=_nodes),
    ])
