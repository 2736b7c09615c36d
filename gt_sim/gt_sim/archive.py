"""Archival scenario generator for segmented subspace identification (4.5.2).

Months of hourly snapshots from a fleet unit as a remote monitoring centre stores them:
fired stretches of very different lengths (some > 200 h, many shorter, Fig. 4.3) separated by
shutdowns, long steady stretches with little excitation, occasional transients (load changes,
starts, trips), and missing samples (random drops and communication outages).

Signals: inputs N_GP [% rated], GV_C (VIGV command) [deg], P_L (lube-oil pressure) [kPa];
outputs T_BRG23, T_GPTHRUST [K] from the bearing thermal model (`bearing.py`), plus the load
fraction.  The gas-producer speed of these (gas-compression) units follows load.

`generate_joint_archive` is the 4.5.2 example with a truth: two long training stretches that are each
uninformative for one input (VIGV command held in manual; lube-oil pressure regulated, so the archive
repeats one value) but informative together, plus held-out validation stretches, the measured ambient
(oil-inlet) temperature and the bearing model's true gains and modes (`BearingTruth`).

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

__all__ = ["PAPER_LIKE", "UnitOperation", "UNIT_OPERATIONS", "ArchiveConfig", "ArchiveRecord", "BearingTruth",
           "JointArchive", "JointArchiveConfig", "bearing_truth", "generate_archive", "generate_fleet",
           "generate_joint_archive"]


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
    t_ambient: np.ndarray | None = None   # K, measured ambient / oil-inlet temperature (joint scenario only)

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

    def temperature_rise(self) -> np.ndarray:
        """(N, 2) bearing temperatures over the measured ambient, [K] (needs ``t_ambient``)."""
        if self.t_ambient is None:
            raise ValueError("this archive has no measured ambient temperature (t_ambient)")
        return self.outputs() - self.t_ambient[:, None]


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


# --------------------------------------------------------------------------------------------------
# The 4.5.2 example with a truth: inputs identifiable only jointly
# --------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BearingTruth:
    """What identification should recover from the bearing model (`bearing.py`).

    ``gain``: (2, 3) steady-state gain C(-A)^-1 B from [N_GP %, GV_C deg, P_L kPa] to [T_BRG23, T_GPTHRUST]
    in K per input unit; ``tau_heating_h``: the frictional-heating time constant; ``omega_rad_s`` /
    ``zeta``: the underdamped oil-cooler / thrust-load mode; ``poles``: the three discrete poles at the
    sample period (exact ZOH).
    """

    gain: np.ndarray
    tau_heating_h: float
    omega_rad_s: float
    zeta: float
    poles: np.ndarray
    sample_period_s: float


def bearing_truth(p: BearingParams, sample_period_s: float = 3600.0) -> BearingTruth:
    """Gains and modes of the bearing model `p` (continuous model, discrete poles at the sample period)."""
    a, b, c, _ = continuous_ss(p)
    ad, _ = discretize(p, sample_period_s)
    return BearingTruth(gain=c @ np.linalg.solve(-a, b), tau_heating_h=p.tau_s_h, omega_rad_s=p.omega_rad_s,
                        zeta=p.zeta, poles=np.linalg.eigvals(ad), sample_period_s=sample_period_s)


@dataclass(frozen=True)
class JointArchiveConfig:
    """The joint-identifiability scenario: stretch lengths [h], noise and how the unit is run.

    Stretches in time order: each training stretch followed by a validation stretch while there are any,
    the remaining validation stretches last. ``train_held`` says per training stretch which input the unit
    holds there: 1 = VIGV in manual (GV_C held at ``vigv_manual_deg``), 2 = lube-oil pressure regulated at
    ``lube_regulated_kpa`` (the historian's deadband stores that one value), None = every input moves (a
    stretch identifiable on its own). The default, (1, 2), has no stretch identifiable alone; `PAPER_LIKE`
    has one, as the dissertation's segment 2 (Fig. 4.4). Between stretches the unit is shut down for
    ``gap_h`` hours (uniform), so each stretch starts from its own partly cooled state.
    """

    unit: int = 0
    seed: int = 0
    train_h: tuple[int, ...] = (300, 280)
    train_held: tuple[int | None, ...] = (1, 2)
    validation_h: tuple[int, ...] = (200, 180)
    gap_h: tuple[int, int] = (12, 72)
    load_range: tuple[float, float] = (0.4, 1.0)
    hold_h: tuple[int, int] = (6, 30)        # how long a load / setpoint level is held
    ngp_idle_pct: float = 80.0               # speed-load line of the compressor: N_GP = idle + per_load * load
    ngp_per_load_pct: float = 20.0
    vigv_manual_deg: float = 55.0
    vigv_trim_deg: float = 6.0               # T5-trim of the VIGV about its schedule (independent of load)
    lube_range_kpa: tuple[float, float] = (200.0, 280.0)
    lube_regulated_kpa: float = 245.0
    ambient_daily_k: float = 3.0             # measured (oil-inlet) ambient swing
    noise_k: float = 0.1                     # temperature sensor noise (std), also on the ambient sensor
    noise_kpa: float = 0.5                   # lube-oil pressure sensor noise (std) where it is not held

    def __post_init__(self) -> None:
        if isinstance(self.unit, bool) or not isinstance(self.unit, (int, np.integer)) or not 0 <= self.unit <= 2:
            raise ValueError(f"JointArchiveConfig.unit must be 0, 1 or 2, got {self.unit!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError("JointArchiveConfig.seed must be a non-negative int")
        if not 2 <= len(self.train_h) <= 8 or len(self.validation_h) < 1:
            raise ValueError("JointArchiveConfig needs 2 to 8 training stretches and at least one validation stretch")
        if len(self.train_held) != len(self.train_h) or any(h not in (None, 1, 2) for h in self.train_held):
            raise ValueError("JointArchiveConfig.train_held needs one entry per training stretch, each 1 (VIGV "
                             "held), 2 (lube-oil pressure held) or None (every input moves)")
        if any(int(h) != h or not 48 <= h <= 20000 for h in (*self.train_h, *self.validation_h)):
            raise ValueError("JointArchiveConfig: stretch lengths must be whole hours in [48, 20000]")
        lo, hi = self.gap_h
        if not 1 <= lo <= hi <= 2000 or not 1 <= self.hold_h[0] <= self.hold_h[1] <= 1000:
            raise ValueError("JointArchiveConfig: gap_h and hold_h must be ordered ranges of hours >= 1")
        for name in ("ngp_idle_pct", "ngp_per_load_pct", "vigv_manual_deg", "vigv_trim_deg", "lube_regulated_kpa",
                     "ambient_daily_k", "noise_k", "noise_kpa"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0.0:
                raise ValueError(f"JointArchiveConfig.{name} must be finite and >= 0")
        if not 0.0 <= self.load_range[0] < self.load_range[1] <= 1.0:
            raise ValueError("JointArchiveConfig.load_range must satisfy 0 <= low < high <= 1")
        if not 0.0 < self.lube_range_kpa[0] < self.lube_range_kpa[1]:
            raise ValueError("JointArchiveConfig.lube_range_kpa must be an increasing positive range")


#: the dissertation's situation (4.5.2): one shorter training stretch identifiable on its own (every input
#: moves), two that are not (VIGV in manual; lube-oil pressure regulated)
PAPER_LIKE = JointArchiveConfig(train_h=(300, 150, 280), train_held=(1, None, 2), validation_h=(200, 180))


@dataclass(frozen=True, eq=False)
class JointArchive:
    """An archive whose training stretches are identifiable only together, with its truth.

    ``record.segments()`` are the stretches in time order; ``train`` / ``validation`` index them;
    ``held_constant`` names, per stretch, the input column (0 N_GP, 1 GV_C, 2 P_L) the archive holds
    constant there (None if all move); ``rise_noise_k``: standard deviation of the sensor noise on the
    temperature rise over ambient (bearing and ambient sensors), as a sensor data sheet would give it.
    """

    record: ArchiveRecord
    train: tuple[int, ...]
    validation: tuple[int, ...]
    held_constant: tuple[int | None, ...]
    truth: BearingTruth
    rise_noise_k: float = 0.0


def _levels(rng: np.random.Generator, n: int, lo: float, hi: float, hold: tuple[int, int]) -> np.ndarray:
    """Piecewise-constant levels, each held for a uniform number of hours in ``hold``, with 1-3 h ramps."""
    out = np.empty(n)
    i, prev = 0, rng.uniform(lo, hi)
    while i < n:
        h = int(rng.integers(hold[0], hold[1] + 1))
        new = rng.uniform(lo, hi)
        ramp = int(rng.integers(1, 4))
        seg = np.full(h, new)
        k = min(ramp, h)
        seg[:k] = prev + (new - prev) * np.arange(1, k + 1) / (k + 1)
        out[i:i + h] = seg[: n - i]
        i += h
        prev = new
    return out


def _stretch_inputs(rng: np.random.Generator, cfg: JointArchiveConfig, n: int, held: int | None) -> np.ndarray:
    """(n, 3) hourly [N_GP, GV_C, P_L] of one fired stretch; column ``held`` is held constant."""
    load = _levels(rng, n, cfg.load_range[0], cfg.load_range[1], cfg.hold_h)
    ngp = cfg.ngp_idle_pct + cfg.ngp_per_load_pct * load
    trim = _levels(rng, n, -cfg.vigv_trim_deg, cfg.vigv_trim_deg, (max(1, cfg.hold_h[0] // 2), cfg.hold_h[1]))
    gv = np.clip(18.0 + 60.0 * (load - 0.4) + trim, 0.0, 60.0)
    pl = _levels(rng, n, cfg.lube_range_kpa[0], cfg.lube_range_kpa[1], cfg.hold_h)
    if held == 1:
        gv = np.full(n, cfg.vigv_manual_deg)
    elif held == 2:
        pl = np.full(n, cfg.lube_regulated_kpa)
    return np.column_stack([ngp, gv, pl])


def generate_joint_archive(cfg: JointArchiveConfig = JointArchiveConfig()) -> JointArchive:
    """Hourly archive of the joint-identifiability scenario (deterministic for cfg.seed and cfg.unit).

    Inputs are held over each hour and the bearing model is discretised exactly (ZOH), so the hourly data
    come from a known third-order discrete system; temperatures carry sensor noise and the ambient swing,
    which is also measured (``t_ambient``, with the same sensor noise).
    """
    if not isinstance(cfg, JointArchiveConfig):
        raise ValueError("generate_joint_archive needs a JointArchiveConfig")
    unit = int(cfg.unit)
    bp = UNIT_BEARINGS[unit]
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(cfg.seed), unit, 45])))
    ad, bd = discretize(bp, 3600.0)
    _, _, c, _ = continuous_ss(bp)
    lengths, held, role = [], [], []
    vals = list(cfg.validation_h)
    for n_train, h in zip(cfg.train_h, cfg.train_held):
        lengths.append(int(n_train))
        held.append(h)
        role.append("train")
        if vals:
            lengths.append(int(vals.pop(0)))
            held.append(None)
            role.append("val")
    for n_val in vals:
        lengths.append(int(n_val))
        held.append(None)
        role.append("val")
    x = np.zeros(3)
    k0, rows_u, rows_x, ks = int(rng.integers(0, 24)), [], [], []
    for n, h in zip(lengths, held):
        gap = int(rng.integers(cfg.gap_h[0], cfg.gap_h[1] + 1))
        for _ in range(gap):                                 # shut down: inputs 0, the bearings cool
            x = ad @ x
        k0 += gap
        u = _stretch_inputs(rng, cfg, n, h)
        for t in range(n):
            rows_x.append(c @ x)
            x = ad @ x + bd @ u[t]
        rows_u.append(u)
        ks.append(np.arange(k0, k0 + n, dtype=np.int64))
        k0 += n
    u = np.vstack(rows_u)
    cx = np.array(rows_x)
    k = np.concatenate(ks)
    amb = bp.t_amb_k + cfg.ambient_daily_k * np.sin(2.0 * np.pi * k / 24.0)
    noise = rng.standard_normal((k.size, 4))
    pl = u[:, 2] + np.where(np.repeat(np.array(held, dtype=object), lengths) == 2, 0.0,
                            cfg.noise_kpa * noise[:, 3])
    t_brg = amb + cx[:, 0] + cfg.noise_k * noise[:, 0]
    t_thr = amb + cx[:, 1] + cfg.noise_k * noise[:, 1]
    rec = ArchiveRecord(unit=unit, t=3600.0 * k.astype(float), k=k, n_gp=u[:, 0].copy(), vigv_cmd=u[:, 1].copy(),
                        lube_oil_pressure=pl, t_brg23=t_brg, t_gpthrust=t_thr,
                        load_fraction=(u[:, 0] - cfg.ngp_idle_pct) / max(cfg.ngp_per_load_pct, 1e-12),
                        bearing=bp, t_ambient=amb + cfg.noise_k * noise[:, 2])
    train = tuple(i for i, r in enumerate(role) if r == "train")
    val = tuple(i for i, r in enumerate(role) if r == "val")
    return JointArchive(record=rec, train=train, validation=val, held_constant=tuple(held),
                        truth=bearing_truth(bp, 3600.0), rise_noise_k=math.sqrt(2.0) * cfg.noise_k)
