"""Console entry points of ``sim_node`` and the OPC UA plant emulator: nothing heavy is imported before the
process can stop quietly (gt_ros.entry says why and how)."""
from __future__ import annotations

from gt_ros.entry import run_quietly


def sim_node() -> int:
    return run_quietly("gt_sim.node")


def opcua_plant() -> int:
    return run_quietly("gt_sim.opcua_plant")
