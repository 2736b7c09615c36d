"""Standard experiments on the simulator and the figures they are judged by.

- `load_step_experiment`: a load step rejected by the existing controllers C11/C22
  (speed dip, T5 excursion, recovery time).
- `chapter3_experiment`: 70 % load, r_e = i.i.d. U[-4, 4] % on the speed reference, 10 Hz,
  N = 8184 (3.6.1), healthy or with the (3.38) deposit.
- `coherence_w_y`: γ²(ω) of w -> y, y = N_GP - speed set point (3.40).
- `histogram_distortion`: numbers behind Fig. 3.4 (pile-up of w where f is flat).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import signal

from .excitation import CHAPTER3
from .simulator import NOISE_OFF, Record, SimConfig, Simulator, simulate
from .valve import DEFAULT_CONTAMINATION

__all__ = ["LoadStepMetrics", "load_step_metrics", "load_step_experiment", "chapter3_experiment",
           "coherence_w_y", "HistogramDistortion", "histogram_distortion"]


@dataclass(frozen=True)
class LoadStepMetrics:
    load_from: float
    load_to: float
    speed_dip_pct: float        # largest deviation of N_GP from the set point (% rated, signed)
    dip_time_s: float           # time from the step to that extreme
    speed_overshoot_pct: float  # largest deviation of the opposite sign afterwards
    recovery_time_s: float      # last time |N_GP - ref| exceeds band_pct, after the step
    t5_excursion_k: float       # largest |T5 - T5 before the step| (signed value)
    t5_settle_s: float          # last time |T5 - T5_ref| exceeds 2 K (regulating) or NaN
    band_pct: float


def load_step_metrics(rec: Record, k_step: int, load_from: float, load_to: float,
                      band_pct: float = 0.1) -> LoadStepMetrics:
    """Metrics of a load step applied before sample k_step."""
    if not (0 < k_step < len(rec)):
        raise ValueError("k_step must lie inside the record")
    e = rec.n_gp[k_step:] - rec.speed_ref[k_step:]
    up = load_to > load_from
    i = int(np.argmin(e) if up else np.argmax(e))
    dip = float(e[i])
    after = e[i:]
    over = float(after.max() if up else after.min())
    out = np.nonzero(np.abs(e) > band_pct)[0]
    rec_t = float((out[-1] + 1) * rec.dt) if out.size else 0.0
    t5_0 = float(np.mean(rec.t5[max(0, k_step - 20):k_step]))
    d5 = rec.t5[k_step:] - t5_0
    j = int(np.argmax(np.abs(d5)))
    if np.all(rec.t5_regulating[k_step:] == 1):
        o5 = np.nonzero(np.abs(rec.t5[k_step:] - rec.t5_ref[k_step:]) > 2.0)[0]
        t5s = float((o5[-1] + 1) * rec.dt) if o5.size else 0.0
    else:
        t5s = float("nan")
    return LoadStepMetrics(load_from, load_to, dip, i * rec.dt, over, rec_t, float(d5[j]), t5s, band_pct)


def load_step_experiment(load: float = 0.7, delta: float = 0.05, pre_s: float = 10.0, post_s: float = 120.0,
                         config: SimConfig | None = None) -> tuple[Record, LoadStepMetrics, int]:
    """Trim at `load`, step the load set point by `delta`, return (record, metrics, k_step)."""
    cfg = config if config is not None else SimConfig(noise=NOISE_OFF)
    cfg = replace(cfg, load_fraction=load)
    sim = Simulator(cfg)
    n_pre = int(round(pre_s / sim.dt))
    a = sim.run(n_pre)
    sim.step_load(delta)
    b = sim.run(int(round(post_s / sim.dt)))
    rec = Record.concat([a, b])
    return rec, load_step_metrics(rec, n_pre, load, load + delta), n_pre


def chapter3_experiment(contaminated: bool, n_samples: int = 8184, seed: int = 1,
                        load: float = 0.7) -> Record:
    """3.6.1: speed-reference excitation U[-4, 4] %, 10 Hz, healthy or contaminated valve."""
    cfg = SimConfig(load_fraction=load, sample_rate_hz=10.0, excitation=CHAPTER3, seed=seed,
                    contamination=DEFAULT_CONTAMINATION if contaminated else None)
    return simulate(cfg, n_samples)


def coherence_w_y(rec: Record, nperseg: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """(f [Hz], γ²) of w -> y with y = N_GP - set point (3.40), Welch/Hann segments."""
    y = rec.n_gp - rec.speed_ref
    return signal.coherence(rec.w, y, fs=1.0 / rec.dt, nperseg=nperseg)


@dataclass(frozen=True)
class HistogramDistortion:
    """Fig. 3.4 in numbers (bins of common width on each signal)."""

    peak_density_w: float   # largest histogram density of w (1 / unit w)
    skew_w: float
    skew_u: float
    std_w_over_std_u: float  # effective valve gain seen by the data
    mode_w: float


def _skew(x: np.ndarray) -> float:
    d = x - x.mean()
    return float(np.mean(d**3) / np.mean(d**2) ** 1.5)


def histogram_distortion(rec: Record, bin_w: float = 0.002) -> HistogramDistortion:
    w = rec.w
    edges = np.arange(w.min(), w.max() + bin_w, bin_w)
    h, e = np.histogram(w, bins=edges, density=True)
    j = int(np.argmax(h))
    return HistogramDistortion(float(h[j]), _skew(w), _skew(rec.fuel_demand),
                               float(w.std() / rec.fuel_demand.std()), float(0.5 * (e[j] + e[j + 1])))
