"""Wall-clock timing and process CPU shared by the benchmark scripts (each imports it from its own folder, the
first entry of sys.path when it runs as a script)."""
from __future__ import annotations

import math
import os
import time
from pathlib import Path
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


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system) process ``pid`` used so far (Linux /proc; NaN when it cannot be read)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return math.nan
