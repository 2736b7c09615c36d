"""Joining the outer loop's fuel command to the samples it acts on (no ROS).

The valve monitor (chapter 3) must know everything added to the C11 output that K(q) does not
produce (3.4): the excitation u_e1 and, while gt_control runs, its additive fuel command. The command
answering sample k is applied at sample k + 1 (the simulator's lockstep handshake; a unit's own
integration does the same), but it reaches the ident node on another topic, from another process, so
it may arrive before or after that sample's excitation. `OuterJoin` holds each sample back until the
command applied at it is known, and releases the samples in index order:

- a sample whose command arrived is released with it;
- a later command proves an earlier one lost: the samples before it are released with the previous
  command held (that is what the plant got: the simulator keeps the last command), and counted;
- without any outer loop (no command ever seen) samples are released at once with 0;
- at most ``max_wait`` samples are held; the oldest is then released with the held command.

A command is any value (the node joins (fuel, 1 if the loop was ACTIVE else 0, VIGV)); ``rest`` is what a sample
gets before any command was seen.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Any


class OuterJoin:
    """Samples (index, payload) -> (index, payload, outer fuel) in index order (see module docstring)."""

    def __init__(self, max_wait: int = 50, rest: Any = 0.0):
        if max_wait < 1:
            raise ValueError(f"max_wait must be >= 1, got {max_wait}")
        self.max_wait = int(max_wait)
        self._rest = rest
        self._cmd: dict[int, Any] = {}                 # applied-at index -> command
        self._held = rest
        self._newest_cmd: int | None = None            # newest applied-at index seen
        self._pending: OrderedDict[int, Any] = OrderedDict()
        self.missing = 0                               # samples released without their own command

    def command(self, answered_index: int, fuel: Any) -> list[tuple[int, Any, Any]]:
        """The command that answered sample ``answered_index`` (so applied at answered_index + 1)."""
        k = int(answered_index) + 1
        self._cmd[k] = fuel
        if self._newest_cmd is None or k > self._newest_cmd or k < self._newest_cmd - 4 * self.max_wait:
            self._newest_cmd = k                       # (far back: the stream restarted)
        while len(self._cmd) > 4 * self.max_wait:     # bounded: drop the oldest
            self._cmd.pop(next(iter(self._cmd)))
        return self._release()

    def sample(self, index: int, payload: Any) -> list[tuple[int, Any, Any]]:
        """A sample (its excitation row); returns every sample that can now be released."""
        if self._newest_cmd is None:                   # no outer loop on this graph
            return [(int(index), payload, self._rest)]
        self._pending[int(index)] = payload
        return self._release()

    def _release(self) -> list[tuple[int, Any, Any]]:
        out = []
        while self._pending:
            k = next(iter(self._pending))
            if k in self._cmd:
                self._held = self._cmd.pop(k)
            elif self._newest_cmd is not None and k < self._newest_cmd or len(self._pending) > self.max_wait:
                self.missing += 1                      # lost (a later one came) or waited too long: hold
            else:
                break
            out.append((k, self._pending.pop(k), self._held))
        return out


class ActiveSpans:
    """The sample-index spans in which the outer loop was ACTIVE (from its commands, in any order of arrival),
    bounded to the newest ``max_spans``: COBRA (5.2) identifies the plant under the existing controllers
    only, so a 5.4 experiment window with the outer loop ACTIVE anywhere in it is not identified."""

    def __init__(self, max_spans: int = 1000, join_gap: int = 5):
        if max_spans < 1 or join_gap < 1:
            raise ValueError("max_spans and join_gap must be >= 1")
        self._spans: list[list[int]] = []
        self._max, self._gap = int(max_spans), int(join_gap)

    def add(self, index: int) -> None:
        """One ACTIVE command answering sample ``index`` (a lost command shorter than ``join_gap`` samples
        between two ACTIVE ones does not split the span)."""
        k = int(index)
        if self._spans and self._spans[-1][0] - self._gap <= k <= self._spans[-1][1] + self._gap:
            s = self._spans[-1]
            s[0], s[1] = min(s[0], k), max(s[1], k)
            return
        self._spans.append([k, k])
        self._spans.sort()
        del self._spans[:-self._max]

    def overlaps(self, start: int, end: int) -> tuple[int, int] | None:
        """The first ACTIVE span that meets samples ``start``..``end`` (inclusive), or None."""
        for a, b in self._spans:
            if a <= end and b >= start:
                return a, b
        return None
