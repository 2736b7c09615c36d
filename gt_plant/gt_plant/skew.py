"""The plant's clock against the host's, from pairs of (source timestamp, host time of arrival), for /diagnostics.

Each pair's difference ``host - source`` is the clock offset plus the transport delay of that value.
`ClockSkew` keeps the newest ``window`` differences: ``offset_s`` is their median (a few slow deliveries
do not move it), ``spread_s`` their range (max - min: how much the delay varies), ``n`` how many there are.
A positive offset means the host's clock is ahead of the plant's (or values take that long to arrive).
Pairs with a non-finite time are not kept (``rejected``). Without pairs, offset and spread are NaN.
"""
from __future__ import annotations

import collections
import math
import numbers
import statistics
from typing import Any

from gt_plant.errors import PlantError

__all__ = ["ClockSkew"]


class ClockSkew:
    """A sliding window of host - source time differences (see the module docstring)."""

    def __init__(self, window: int = 200) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise PlantError(f"window must be an int >= 1, got {window!r}")
        self._diffs: collections.deque[float] = collections.deque(maxlen=window)
        self._rejected = 0

    def add(self, source_ts_s: float, host_ts_s: float) -> None:
        """One value's source timestamp and the host time it arrived at, both in seconds (Unix time)."""
        if not (_finite(source_ts_s) and _finite(host_ts_s)):
            self._rejected += 1
            return
        self._diffs.append(float(host_ts_s) - float(source_ts_s))

    @property
    def window(self) -> int:
        return self._diffs.maxlen or 0

    @property
    def n(self) -> int:
        """Differences in the window."""
        return len(self._diffs)

    @property
    def rejected(self) -> int:
        """Pairs not kept because a time was missing or not finite."""
        return self._rejected

    @property
    def offset_s(self) -> float:
        """Median of host - source over the window [s]; NaN when empty."""
        return statistics.median(self._diffs) if self._diffs else math.nan

    @property
    def spread_s(self) -> float:
        """Range (max - min) of host - source over the window [s]; NaN when empty."""
        return max(self._diffs) - min(self._diffs) if self._diffs else math.nan

    def describe(self) -> str:
        """One line for /diagnostics: ``"host - plant +0.012 s (spread 0.004 s, 200 samples)"``."""
        if not self._diffs:
            return "host - plant: no samples yet"
        return f"host - plant {self.offset_s:+.3f} s (spread {self.spread_s:.3f} s, {self.n} samples)"


def _finite(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)
