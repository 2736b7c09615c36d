"""Shared pytest setup: core packages importable from the source tree."""
from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("gt_ros", "gt_unit", "gt_sim", "gt_ident", "gt_control", "gt_bringup"):
    p = str(ROOT / pkg)
    if p not in sys.path:
        sys.path.insert(0, p)

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# Every test run gets its own DDS domain and stays on this host, so concurrent runs never see each
# other's nodes. Set before anything initialises rclpy; child processes inherit it.
os.environ["ROS_DOMAIN_ID"] = os.environ.get("GT_TEST_DOMAIN_ID", str(10 + os.getpid() % 90))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
sys.path.insert(0, str(ROOT / "ros2_ws" / "tools"))
sys.path.insert(0, str(ROOT / "tests"))
os.environ.setdefault("MPLBACKEND", "Agg")


def _sigterm_to_keyboard_interrupt(signum, frame):  # noqa: ARG001
    """A test run stopped with SIGTERM (e.g. by `timeout`) still runs its teardowns, so every
    process a test started is stopped by pid."""
    raise KeyboardInterrupt("SIGTERM")


signal.signal(signal.SIGTERM, _sigterm_to_keyboard_interrupt)
