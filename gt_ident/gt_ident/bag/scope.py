"""Which topics the recorder records and which messages the player replays (no ROS).

The recorder, unless told otherwise, takes the topics of its own namespace (the unit's; every topic in
the root namespace), ``/diagnostics`` and ``/clock`` as the node resolves them (a unit clock is in the
namespace): `default_regex`.  An explicit topic list wins over the regular expressions; ``exclude_regex``
takes topics out of what ``topic_regex`` finds: `TopicFilter`.  Of /diagnostics, shared by every unit on
the domain, ``diagnostics_scope: unit`` writes the unit's statuses only: `StatusFilter`.

The player replays the topics asked for (all by default) that hold messages, less the excluded ones, in
a log-time window given as offsets from the bag's first log time: `replay_scope`.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Callable, Iterable, Mapping

from gt_ident.bag.reader import TopicInfo

__all__ = ["SCOPES", "ReplayScope", "StatusFilter", "TopicFilter", "bag_folder", "compile_regex", "default_regex",
           "replay_scope", "topic_filter"]

#: ``diagnostics_scope``: ``unit`` writes of /diagnostics the statuses of the recorder's namespace only,
#: ``all`` every message as received.
SCOPES = ("unit", "all")


def default_regex(namespace: str, diagnostics: str = "/diagnostics", clock: str = "/clock") -> str:
    """What the recorder records unless told otherwise: the topics of its namespace (every topic in the root
    namespace), ``/diagnostics`` and ``/clock`` (as the node resolves them: a unit clock is in the namespace)."""
    ns = namespace.rstrip("/")
    own = f"^{re.escape(ns)}/.*" if ns else "^/.*"
    return "|".join([own, f"^{re.escape(diagnostics)}$", f"^{re.escape(clock)}$"])


def bag_folder(output: str, now: datetime) -> Path:
    """The recorder's bag folder: ``output`` (``~`` expanded), or ``bags/gt_<UTC time of now>`` when empty."""
    return Path(output or f"bags/gt_{now.strftime('%Y_%m_%d-%H_%M_%S')}").expanduser()


def compile_regex(pattern: str, name: str) -> re.Pattern:
    """``pattern`` compiled; ValueError naming the parameter ``name`` when it is no regular expression."""
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise ValueError(f"{name} {pattern!r} is not a regular expression: {exc}") from None


@dataclass(frozen=True)
class TopicFilter:
    """The recorder's choice of topics: exactly ``explicit`` when given, else what ``regex`` finds and
    ``exclude`` does not."""

    explicit: tuple[str, ...]
    regex: re.Pattern
    exclude: re.Pattern | None = None

    def wants(self, topic: str) -> bool:
        if self.explicit:
            return topic in self.explicit
        return bool(self.regex.search(topic)) and not (self.exclude and self.exclude.search(topic))

    def describe(self) -> str:
        """For the log line at start: the topic list or the regular expression."""
        return "topics " + str(list(self.explicit)) if self.explicit else "regex " + self.regex.pattern


def topic_filter(topics: Iterable[str], topic_regex: str, exclude_regex: str, namespace: str,
                 diagnostics: str, clock: str) -> TopicFilter:
    """The `TopicFilter` of the recorder's parameters (empty strings in ``topics`` are no topic; an empty
    ``topic_regex`` is `default_regex` of the node's namespace and its resolved /diagnostics and /clock)."""
    regex = compile_regex(topic_regex or default_regex(namespace, diagnostics, clock), "topic_regex")
    exclude = compile_regex(exclude_regex, "exclude_regex") if exclude_regex else None
    return TopicFilter(tuple(t for t in topics if t), regex, exclude)


Write = Callable[[str, "int | None", bytes], None]


class StatusFilter:
    """``diagnostics_scope: unit``: what is written of each /diagnostics message is what ``reduce`` keeps of
    it (bytes, or None: nothing), and the statuses it leaves out are counted in `left_out`."""

    def __init__(self, reduce: Callable[[bytes], "tuple[bytes | None, int]"]) -> None:
        self._reduce = reduce
        self.left_out = 0

    def writer(self, write: Write) -> Write:
        """``write`` (topic, log time, bytes) for what ``reduce`` keeps."""
        def reduced_write(topic: str, t: int | None, data: bytes) -> None:
            kept, left = self._reduce(bytes(data))
            self.left_out += left
            if kept is not None:
                write(topic, t, kept)
        return reduced_write


@dataclass(frozen=True)
class ReplayScope:
    """What the player replays: topic names (in the bag's order) and the log-time window [lo, hi] in ns
    (None: unbounded)."""

    names: tuple[str, ...]
    lo: int | None
    hi: int | None


def replay_scope(topics: Mapping[str, TopicInfo], first_ns: int | None, only: Iterable[str],
                 exclude: Iterable[str], start_s: float, end_s: float, bag: str) -> ReplayScope:
    """The topics of ``only`` (all of ``topics`` when empty) that hold messages, less ``exclude``; the
    window from the offsets ``start_s`` (<= 0: from the start) and ``end_s`` (< 0: to the end) after the
    first log time. ValueError when ``only`` names a topic the bag does not have."""
    asked = [t for t in only if t]
    unknown = [t for t in asked if t not in topics]
    if unknown:
        raise ValueError(f"topics {unknown} not in the bag {bag} (it has {sorted(topics)})")
    left_out = {t for t in exclude if t}
    names = tuple(t for t in (asked or topics) if t not in left_out and topics[t].message_count > 0)
    lo = None if first_ns is None or start_s <= 0 else first_ns + int(start_s * 1e9)
    hi = None if first_ns is None or end_s < 0 else first_ns + int(end_s * 1e9)
    return ReplayScope(names, lo, hi)
