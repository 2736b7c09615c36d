"""What the fleet jobs need to know about a unit, from its unit profile (no ROS, no gt_sim).

`FleetUnit` is the small, picklable part of a unit profile a fleet task uses: the sample period, the
known speed controller K(q) (3.2), the nominal valve map f0 as a monotone table, which data column holds
each signal role, the Hammerstein settings and the threshold tau. `load_unit` reads it from a profile
YAML. This module is the one place to swap when the project-wide ``gt_ident.profile.load_profile``
lands: it then only translates that profile into a `FleetUnit`.

Profile keys read here (SI or stated units)::

    unit: unit-a
    sample_period_s: 0.1
    speed_controller: {num: [..], den: [..]}     # K(z) from speed error [%] to fuel demand [% span]
    valve_map: {u_pct: [..], w: [..]}            # f0, strictly increasing
    signals: {n_gp: col, speed_ref: col, fuel_demand: col, load_fraction: col, r_e: col, u_e1: col,
              sample_index: col, time: col}      # time in s since the UNIX epoch
    hammerstein: {n_a: 3, n_b: 2, n_e: 5, M: 9, td: 1, max_iter: 10}
    tau: 0.02
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.interpolate import PchipInterpolator

from gt_ident.hammerstein.fit import HammersteinConfig
from gt_ident.hammerstein.model import IdentificationError, KnownLoop
from gt_ident.online.pipeline import EXCITATION_COLUMNS, SIGNAL_COLUMNS

#: Signal roles a valve-health window needs, plus the row keys.
ROLES = SIGNAL_COLUMNS + EXCITATION_COLUMNS
KEYS = ("sample_index", "time")
_HAMMERSTEIN_KEYS = ("n_a", "n_b", "n_e", "M", "td", "max_iter")
MAX_PROFILE_BYTES = 1 << 20


class ProfileError(ValueError):
    """A unit profile that cannot be used (missing key, wrong type, non-monotone map, ...)."""


@dataclass(frozen=True)
class FleetUnit:
    """The fleet view of one unit profile (see module docstring)."""

    name: str
    dt: float
    k_num: tuple[float, ...]
    k_den: tuple[float, ...]
    f0_u: tuple[float, ...]
    f0_w: tuple[float, ...]
    columns: dict[str, str] = field(hash=False)
    hammerstein: HammersteinConfig = HammersteinConfig()
    tau: float = 0.02

    def known_loop(self) -> KnownLoop:
        """K(q) in powers of q^-1 (strictly proper when deg num < deg den) and f0, f0' from the table
        (monotone cubic, so f0' is continuous for the Levenberg-Marquardt gradients)."""
        num = np.trim_zeros(np.asarray(self.k_num, dtype=float), "f")
        den = np.asarray(self.k_den, dtype=float)
        num = np.zeros(1) if num.size == 0 else num
        if num.size > den.size:
            raise IdentificationError("controller K(z) must be proper")
        f0 = PchipInterpolator(np.asarray(self.f0_u), np.asarray(self.f0_w), extrapolate=True)
        return KnownLoop(num=np.concatenate([np.zeros(den.size - num.size), num]), den=den, f0=f0,
                         df0=f0.derivative())

    def config_doc(self) -> dict:
        """Everything that changes a result (for the task keys)."""
        h = self.hammerstein
        return {"dt": self.dt, "k_num": list(self.k_num), "k_den": list(self.k_den), "f0_u": list(self.f0_u),
                "f0_w": list(self.f0_w), "columns": dict(sorted(self.columns.items())), "tau": self.tau,
                "hammerstein": {k: getattr(h, k) for k in _HAMMERSTEIN_KEYS}}


def _floats(doc: dict, key: str, where: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in doc[key])
    except (KeyError, TypeError, ValueError) as exc:
        raise ProfileError(f"{where}.{key}: a list of numbers is required ({exc})") from exc
    if not vals or not all(math.isfinite(v) for v in vals):
        raise ProfileError(f"{where}.{key}: must be a non-empty list of finite numbers")
    return vals


def _section(doc: dict, key: str) -> dict:
    sec = doc.get(key)
    if not isinstance(sec, dict):
        raise ProfileError(f"profile needs a mapping '{key}'")
    return sec


def unit_from_dict(doc: dict, name: str | None = None) -> FleetUnit:
    """`FleetUnit` from a parsed profile (ProfileError with the reason when unusable)."""
    if not isinstance(doc, dict):
        raise ProfileError("a unit profile is a YAML mapping")
    try:
        dt = float(doc["sample_period_s"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ProfileError(f"sample_period_s: a positive number is required ({exc})") from exc
    if not (math.isfinite(dt) and dt > 0):
        raise ProfileError(f"sample_period_s must be finite and > 0, got {dt}")
    k = _section(doc, "speed_controller")
    vm = _section(doc, "valve_map")
    u, w = _floats(vm, "u_pct", "valve_map"), _floats(vm, "w", "valve_map")
    if len(u) != len(w) or len(u) < 4 or np.any(np.diff(u) <= 0) or np.any(np.diff(w) <= 0):
        raise ProfileError("valve_map: u_pct and w need >= 4 points of equal length, both strictly increasing")
    sig = _section(doc, "signals")
    missing = [r for r in ROLES + KEYS if not isinstance(sig.get(r), str) or not sig.get(r)]
    if missing:
        raise ProfileError(f"signals: no column named for {', '.join(missing)}")
    hdoc = doc.get("hammerstein", {}) or {}
    if not isinstance(hdoc, dict) or set(hdoc) - set(_HAMMERSTEIN_KEYS):
        raise ProfileError(f"hammerstein: only {', '.join(_HAMMERSTEIN_KEYS)} may be set")
    try:
        cfg = HammersteinConfig(**{key: int(v) for key, v in hdoc.items()},
                                u_range=(float(u[0]), float(u[-1])))
        tau = float(doc.get("tau", 0.02))
    except (IdentificationError, TypeError, ValueError) as exc:
        raise ProfileError(f"hammerstein/tau: {exc}") from exc
    if not (math.isfinite(tau) and tau > 0):
        raise ProfileError(f"tau must be finite and > 0, got {tau}")
    unit = FleetUnit(name=str(name or doc.get("unit") or "unit"), dt=dt, k_num=_floats(k, "num", "speed_controller"),
                     k_den=_floats(k, "den", "speed_controller"), f0_u=u, f0_w=w,
                     columns={r: sig[r] for r in ROLES + KEYS}, hammerstein=cfg, tau=tau)
    try:
        unit.known_loop()
    except IdentificationError as exc:
        raise ProfileError(f"speed_controller: {exc}") from exc
    return unit


def load_unit(path: str | Path, name: str | None = None) -> FleetUnit:
    """Read a unit profile YAML (at most 1 MiB) into a `FleetUnit`."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_PROFILE_BYTES:
            raise ProfileError(f"{p}: profile larger than {MAX_PROFILE_BYTES} bytes")
        doc = yaml.safe_load(p.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ProfileError(f"cannot read profile {p}: {exc}") from exc
    try:
        return unit_from_dict(doc, name)
    except ProfileError as exc:
        raise ProfileError(f"{p}: {exc}") from exc
