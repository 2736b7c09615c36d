"""ros2 launch gt_ident player.launch.py — the player (a bag back onto its topics, driving /clock).

Arguments: ``namespace``, ``params_file``, ``bag``.
"""
from gt_ros.launch_one import one_node


def generate_launch_description():
    return one_node("gt_ident", "player", "player", "player.yaml", follows_clock=False,
                    extra={"bag": ("", "bag folder or .mcap file to play (required)")})
