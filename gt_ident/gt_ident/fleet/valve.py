"""Fleet valve-health tasks (chapter 3 trended over time): one task per unit, on a Dask worker.

Every window of a file goes through ``gt_ident.online.pipeline.screened_refit`` -- the one-window pipeline
of the live ident node behind the excitation screen -- against the unit's healthy baseline (3.6.4), in time
order through one valve monitor (`gt_ident.online.monitor`, `window_rows`): a window under another outer-loop
condition is judged against the reference carried over from the last judged window, as the node does.
`unit_task` takes a unit's files in time order (each file's first time stamp, kept under ``DIR/tasks`` by its
content hash) through one monitor, so a reference carried over in one file goes on in the next (`Carry`):
the files of one unit are judged one after the other, as the node would have seen them, while the units run
in parallel. A task takes file paths, reads the data itself (`gt_ident.fleet.source`) and returns one row per window
(a judged window's row also holds its ΔΨ curve, ``dpsi_v`` / ``dpsi`` / ``dpsi_std`` / ``dpsi_std_ref``, the sample of the
unit's trend, `sample_of_row`);
The data are read as the unit profile describes them by ``gt_ident.data.load_data`` (CSV, Parquet or bag;
checked: gaps, duplicated stamps, NaN, out of range and wrong units break segments or refuse the file) and
cut by ``gt_ident.data.hammerstein_windows`` -- the same readers ``gt-valve-health`` uses. A task's rows are
also written atomically under its key (`gt_ident.fleet.store`), with what it carries on to the unit's next
file (``<key>.carry/``: the carried references and the last judged window), so a rerun (or a retry after a
worker died) reuses them; a file's key holds the key of the file before it, so a changed or new earlier
file recomputes the later ones. A file that cannot be read is one ``failed`` row with the reason.
No ROS, no Dask here: the functions are plain and the engine (`gt_ident.fleet.engine`) maps them.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from gt_ident.data import DataWindow, chapter3_roles, hammerstein_windows, iter_hammerstein_windows, load_data
from gt_ident.fleet.store import load_rows, save_rows, task_key, task_path, write_atomic
from gt_ident.fleet.unit import FleetUnit
from gt_ident.hammerstein import IdentificationError, OuterFuelPath, ValveBaseline
from gt_ident.online import (Carry, HealthSample, MonitorSettings, MonitorUnit, ValveMonitor, WindowVerdict,
                             bridges_dir, judged_sample, load_bridges, load_judged, record_baseline, save_bridge,
                             save_judged)

FAILED = "failed"


@dataclass(frozen=True)
class WindowConfig:
    """How windows are cut and validated; None takes the unit profile's ``identification`` default (the
    node's ``window_length`` / ``window_hop`` / ``validate_fraction``)."""

    length: int | None = None
    hop: int | None = None
    validate_fraction: float | None = None

    def __post_init__(self) -> None:
        if (self.length is not None and self.length < 2) or (self.hop is not None and self.hop < 1) or (
                self.validate_fraction is not None and not 0.0 <= self.validate_fraction < 1.0):
            raise ValueError(f"window length >= 2, hop >= 1, 0 <= validate_fraction < 1; got {self}")

    def resolve(self, unit: FleetUnit) -> "WindowConfig":
        ident = unit.profile().identification
        return WindowConfig(ident.window if self.length is None else self.length,
                            ident.hop if self.hop is None else self.hop,
                            ident.validate_fraction if self.validate_fraction is None else self.validate_fraction)


@dataclass(frozen=True)
class BaselineResult:
    """The unit's healthy baseline (None if none could be made) and where it came from / why not."""

    unit: str
    baseline: ValveBaseline | None
    note: str
    key: str


def row_schema():
    import pyarrow as pa

    ts = pa.timestamp("ms", tz="UTC")
    return pa.schema([("unit", pa.string()), ("source", pa.string()), ("content_hash", pa.string()),
                      ("window_start", pa.int64()), ("window_end", pa.int64()), ("start_time", ts),
                      ("end_time", ts), ("verdict", pa.string()), ("reason", pa.string()),
                      ("max_abs_dpsi", pa.float64()), ("argmax_w", pa.float64()), ("argmax_u", pa.float64()),
                      ("band", pa.float64()), ("tau", pa.float64()), ("fit_pct", pa.float64()),
                      ("converged", pa.bool_()), ("status", pa.string()), ("skipped", pa.bool_()),
                      ("seconds", pa.float64()), ("dpsi_v", pa.list_(pa.float64())),
                      ("dpsi", pa.list_(pa.float64())), ("dpsi_std", pa.list_(pa.float64())),
                      ("dpsi_std_ref", pa.list_(pa.float64()))])


def _ms(t: float | None) -> int | None:
    return None if t is None or not math.isfinite(t) else int(round(t * 1000.0))


def _health_fields(r: WindowVerdict) -> dict:
    h = r.health
    if h is None:
        return {"max_abs_dpsi": None, "argmax_w": None, "argmax_u": None, "band": None, "tau": None}
    b = np.asarray(h.band, dtype=float)               # confidence band half-width per cell (3.6.4)
    band = float(b[int(np.argmax(np.abs(h.delta_psi)))]) if b.size else None
    au = float(h.argmax_u)
    return {"max_abs_dpsi": float(h.max_abs), "argmax_w": float(h.argmax_v),
            "argmax_u": au if np.isfinite(au) else None, "band": band, "tau": float(h.tau)}


_CURVE = ("dpsi_v", "dpsi", "dpsi_std", "dpsi_std_ref")


def _curve_fields(s: HealthSample | None) -> dict:
    """The ΔΨ curve of a judged window (None for the others)."""
    if s is None:
        return dict.fromkeys(_CURVE)
    return {"dpsi_v": s.v.tolist(), "dpsi": s.delta_psi.tolist(), "dpsi_std": s.std.tolist(),
            "dpsi_std_ref": None if s.std_ref is None else s.std_ref.tolist()}


def window_row(unit: str, source: str, digest: str, r: WindowVerdict, t0: float, t1: float) -> dict:
    """The table row of one window verdict."""
    return {"unit": unit, "source": source, "content_hash": digest, "window_start": int(r.start),
            "window_end": int(r.end), "start_time": _ms(t0), "end_time": _ms(t1), "verdict": r.verdict.value,
            "reason": r.reason, **_health_fields(r), "fit_pct": None if math.isnan(r.fit_pct) else float(r.fit_pct),
            "converged": None if not r.status else r.converged, "status": r.status or None,
            "skipped": r.fit is None and r.reason.startswith("skipped:"), "seconds": float(r.seconds),
            **_curve_fields(judged_sample(0.5 * (t0 + t1), r.verdict, r.health))}


def sample_of_row(row: dict) -> HealthSample | None:
    """The trend's sample of a table row (as `Table.to_pylist` gives it): the judged window's ΔΨ curve at
    the middle of the window [s] (what a slowly growing deposit was on average in it); None for a row
    without one."""
    if row.get("dpsi") is None or row["end_time"] is None or row["start_time"] is None:
        return None
    t0, t1 = (t.timestamp() if isinstance(t, datetime) else float(t) / 1000.0
              for t in (row["start_time"], row["end_time"]))
    t = 0.5 * (t0 + t1)
    ref = row.get("dpsi_std_ref")
    return HealthSample(t, np.asarray(row["dpsi_v"], dtype=float), np.asarray(row["dpsi"], dtype=float),
                        np.asarray(row["dpsi_std"], dtype=float), float(row["tau"]),
                        None if ref is None else np.asarray(ref, dtype=float))


def failed_row(unit: str, source: str, reason: str, digest: str = "", seconds: float = 0.0) -> dict:
    empty = {k: None for k in ("window_start", "window_end", "start_time", "end_time", "max_abs_dpsi", "argmax_w",
                               "argmax_u", "band", "tau", "fit_pct", "converged", "status", *_CURVE)}
    return {"unit": unit, "source": source, "content_hash": digest, **empty, "verdict": FAILED,
            "reason": reason, "skipped": False, "seconds": float(seconds)}


def content_hash(path: str | Path, chunk: int = 1 << 20) -> str:
    """sha256 of a file's bytes, or of a bag folder's files (names and bytes, sorted), streamed."""
    p = Path(path)
    files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(p) if p.is_dir() else f.name).encode() + b"\0")
        with open(f, "rb") as fh:
            while block := fh.read(chunk):
                h.update(block)
    return h.hexdigest()


def iter_windows(path: str | Path, unit: FleetUnit, length: int, hop: int, lazy: bool = False):
    """The chapter-3 windows (`gt_ident.data.DataWindow`) of one data source of ``unit``: a list, or with
    ``lazy`` an iterator holding one window at a time."""
    prof = unit.profile()
    data = load_data(path, prof, chapter3_roles(prof), outer_loop=True)
    return (iter_hammerstein_windows if lazy else hammerstein_windows)(data, prof, length, hop)


def _task_config(unit: FleetUnit, win: WindowConfig, baseline_key: str) -> dict:
    return {"unit": unit.config_doc(), "window": win.__dict__, "baseline": baseline_key}


def file_rows(path: str, unit: FleetUnit, baseline: ValveBaseline | None, win: WindowConfig,
              digest: str = "", label: str | None = None, carry: Carry | None = None) -> tuple[list[dict], Carry]:
    """Every window of one file through the live node's pipeline and valve monitor (no caching), going on
    from ``carry`` (what the unit's file before left); the rows and what this file leaves."""
    windows = iter_windows(path, unit, win.length, win.hop, lazy=True)
    mon = unit_monitor(unit, baseline, carry)
    rows = window_rows(unit, baseline, windows, win, label or str(path), digest, monitor=mon)
    if not rows:
        raise ValueError(f"{Path(path).name}: no window of {win.length} gap-free valid samples")
    return rows, mon.carry()


def unit_monitor(unit: FleetUnit, baseline: ValveBaseline | None, carry: Carry | None = None) -> ValveMonitor:
    """The unit's valve monitor (the node's default settings at the profile's tau) from ``baseline``."""
    prof = unit.profile()
    mon = ValveMonitor(MonitorUnit.of(prof), MonitorSettings(tau=prof.identification.tau))
    if baseline is not None:
        mon.install(baseline, "fleet baseline")
        if carry is not None:
            mon.resume(carry)
    return mon


def window_rows(unit: FleetUnit, baseline: ValveBaseline | None, windows: Iterable[DataWindow], win: WindowConfig,
                label: str, digest: str = "", outer: Sequence[OuterFuelPath] = (),
                monitor: ValveMonitor | None = None) -> list[dict]:
    """The rows of one unit's windows in time order (`gt_ident.data.DataWindow`), judged by one valve monitor
    (`gt_ident.online.monitor`, as the live node and ``gt-valve-health`` judge them; ``monitor``, default a
    new `unit_monitor`) behind the excitation screen: a window under another outer-loop condition gets the
    reference carried over from the last judged window within the unit's ``bridge_max_gap_s`` (the node's
    default). ``outer``: the controllers published around the windows (default: those each window of a bag
    brings)."""
    mon = unit_monitor(unit, baseline) if monitor is None else monitor
    return [window_row(unit.name, label, digest, mon.assess(dw, win.validate_fraction, outer, screen=True).result,
                       dw.t_start, dw.t_end) for dw in windows]


def archive_task(path: str, unit: FleetUnit, base: BaselineResult, win: WindowConfig, out: str,
                 label: str | None = None) -> list[dict]:
    """Rows of one archive file on its own (nothing carried in from another file); reuses the finished result with the same key. Never raises for a bad
    file: that is a ``failed`` row with the reason."""
    t0 = time.perf_counter()
    label = label or str(path)
    try:
        win = win.resolve(unit)
        digest = content_hash(path)
        key = task_key("valve-health", digest, _task_config(unit, win, base.key))
        where = task_path(out, key)
        cached = load_rows(where, row_schema())
        if cached is not None:
            return [dict(r, source=label) for r in cached]
        rows = file_rows(path, unit, base.baseline, win, digest, label)[0]
        save_rows(where, rows, row_schema())
        return rows
    except (IdentificationError, OSError, ValueError, MemoryError) as exc:
        return [failed_row(unit.name, label, f"{type(exc).__name__}: {exc}", seconds=time.perf_counter() - t0)]


def baseline_task(path: str, unit: FleetUnit, win: WindowConfig, out: str) -> BaselineResult:
    """The unit's healthy baseline: the first valid window of its baseline file, with its covariance band
    at the profile's confidence (`gt_ident.online.baseline.fit_baseline`, as ``gt-valve-health``); saved as
    ``DIR/baselines/<unit>-<key>.json``. Never raises for bad data."""
    try:
        win = win.resolve(unit)
        digest = content_hash(path)
        key = task_key("baseline", digest, _task_config(unit, win, ""))
        where = Path(out) / "baselines" / f"{unit.name}-{key}.json"
        if where.is_file():
            try:
                return BaselineResult(unit.name, ValveBaseline.load(where), f"reused {where.name}", key)
            except IdentificationError:
                pass
        prof = unit.profile()
        data = load_data(path, prof, chapter3_roles(prof), outer_loop=True)
        base, res, _ = record_baseline(data, prof, win.length, win.hop, prof.identification.tau,
                                       win.validate_fraction)
        write_atomic(where, base.save)
        return BaselineResult(unit.name, base, f"window {res.start}..{res.end} of {Path(path).name} "
                              f"(fit {res.fit_pct:.1f} %)", key)
    except (IdentificationError, OSError, ValueError, MemoryError) as exc:
        return BaselineResult(unit.name, None, f"baseline {Path(path).name} unusable: {type(exc).__name__}: {exc}",
                              "none")


# -- a unit's files in time order ----------------------------------------------------------------------
_TASK_ERRORS = (IdentificationError, OSError, ValueError, MemoryError)


def first_time(path: str, unit: FleetUnit, digest: str, out: str) -> float:
    """The first time stamp [s] of a file's data (kept as ``DIR/tasks/start-<digest>.json``); ValueError /
    OSError when it cannot be read."""
    where = Path(out) / "tasks" / f"start-{digest[:32]}.json"
    try:
        return float(json.loads(where.read_text())["t"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    prof = unit.profile()
    data = load_data(path, prof, chapter3_roles(prof))
    if not len(data):
        raise ValueError(f"{Path(path).name}: no rows")
    t = float(data.t[0])
    write_atomic(where, lambda tmp: Path(tmp).write_text(json.dumps({"t": t})))
    return t


def save_carry(folder: Path, c: Carry) -> None:
    """What a file leaves for the unit's next one: carried references, last judged window, its span."""
    folder.mkdir(parents=True, exist_ok=True)
    for b in c.bridges:
        save_bridge(folder, b)
    if c.last_judged is not None and c.span_s is not None:
        save_judged(folder, c.last_judged)
        write_atomic(folder / "span.json", lambda tmp: Path(tmp).write_text(json.dumps(list(c.span_s))))
    write_atomic(folder / "done.json", lambda tmp: Path(tmp).write_text("{}"))


def load_carry(folder: Path) -> Carry | None:
    """`save_carry`'s state back; None if it is absent or incomplete (the file is then judged again)."""
    if not (folder / "done.json").is_file():
        return None
    bridges, refused = load_bridges(folder)
    judged = load_judged(folder)
    try:
        span = tuple(float(x) for x in json.loads((folder / "span.json").read_text())) if judged else None
    except (OSError, ValueError, TypeError):
        return None
    if refused or (span is not None and len(span) != 2):
        return None
    return Carry(tuple(bridges.values()), judged, span)


def _ordered(paths: Sequence[str], labels: Sequence[str], unit: FleetUnit, out: str
             ) -> tuple[list[tuple[float, str, str, str]], list[dict]]:
    """(first time, label, path, digest) of the readable files in time order, and failed rows for the rest."""
    good, failed = [], []
    for path, label in zip(paths, labels):
        t0 = time.perf_counter()
        try:
            digest = content_hash(path)
            good.append((first_time(path, unit, digest, out), label, path, digest))
        except _TASK_ERRORS as exc:
            failed.append(failed_row(unit.name, label, f"{type(exc).__name__}: {exc}",
                                     seconds=time.perf_counter() - t0))
    return sorted(good), failed


def _one_file(path: str, label: str, digest: str, unit: FleetUnit, base: BaselineResult, win: WindowConfig,
              key: str, out: str, carry: Carry) -> tuple[list[dict], Carry]:
    where = task_path(out, key)
    cached, left = load_rows(where, row_schema()), load_carry(bridges_dir(where))
    if cached is not None and left is not None:
        return [dict(r, source=label) for r in cached], left
    rows, left = file_rows(path, unit, base.baseline, win, digest, label, carry)
    save_carry(bridges_dir(where), left)
    save_rows(where, rows, row_schema())
    return rows, left


def unit_task(paths: Sequence[str], unit: FleetUnit, base: BaselineResult, win: WindowConfig, out: str,
              labels: Sequence[str] | None = None) -> list[dict]:
    """Rows of every archive file of one unit, the files in time order through one valve monitor (module
    docstring); each file's rows and what it carries on are reused under its key. Never raises for a bad
    file: that is a ``failed`` row with the reason, and the next file goes on from the one before it."""
    labels = list(paths) if labels is None else list(labels)
    try:
        win = win.resolve(unit)
    except _TASK_ERRORS as exc:
        return [failed_row(unit.name, lab, f"{type(exc).__name__}: {exc}") for lab in labels]
    files, rows = _ordered(paths, labels, unit, out)
    carry, after = Carry(), ""
    for _, label, path, digest in files:
        t0 = time.perf_counter()
        key = task_key("valve-health", digest, {**_task_config(unit, win, base.key), "after": after})
        after = key
        try:
            got, carry = _one_file(path, label, digest, unit, base, win, key, out, carry)
            rows += got
        except _TASK_ERRORS as exc:
            rows.append(failed_row(unit.name, label, f"{type(exc).__name__}: {exc}", digest,
                                   time.perf_counter() - t0))
    return rows
