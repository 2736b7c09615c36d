"""OPC UA values into gt samples: each value gets a sample index from its source timestamp, rows come out in order.

Two ways in: `Assembler.update` takes one role's value as a data change notification brings it, and
`Assembler.sample` takes a whole row read at once (what the bridge does every sample, on the plant's
sample-time tag). `Assembler.ready` hands back, in index order, the rows that are done: a whole row at once,
a row of updates when every role has a value at its index or when a value has arrived for an index more than
``lateness_samples`` beyond it (the newest value seen, not the newest complete row: a tag whose value does
not change sends no notification, so a complete row could be waited for forever). Rows go out in order: a
complete row waits behind an earlier one that is still in time. Roles without a value are NaN and
listed in ``missing``; values of Bad quality (Uncertain ones under ``uncertain="bad"``), non-finite or not
numbers are NaN and listed in ``bad`` with the reason in ``reasons``.

Indexing. The sample index is ``floor((source_ts - epoch) / period - phase + 0.5)`` (halves round up), the
epoch the first source timestamp seen. ``phase`` (in periods, within +-0.5) is the mean offset of the stamps
from the grid points they were given (the first ``PHASE_SAMPLES`` averaged, then followed with gain
1/``PHASE_SAMPLES``), so a first stamp that came early or late does not shift every later index: stamps
jittered by up to +-30 % of a period land on their own index, however the first one fell. A whole row is
one sample: a row stamped later than the previous row and past the previous row's grid point gets the next
index even when its stamp rounds onto the previous one (a first stamp 0.3 period late and a second 0.3
early are two samples), but never more than one ahead of where its stamp rounds to (a caller reading
faster than the period does not run the index ahead of time). Updates have no such rule (one tag may
change twice within a period), so there the second stamp must lie within half a period of the first
stamp's grid. A gap makes the index jump (a gap of 50 samples: the index moves by 51);
nothing is filled in, interpolated or repeated: the gap is in ``counts`` (``gaps``, ``gap_samples``).

Time going back, duplicates, late values:

* a stamp equal to the newest of its role (``update``) or of the previous row (``sample``) is a duplicate:
  dropped, counted in ``duplicates``; an update for an index that already has that role replaces it (the
  newer value wins) and is counted too;
* a stamp *earlier* than the newest of its role or row means the server's clock or state restarted: the
  rows pending are closed (released as they are by the next `ready`), a new epoch starts at that stamp and
  its first index is the old newest index + 2, so the restart reads as a gap of at least one sample and no
  window spans it unnoticed (``restarts``);
* a value whose index was already released is dropped (``late``);
* a value without a usable stamp (None, NaN, Inf) cannot be placed: dropped (``unstamped``).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping, Sequence

from gt_plant.errors import PlantError
from gt_plant.quality import UNCERTAIN_POLICIES, Quality, describe

__all__ = ["PHASE_SAMPLES", "Assembler", "AssemblerCounts", "Row"]

#: Stamps averaged into the phase estimate before it follows with gain 1/PHASE_SAMPLES.
PHASE_SAMPLES = 20
_EMPTY: Mapping[str, str] = MappingProxyType({})


@dataclass(frozen=True)
class Row:
    """One gt sample: ``values`` by role (NaN where missing or bad), which roles are bad or missing and why.

    ``stamp_s`` is the source timestamp (of a whole row, or the earliest of its updates); ``uncertain``
    lists roles whose Uncertain value was used (``uncertain="good"``); ``reasons`` says why each bad role is.
    """

    sample_index: int
    stamp_s: float
    values: Mapping[str, float]
    bad: tuple[str, ...]
    missing: tuple[str, ...]
    uncertain: tuple[str, ...] = ()
    reasons: Mapping[str, str] = field(default_factory=lambda: _EMPTY)

    @property
    def good(self) -> bool:
        """Every role has a usable value."""
        return not self.bad and not self.missing


@dataclass(frozen=True)
class AssemblerCounts:
    """What the assembler did, for /diagnostics (see the module docstring for each kind)."""

    rows: int
    incomplete_rows: int
    bad_rows: int
    gaps: int
    gap_samples: int
    late: int
    duplicates: int
    restarts: int
    unstamped: int


@dataclass(frozen=True)
class _Entry:
    value: float
    reason: str | None
    uncertain: bool
    stamp_s: float


@dataclass
class _Slot:
    entries: dict[str, _Entry] = field(default_factory=dict)
    closed: bool = False
    stamp_s: float | None = None


class Assembler:
    """Turns per-role values or whole rows with source timestamps into ordered `Row` s (module docstring)."""

    def __init__(self, roles: Sequence[str], sample_period_s: float, uncertain: str = "bad",
                 lateness_samples: int = 2) -> None:
        self._roles = _check_roles(roles)
        self._period = _check_period(sample_period_s)
        if uncertain not in UNCERTAIN_POLICIES:
            raise PlantError(f"uncertain must be one of {list(UNCERTAIN_POLICIES)}, got {uncertain!r}")
        if isinstance(lateness_samples, bool) or not isinstance(lateness_samples, int) or lateness_samples < 0:
            raise PlantError(f"lateness_samples must be an int >= 0, got {lateness_samples!r}")
        self._policy = uncertain
        self._lateness = lateness_samples
        self._epoch: float | None = None
        self._base = 0
        self._phase = 0.0
        self._phase_n = 0
        self._slots: dict[int, _Slot] = {}
        self._released: int | None = None
        self._newest: int | None = None
        self._role_ts: dict[str, float] = {}
        self._row_ts: float | None = None
        self._n = dict.fromkeys(AssemblerCounts.__dataclass_fields__, 0)

    @property
    def roles(self) -> tuple[str, ...]:
        return self._roles

    @property
    def epoch_s(self) -> float | None:
        """The source timestamp of index ``base`` of the current epoch (None before the first value)."""
        return self._epoch

    @property
    def phase(self) -> float:
        """The learnt offset of the stamps from the epoch's grid, in periods."""
        return self._phase

    @property
    def pending(self) -> int:
        """Rows not yet released."""
        return len(self._slots)

    @property
    def counts(self) -> AssemblerCounts:
        return AssemblerCounts(**self._n)

    def update(self, role: str, value: Any, source_ts_s: float | None, status_code: Any) -> None:
        """One role's value, its source timestamp [s] and its OPC UA status code (a data change)."""
        if role not in self._roles:
            raise PlantError(f"unknown role {role!r}; the assembler has {list(self._roles)}")
        ts = self._stamp(source_ts_s)
        if ts is None:
            return
        newest = self._role_ts.get(role)
        if newest is not None and ts == newest:
            self._n["duplicates"] += 1
            return
        if newest is not None and ts < newest:
            self._restart(ts)
        self._role_ts[role] = ts
        self._put(self._index(ts), {role: self._entry(value, status_code, ts)}, ts, closed=False)

    def sample(self, ts_s: float | None, values: Mapping[str, tuple[Any, Any]]) -> None:
        """A whole row read at once: its stamp [s] and role -> (value, status code); absent roles are missing."""
        unknown = sorted(str(r) for r in values if r not in self._roles)
        if unknown:
            raise PlantError(f"unknown role(s) {unknown}; the assembler has {list(self._roles)}")
        ts = self._stamp(ts_s)
        if ts is None:
            return
        if self._row_ts is not None and ts == self._row_ts:
            self._n["duplicates"] += 1
            return
        if self._row_ts is not None and ts < self._row_ts:
            self._restart(ts)
        self._row_ts = ts
        position = self._position(ts)
        index = math.floor(position + 0.5)
        if index == self._newest and position > index:
            index += 1                # later than the previous row's grid point: the next sample
        entries = {r: self._entry(v, s, ts) for r, (v, s) in values.items()}
        self._put(index, entries, ts, closed=True)

    def ready(self) -> list[Row]:
        """The rows that are done, in index order (see the module docstring); each is handed out once."""
        out = []
        while self._slots:
            index = min(self._slots)
            slot = self._slots[index]
            done = slot.closed or len(slot.entries) == len(self._roles)
            if not done and self._newest - index <= self._lateness:
                break
            out.append(self._release(index, self._slots.pop(index)))
        return out

    def flush(self) -> list[Row]:
        """Every pending row, in index order, as it is (at shutdown or before a deliberate restart)."""
        return [self._release(i, self._slots.pop(i)) for i in sorted(self._slots)]

    # --- internals --------------------------------------------------------------------------------------

    def _stamp(self, ts: Any) -> float | None:
        if ts is None or (isinstance(ts, numbers.Real) and not isinstance(ts, bool) and not math.isfinite(ts)):
            self._n["unstamped"] += 1
            return None
        if isinstance(ts, bool) or not isinstance(ts, numbers.Real):
            raise PlantError(f"a source timestamp is seconds (a number), got {type(ts).__name__} {ts!r}")
        ts = float(ts)
        if self._epoch is None:
            self._epoch = ts
        return ts

    def _position(self, ts: float) -> float:
        return self._base + (ts - self._epoch) / self._period - self._phase

    def _index(self, ts: float) -> int:
        return math.floor(self._position(ts) + 0.5)

    def _track(self, ts: float, index: int) -> None:
        offset = min(0.5, max(-0.5, (ts - self._epoch) / self._period - (index - self._base)))
        self._phase_n += 1
        self._phase += (offset - self._phase) / min(self._phase_n, PHASE_SAMPLES)   # stays in [-0.5, 0.5]

    def _restart(self, ts: float) -> None:
        for slot in self._slots.values():
            slot.closed = True
        self._base = (self._newest if self._newest is not None else -1) + 2
        self._epoch, self._phase, self._phase_n = ts, 0.0, 0
        self._role_ts.clear()
        self._row_ts = None
        self._n["restarts"] += 1

    def _entry(self, value: Any, status: Any, ts: float) -> _Entry:
        try:
            q = Quality.of(status)
        except PlantError:
            return _Entry(math.nan, f"unreadable status code {status!r}", False, ts)
        if q is Quality.BAD or (q is Quality.UNCERTAIN and self._policy == "bad"):
            return _Entry(math.nan, describe(status), False, ts)
        if isinstance(value, str) or not isinstance(value, numbers.Real):
            return _Entry(math.nan, f"value of type {type(value).__name__} is not a number", False, ts)
        if not math.isfinite(value):
            return _Entry(math.nan, f"value {float(value)} is not finite", False, ts)
        return _Entry(float(value), None, q is Quality.UNCERTAIN, ts)

    def _put(self, index: int, entries: Mapping[str, _Entry], ts: float, closed: bool) -> None:
        if self._released is not None and index <= self._released:
            self._n["late"] += 1
            return
        slot = self._slots.setdefault(index, _Slot())
        self._n["duplicates"] += sum(1 for r in entries if r in slot.entries)
        slot.entries.update(entries)
        if closed:
            slot.closed, slot.stamp_s = True, ts
        self._newest = index if self._newest is None else max(self._newest, index)
        self._track(ts, index)

    def _release(self, index: int, slot: _Slot) -> Row:
        e = slot.entries
        values = MappingProxyType({r: e[r].value if r in e else math.nan for r in self._roles})
        bad = tuple(r for r in self._roles if r in e and e[r].reason is not None)
        missing = tuple(r for r in self._roles if r not in e)
        uncertain = tuple(r for r in self._roles if r in e and e[r].uncertain)
        stamp = slot.stamp_s if slot.stamp_s is not None else min(x.stamp_s for x in e.values())
        if self._released is not None and index > self._released + 1:
            self._n["gaps"] += 1
            self._n["gap_samples"] += index - self._released - 1
        self._released = index
        self._n["rows"] += 1
        self._n["incomplete_rows"] += bool(missing)
        self._n["bad_rows"] += bool(bad)
        return Row(index, stamp, values, bad, missing, uncertain, MappingProxyType({r: e[r].reason for r in bad}))


def _check_roles(roles: Sequence[str]) -> tuple[str, ...]:
    if isinstance(roles, str) or not isinstance(roles, Sequence):
        raise PlantError(f"roles must be a sequence of role names, got {roles!r}")
    out = tuple(roles)
    if not out or not all(isinstance(r, str) and r for r in out):
        raise PlantError(f"roles must be non-empty strings (at least one), got {list(out)!r}")
    if len(set(out)) != len(out):
        raise PlantError(f"roles repeat: {sorted({r for r in out if out.count(r) > 1})}")
    return out


def _check_period(period: Any) -> float:
    if isinstance(period, bool) or not isinstance(period, numbers.Real) or not math.isfinite(period) or period <= 0:
        raise PlantError(f"sample_period_s must be a finite number > 0, got {period!r}")
    return float(period)
