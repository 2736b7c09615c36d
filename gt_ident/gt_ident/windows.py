"""Sample alignment and windowing for online identification (no ROS).

The identification node receives two streams keyed by ``sample_index`` (signals and excitation).
`WindowBuffer` joins them row by row, keeps the current contiguous segment in a preallocated ring,
and hands out full windows of ``length`` rows every ``hop`` rows. A gap in ``sample_index`` (or a
non-finite row, or a step back in the index, e.g. a simulator restart) ends the segment: a window
never spans a gap and nothing is interpolated.

What a window would have held but cannot use is an `Interruption`: a gap (indices that never arrived) or a run
of rows with a non-finite value (a value the source marked bad arrives as NaN). `WindowBuffer.interruptions`
hands them out, in order, so the caller can publish that window as INVALID with the reason; a run of bad rows
is one interruption at its first row and one more for every further ``length`` rows it lasts (one per window
it spoils, never one per row). A step back in the index is a new stream, not an interruption.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class Window:
    """One contiguous identification window: ``data[:, j]`` is column ``columns[j]``."""

    start: int          # sample index of the first row
    columns: tuple[str, ...]
    data: np.ndarray    # (length, n_columns), a copy

    @property
    def end(self) -> int:
        return self.start + self.data.shape[0] - 1

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


@dataclass(frozen=True)
class Interruption:
    """Rows ``first..last`` the windows cannot use: ``kind`` "gap" (they never arrived) or "nonfinite" (each has a
    non-finite value; ``columns``: where, in the first of them). ``window_start`` is the first index of the next
    window the buffer would have handed out, the one that would have held ``first`` (``first`` itself when no
    segment ran up to it)."""

    kind: str
    first: int
    last: int
    window_start: int
    columns: tuple[str, ...] = ()


#: Interruptions kept until `WindowBuffer.interruptions` takes them (the oldest dropped beyond).
MAX_INTERRUPTIONS = 64


@dataclass(frozen=True)
class BufferStats:
    """Counters of what the buffer saw (for /diagnostics)."""

    rows: int
    gaps: int
    rejected_nonfinite: int
    restarts: int
    unmatched_dropped: int
    segment_rows: int


class WindowBuffer:
    """Join two keyed streams and cut contiguous windows (see module docstring)."""

    def __init__(self, primary: Sequence[str], secondary: Sequence[str], length: int, hop: int,
                 max_pending: int = 256):
        if length < 2 or hop < 1:
            raise ValueError(f"window length must be >= 2 and hop >= 1, got {length}, {hop}")
        self.columns = tuple(primary) + tuple(secondary)
        if len(set(self.columns)) != len(self.columns):
            raise ValueError("column names must be unique")
        self._n1 = len(primary)
        self.length = int(length)
        self.hop = int(hop)
        self._ring = np.empty((self.length, len(self.columns)))
        self._count = 0            # rows in the current segment
        self._since_window = 0     # rows since the last window was emitted
        self._next = None          # next expected sample index
        self._pending_a: OrderedDict[int, np.ndarray] = OrderedDict()
        self._pending_b: OrderedDict[int, np.ndarray] = OrderedDict()
        self._max_pending = int(max_pending)
        self._rows = self._gaps = self._nonfinite = self._restarts = self._dropped = 0
        self._bad_run = 0          # rows of the current run of non-finite rows
        self._last: int | None = None   # index of the last row pushed (finite or not)
        self._held: list[Interruption] = []

    # -- input ------------------------------------------------------------------------------
    def add_primary(self, index: int, values: Sequence[float]) -> list[Window]:
        return self._add(self._pending_a, self._pending_b, index, values, first=True)

    def add_secondary(self, index: int, values: Sequence[float]) -> list[Window]:
        return self._add(self._pending_b, self._pending_a, index, values, first=False)

    def _add(self, mine: OrderedDict, other: OrderedDict, index: int, values: Sequence[float],
             first: bool) -> list[Window]:
        row = np.asarray(values, dtype=float)
        if index in other:
            partner = other.pop(index)
            full = np.concatenate([row, partner] if first else [partner, row])
            return self._push(int(index), full)
        mine[int(index)] = row
        while len(mine) > self._max_pending:
            mine.popitem(last=False)
            self._dropped += 1
        return []

    def _push(self, index: int, row: np.ndarray) -> list[Window]:
        last, self._last = self._last, index
        if last is not None and index != last + 1:      # a gap or a step back ends a run of bad rows
            if index > last + 1:
                self._note("gap", last + 1, index - 1, ())
            self._bad_run = 0
        ok = np.isfinite(row)
        if not np.all(ok):
            self._nonfinite += 1
            if self._bad_run % self.length == 0:
                self._note("nonfinite", index, index, tuple(c for c, g in zip(self.columns, ok) if not g))
            self._bad_run += 1
            self._break()
            return []
        self._bad_run = 0
        if self._next is not None and index != self._next:
            if index < self._next:
                self._restarts += 1
            else:
                self._gaps += 1
            self._break()
        self._ring[self._count % self.length] = row
        self._count += 1
        self._since_window += 1
        self._rows += 1
        self._next = index + 1
        if self._count >= self.length and self._since_window >= self.hop:
            self._since_window = 0
            return [self._window(index)]
        return []

    def _note(self, kind: str, first: int, last: int, columns: tuple[str, ...]) -> None:
        start = first
        if self._next == first:       # the segment ran up to it: the next window of its cadence
            end = first - 1 + max(self.hop - self._since_window, self.length - self._count)
            start = end - self.length + 1
        self._held.append(Interruption(kind, first, last, start, columns))
        del self._held[:-MAX_INTERRUPTIONS]

    def interruptions(self) -> list[Interruption]:
        """The interruptions since the last call, in order (see the module docstring)."""
        out, self._held = self._held, []
        return out

    def _break(self) -> None:
        self._count = 0
        self._since_window = 0
        self._next = None

    def _window(self, last_index: int) -> Window:
        i = self._count % self.length
        data = np.concatenate([self._ring[i:], self._ring[:i]]) if i else self._ring.copy()
        return Window(start=last_index - self.length + 1, columns=self.columns, data=data)

    # -- state ------------------------------------------------------------------------------
    def split(self) -> None:
        """End the current segment here (e.g. an experiment switched on or off); rows waiting for
        their partner stay pending."""
        self._break()

    def reset(self) -> None:
        self._break()
        self._last, self._bad_run, self._held = None, 0, []
        self._pending_a.clear()
        self._pending_b.clear()

    @property
    def stats(self) -> BufferStats:
        return BufferStats(self._rows, self._gaps, self._nonfinite, self._restarts, self._dropped,
                           min(self._count, self.length))

