"""Archival scenario generator for segmented subspace identification (4.5.2).

Months of hourly snapshots from a fleet unit as a remote monitoring centre stores them:
fired stretches of very different lengths (some > 200 h, many shorter, Fig. 4.3) separated by
shutdowns, long steady stretches with little excitation, occasional transients (load changes,
starts, trips), and missing samples (random drops and communication outages).

Signals: inputs N_GP [% rated], GV_C (VIGV command) [deg], P_L (lube-oil pressure) [kPa];
outputs T_BRG23, T_GPTHRUST [K] from the bearing thermal model (`bearing.py`), plus the load
fraction.  The gas-producer speed of these (gas-compression) units follows load.

The operating profile is integrated on a 5-minute grid (piecewise-constant inputs, exact ZOH
discretisation of the bearing model); a snapshot is stored on every full hour while the unit is
fired and the sample was not lost.  `k` counts hours from the start, so a jump in `k` marks a
gap; never interpolate across it.  `segments()` returns the contiguous stretches.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .bearing import UNIT_BEARINGS, BearingParams, discretize, continuous_ss

__all__ = ["UnitOperation", "UNIT_OPERATIONS", "ArchiveConfig", "ArchiveRecord", "generate_archive",
           "generate_fleet"]


@dataclass(frozen=True)
class UnitOperation:
    """How one unit is run (per-unit differences besides its bearing parameters)."""

    lube_nominal_kpa: float = 250.0
    ngp_at_zero_load: float = 90.0     # % rated
    ngp_per_load: float = 10.0         # % per unit load fraction
    run_median_h: float = 160.0        # log-normal length of fired stretches
    run_sigma: float = 0.9
    stop_median_h: float = 20.0        # log-normal length of shutdowns
    stop_sigma: float = 0.8
    level_median_h: float = 90.0       # how long a load level is held
    load_low: float = 0.55
    load_high: float = 0.95


UNIT_OPERATIONS: tuple[UnitOperation, UnitOperation, UnitOperation] = (
    UnitOperation(),
    UnitOperation(lube_nominal_kpa=265.0, ngp_at_zero_load=88.0, ngp_per_load=11.5, run_median_h=220.0,
                  stop_median_h=30.0, level_median_h=120.0, load_low=0.6, load_high=0.95),
    UnitOperation(lube_nominal_kpa=240.0, ngp_at_zero_load=91.0, ngp_per_load=8.5, run_median_h=110.0,
                  stop_median_h=14.0, level_median_h=60.0, load_low=0.5, load_high=0.9),
)


@dataclass(frozen=True)
class ArchiveConfig:
    unit: int = 0
    days: float = 120.0
    seed: int = 0
    start_time_s: float = 0.0          # timestamp of hour 0 (e.g. a UNIX time)
    missing_prob: float = 0.003        # independent loss of single hourly samples
    outages_per_day: float = 0.01      # communication outages (3..12 h of lost samples)
    trips_per_day: float = 0.01        # short unplanned shutdowns (2..6 h)
    transients_per_level: float = 1.0  # a level change is a ramp of 0.5..3 h
    noise_k: float = 0.1               # temperature sensor noise (std)
    noise_kpa: float = 1.5             # lube-oil pressure sensor noise (std)
    ambient_daily_k: float = 0.5       # daily ambient swing amplitude (unmeasured disturbance)
    weather_k: float = 0.3             # std of the slow (6 h) ambient wander (unmeasured)

    def __post_init__(self) -> None:
        if isinstance(self.unit, bool) or not isinstance(self.unit, (int, np.integer)) or not 0 <= self.unit <= 2:
            raise ValueError(f"ArchiveConfig.unit must be 0, 1 or 2, got {self.unit!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError("ArchiveConfig.seed must be a non-negative int")
        for name in ("days", "start_time_s", "missing_prob", "outages_per_day", "trips_per_day",
                     "transients_per_level", "noise_k", "noise_kpa", "ambient_daily_k", "weather_k"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"ArchiveConfig.{name} must be finite")
            if name != "start_time_s" and v < 0.0:
                raise ValueError(f"ArchiveConfig.{name} must be >= 0")
        if not (1.0 <= self.days <= 3650.0):
            raise ValueError("ArchiveConfig.days must be in [1, 3650]")
        if self.missing_prob >= 0.5:
            raise ValueError("ArchiveConfig.missing_prob must be < 0.5")


@dataclass(frozen=True, eq=False)
class ArchiveRecord:
    unit: int
    t: np.ndarray                  # timestamp [s]
    k: np.ndarray                  # hour index (int64); jumps mark gaps
    n_gp: np.ndarray               # % rated
    vigv_cmd: np.ndarray           # deg
    lube_oil_pressure: np.ndarray  # kPa
    t_brg23: np.ndarray            # K
    t_gpthrust: np.ndarray         # K
    load_fraction: np.ndarray
    bearing: BearingParams
    sample_period_s: float = 3600.0

    def __len__(self) -> int:
        return int(self.k.shape[0])

    def segments(self, min_length: int = 1) -> list[slice]:
        """Contiguous stretches (consecutive k) of at least min_length samples."""
        if self.k.size == 0:
            return []
        breaks = np.nonzero(np.diff(self.k) != 1)[0] + 1
        starts = np.concatenate(([0], breaks))
        ends = np.concatenate((breaks, [self.k.size]))
        return [slice(int(a), int(b)) for a, b in zip(starts, ends) if b - a >= min_length]

    def inputs(self) -> np.ndarray:
        """(N, 3) array [N_GP, GV_C, P_L] (4.5.2 input order)."""
        return np.column_stack([self.n_gp, self.vigv_cmd, self.lube_oil_pressure])

    def outputs(self) -> np.ndarray:
        """(N, 2) array [T_BRG23, T_GPTHRUST]."""
        return np.column_stack([self.t_brg23, self.t_gpthrust])


def _schedule_runs(rng: np.random.Generator, op: UnitOperation, cfg: ArchiveConfig, n_steps: int,
                   steps_per_h: int) -> np.ndarray:
    """Boolean fired flag per 5-minute step: alternating log-normal runs and shutdowns + trips."""
    fired = np.zeros(n_steps, dtype=bool)
    i = int(rng.integers(0, 12 * steps_per_h))       # first start within the first half day
    while i < n_steps:
        run = max(2, int(op.run_median_h * math.exp(op.run_sigma * rng.standard_normal()) * steps_per_h))
        fired[i:i + run] = True
        i += run
        stop = max(steps_per_h, int(op.stop_median_h * math.exp(op.stop_sigma * rng.standard_normal())
                                    * steps_per_h))
        i += stop
    n_trips = rng.poisson(cfg.trips_per_day * n_steps / (24 * steps_per_h))
    for _ in range(int(n_trips)):
        a = int(rng.integers(0, n_steps))
        fired[a:a + int(rng.uniform(2, 6) * steps_per_h)] = False
    return fired


def generate_archive(cfg: ArchiveConfig = ArchiveConfig()) -> ArchiveRecord:
    """Generate one unit's hourly archive (deterministic for cfg.seed and cfg.unit)."""
    if not isinstance(cfg, ArchiveConfig):
        raise ValueError("generate_archive needs an ArchiveConfig")
    unit = int(cfg.unit)
    bp = UNIT_BEARINGS[unit]
    op = UNIT_OPERATIONS[unit]
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(cfg.seed), unit])))
    h_s = 300.0
    steps_per_h = int(round(3600.0 / h_s))
    n_hours = int(round(cfg.days * 24.0))
    n_steps = n_hours * steps_per_h
    fired = _schedule_runs(rng, op, cfg, n_steps, steps_per_h)

    ad, bd = discretize(bp, h_s)
    _, _, c, y0 = continuous_ss(bp)
    ad_l = ad.tolist()
    bd_l = bd.tolist()
    c_l = c.tolist()
    x = [0.0, 0.0, 0.0]                  # cold unit at ambient
    # pre-drawn randomness (all from one generator)
    ou = rng.standard_normal((n_steps, 4)).tolist()
    level = op.load_low + (op.load_high - op.load_low) * rng.uniform()
    target = level
    ramp = 0.0
    hold_left = 0
    drift = 0.0                          # lube-oil filter fouling [kPa], reset at each start
    wander = 0.0
    gv_noise = 0.0
    amb_w = 0.0
    n_prev = 0.0
    rows: list[tuple] = []
    a_ou = math.exp(-h_s / (6 * 3600.0))
    w_gain = cfg.weather_k * math.sqrt(1.0 - a_ou * a_ou)
    for i in range(n_steps):
        z = ou[i]
        on = bool(fired[i])
        if on and n_prev == 0.0:          # start: new level, maintenance resets the filter drift
            drift = 0.0
            hold_left = 0
        if on:
            if hold_left <= 0:
                target = op.load_low + (op.load_high - op.load_low) * rng.uniform()
                hold_left = int(op.level_median_h * math.exp(0.7 * rng.standard_normal()) * steps_per_h)
                dur = rng.uniform(0.5, 3.0) * steps_per_h if rng.uniform() < cfg.transients_per_level else 1
                ramp = abs(target - level) / max(dur, 1.0)
            hold_left -= 1
            if level != target:
                d = target - level
                level = target if abs(d) <= ramp else level + math.copysign(ramp, d)
            wander = a_ou * wander + 0.004 * z[0]
            load = min(max(level + wander, 0.3), 1.0)
            ngp = op.ngp_at_zero_load + op.ngp_per_load * load
            gv_noise = a_ou * gv_noise + 0.15 * z[1]
            gv = min(max(18.0 + 60.0 * (load - 0.4) + gv_noise, 0.0), 60.0)
            drift += 0.02 * abs(z[2]) - 0.0005 * drift
            pl = op.lube_nominal_kpa * (ngp / 100.0) ** 2 - drift
        else:
            load, ngp, gv, pl = 0.0, 0.0, 0.0, 0.0
        n_prev = ngp
        # ambient: daily cycle + slow weather (unmeasured)
        amb_w = a_ou * amb_w + w_gain * z[3]
        hour = i / steps_per_h
        amb = cfg.ambient_daily_k * math.sin(2.0 * math.pi * hour / 24.0) + amb_w
        if i % steps_per_h == 0:
            y1 = y0[0] + c_l[0][0] * x[0] + c_l[0][1] * x[1] + amb
            y2 = y0[1] + c_l[1][0] * x[0] + c_l[1][1] * x[1] + amb
            rows.append((i // steps_per_h, on, ngp, gv, pl, y1, y2, load))
        x = [ad_l[j][0] * x[0] + ad_l[j][1] * x[1] + ad_l[j][2] * x[2]
             + bd_l[j][0] * ngp + bd_l[j][1] * gv + bd_l[j][2] * pl for j in range(3)]

    arr = np.array(rows, dtype=float)
    keep = arr[:, 1] > 0.5
    # missing samples: random single losses and communication outages
    nh = arr.shape[0]
    lost = rng.uniform(size=nh) < cfg.missing_prob
    n_out = rng.poisson(cfg.outages_per_day * cfg.days)
    for _ in range(int(n_out)):
        a = int(rng.integers(0, nh))
        lost[a:a + int(rng.integers(3, 13))] = True
    keep &= ~lost
    arr = arr[keep]
    nk = arr.shape[0]
    noise = rng.standard_normal((nk, 3))
    k = arr[:, 0].astype(np.int64)
    return ArchiveRecord(
        unit=unit,
        t=cfg.start_time_s + 3600.0 * k.astype(float),
        k=k,
        n_gp=arr[:, 2].copy(),
        vigv_cmd=arr[:, 3].copy(),
        lube_oil_pressure=arr[:, 4] + cfg.noise_kpa * noise[:, 0],
        t_brg23=arr[:, 5] + cfg.noise_k * noise[:, 1],
        t_gpthrust=arr[:, 6] + cfg.noise_k * noise[:, 2],
        load_fraction=arr[:, 7].copy(),
        bearing=bp,
    )


def generate_fleet(days: float = 120.0, seed: int = 0) -> tuple[ArchiveRecord, ArchiveRecord, ArchiveRecord]:
    """Archives of the three units U1..U3 (same seed, per-unit streams and parameters)."""
    return tuple(generate_archive(ArchiveConfig(unit=u, days=days, seed=seed)) for u in range(3))  # type: ignore[return-value]
