"""ros2 launch gt_ident recorder.launch.py — the recorder (every /gt topic and /diagnostics into a bag).

Arguments: ``namespace``, ``use_sim_time``, ``params_file``, ``output``.
"""
from gt_ros.launch_one import one_node


def generate_launch_description():
    return one_node("gt_ident", "recorder", "recorder", "recorder.yaml",
                    extra={"output": ("bags/gt_run", "bag folder to write (must not exist or be empty)")})
