"""Fuel-valve health metric Delta Psi (dissertation 3.6.4, Fig. 3.9).

Psi_p(v) = trapezoidal integral of delta_p over a fine grid v (R > M points) spanning the excited
range of the healthy baseline, from its lower end, with the RBF grid spacing h as unit length
("normalised grid spacing"):   Psi_p(v_r) = sum_{i<r} (delta_p(v_i) + delta_p(v_{i+1}))/2 (v_{i+1}-v_i)/h.
Delta Psi(v) = Psi_2(v) - Psi_1(v) against a stored healthy baseline (p = 1); contamination is
flagged when max |Delta Psi| >= tau (default 0.02).

Gain convention. delta and G share an arbitrary gain. The baseline fixes it by giving delta unit
slope over the excited range (delta in flow-area units, see hammerstein_fit.gain_normalized).
A later model is brought to the same scale by equating the H2 norm of its plant G with the
baseline's (the turbine dynamics do not change when the valve fouls, and the H2 gain is what the
white excitation identifies best); only then is delta_2 compared. A fouled valve then shows
delta_2 - delta_1 ~ -Delta_f(f0^{-1}(v)) (the operating flow is set by the load, not by the valve).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from gt_ident.hammerstein.model import HammersteinModel, IdentificationError

DEFAULT_TAU = 0.02


def _cumtrapz(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))])


def h2_gain(model: HammersteinModel, n_imp: int = 4000) -> float:
    """l2 norm of the impulse response of G(q) = q^{-td} B/A (the H2 norm)."""
    if model.n_a and np.any(np.abs(np.roots(model.A)) >= 1.0):
        raise IdentificationError("plant is unstable: no finite H2 gain")
    imp = np.zeros(n_imp)
    imp[0] = 1.0
    g = lfilter(model.Bd, model.A, imp)
    val = float(np.sqrt(np.sum(g**2)))
    if not np.isfinite(val) or val == 0.0:
        raise IdentificationError("plant has no finite H2 gain (unstable or zero)")
    return val


def psi_curve(delta_v: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    """Psi(v): trapezoidal integral of delta over v from v[0], in units of the grid spacing h."""
    return _cumtrapz(np.asarray(delta_v, dtype=float), np.asarray(v, dtype=float)) / h


@dataclass(frozen=True)
class ValveBaseline:
    """Healthy reference: grid v, delta_1(v), Psi_1(v), spacing h, H2 gain of G_1, w_bar, tau."""

    v: np.ndarray
    delta: np.ndarray
    psi: np.ndarray
    h: float
    g_h2: float
    w_bar: float
    tau: float = DEFAULT_TAU
    dt: float = float("nan")      # sample period of the baseline model [s]; models at another dt are not comparable

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        doc = {
            "format": "gt_ident.valve_baseline/1",
            "v": self.v.tolist(),
            "delta": self.delta.tolist(),
            "psi": self.psi.tolist(),
            "h": self.h,
            "g_h2": self.g_h2,
            "w_bar": self.w_bar,
            "tau": self.tau,
            "dt": self.dt,
        }
        p.write_text(json.dumps(doc))
        return p

    @staticmethod
    def load(path: str | Path) -> "ValveBaseline":
        try:
            doc = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise IdentificationError(f"cannot read valve baseline {path}: {exc}") from exc
        if doc.get("format") != "gt_ident.valve_baseline/1":
            raise IdentificationError(f"{path} is not a valve baseline file")
        try:
            arr = {k: np.asarray(doc[k], dtype=float) for k in ("v", "delta", "psi")}
            scal = {k: float(doc[k]) for k in ("h", "g_h2", "w_bar", "tau")}
        except (KeyError, TypeError, ValueError) as exc:
            raise IdentificationError(f"{path}: corrupt baseline ({exc})") from exc
        ok = all(a.ndim == 1 and np.all(np.isfinite(a)) for a in arr.values()) and len({a.size for a in arr.values()}) == 1
        if not ok or not all(np.isfinite(x) for x in scal.values()) or scal["h"] <= 0 or scal["g_h2"] <= 0:
            raise IdentificationError(f"{path}: corrupt baseline arrays")
        return ValveBaseline(**scal, **arr)


@dataclass(frozen=True)
class ValveHealth:
    """Result of a comparison: Delta Psi on the grid v, its max |.|, the threshold and the verdict."""

    v: np.ndarray
    delta_psi: np.ndarray
    psi: np.ndarray
    max_abs: float
    argmax_v: float
    tau: float
    contaminated: bool


def make_baseline(model: HammersteinModel, R: int = 200, tau: float = DEFAULT_TAU) -> ValveBaseline:
    """Baseline from a healthy model (delta normalised to unit slope on its excited range)."""
    if R <= model.basis.M:
        raise IdentificationError("the evaluation grid needs R > M points")
    lo, hi = model.w_excited
    v = np.linspace(lo, hi, R)
    x = v - model.basis.w_bar
    d = model.delta(v)
    s = float(np.dot(d, x) / np.dot(x, x))
    if not np.isfinite(s) or abs(s) < 1e-12:
        raise IdentificationError("baseline nonlinearity has no slope")
    d = d / s
    gh2 = h2_gain(model) * s
    return ValveBaseline(v=v, delta=d, psi=psi_curve(d, v, model.basis.spacing), h=model.basis.spacing, g_h2=gh2, w_bar=model.basis.w_bar, tau=tau, dt=float(model.dt))


def scaled_delta(model: HammersteinModel, baseline: ValveBaseline, v: np.ndarray) -> np.ndarray:
    """delta of ``model`` on v, in the baseline's gain (equal H2 norm of G)."""
    return model.delta(v) * (h2_gain(model) / baseline.g_h2)


def compare(model: HammersteinModel, baseline: ValveBaseline, tau: float | None = None, min_overlap: float = 0.25) -> ValveHealth:
    """Delta Psi(v) = Psi_2(v) - Psi_1(v) on the part of the baseline grid that ``model``'s data
    also excited; verdict max |Delta Psi| >= tau. Raises IdentificationError if the two excited
    ranges overlap on less than ``min_overlap`` of the baseline range."""
    tau = baseline.tau if tau is None else float(tau)
    if np.isfinite(baseline.dt) and abs(baseline.dt - model.dt) > 1e-9 * baseline.dt:
        raise IdentificationError(f"model sampled at {model.dt} s, baseline at {baseline.dt} s: not comparable")
    lo = max(baseline.v[0], model.w_excited[0])
    hi = min(baseline.v[-1], model.w_excited[1])
    keep = (baseline.v >= lo) & (baseline.v <= hi)
    if hi <= lo or np.ptp(baseline.v[keep]) < min_overlap * np.ptp(baseline.v):
        raise IdentificationError("excited range of the new data does not overlap the baseline range enough")
    v = baseline.v[keep]
    d2 = scaled_delta(model, baseline, v)
    psi2 = psi_curve(d2, v, baseline.h)
    psi1 = psi_curve(baseline.delta[keep], v, baseline.h)
    dpsi = psi2 - psi1
    i = int(np.argmax(np.abs(dpsi)))
    mx = float(np.abs(dpsi[i]))
    return ValveHealth(v=v, delta_psi=dpsi, psi=psi2, max_abs=mx, argmax_v=float(v[i]), tau=tau, contaminated=bool(mx >= tau))


def true_delta_psi(v: np.ndarray, delta_f_of_v: np.ndarray, h: float) -> np.ndarray:
    """Reference curve for validation: -integral of the true Delta_f(f0^{-1}(v)) over v, same units."""
    return -psi_curve(np.asarray(delta_f_of_v, dtype=float), v, h)
