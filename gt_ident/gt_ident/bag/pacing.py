"""When the player publishes each message and each /clock, and when it waits for its readers (no ROS).

* `ReplayPacer`: a message is due ``(log time - anchor log time) / rate`` wall seconds after the anchor; the
  anchor is the first message played and is set again after a pause or a change of rate (so neither
  makes the replay rush to catch up).  Rate 0: every message at once.
* `ReplayClock`: the /clock time to publish before a message, from its log time or from the largest
  ``header.stamp`` so far (`header_stamp_ns`, for the topics whose type starts with a std_msgs/Header,
  `has_header`), at most one per ``period_ns`` of recorded time (0: at every new time).
* `AckWindow`: in reliable_ack mode, the publishers that sent since the last wait, and when the next wait
  is due (every ``window`` messages).
"""
from __future__ import annotations

import struct

from gt_ident.bag.cdr import parse_schema
from gt_ident.bag.errors import BagError
from gt_ident.bag.reader import TopicInfo

__all__ = ["AckWindow", "ReplayClock", "ReplayPacer", "has_header", "header_stamp_ns"]


def has_header(info: TopicInfo) -> bool:
    """Whether the type's first field is ``std_msgs/Header header`` (its stamp then sits at CDR bytes 4..12)."""
    try:
        mt = parse_schema(info.type, info.schema or "")
    except BagError:
        return False
    return bool(mt.fields) and mt.fields[0].name == "header" and mt.fields[0].base == "std_msgs/Header" \
        and mt.fields[0].array is None


def header_stamp_ns(data: bytes) -> int | None:
    """``header.stamp`` of a CDR message whose first field is a std_msgs/Header (None when too short)."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec


class ReplayPacer:
    """Wall-time pacing of one pass over the bag (see module docstring). `retime` may be called from
    another thread (a parameter or service callback): the anchor is replaced in one assignment."""

    def __init__(self) -> None:
        self._anchor: tuple[int, float] | None = None     # (log time ns, wall time s)

    def retime(self) -> None:
        """Anchor again at the next message (after a pause or a change of rate)."""
        self._anchor = None

    def delay(self, log_ns: int, rate: float, now: float) -> float:
        """Wall seconds from ``now`` until the message of log time ``log_ns`` is due (<= 0: due now)."""
        anchor = self._anchor
        if anchor is None:
            anchor = self._anchor = (log_ns, now)
        if rate <= 0:
            return 0.0
        t0, wall0 = anchor
        return wall0 + (log_ns - t0) * 1e-9 / rate - now


class ReplayClock:
    """The /clock of one pass over the bag (see module docstring)."""

    def __init__(self, period_ns: int, header: bool = False, stamped: frozenset[str] = frozenset()) -> None:
        self.period_ns = period_ns
        self.header = header
        self.stamped = stamped
        self.last: int | None = None      # the last /clock time published

    def tick(self, topic: str, log_ns: int, data: bytes) -> int | None:
        """The /clock time [ns] to publish before this message, or None (nothing new, or too soon after the
        last; no stamp seen yet). A time returned counts as published."""
        now = log_ns
        last = self.last
        if self.header:
            stamp = header_stamp_ns(data) if topic in self.stamped else None
            now = max(stamp, last or stamp) if stamp is not None else last
        if now is None:
            return None
        if last is None or now - last > self.period_ns or (self.period_ns == 0 and now > last):
            self.last = now
            return now
        return None


class AckWindow:
    """reliable_ack bookkeeping: the publishers to wait for and the messages sent since the last wait."""

    def __init__(self, window: int) -> None:
        self.window = window
        self.pending: set = set()
        self.since = 0

    def clock_sent(self, pub: object) -> None:
        """A /clock went out on ``pub`` (waited for with the messages; not counted in the window)."""
        self.pending.add(pub)

    def sent(self, pub: object) -> bool:
        """A message went out on ``pub``; True when the window is full (then wait for `take`)."""
        self.pending.add(pub)
        self.since += 1
        return self.since >= self.window

    def take(self) -> set:
        """The publishers to wait for; the window starts again."""
        pending, self.pending, self.since = self.pending, set(), 0
        return pending
