"""The published sample index and time of the simulator node (no ROS).

The simulator counts its own time from 0; a scenario restart builds a new one. What the node publishes
stays continuous: after a restart the time goes on one sample period after the last published sample
and the index skips one (a segment break a reader can see).
"""
from __future__ import annotations

__all__ = ["Timeline"]


class Timeline:
    """Published time = offset + simulator time; the index counts samples, plus one per restart."""

    def __init__(self) -> None:
        self.offset = 0.0
        self.last = 0.0        # published time of the newest sample [s]
        self.next_index = 0    # index the next sample gets unless a restart skips one
        self._gap = 0

    def sample(self, sim_t: float) -> tuple[int, float]:
        """Index and published time of the sample the simulator stepped to at ``sim_t``."""
        t = self.offset + sim_t
        self.last = t
        k = self.next_index + self._gap
        self.next_index = k + 1
        self._gap = 0
        return k, t

    def restart(self, dt: float) -> None:
        """A new simulator (its time from 0): go on at ``dt`` after the newest sample, one index skipped."""
        self.offset = self.last + dt
        self._gap = 1
