"""Wall-clock timing shared by the benchmark scripts (each imports it from its own folder, the first entry of
sys.path when it runs as a script)."""
from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np


def timed(fn: Callable[[], Any], k: int, warm_up: bool = False) -> tuple[list[float], Any]:
    """``k`` timed calls of ``fn`` (after one untimed call when ``warm_up``): their wall times [s] and the
    last call's result."""
    if warm_up:
        fn()
    times, res = [], None
    for _ in range(k):
        t0 = time.perf_counter()
        res = fn()
        times.append(time.perf_counter() - t0)
    return times, res


def median_time(fn: Callable[[], Any], k: int) -> float:
    """The median wall time [s] of ``k`` calls of ``fn`` after one untimed warm-up call."""
    return float(np.median(timed(fn, k, warm_up=True)[0]))
