"""The outer loop at its design rate on a faster signal stream (no ROS).

The controller K_p of 5.3 is designed at the sample period of its plant family (the COBRA models',
T_s = 0.25 s in chapter 5, or what the unit profile says), while the unit's one data stream may be
faster (e.g. 10 Hz, the chapter-3 rate). The node then steps the controller on every ``factor``-th
sample and holds its output in between (zero-order hold), which is exactly the sampled-data loop
the discrete design assumes, as long as the design period is an integer multiple of the signal
period. Any other ratio is refused with the reason: stepping on a jittered grid would not be the
designed loop.
"""
from __future__ import annotations

import math
from gt_control.errors import RateError


def hold_factor(signal_dt: float, design_dt: float, rtol: float = 1e-6) -> int:
    """Signal samples per controller step, ``design_dt / signal_dt``, if it is an integer >= 1."""
    for name, v in (("signal sample period", signal_dt), ("controller sample period", design_dt)):
        if not (math.isfinite(v) and v > 0):
            raise RateError(f"{name} must be finite and > 0, got {v}")
    ratio = design_dt / signal_dt
    m = int(round(ratio))
    if m < 1 or abs(ratio - m) > rtol * max(ratio, 1.0):
        raise RateError(f"controller sample period {design_dt:g} s is not an integer multiple of the "
                        f"signal period {signal_dt:g} s (ratio {ratio:.4g}); the outer loop can only run "
                        "at its design rate on such a stream")
    return m


class StepClock:
    """Decides which samples of the stream step the controller: the first one, then every
    ``factor``-th sample index. A gap longer than a step, or an index that goes back (a restart),
    steps at once and re-anchors the grid there."""

    def __init__(self, factor: int):
        if int(factor) != factor or factor < 1:
            raise RateError(f"hold factor must be an integer >= 1, got {factor}")
        self.factor = int(factor)
        self._anchor: int | None = None

    def due(self, index: int) -> bool:
        """True if the controller steps at sample ``index`` (call once per received sample)."""
        a = self._anchor
        if a is None or index < a or index - a >= self.factor:
            self._anchor = index              # on the grid, or first sample / gap / restart: anchor here
            return True
        return False
