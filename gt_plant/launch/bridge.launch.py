"""ros2 launch gt_plant bridge.launch.py unit_profile:=unit.yaml — the OPC UA bridge to a unit's control system.

Arguments: ``namespace``, ``unit_profile`` (required: the profile's opcua: section), ``params_file``. The
bridge publishes ``/clock`` from the unit's simulated-time tag, if it has one, and never follows it itself.
"""
from gt_ros.launch_one import one_node


def generate_launch_description():
    return one_node("gt_plant", "opcua_bridge", "bridge", "opcua_bridge.yaml", follows_clock=False, takes_profile=True)
