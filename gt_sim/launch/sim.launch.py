"""ros2 launch gt_sim sim.launch.py — the simulator alone (it owns /clock: use_sim_time is always false).

Arguments: ``namespace``, ``params_file``.
"""
from gt_ros.launch_one import one_node


def generate_launch_description():
    return one_node("gt_sim", "sim_node", "sim", "sim.yaml", follows_clock=False)
