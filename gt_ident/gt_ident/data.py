"""One unit's signals from any source (bag, CSV, Parquet), checked and cut into gap-free segments (no ROS).

    data = load_data("export.csv", profile)         # or a bag folder / .mcap file
    print(data.report())                            # gaps, duplicated / non-monotone stamps, NaN, out of range
    for w in hammerstein_windows(data, profile, 3000, 1500):
        result = gt_ident.online.pipeline.refit(w, profile.sample_period_s, loop, cfg, baseline)

Every problem in the data is *found and reported* (`DataIssue`) and becomes a segment break; nothing is
interpolated, a window never spans a break. Data that cannot be used at all (a missing column, a sample
period that is not the profile's, a signal whose values say it is in another unit) raise `DataError`.

Windows for chapter 3 carry the columns `gt_ident.online.pipeline.window_data` reads, in gt's own
semantics (TurbineSignals.speed_ref_pct includes r_e): ``n_gp`` = speed, ``fuel_demand`` = fuel command,
``u_e1`` = fuel-command excitation (0 if not logged), ``r_e`` and ``speed_ref`` from the profile's roles:

* speed_excitation logged: r_e is it; speed_ref gets r_e added unless it ``includes_excitation``;
* speed_ref ``includes_excitation`` and no separate excitation (a historian logs the reference C11 sees):
  the set point is the median of the reference over the window (constant within a window), r_e = ref - it.
  The controller error r - y = ref - speed is exact either way;
* neither: r_e = 0 (the excitation must then be the fuel-command excitation).

The outer loop: ``load_data(..., outer_loop=True)`` of a bag that holds gt_control's ``outer_loop`` and
``control/controller`` topics (`gt_ident.bag.join.bag_record`) also gives the outer-loop command applied at
each row (``UnitData.outer``: the window columns ``outer_fuel``, ``outer_mode``, ``outer_vigv``, joined on the
sample index as the ident node joins them) and the controllers published (``UnitData.controllers``, with
their times); each window then carries both, the controllers published up to its last sample in
``DataWindow.controllers``. A source without those topics gives neither: its windows are what they were.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Iterator, Mapping

import numpy as np

from gt_ident.windows import Window
from gt_ident.bag import OuterLog, PublishedMessage, bag_columns, bag_record, outer_columns, table_columns
from gt_unit.profile import ROLES, UnitProfile
from gt_ident.source import DataError, DataIssue, SourceColumns

__all__ = ["DataError", "DataIssue", "UnitData", "assemble", "assemble_columns", "chapter3_columns", "chapter3_roles",
           "hammerstein_windows", "iter_hammerstein_windows", "load_data",
           "PLAUSIBLE", "TABLE_SUFFIXES"]

TABLE_SUFFIXES = (".csv", ".txt", ".parquet", ".pq")

#: Plausible median of a signal in its canonical unit; a median outside says the profile's unit is wrong.
PLAUSIBLE: Mapping[str, tuple[float, float]] = MappingProxyType({
    "speed": (20.0, 150.0), "span": (-10.0, 110.0), "temperature": (150.0, 2500.0), "pressure": (1.0, 1e5),
    "angle": (-180.0, 180.0), "power": (-10.0, 2000.0), "fraction": (-0.1, 1.2)})
#: Roles that are deviations around zero (no plausibility test on their median).
DEVIATION_ROLES = ("speed_excitation", "fuel_excitation", "vigv_excitation", "load_disturbance", "excitation_active")


@dataclass(frozen=True, eq=False)
class UnitData:
    """Rows of one unit: time ``t`` [s], ``index`` (sample index), ``values`` role -> canonical units,
    ``segments`` (start, stop) row ranges that are gap-free and valid, and the issues found; from a bag with
    the outer loop, ``outer`` (window column -> the command applied at each row) and ``controllers``
    (the OuterController messages published, in time order); both empty otherwise."""

    source: str
    unit: str
    sample_period_s: float
    t: np.ndarray
    index: np.ndarray
    values: Mapping[str, np.ndarray]
    valid: np.ndarray
    segments: tuple[tuple[int, int], ...]
    issues: tuple[DataIssue, ...]
    outer: Mapping[str, np.ndarray] = dataclasses.field(default_factory=lambda: MappingProxyType({}))
    controllers: tuple[PublishedMessage, ...] = ()

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def longest_segment(self) -> int:
        return max((b - a for a, b in self.segments), default=0)

    def report(self) -> str:
        lines = [f"{self.source}: unit {self.unit}, {len(self)} rows, {len(self.segments)} gap-free segment(s), "
                 f"longest {self.longest_segment} samples at {self.sample_period_s:g} s"]
        lines += [f"  {i.describe()}" for i in self.issues]
        return "\n".join(lines)


# -- checks ---------------------------------------------------------------------------------------
def _issue(kind: str, role: str, mask: np.ndarray, t: np.ndarray, detail: str) -> DataIssue | None:
    n = int(np.count_nonzero(mask))
    if n == 0:
        return None
    first = float(t[np.argmax(mask)]) if t.size else float("nan")
    return DataIssue(kind, role, n, first, detail)


def _time_breaks(t: np.ndarray, dt: float, tol: float) -> tuple[np.ndarray, np.ndarray, list[DataIssue]]:
    """(keep rows, break before row k, issues) from the time stamps alone (rows in file order)."""
    n = t.size
    keep = np.isfinite(t)
    issues = [_issue("non_finite", "time", ~keep, np.where(keep, t, np.nan), "rows without a time stamp dropped")]
    t = np.where(keep, t, -np.inf)
    brk = np.zeros(n, dtype=bool)
    if n > 1:
        step = np.diff(t)
        step[~keep[1:] | ~keep[:-1]] = np.nan
        dup = step == 0
        keep[1:] &= ~dup                                      # the later of two equal stamps goes
        back = step < 0
        gap = step > dt + tol
        irregular = np.isfinite(step) & ~dup & ~back & ~gap & (np.abs(step - dt) > tol)
        brk[1:] = back | gap | irregular | dup | ~np.isfinite(step)
        tt = t[1:]
        issues += [
            _issue("duplicate", "time", dup, tt, "duplicated time stamp: the later row dropped, segment broken"),
            _issue("non_monotone", "time", back, tt, "time steps back: segment broken (rows never reordered)"),
            _issue("gap", "time", gap, tt, f"{int(np.nansum(np.round(step[gap] / dt) - 1)) if gap.any() else 0} "
                                           "missing sample(s): segment broken, never interpolated"),
            _issue("irregular", "time", irregular, tt, f"step differs from {dt:g} s by more than {tol:g} s: "
                                                       "segment broken"),
        ]
    return keep, brk, [i for i in issues if i is not None]


def _value_checks(values: Mapping[str, np.ndarray], profile: UnitProfile, t: np.ndarray,
                  present: np.ndarray) -> tuple[np.ndarray, list[DataIssue]]:
    ok = np.ones(t.size, dtype=bool)
    issues = []
    for role, v in values.items():
        bad = ~np.isfinite(v) & present
        issues.append(_issue("non_finite", role, bad, t, "NaN/Inf or missing: row unusable, segment broken"))
        ok &= ~bad
        rng = profile.signal(role).range
        if rng is not None:
            out = np.isfinite(v) & ((v < rng[0]) | (v > rng[1]))
            issues.append(_issue("out_of_range", role, out, t, f"outside [{rng[0]:g}, {rng[1]:g}] "
                                 f"{profile.signal(role).canonical_unit}: row unusable, segment broken"))
            ok &= ~out
    return ok, [i for i in issues if i is not None]


def _plausible(values: Mapping[str, np.ndarray], profile: UnitProfile, source: str) -> None:
    for role, v in values.items():
        quantity = ROLES[role][0]
        if role in DEVIATION_ROLES or quantity not in PLAUSIBLE:
            continue
        fin = v[np.isfinite(v)]
        if fin.size == 0:
            raise DataError(f"{source}: {profile.signal(role).describe()}: no finite value at all")
        med = float(np.median(fin))
        lo, hi = PLAUSIBLE[quantity]
        if not lo <= med <= hi:
            s = profile.signal(role)
            raise DataError(f"{source}: {s.describe()}: median {med:.6g} {s.canonical_unit} after conversion is "
                            f"not a plausible {quantity} ({lo:g}..{hi:g} {s.canonical_unit}): wrong unit in the "
                            f"profile (it says {s.unit!r})?")


def _segments(ok: np.ndarray, brk: np.ndarray) -> tuple[tuple[int, int], ...]:
    """(start, stop) of the runs of ``ok`` rows, cut before every row with ``brk``."""
    n = ok.size
    if n == 0:
        return ()
    cut = np.r_[True, brk[1:] | ~ok[:-1]]
    starts = np.nonzero(ok & cut)[0]
    ends = np.nonzero(ok & np.r_[cut[1:], True] | ok & np.r_[~ok[1:], True])[0] + 1
    return tuple((int(a), int(b)) for a, b in zip(starts, ends))


def assemble(source: str, profile: UnitProfile, t: np.ndarray, raw: Mapping[str, np.ndarray],
             index: np.ndarray | None = None, extra_issues: tuple[DataIssue, ...] = (),
             present: np.ndarray | None = None) -> UnitData:
    """Convert ``raw`` (role -> values in the profile's units) and check everything (module docstring).

    With ``index`` (gt's sample_index) the index is the exact segmentation; else the time stamps are.
    ``present`` marks rows where every role had a sample (a join); others are gaps, reported by the caller.
    """
    t = np.asarray(t, dtype=float)
    dt, tol = profile.sample_period_s, profile.join_tolerance_s
    _check_period(t, dt, tol, source)
    if index is None:
        keep, brk, issues = _time_breaks(t, dt, tol)
    else:
        index = np.asarray(index, dtype=np.int64)
        keep = np.isfinite(t)
        brk = np.r_[False, np.diff(index) != 1]
        issues = [i for i in [_issue("gap", "sample_index", brk, t, "sample_index jumps: segment broken")] if i]
    sel = np.nonzero(keep)[0]
    t, brk = t[sel], brk[sel]
    brk[1:] |= np.diff(sel) > 1           # dropped rows break the segment at the next kept row
    pres = np.ones(t.size, dtype=bool) if present is None else np.asarray(present, dtype=bool)[sel]
    values = {r: profile.signal(r).to_canonical(np.asarray(v, dtype=float)[sel]) for r, v in raw.items()}
    _plausible(values, profile, source)
    ok, vissues = _value_checks(values, profile, t, pres)
    ok &= pres
    if index is None:
        idx = np.r_[0, np.cumsum(np.round(np.diff(t) / dt))].astype(np.int64) if t.size else np.zeros(0, np.int64)
    else:
        idx = index[sel]
    return UnitData(source, profile.unit, dt, t, idx, MappingProxyType(values), ok, _segments(ok, brk),
                    tuple(issues) + tuple(extra_issues) + tuple(vissues))


def _check_period(t: np.ndarray, dt: float, tol: float, source: str) -> None:
    fin = t[np.isfinite(t)]
    if fin.size < 2:
        raise DataError(f"{source}: fewer than 2 time-stamped rows")
    step = np.diff(fin)
    step = step[step > 0]
    if step.size == 0:
        raise DataError(f"{source}: every time stamp is the same")
    med = float(np.median(step))
    if abs(med - dt) > tol:
        raise DataError(f"{source}: sampled every {med:.6g} s (median step), the profile says sample_period_s "
                        f"{dt:g} s: wrong time unit or wrong profile?")


# -- sources --------------------------------------------------------------------------------------
def load_data(path: str | Path, profile: UnitProfile, roles: tuple[str, ...] | None = None,
              outer_loop: bool = False) -> UnitData:
    """A bag (folder or .mcap), CSV or Parquet file of one unit, as the profile describes it.

    ``roles`` limits what is read (default: every role of the profile); with ``outer_loop`` a bag's
    outer loop too (module docstring).
    """
    p = Path(path)
    if not p.exists():
        raise DataError(f"{p}: no such file or folder")
    roles = tuple(profile.signals) if roles is None else tuple(roles)
    profile.require(*roles)
    if p.is_file() and p.suffix.lower() in TABLE_SUFFIXES:
        return assemble_columns(table_columns(p, profile, roles), profile)
    if not outer_loop:
        return assemble_columns(bag_columns(p, profile, roles), profile)
    cols, log = bag_record(p, profile, roles)
    data = assemble_columns(cols, profile)
    return data if log is None else with_outer(data, log, cols.index is not None)


def with_outer(data: UnitData, log: OuterLog, by_index: bool) -> UnitData:
    """``data`` with the outer loop of its bag (DataError when commands cannot be joined: no sample index)."""
    if log.applied_at is not None and not by_index:
        raise DataError(f"{data.source}: the bag holds outer-loop commands but its signals carry no sample_index "
                        "to join them on")
    cols, held = outer_columns(log, data.index, data.t)
    issues = data.issues + log.issues + ((held,) if held is not None else ())
    return dataclasses.replace(data, outer=MappingProxyType(cols), controllers=log.controllers, issues=issues)


def assemble_columns(cols: SourceColumns, profile: UnitProfile) -> UnitData:
    """`assemble` on what a reader returned."""
    return assemble(cols.source, profile, cols.t, cols.raw, index=cols.index, extra_issues=cols.issues,
                    present=cols.present)


# -- chapter-3 windows ----------------------------------------------------------------------------
CHAPTER3_ROLES = ("speed", "speed_ref", "fuel_command")
OPTIONAL_CHAPTER3_ROLES = ("speed_excitation", "fuel_excitation", "load_fraction")


def chapter3_roles(profile: UnitProfile) -> tuple[str, ...]:
    """The roles chapter 3 reads from this unit's data."""
    return CHAPTER3_ROLES + tuple(r for r in OPTIONAL_CHAPTER3_ROLES if profile.has(r))


def chapter3_columns(values: Mapping[str, np.ndarray], profile: UnitProfile) -> dict[str, np.ndarray]:
    """Role arrays of one window (canonical units) -> the columns `pipeline.window_data` reads
    (n_gp, speed_ref incl. r_e, fuel_demand, r_e, u_e1[, load_fraction]); see the module docstring.
    For the live node as well: buffer the profile's roles, then call this on each window."""
    ref = np.asarray(values["speed_ref"], dtype=float)
    n = ref.size
    if "speed_excitation" in values:
        r_e = np.asarray(values["speed_excitation"], dtype=float)
        ref_incl = ref if profile.speed_ref_includes_excitation else ref + r_e
    elif profile.speed_ref_includes_excitation:
        r_e = ref - np.median(ref)
        ref_incl = ref
    else:
        r_e, ref_incl = np.zeros(n), ref
    cols = {"n_gp": np.asarray(values["speed"], dtype=float), "speed_ref": ref_incl,
            "fuel_demand": np.asarray(values["fuel_command"], dtype=float), "r_e": r_e,
            "u_e1": np.asarray(values["fuel_excitation"], dtype=float) if "fuel_excitation" in values else np.zeros(n)}
    if "load_fraction" in values:
        cols["load_fraction"] = np.asarray(values["load_fraction"], dtype=float)
    return cols


@dataclass(frozen=True)
class DataWindow:
    """A chapter-3 window of a source plus where it is in time, and the outer-loop controllers published up
    to its last sample (empty: none known)."""

    window: Window
    t_start: float
    t_end: float
    controllers: tuple[PublishedMessage, ...] = ()


def hammerstein_windows(data: UnitData, profile: UnitProfile, length: int, hop: int) -> list[DataWindow]:
    """Windows of ``length`` rows every ``hop`` rows inside each gap-free segment (never across a break)."""
    return list(iter_hammerstein_windows(data, profile, length, hop))


def iter_hammerstein_windows(data: UnitData, profile: UnitProfile, length: int, hop: int) -> Iterator[DataWindow]:
    """`hammerstein_windows` one at a time: memory of one window, not of every (overlapping) window of a
    long record (a month at 10 Hz cut 8192/4096 would be twice the data). Argument errors are raised here,
    not at the first ``next``."""
    if length < 2 or hop < 1:
        raise ValueError(f"window length must be >= 2 and hop >= 1, got {length}, {hop}")
    missing = [r for r in CHAPTER3_ROLES if r not in data.values]
    if missing:
        raise DataError(f"{data.source}: chapter 3 needs role(s) {missing}")
    return _windows(data, profile, length, hop)


def _windows(data: UnitData, profile: UnitProfile, length: int, hop: int) -> Iterator[DataWindow]:
    for a, b in data.segments:
        for s in range(a, b - length + 1, hop):
            cols = chapter3_columns({r: x[s:s + length] for r, x in data.values.items()}, profile)
            cols.update({c: x[s:s + length] for c, x in data.outer.items()})
            names = tuple(cols)
            w = Window(start=int(data.index[s]), columns=names, data=np.column_stack([cols[c] for c in names]))
            t1 = float(data.t[s + length - 1])
            yield DataWindow(w, float(data.t[s]), t1, tuple(m for m in data.controllers if m.t <= t1))
