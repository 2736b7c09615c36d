"""The lockstep handshake with the outer loop, without ROS: its book-keeping, pace and peers.

In lockstep the node publishes sample k and waits (at most ``lockstep_timeout_s`` wall seconds) for the
outer-loop command answering k before it steps to k+1; on a timeout it goes on with the last command.
After ``lockstep_max_timeouts`` timeouts in a row the partner counts as dead: the simulator free-runs at
`LockstepBook.free_rtf` while the partner's last command ramps to zero (`ramp_toward_zero`), until the
partner's first command takes it back into lockstep. The node owns the threads and timers; this module
counts, times and decides the pace.
"""
from __future__ import annotations

import collections
import math
from typing import Sequence

__all__ = ["LATENCY_KEEP", "STEP_KEEP", "LockstepBook", "due_in", "missing_peers", "percentile_ms",
           "readers_needed", "ramp_toward_zero"]

LATENCY_KEEP = 100_000   # command latencies kept for the summary (the newest ones): bounded memory
STEP_KEEP = 200          # wall seconds per lockstep step kept for the free-run pace (the newest ones)


class LockstepBook:
    """What the handshake counts and times: timeouts (in a row and in all), the partner lost and back,
    command latencies and wall seconds per lockstep step (bounded queues: the oldest go first)."""

    def __init__(self) -> None:
        self.timeouts = 0
        self.in_a_row = 0
        self.partner_lost = 0
        self.partner_back = 0
        self.latencies: collections.deque[float] = collections.deque(maxlen=LATENCY_KEEP)
        self.step_wall: collections.deque[float] = collections.deque(maxlen=STEP_KEEP)
        self._reported = 0

    def answered(self, latency_s: float) -> None:
        """The command answering the newest sample came ``latency_s`` wall seconds after its publication."""
        self.latencies.append(latency_s)
        self.in_a_row = 0

    def stepped(self, wall_s: float) -> None:
        """A lockstep step took ``wall_s`` wall seconds, publication to publication."""
        self.step_wall.append(wall_s)

    def timed_out(self, max_in_a_row: int) -> bool:
        """One more step timeout; True when it makes ``max_in_a_row`` in a row: the partner is lost."""
        self.timeouts += 1
        self.in_a_row += 1
        if self.in_a_row >= max_in_a_row:
            self.partner_lost += 1
            return True
        return False

    def lost_reason(self, sample: int) -> str:
        """What /diagnostics and the log say while the partner is lost."""
        return (f"lockstep partner lost after {self.in_a_row} step timeouts at sample {sample}: "
                "free-running until it answers")

    def rejoined(self) -> None:
        """The lost partner answered again."""
        self.in_a_row = 0
        self.partner_back += 1

    def new_timeouts(self) -> int:
        """Timeouts since the last call (each /diagnostics message reports its own)."""
        new, self._reported = self.timeouts - self._reported, self.timeouts
        return new

    def free_rtf(self, rtf: float, dt: float) -> float:
        """Pace while free-running: ``rtf``, or the pace lockstep had (its median step) when ``rtf`` is 0."""
        if rtf > 0.0 or not self.step_wall:
            return rtf
        step = sorted(self.step_wall)[len(self.step_wall) // 2]
        return dt / max(step, 1e-6)


def percentile_ms(values_s: Sequence[float], q: float) -> float:
    """The ``q`` quantile (nearest rank below) of wall seconds, in ms to 3 decimals; NaN when empty."""
    ordered = sorted(values_s)
    if not ordered:
        return float("nan")
    return round(1e3 * ordered[min(len(ordered) - 1, int(q * len(ordered)))], 3)


def ramp_toward_zero(cmd: Sequence[float], rates_per_s: Sequence[float], dt: float) -> tuple[float, ...]:
    """A held command one sample ``dt`` closer to zero at ``rates_per_s`` (each stops at zero: no overshoot)."""
    return tuple(math.copysign(max(abs(u) - float(r) * dt, 0.0), u) for u, r in zip(cmd, rates_per_s))


def due_in(pace: tuple[float, float], t: float, rtf: float, now: float) -> float:
    """Wall seconds from ``now`` until simulated time ``t`` is due at ``rtf``, counted from ``pace`` =
    (wall, simulated time); negative when overdue, 0 when ``rtf`` is 0 (as fast as possible)."""
    if rtf <= 0.0:
        return 0.0
    wall0, t0 = pace
    return wall0 + (t - t0) / rtf - now


def readers_needed(lockstep: bool, signals: int, excitation: int, truth: int) -> tuple[int, int, int]:
    """Readers the start waits for on signals, excitation and truth; lockstep needs a signals reader."""
    return max(signals, 1 if lockstep else 0), excitation, truth


def missing_peers(readers: Sequence[tuple[str, int, int]], outer_topic: str, controllers: int | None) -> list[str]:
    """What the start still waits for: each (topic, readers, needed) short of readers, and in lockstep
    (``controllers`` not None) the outer loop's topic while no controller publishes on it."""
    missing = [f"{topic}: {have} of {need} readers" for topic, have, need in readers if have < need]
    if controllers is not None and controllers < 1:
        missing.append(f"{outer_topic}: no controller (lockstep)")
    return missing
