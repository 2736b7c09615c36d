"""ros2 launch gt_bringup gt.launch.py — the whole gt graph on a regular ROS 2 install.

Arguments: ``use_sim_time`` (true), ``namespace`` (/gt), ``unit_profile`` (a unit profile file for
ident and control; empty: their default), ``params_file`` (one more parameter file for every node,
after the package defaults), ``record`` (a bag folder: the recorder runs too; empty: no recording),
``dashboard`` (false; true: the dashboard node serves its page), ``unit_clock`` (false; true: the unit's
own ``<namespace>/clock``, for several simulated units on one domain), ``graph`` (the graph file, default this
package's gt.graph.yaml).

It reads the same graph file as the project's own launcher (ros2_ws/tools/launcher.py) through the
same reader (`gt_bringup.graph`), so both start exactly the same nodes with the same parameters.
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from gt_bringup.graph import load_graph, parse_bool

ARGUMENTS = {
    "use_sim_time": ("true", "nodes follow the simulator's /clock (the simulator itself never does)"),
    "namespace": ("/gt", "namespace of every node and topic"),
    "unit_profile": ("", "unit profile file for ident and control (empty: their default)"),
    "params_file": ("", "extra parameter file for every node (applied after the package defaults)"),
    "record": ("", "bag folder to record the unit's topics into (empty: no recorder)"),
    "dashboard": ("false", "serve the dashboard page (gt_ident dashboard node, http://127.0.0.1:5006/)"),
    "unit_clock": ("false", "true: the simulator publishes, and every node follows, <namespace>/clock instead of "
                            "/clock (several simulated units on one domain)"),
    "graph": ("gt.graph.yaml", "graph file (relative: in gt_bringup's share/launch)"),
}


def _param_file(package: str, name: str) -> str:
    return name if Path(name).is_absolute() else str(Path(get_package_share_directory(package)) / "config" / name)


def _nodes(context):
    arg = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    graph_file = Path(arg["graph"])
    if not graph_file.is_absolute():
        graph_file = Path(get_package_share_directory("gt_bringup")) / "launch" / graph_file
    graph = load_graph(graph_file, namespace=arg["namespace"], use_sim_time=parse_bool(arg["use_sim_time"]),
                       unit_profile=arg["unit_profile"], params_file=arg["params_file"], record=arg["record"],
                       dashboard=parse_bool(arg["dashboard"]), unit_clock=parse_bool(arg["unit_clock"]))
    return [
        Node(package=n.package, executable=n.executable, name=n.name, namespace=graph.namespace,
             parameters=[*(_param_file(n.package, p) for p in n.params),
                         {"use_sim_time": graph.use_sim_time, **dict(n.parameters)}],
             remappings=[*graph.remaps, *n.remaps], arguments=list(n.args), output="screen")
        for n in graph.nodes
    ]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(k, default_value=v, description=d) for k, (v, d) in ARGUMENTS.items()),
        OpaqueFunction(function=_nodes),
    ])
