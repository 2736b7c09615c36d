"""ros2 launch gt_control control.launch.py — the outer-loop controller.

Arguments: ``namespace``, ``use_sim_time``, ``unit_profile``, ``params_file``.
"""
from gt_ros.launch_one import one_node


def generate_launch_description():
    return one_node("gt_control", "control_node", "control", "control.yaml", takes_profile=True)
