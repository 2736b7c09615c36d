"""Console entry point of ``opcua_bridge``: nothing heavy is imported before the process can stop quietly
(gt_ros.entry says why and how)."""
from __future__ import annotations

from gt_ros.entry import run_quietly


def opcua_bridge() -> int:
    return run_quietly("gt_plant.bridge_node")
