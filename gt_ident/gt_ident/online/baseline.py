"""The healthy valve baseline of a unit (3.6.4), made the same way everywhere (no ROS).

Two ways in, one result:

* `profile_baseline(result, profile)`: from a valid one-window result (`gt_ident.online.pipeline.refit`) --
  the live ident node's ``~/set_baseline`` and ``auto_baseline``;
* `fit_baseline(data, profile, ...)`: the first valid window of a healthy record -- ``gt-valve-health
  --baseline`` and the fleet's baseline task (``gt-fleet valve-health``).

Either way the baseline carries the fit's parameter covariance (for the confidence band), the valve-position
axis u = f0^-1(v) of the known loop inverted on the profile's valve-map range, and the profile's confidence
level, so a verdict made online, offline or on a cluster is judged against the same curve and band.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from gt_ident.data import DataWindow, UnitData, hammerstein_windows
from gt_ident.hammerstein import (IdentificationError, KnownLoop, ValveBaseline, ValveHealth, hammerstein_config,
                                  known_loop)
from gt_ident.online.pipeline import Verdict, WindowVerdict, baseline_from, bridge_from, refit
from gt_ident.online.prognosis import HealthSample
from gt_unit.profile import UnitProfile

__all__ = ["bridges_dir", "fit_baseline", "load_bridges", "load_judged", "load_trend", "profile_baseline",
           "profile_bridge", "save_bridge", "save_judged", "save_trend"]


def profile_baseline(result: WindowVerdict, profile: UnitProfile, tau: float | None = None,
                     loop: KnownLoop | None = None) -> ValveBaseline:
    """The healthy baseline of a valid window result as the unit profile describes the unit: ``tau``
    (default the profile's ``identification.tau``), the f0 axis of ``loop`` (default the profile's known
    loop) on the valve map's u range, the profile's confidence. IdentificationError for a window without
    a valid model."""
    loop = known_loop(profile) if loop is None else loop
    return baseline_from(result, profile.identification.tau if tau is None else tau, loop,
                         u_range=profile.valve_map.u_range, confidence=profile.identification.confidence)


def profile_bridge(previous: WindowVerdict, new: WindowVerdict, profile: UnitProfile, tau: float | None = None,
                   loop: KnownLoop | None = None) -> ValveBaseline:
    """The reference of ``new``'s outer-loop condition carried over from ``previous`` (`bridge_from`), made
    as `profile_baseline` makes a baseline (tau, f0 axis, u range, confidence of the profile)."""
    loop = known_loop(profile) if loop is None else loop
    return bridge_from(previous, new, profile.identification.tau if tau is None else tau, loop,
                       u_range=profile.valve_map.u_range, confidence=profile.identification.confidence)


def fit_baseline(data: UnitData, profile: UnitProfile, length: int, hop: int, tau: float,
                 validate_fraction: float) -> tuple[ValveBaseline, WindowVerdict, DataWindow]:
    """The first valid window of healthy data -> (ValveBaseline, its WindowVerdict, its DataWindow).

    Windows of ``length`` samples every ``hop`` (`gt_ident.data.hammerstein_windows`: never across a gap)
    go through the live node's one-window pipeline (`refit`, no baseline); IdentificationError with the
    first reasons when none gives a valid model."""
    loop, cfg = known_loop(profile), hammerstein_config(profile)
    reasons = []
    for dw in hammerstein_windows(data, profile, length, hop):
        res = refit(dw.window, profile.sample_period_s, loop, cfg, None, validate_fraction)
        if res.fit is not None:
            return profile_baseline(res, profile, tau, loop), res, dw
        reasons.append(f"t {dw.t_start:.6g}..{dw.t_end:.6g} s: {res.reason}")
    if not reasons:
        reasons.append(f"no gap-free stretch of {length} samples (longest {data.longest_segment})")
    raise IdentificationError(f"{data.source}: no valid baseline window: " + "; ".join(reasons[:5]))


# -- carried references on disk (the live node's restarts) -------------------------------------------------
#: At most this many carried references are kept next to a baseline file (the oldest go first).
MAX_BRIDGES = 32
_BRIDGE_FILE = re.compile(r"^(K_o_[0-9a-f]{12}|bypass)\.json$")
LAST_JUDGED = "last_judged.json"
VALVE_TREND = "valve_trend.json"
#: A trend file holds at most this many judged windows and is refused unread above this size.
MAX_TREND_SAMPLES = 2000
MAX_TREND_BYTES = 64 << 20
TREND_FORMAT = "gt-valve-trend/1"


def bridges_dir(baseline_file: Path) -> Path:
    """Where the references carried over from ``baseline_file`` live: ``<baseline_file>.bridges/``."""
    return baseline_file.with_name(baseline_file.name + ".bridges")


def _file_name(condition: str) -> str:
    """The file of a condition's reference: ``K_o_<12 hex>.json``, ``bypass.json`` for no outer loop ACTIVE."""
    return (condition.replace(":", "_") if condition else "bypass") + ".json"


def save_bridge(folder: Path, bridge: ValveBaseline) -> Path:
    """Write one carried reference (named by its condition) atomically; keeps at most MAX_BRIDGES."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / _file_name(bridge.outer_loop)
    if not _BRIDGE_FILE.match(path.name):
        raise IdentificationError(f"not a carried reference: condition {bridge.outer_loop!r}")
    tmp = bridge.save(folder / (path.name + ".tmp"))
    os.replace(tmp, path)
    files = sorted((p for p in folder.iterdir() if _BRIDGE_FILE.match(p.name)), key=lambda p: p.stat().st_mtime)
    for old in files[:-MAX_BRIDGES]:
        old.unlink(missing_ok=True)
    return path


def load_bridges(folder: Path) -> tuple[dict[str, ValveBaseline], list[str]]:
    """The carried references in ``folder`` by condition, and what was refused (a file whose name is not its
    condition, a corrupt file); only regular files named like ``K_o_<12 hex>.json`` or ``bypass.json`` directly in
    it are read."""
    out: dict[str, ValveBaseline] = {}
    refused: list[str] = []
    if not folder.is_dir():
        return out, refused
    names = sorted(p for p in folder.iterdir() if _BRIDGE_FILE.match(p.name))[: 4 * MAX_BRIDGES]
    for p in names:
        if p.is_symlink() or not p.is_file():
            refused.append(f"{p.name}: not a regular file")
            continue
        try:
            b = ValveBaseline.load(p)
        except IdentificationError as exc:
            refused.append(str(exc))
            continue
        if _file_name(b.outer_loop) != p.name:
            refused.append(f"{p.name}: holds condition {b.outer_loop!r}")
            continue
        out[b.outer_loop] = b
    return out, refused


def save_judged(folder: Path, r: WindowVerdict) -> None:
    """The last window compared with a reference (what a restarted node carries the reference from)."""
    h = r.health
    if h is None:
        return
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"start": int(r.start), "end": int(r.end), "outer_loop": r.outer_loop, "v": h.v.tolist(),
           "delta_psi": h.delta_psi.tolist(), "psi": h.psi.tolist(), "std": h.std.tolist(), "band_complete": bool(h.band_complete),
           "tau": float(h.tau), "confidence": float(h.confidence), "verdict": r.verdict.value}
    tmp = folder / (LAST_JUDGED + ".tmp")
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, folder / LAST_JUDGED)


def load_judged(folder: Path) -> WindowVerdict | None:
    """`save_judged`'s window back (its health holds v, Delta Psi, Psi_2, std; the rest is NaN), or None if
    absent or malformed, or saved without Psi_2 (whose scale a carried reference needs): a restarted node then
    waits for its own first judged window."""
    p = folder / LAST_JUDGED
    try:
        if p.is_symlink() or not p.is_file() or p.stat().st_size > (4 << 20):
            return None
        doc = json.loads(p.read_text())
        v, d, psi, s = (np.asarray(doc[k], dtype=float) for k in ("v", "delta_psi", "psi", "std"))
        key, start, end = str(doc["outer_loop"]), int(doc["start"]), int(doc["end"])
        tau, conf = float(doc["tau"]), float(doc["confidence"])
        verdict = Verdict(doc["verdict"])
    except (OSError, ValueError, TypeError, KeyError):
        return None
    ok = (v.ndim == 1 and 2 <= v.size <= 100_000 and d.shape == v.shape == s.shape == psi.shape and len(key) <= 64
          and all(np.all(np.isfinite(a)) for a in (v, d, psi, s)) and np.all(np.diff(v) > 0) and np.all(s >= 0))
    if not ok:
        return None
    a = np.abs(d)
    i = int(np.argmax(a))
    nan = np.full(v.size, np.nan)
    health = ValveHealth(v=v, delta_psi=d, psi=psi, max_abs=float(a[i]), argmax_v=float(v[i]), tau=tau,
                         contaminated=verdict is Verdict.FAULT, u=nan, band=nan, std=s, confidence=conf,
                         argmax_u=float("nan"), exceeds_tau=bool(a[i] >= tau), significant=False,
                         min_detectable=float("nan"), band_complete=bool(doc.get("band_complete", False)))
    return WindowVerdict(start, end, verdict, "restored", None, health, float("nan"), 0.0, outer_loop=key)


def save_trend(folder: Path, samples: Sequence[HealthSample]) -> Path:
    """The judged windows of the valve-health trend (`gt_ident.online.prognosis.HealthSample`), written
    atomically; the newest MAX_TREND_SAMPLES at most."""
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"format": TREND_FORMAT, "samples": [s.as_json() for s in list(samples)[-MAX_TREND_SAMPLES:]]}
    tmp = folder / (VALVE_TREND + ".tmp")
    tmp.write_text(json.dumps(doc))
    path = folder / VALVE_TREND
    os.replace(tmp, path)
    return path


def load_trend(folder: Path) -> tuple[list[HealthSample], str]:
    """`save_trend`'s windows back in time order, and why the file was refused ("" when it was read or is
    absent; then the list is empty): not a regular file (a symlink), above MAX_TREND_BYTES, not JSON of that
    format, a malformed window, more than MAX_TREND_SAMPLES."""
    p = folder / VALVE_TREND
    if not p.exists() and not p.is_symlink():
        return [], ""
    try:
        if p.is_symlink() or not p.is_file():
            return [], f"{p}: not a regular file"
        size = p.stat().st_size
        if size > MAX_TREND_BYTES:
            return [], f"{p}: {size} bytes, above {MAX_TREND_BYTES}"
        doc = json.loads(p.read_text())
        if not isinstance(doc, dict) or doc.get("format") != TREND_FORMAT or not isinstance(doc.get("samples"), list):
            return [], f"{p}: not a valve-trend file ({TREND_FORMAT})"
        if len(doc["samples"]) > MAX_TREND_SAMPLES:
            return [], f"{p}: {len(doc['samples'])} windows, above {MAX_TREND_SAMPLES}"
        samples = [HealthSample.from_json(d) for d in doc["samples"]]
    except (OSError, ValueError, TypeError, KeyError, AttributeError, RecursionError) as exc:
        return [], f"{p}: {exc}"
    return sorted(samples, key=lambda s: s.t), ""
