"""The recorder's bookkeeping (no ROS): messages lost per topic, messages held until simulated time is
known, the log time of a message taken now.

Under ``use_sim_time`` the node's clock reads 0 until its time source has a /clock message, and what a
transient-local publisher hands a newly matched recorder arrives right then: such messages are held (in
order, at most `HOLD_MAX_BYTES`) and written with the first known simulated time, not with log time 0 in
the middle of a run (`Stamping`). /clock's own time 0 (a run that starts at 0) is a known time.
"""
from __future__ import annotations

from typing import Callable

__all__ = ["HOLD_MAX_BYTES", "Held", "Losses", "Stamping", "log_time"]

#: Bytes held while simulated time is not known yet; beyond, they are written with log time 0.
HOLD_MAX_BYTES = 64 << 20


def log_time(now_ns: int, sim: bool, clock_ns: int | None) -> int | None:
    """The log time of a message taken when the node's clock reads ``now_ns``: that, or under ``sim`` while
    the clock still reads 0 the last /clock seen (``clock_ns``: seen before the time source applied it),
    or None while no /clock was seen."""
    if now_ns == 0 and sim:
        return clock_ns
    return now_ns


class Held:
    """Messages (topic, bytes) taken while simulated time is unknown, in the order taken."""

    def __init__(self, max_bytes: int = HOLD_MAX_BYTES) -> None:
        self.max_bytes = max_bytes
        self._items: list[tuple[str, bytes]] = []
        self.nbytes = 0

    def __len__(self) -> int:
        return len(self._items)

    def add(self, topic: str, data: bytes) -> bool:
        """Hold one message; True when more than ``max_bytes`` are held (then write them: `take`)."""
        self._items.append((topic, bytes(data)))
        self.nbytes += len(data)
        return self.nbytes > self.max_bytes

    def take(self) -> list[tuple[str, bytes]]:
        """Every held message, in order; nothing is held afterwards."""
        items, self._items, self.nbytes = self._items, [], 0
        return items


class Stamping:
    """The log time of each message taken and the messages held while it is unknown; held messages are
    written (with ``write``, in order) with the first log time known."""

    def __init__(self, write: Callable[[str, int, bytes], None], sim: bool, max_bytes: int = HOLD_MAX_BYTES) -> None:
        self._write = write
        self.sim = sim
        self.clock_ns: int | None = None      # the last /clock seen [ns]
        self.held = Held(max_bytes)

    def on_clock(self, sec: int, nanosec: int) -> None:
        self.clock_ns = int(sec) * 1_000_000_000 + int(nanosec)

    def log_time(self, now_ns: int) -> int | None:
        """`log_time` of a message taken now (None: hold it); what is held is written first once it is known."""
        t = log_time(now_ns, self.sim, self.clock_ns)
        if t is not None and len(self.held):
            self.release(t)
        return t

    def hold(self, topic: str, data: bytes) -> bool:
        """Hold a message taken while the log time is unknown; True when too much is held (`release` them)."""
        return self.held.add(topic, data)

    def release(self, t: int) -> None:
        """Write every held message with log time ``t``."""
        for topic, data in self.held.take():
            self._write(topic, t, data)


class Losses:
    """Messages lost per topic before the recorder took them (the middleware's message-lost events).

    An event carries its subscription's running total; a topic subscribed again (its QoS adapted) starts
    a new subscription, whose total adds to what the earlier ones lost."""

    def __init__(self) -> None:
        self._lost: dict[str, int] = {}
        self._base: dict[str, int] = {}

    def start(self, topic: str) -> None:
        """The topic's first subscription: nothing lost yet."""
        self._lost[topic] = 0

    def restart(self, topic: str) -> None:
        """The topic subscribed again: later totals count from what is lost so far."""
        self._base[topic] = self._lost.get(topic, 0)

    def event(self, topic: str, total: int) -> None:
        """A message-lost event of the topic's current subscription, with its running ``total``."""
        self._lost[topic] = self._base.get(topic, 0) + int(total)

    @property
    def per_topic(self) -> dict[str, int]:
        """Every recorded topic's losses (0 when none)."""
        return dict(self._lost)

    @property
    def nonzero(self) -> dict[str, int]:
        return {t: n for t, n in self._lost.items() if n}

    @property
    def total(self) -> int:
        return sum(self._lost.values())
