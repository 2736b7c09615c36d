"""CPU priority of the dashboard process (core, no rclpy).

The page must cost the graph nothing, also on a small edge computer where sim / ident / control keep the
cores busy. On Linux the nice value and the scheduling policy are per thread, and a new thread inherits
them from the thread that creates it; :func:`lower_priority` therefore changes every thread the process
already has (DDS, the Bokeh server, the executor), and threads started later inherit it.

Levels: ``normal`` (as the graph), ``low`` (nice 10), ``idle`` (SCHED_IDLE: the dashboard runs only on CPU
time nobody else wants; under a saturated machine the page then refreshes late, never the graph).
Lowering needs no privilege; where the OS refuses (not Linux), the call is a no-op and says so.
"""
from __future__ import annotations

import os
from pathlib import Path

LEVELS = ("normal", "low", "idle")


def _tids() -> list[int]:
    try:
        return sorted(int(p.name) for p in Path("/proc/self/task").iterdir() if p.name.isdigit())
    except OSError:
        return [0]


def _lower(tid: int, level: str) -> bool:
    if level == "idle" and hasattr(os, "SCHED_IDLE"):
        os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
        return True
    if os.getpriority(os.PRIO_PROCESS, tid) < 10:
        os.setpriority(os.PRIO_PROCESS, tid, 10)
        return True
    return False


def lower_priority(level: str) -> int:
    """Apply ``level`` (one of LEVELS) to every thread of this process; returns how many threads changed.
    An unknown level is a ValueError; a thread that ended meanwhile is skipped."""
    if level not in LEVELS:
        raise ValueError(f"cpu_priority must be one of {', '.join(LEVELS)}, got {level!r}")
    if level == "normal":
        return 0
    changed = 0
    for tid in _tids():
        try:
            changed += _lower(tid, level)
        except (ProcessLookupError, PermissionError, OSError):
            continue
    return changed
