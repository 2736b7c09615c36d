"""Offline views (core, no rclpy): a recorded bag into a `DashboardState`, a gt-fleet result folder into trends.

A bag is read with gt's own reader (`gt_ident.bag`: crash-tolerant, hostile-file safe) and each message is
decoded with rosbags' CDR deserializer from the message definitions stored in the bag itself, so the page
shows exactly what was recorded (strings, ΔΨ curves and all). Long bags are thinned evenly to the state's
capacity (never interpolated); how many rows were left out is reported. A ValveHealth recorded before it had
the trend fields shows no trend.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from gt_ident.bag import BagError, iter_messages, scan_bag
from gt_ident.dashboard.state import Curve, DashboardState, Plant, as_tuple, band_at, trend_of

_SEP = re.compile(r"^={10,}\s*$", re.M)


@dataclass(frozen=True)
class BagView:
    """What was loaded: rows per stream, rows left out by thinning, topics not shown."""

    bag: str
    rows: Mapping[str, int]
    thinned: Mapping[str, int]
    skipped: Mapping[str, str]


def _typestore(topics) -> object:
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    ts = get_typestore(Stores.ROS2_JAZZY)
    for info in topics.values():
        if not info.schema or info.encoding != "cdr":
            continue
        parts = _SEP.split(info.schema)
        types = {}
        try:
            types.update(get_types_from_msg(parts[0], info.type))
            for part in parts[1:]:
                head, _, body = part.strip().partition("\n")
                if head.startswith("MSG: "):
                    types.update(get_types_from_msg(body, head[5:].strip()))
            ts.register({k: v for k, v in types.items() if k not in ts.types})
        except Exception:         # noqa: BLE001 - a broken definition only hides that topic
            continue
    return ts


def _decode(ts, data: bytes | memoryview, typename: str) -> object:
    """One CDR message. rclpy serializes a message with an empty sequence of 8-byte elements into a buffer up
    to 4 bytes per such sequence longer than its content (the tail is not part of the message), which rosbags
    refuses as a size mismatch: such a message is decoded from its content alone, the tail bounded by the
    sequences the type has."""
    from rosbags.interfaces import Nodetype
    from rosbags.serde import SerdeError

    try:
        return ts.deserialize_cdr(data, typename)
    except SerdeError as exc:
        if "size mismatch" not in str(exc):
            raise
        msgdef = ts.get_msgdef(typename)
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        message, pos = func(memoryview(data)[4:], 0, msgdef.cls, ts)
        n_seq = sum(1 for _, desc in msgdef.fields if desc[0] == Nodetype.SEQUENCE)
        if not (0 <= len(data) - 4 - pos <= 4 * n_seq + 7):
            raise
        return message


def _norm(name: str) -> str:
    return name if "/msg/" in name else name.replace("/", "/msg/", 1)


def _stamp(m) -> float:
    return float(m.header.stamp.sec) + 1e-9 * float(m.header.stamp.nanosec)


def _level(x) -> int:
    return int(x[0]) if isinstance(x, (bytes, bytearray)) else int(x)


def _rows(kind: str, m) -> tuple[str, float, dict] | None:
    t = _stamp(m) if hasattr(m, "header") else math.nan
    if kind == "TurbineSignals":
        return "signals", t, dict(n_gp=m.n_gp_pct, speed_ref=m.speed_ref_pct, t5=m.t5_k, t5_ref=m.t5_ref_k,
                                  fuel=m.fuel_demand_pct, vigv=m.vigv_cmd_deg, load_fraction=m.load_fraction,
                                  load_mw=m.load_power_mw)
    if kind == "Excitation":
        return "excitation", t, dict(r_e=m.r_e_pct, u_e1=m.u_e1_pct, u_e2=m.u_e2_deg, omega_d=m.omega_d_mw)
    if kind == "OuterLoopCommand":
        return "outer", t, dict(fuel=m.fuel_pct, vigv=m.vigv_deg)
    if kind == "ControllerStatus":
        return "mode", t, dict(mode=m.mode, load_fraction=m.load_fraction,
                               design_load_fraction=m.design_load_fraction)
    return None


def curve_from(m) -> Curve:
    return Curve(t=_stamp(m), window=(int(m.window_start), int(m.window_end)), v=as_tuple(m.v),
                 delta_psi=as_tuple(m.delta_psi), band=as_tuple(getattr(m, "band", None)),
                 verdict=int(m.verdict), reason=str(m.reason), max_abs=float(m.max_abs_delta_psi),
                 tau=float(m.tau), argmax_v=float(getattr(m, "argmax_v", math.nan)),
                 argmax_u=float(getattr(m, "argmax_u", math.nan)))


def load_bag(bag: str | Path, state: DashboardState, progress: Callable[[int], None] | None = None) -> BagView:
    """Fill ``state`` from a bag (raises `BagError` for a bag that cannot be read at all)."""
    topics, _, _ = scan_bag(bag)
    ts = _typestore(topics)
    kinds = {name: _norm(info.type).rsplit("/", 1)[-1] for name, info in topics.items()}
    wanted = [n for n, k in kinds.items() if k in ("TurbineSignals", "Excitation", "OuterLoopCommand",
                                                   "ControllerStatus", "ValveHealth", "GeneralizedPlant",
                                                   "DiagnosticArray")]
    skipped = {n: f"type {topics[n].type} is not shown" for n in topics if n not in wanted}
    _, msgs, _ = iter_messages(bag, topics=wanted)
    per_stream: dict[str, list[tuple[float, dict]]] = {}
    for i, raw in enumerate(msgs):
        kind = kinds[raw.topic]
        try:
            m = _decode(ts, raw.data, _norm(topics[raw.topic].type))
        except Exception:          # noqa: BLE001 - one undecodable message is skipped and counted
            skipped[raw.topic] = "some messages could not be decoded"
            continue
        row = _rows(kind, m)
        if kind == "TurbineSignals":
            state.name_unit(m.header.frame_id)
        if row is not None:
            per_stream.setdefault(row[0], []).append((row[1], row[2]))
            if kind == "ControllerStatus":
                state.set_control(mode=int(m.mode), reason=str(m.reason), enabled=bool(m.enabled),
                                  sigma=as_tuple(m.sigma), design_load_fraction=m.design_load_fraction,
                                  load_fraction=m.load_fraction)
        elif kind == "ValveHealth":
            c = curve_from(m)
            per_stream.setdefault("health", []).append((c.t, dict(
                max_abs=c.max_abs, tau=c.tau, band=band_at(c), verdict=c.verdict, argmax_v=c.argmax_v,
                argmax_u=c.argmax_u, detectable=float(getattr(m, "min_detectable", math.nan)))))
            state.set_curve(c)
            state.set_trend(trend_of(m))
        elif kind == "GeneralizedPlant":
            state.set_plant(Plant(float(m.load_fraction), int(m.n_x), bool(m.stable), float(m.max_abs_eig),
                                  as_tuple(m.fit_pct)))
        elif kind == "DiagnosticArray":
            for st in m.status:
                state.set_diagnostic(str(st.hardware_id), str(st.name), _level(st.level), str(st.message))
        if progress is not None and i % 10000 == 0:
            progress(i)
    rows, thinned = {}, {}
    for stream, items in per_stream.items():
        cap = state.capacity(stream)
        keep = np.unique(np.linspace(0, len(items) - 1, cap).round().astype(int)) if len(items) > cap else \
            np.arange(len(items))
        for k in keep:
            t, vals = items[int(k)]
            state.append(stream, t, **vals)
        rows[stream], thinned[stream] = int(keep.size), len(items) - int(keep.size)
    if not per_stream and not state.since().diagnostics:
        raise BagError(f"{bag}: no gt topic to show (topics: {sorted(topics)})")
    return BagView(str(bag), rows, thinned, skipped)
