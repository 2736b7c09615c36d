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

The outer loop (`bag_record`): a bag that also holds ``outer_loop`` (OuterLoopCommand) and / or
``control/controller`` (OuterController) in the signals' namespace gives them as an `OuterLog`, read in one
more pass over the bag (a bag without them is read once, as `bag_columns` reads it). `outer_columns` joins the
commands to the rows as the ident node's `online.outer.OuterJoin` does: the command answering sample k is
applied at sample k + 1, a sample without its own command holds the previous one (counted as an issue), a
sample before the first command gets 0 (not ACTIVE). The controllers come whole (their ``a``/``b``/``c``
sequences too), each with its time; one that does not decode is kept with the reason.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Iterable, Sequence

import numpy as np

from gt_ident.bag.errors import UnknownTypeError
from gt_ident.bag.reader import (BagContents, BagError, MessageType, SignalStream, TopicInfo, decode_messages,
                                 index_bag, parse_schema, read_bag, stream_messages)
from gt_unit.profile import UnitProfile
from gt_ident.source import DataError, DataIssue, SourceColumns

__all__ = ["OUTER_COLUMNS", "OuterLog", "PublishedMessage", "bag_columns", "bag_record", "join_by_index",
           "join_by_time", "outer_columns", "pick_stream", "recorded_names"]

GT_NAMESPACE = "/gt"     # the namespace a profile names gt's own topics in
OUTER_TOPIC, CONTROLLER_TOPIC = "/outer_loop", "/control/controller"     # under the signals' namespace
#: The window columns of the outer-loop command applied at each sample (`gt_ident.online.pipeline`'s
#: ``outer_fuel``, OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN): fuel [% span], 1 if ACTIVE else 0, VIGV [deg].
OUTER_COLUMNS = ("outer_fuel", "outer_mode", "outer_vigv")
MODE_ACTIVE = 1          # OuterLoopCommand.MODE_ACTIVE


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
    return _columns(bag, profile, roles)[0]


def _columns(bag: str | Path, profile: UnitProfile, roles: Sequence[str]
             ) -> tuple[SourceColumns, BagContents, dict[str, str]]:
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
                         present=present), c, names


# -- the outer loop -------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PublishedMessage:
    """One message of a topic read whole: its time ``t`` [s] (header stamp, else log time), its fields
    (``message``, nested types as namespaces, sequences as lists; None when it did not decode) and why not."""

    t: float
    message: Any | None
    error: str = ""


@dataclass(frozen=True, eq=False)
class OuterLog:
    """The outer loop of a bag: the commands (``applied_at`` = the sample each is applied at, i.e. the one
    it answers + 1, sorted; ``fuel`` [% span], ``active`` 1/0, ``vigv`` [deg]; None without the topic), the
    controllers published in time order, and what was found wrong."""

    applied_at: np.ndarray | None
    fuel: np.ndarray
    active: np.ndarray
    vigv: np.ndarray
    controllers: tuple[PublishedMessage, ...]
    issues: tuple[DataIssue, ...] = ()


_FMT = {"bool": "?", "byte": "B", "char": "B", "uint8": "B", "int8": "b", "int16": "h", "uint16": "H",
        "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "float32": "f", "float64": "d"}


class _Reader:
    """Reads one whole CDR message (XCDR1) by its parsed type; BagError / struct.error when it does not fit."""

    def __init__(self, buf: bytes, mt: MessageType) -> None:
        if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
            raise BagError("not a CDR_LE / CDR_BE message")
        self.buf, self.mt, self.pos, self.end = buf, mt, 4, "<" if buf[1] == 1 else ">"

    def _prim(self, base: str, n: int | None = None) -> Any:
        size = struct.calcsize(_FMT[base])
        if (self.pos - 4) % size:
            self.pos += size - (self.pos - 4) % size
        count = 1 if n is None else n
        if count > len(self.buf) or self.pos + size * count > len(self.buf):
            raise BagError("CDR message shorter than its fields")
        vals = struct.unpack_from(f"{self.end}{count}{_FMT[base]}", self.buf, self.pos)
        self.pos += size * count
        return vals[0] if n is None else list(vals)

    def _one(self, base: str) -> Any:
        if base in _FMT:
            return self._prim(base)
        if base in ("string", "wstring"):
            n = self._prim("uint32") * (4 if base == "wstring" else 1)
            raw = self.buf[self.pos:self.pos + n]
            self.pos += n
            return raw.rstrip(b"\0").decode("utf-8", "replace")
        return self.fields(self.mt.deps[base])

    def fields(self, fields: Sequence[Any]) -> SimpleNamespace:
        out = {}
        for f in fields:
            if f.array is None:
                out[f.name] = self._one(f.base)
                continue
            n = self._prim("uint32") if f.array < 0 else f.array
            if n > len(self.buf):
                raise BagError(f"CDR sequence length {n} of {f.name} beyond the message")
            out[f.name] = self._prim(f.base, n) if f.base in _FMT else [self._one(f.base) for _ in range(n)]
        return SimpleNamespace(**out)


def _stamp(m: SimpleNamespace, log_time_ns: int) -> float:
    st = getattr(getattr(m, "header", None), "stamp", None)
    return float(st.sec) + 1e-9 * float(st.nanosec) if st is not None else 1e-9 * log_time_ns


def _mt(info: TopicInfo) -> MessageType:
    if info.schema is None or info.encoding != "cdr":
        raise UnknownTypeError(f"{info.name}: type {info.type or '?'}: no cdr + ros2msg schema in the bag")
    return parse_schema(info.type, info.schema)


def _controllers(info: TopicInfo | None, raw: list[tuple[int, bytes]], unit: str) -> tuple[PublishedMessage, ...]:
    """The OuterController messages whole, in log-time order (another unit's, by frame_id, left out)."""
    if info is None:
        return ()
    try:
        mt = _mt(info)
    except (UnknownTypeError, BagError) as exc:
        return tuple(PublishedMessage(1e-9 * lt, None, f"{info.name} not decoded: {exc}") for lt, _ in raw)
    out = []
    for lt, data in raw:
        try:
            m = _Reader(data, mt).fields(mt.fields)
        except (BagError, struct.error, UnicodeDecodeError, RecursionError) as exc:
            out.append(PublishedMessage(1e-9 * lt, None, f"{info.name} message at log time {1e-9 * lt:.3f} s "
                                                         f"does not decode as {info.type}: {exc}"))
            continue
        frame = getattr(getattr(m, "header", None), "frame_id", "")
        if frame in ("", unit):
            out.append(PublishedMessage(_stamp(m, lt), m))
    return tuple(out)


def _commands(info: TopicInfo | None, datas: list[bytes], unit: str, src: str
              ) -> tuple[np.ndarray | None, list[np.ndarray], list[DataIssue]]:
    """(applied-at index, [fuel, active, vigv]) of the OuterLoopCommand messages; DataError if unreadable."""
    if info is None:
        return None, [], []
    try:
        fields, units, _, bad = decode_messages(datas, _mt(info))
    except (UnknownTypeError, BagError) as exc:
        raise DataError(f"{src}: {info.name} holds the outer loop but cannot be read ({exc}): the windows' "
                        "outer-loop condition would be unknown") from None
    need = ("sample_index", "fuel_pct", "vigv_deg", "mode")
    if fields and any(k not in fields for k in need):
        raise DataError(f"{src}: {info.name} ({info.type}) lacks a field of {need}")
    issues = [DataIssue("bag_loss", "outer_loop", len(bad), float("nan"),
                        f"{len(bad)} {info.name} message(s) do not decode (dropped)")] if bad else []
    if not fields:
        return np.zeros(0, dtype=np.int64), [np.zeros(0)] * 3, issues
    mine = np.asarray([u in ("", unit) for u in units.tolist()], dtype=bool)
    at = fields["sample_index"][mine].astype(np.int64) + 1
    vals = [fields["fuel_pct"][mine], (fields["mode"][mine] == MODE_ACTIVE).astype(float), fields["vigv_deg"][mine]]
    ok = np.isfinite(vals[0]) & np.isfinite(vals[2])       # the node drops a non-finite command
    at, vals = at[ok], [v[ok] for v in vals]
    order = np.argsort(at, kind="stable")
    at, vals = at[order], [v[order] for v in vals]
    last = np.r_[at[1:] != at[:-1], True] if at.size else np.zeros(0, dtype=bool)   # a repeated one: the later
    return at[last], [v[last] for v in vals], issues


def _namespace(names: dict[str, str], topics: Sequence[str]) -> str:
    """The namespace the bag holds gt's topics in (``/gt`` unless they were read under another one)."""
    for t in topics:
        got = names.get(t, t)
        if t.startswith(GT_NAMESPACE + "/") and got != t:
            return got[: len(got) - len(t) + len(GT_NAMESPACE)]
    return GT_NAMESPACE


def _outer_log(bag: str | Path, c: BagContents, ns: str, unit: str) -> OuterLog | None:
    outer, ctrl = c.topics.get(ns + OUTER_TOPIC), c.topics.get(ns + CONTROLLER_TOPIC)
    if outer is None and ctrl is None:
        return None
    datas: list[bytes] = []
    raw: list[tuple[int, bytes]] = []
    try:
        for m in stream_messages(index_bag(bag), [t.name for t in (outer, ctrl) if t is not None]):
            if outer is not None and m.topic == outer.name:
                datas.append(m.data)
            else:
                raw.append((m.log_time_ns, m.data))
    except BagError as exc:
        raise DataError(str(exc)) from None
    at, vals, issues = _commands(outer, datas, unit, str(bag))
    empty = np.zeros(0)
    return OuterLog(at, *(vals or [empty] * 3), controllers=_controllers(ctrl, raw, unit), issues=tuple(issues))


def outer_columns(log: OuterLog, index: np.ndarray, t: np.ndarray) -> tuple[dict[str, np.ndarray], DataIssue | None]:
    """The `OUTER_COLUMNS` of rows with sample indices ``index`` (times ``t``), and the issue of the rows that
    held an earlier command (see the module docstring); empty without commands."""
    if log.applied_at is None:
        return {}, None
    idx = np.asarray(index, dtype=np.int64)
    j = np.searchsorted(log.applied_at, idx, side="right") - 1
    have = j >= 0
    cols = {name: np.where(have, v[np.maximum(j, 0)] if v.size else 0.0, 0.0)
            for name, v in zip(OUTER_COLUMNS, (log.fuel, log.active, log.vigv))}
    held = have & (log.applied_at[np.maximum(j, 0)] != idx) if log.applied_at.size else np.zeros(idx.size, bool)
    n = int(held.sum())
    issue = DataIssue("outer_held", "outer_loop", n, float(t[np.argmax(held)]),
                      "no outer-loop command answering the sample before: the previous one held (as the ident "
                      "node does)") if n else None
    return cols, issue


def bag_record(bag: str | Path, profile: UnitProfile, roles: Sequence[str]) -> tuple[SourceColumns, OuterLog | None]:
    """`bag_columns` and the bag's outer loop (`OuterLog`, None when it holds neither topic)."""
    cols, c, names = _columns(bag, profile, roles)
    ns = _namespace(names, sorted(names))
    return cols, _outer_log(bag, c, ns, profile.unit)
