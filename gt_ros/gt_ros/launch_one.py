"""One gt node as a ``ros2 launch`` description: the per-package launch files of a regular ROS install.

Every node package ships ``launch/<node>.launch.py`` that starts its node the way the whole graph
(``gt_bringup/launch/gt.graph.yaml``) does: the package's own ``config/<node>.yaml``, then an extra
``params_file``, then what the arguments set inline. Arguments: ``namespace`` (/gt), ``use_sim_time``
(true; a node that owns its clock, the simulator or the player, never follows one), ``unit_profile``
(nodes that read a unit profile), ``params_file``, and the node's own (e.g. the recorder's ``output``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

__all__ = ["one_node"]

TRUE = ("true", "1", "yes")


def _arguments(follows_clock: bool, takes_profile: bool,
               extra: Mapping[str, tuple[str, str]]) -> dict[str, tuple[str, str]]:
    args = {"namespace": ("/gt", "namespace of the node and its topics")}
    if follows_clock:
        args["use_sim_time"] = ("true", "follow /clock (the simulator's or the player's)")
    if takes_profile:
        args["unit_profile"] = ("", "unit profile file (empty: the node's default)")
    args["params_file"] = ("", "extra parameter file, applied after the package defaults")
    return {**args, **extra}


def _inline(arg: Mapping[str, str], follows_clock: bool, takes_profile: bool, extra: Mapping) -> dict:
    out: dict = {"use_sim_time": arg["use_sim_time"].strip().lower() in TRUE if follows_clock else False}
    if takes_profile and arg["unit_profile"]:
        out["unit_profile"] = arg["unit_profile"]
    out.update({k: arg[k] for k in extra})
    return out


def one_node(package: str, executable: str, name: str, config: str, *, follows_clock: bool = True,
             takes_profile: bool = False, extra: Mapping[str, tuple[str, str]] | None = None) -> LaunchDescription:
    """The launch description of ``package``'s ``executable`` as node ``name`` with ``config/<config>``
    (module docstring); ``extra``: the node's own arguments, name -> (default, description), set inline."""
    extra = dict(extra or {})
    arguments = _arguments(follows_clock, takes_profile, extra)

    def node(context):
        arg = {k: LaunchConfiguration(k).perform(context) for k in arguments}
        files = [str(Path(get_package_share_directory(package)) / "config" / config)]
        if arg.get("params_file"):
            files.append(arg["params_file"])
        return [Node(package=package, executable=executable, name=name, namespace=arg["namespace"],
                     parameters=[*files, _inline(arg, follows_clock, takes_profile, extra)], output="screen")]

    return LaunchDescription([
        *(DeclareLaunchArgument(k, default_value=v, description=d) for k, (v, d) in arguments.items()),
        OpaqueFunction(function=node),
    ])
