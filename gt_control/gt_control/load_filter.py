"""The load the outer loop is scheduled on: the measured load fraction through a first-order low pass
(no ROS), so load excitation does not flap the schedule point."""
from __future__ import annotations

import math

__all__ = ["low_pass"]


def low_pass(prev: float | None, x: float, dt: float | None, tf: float) -> float:
    """The filtered value after the finite sample ``x``: ``prev`` moved by (1 - exp(-dt/tf)) of the way to
    ``x``; ``x`` itself on the first sample, after a non-finite ``prev``, with ``tf`` <= 0 (no filter) or
    while the sample period ``dt`` is unknown."""
    if prev is None or not math.isfinite(prev) or tf <= 0 or dt is None:
        return x
    return prev + (1.0 - math.exp(-dt / tf)) * (x - prev)
