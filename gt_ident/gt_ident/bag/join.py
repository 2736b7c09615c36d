"""Signals of one unit from several topics of a bag, joined into rows (no ROS).

Where every topic carries gt's ``sample_index`` (TurbineSignals, Excitation) the join is exact on the
index. Elsewhere (e.g. one ``std_msgs/Float64`` topic per signal, as many systems log) rows are joined by
time: header stamp, or log time where there is no header. The rows are those of the speed's topic; a
sample of another topic joins a row when it lies within the profile's ``join_tolerance_s`` (default half
a sample period) of it, each sample at most once (the nearest row). A row that some signal lacks is a gap,
never interpolated (`DataIssue` "unmatched").

A profile names gt's own topics as under the default namespace (``/gt/signals``); a bag recorded in another
unit's namespace holds them there (``/plant2/signals``). Such a bag is read under that namespace when exactly one
namespace holds every topic asked for (`recorded_names`); otherwise the error names the topics the bag has.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from gt_ident.bag.reader import BagContents, BagError, SignalStream, index_bag, read_bag
from gt_unit.profile import UnitProfile
from gt_ident.source import DataError, DataIssue, SourceColumns

__all__ = ["join_by_time", "join_by_index", "bag_columns", "pick_stream", "recorded_names"]

GT_NAMESPACE = "/gt"     # the namespace a profile names gt's own topics in


def join_by_time(t_rows: np.ndarray, t_other: np.ndarray, tol: float) -> np.ndarray:
    """For each row time, the position of the nearest ``t_other`` sample within ``tol`` (-1: none).

    ``t_other`` need not be sorted; each other sample joins at most one row (the nearest one)."""
    t_rows, t_other = np.asarray(t_rows, dtype=float), np.asarray(t_other, dtype=float)
    out = np.full(t_rows.size, -1, dtype=np.int64)
    if t_rows.size == 0 or t_other.size == 0:
        return out
    order = np.argsort(t_other, kind="stable")
    ts = t_other[order]
    pos = np.searchsorted(ts, t_rows)
    lo, hi = np.clip(pos - 1, 0, ts.size - 1), np.clip(pos, 0, ts.size - 1)
    d_lo, d_hi = np.abs(t_rows - ts[lo]), np.abs(ts[hi] - t_rows)
    best = np.where(d_hi < d_lo, hi, lo)
    dist = np.minimum(d_lo, d_hi)
    ok = np.isfinite(dist) & (dist <= tol)
    cand = np.nonzero(ok)[0]
    if cand.size:                      # one row per other sample: keep the nearest row
        key = best[cand]
        by = np.lexsort((dist[cand], key))
        first = np.r_[True, key[by][1:] != key[by][:-1]]
        keep = cand[by][first]
        out[keep] = order[best[keep]]
    return out


def join_by_index(idx_rows: np.ndarray, idx_other: np.ndarray) -> np.ndarray:
    """Exact join on sample_index: the position of each row's index in ``idx_other`` (-1: absent)."""
    order = np.argsort(idx_other, kind="stable")
    s = idx_other[order]
    pos = np.clip(np.searchsorted(s, idx_rows), 0, max(s.size - 1, 0))
    hit = (s.size > 0) & (s[pos] == idx_rows) if s.size else np.zeros(idx_rows.size, dtype=bool)
    return np.where(hit, order[pos], -1)


def pick_stream(streams: Sequence[SignalStream], topic: str, unit: str, source: str) -> SignalStream:
    """The stream of ``topic`` for ``unit`` (header.frame_id); a topic with one unit (or none) is taken as is."""
    got = [s for s in streams if s.topic == topic]
    if not got:
        raise DataError(f"{source}: no readable message on {topic}")
    mine = [s for s in got if s.unit == unit]
    if mine:
        return mine[0]
    if len(got) == 1:
        return got[0]
    raise DataError(f"{source}: {topic} holds units {sorted(s.unit for s in got)}, none is the profile's {unit!r}")


def recorded_names(names: Iterable[str], topics: Sequence[str]) -> dict[str, str]:
    """Each of ``topics`` (as a profile names them) -> the name a bag holding ``names`` has it under: as named,
    or, for gt's own ``/gt/...`` topics that the bag lacks, under the one other namespace that holds all of
    them (``/gt/signals`` -> ``/plant2/signals``). Where no namespace or several do, the names stay as given."""
    names = set(names)
    same = {t: t for t in topics}
    gt = [t for t in topics if t.startswith(GT_NAMESPACE + "/")]
    if not gt or all(t in names for t in topics):
        return same
    leaves = [t[len(GT_NAMESPACE):] for t in gt]
    spaces = {n[: -len(leaves[0])] for n in names if n.endswith(leaves[0]) and len(n) > len(leaves[0])}
    fits = sorted(ns for ns in spaces if ns.startswith("/") and all(ns + leaf in names for leaf in leaves))
    if len(fits) != 1:
        return same
    return {**same, **{t: fits[0] + leaf for t, leaf in zip(gt, leaves)}}


def _read(bag: str | Path, topics: list[str]) -> tuple[BagContents, dict[str, str]]:
    """The topics' messages and the names they were read under (`recorded_names`); DataError if absent."""
    try:
        return read_bag(bag, topics=topics), {t: t for t in topics}
    except BagError as exc:
        first = DataError(str(exc))
    try:
        names = recorded_names(index_bag(bag).topics, topics)
    except BagError:
        raise first from None
    if all(a == b for a, b in names.items()):
        raise first from None
    try:
        return read_bag(bag, topics=sorted(set(names.values()))), names
    except BagError as exc:
        raise DataError(str(exc)) from None


def bag_columns(bag: str | Path, profile: UnitProfile, roles: Sequence[str]) -> SourceColumns:
    """The profile's roles from a bag, joined into rows (module docstring); `gt_ident.data.load_data` checks them."""
    src = str(bag)
    fields = profile.topic_fields(tuple(roles))
    topics = sorted({tp for tp, _ in fields.values()})
    c, names = _read(bag, topics)
    streams = {tp: pick_stream(c.streams, names[tp], profile.unit, src) for tp in topics}
    for role, (tp, fld) in fields.items():
        if fld not in streams[tp].fields:
            raise DataError(f"{src}: {tp} ({streams[tp].type}) has no numeric field {fld!r} for {role}; "
                            f"fields: {sorted(streams[tp].fields)}")
    master = streams[fields["speed"][0] if "speed" in fields else topics[0]]
    exact = all(s.index is not None for s in streams.values())
    tol = profile.join_tolerance_s
    raw, present, issues = {}, np.ones(len(master), dtype=bool), []
    for role, (tp, fld) in fields.items():
        s = streams[tp]
        if s is master:
            raw[role] = s.signal(fld)
            continue
        pos = join_by_index(master.index, s.index) if exact else join_by_time(master.t, s.t, tol)
        miss = pos < 0
        raw[role] = np.where(miss, np.nan, s.signal(fld)[np.maximum(pos, 0)])
        present &= ~miss
        if miss.any():
            how = "sample_index" if exact else f"a stamp within {tol:g} s"
            issues.append(DataIssue("unmatched", role, int(miss.sum()), float(master.t[np.argmax(miss)]),
                                    f"no {tp} sample with {how} of the row: gap, never interpolated"))
    for loss in c.losses:
        issues.append(DataIssue("bag_loss", "bag", 1, float("nan"), loss.describe()))
    return SourceColumns(src, master.t, raw, index=master.index if exact else None, issues=tuple(issues),
                         present=present)
