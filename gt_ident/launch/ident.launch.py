"""ros2 launch gt_ident ident.launch.py — the online identification node.

Arguments: ``namespace``, ``use_sim_time``, ``unit_profile``, ``params_file``.
"""
from gt_ros.launch_one import one_node


def generate_launch_description():
    return one_node("gt_ident", "ident_node", "ident", "ident.yaml", takes_profile=True)
