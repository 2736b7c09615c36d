"""Console entry points of ``ident_node``, ``recorder``, ``player`` and ``dashboard``: nothing heavy is imported before the process can stop quietly
(gt_ros.entry says why and how)."""
from __future__ import annotations

from gt_ros.entry import run_quietly


def ident_node() -> int:
    return run_quietly("gt_ident.online.node")


def recorder() -> int:
    return run_quietly("gt_ident.bag.recorder")


def player() -> int:
    return run_quietly("gt_ident.bag.player")


def dashboard() -> int:
    return run_quietly("gt_ident.dashboard.node")
