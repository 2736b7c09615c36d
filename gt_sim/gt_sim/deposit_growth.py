"""A slowly growing sulphur deposit, run compressed: one chapter-3 experiment per test slot.

The (3.38) deposit Δf(u) = s(t) Σ_i κ_i exp(-(u - c_i)² / σ_i) keeps its shape (κ, c, σ) and its
scale s grows over simulated days.  A unit in service runs the chapter-3 identification
experiment (speed-reference excitation U[-4, 4] %, 10 Hz, N = 8192 samples, about 14 minutes)
once per day, between which the load is dispatched elsewhere.  Only the tests are simulated:

  fresh Simulator trimmed at the day's dispatch load, deposit at the day's scale
  -> hold_s at the dispatch load -> ramp to test_load -> settle (approach_s in all)
  -> excitation on, n_samples at test_load  (the experiment record)

The rest of each day is skipped; that is the compression.  The deposit grows over days, not
over the 14 minutes of one test, so its scale is held constant within a test, at its value at
the experiment's end.  `scale_at` is the only source of the true scale; `true_max_dpsi` and
`true_crossing_day` turn it into the true local distortion a monitor should see and the day it
first reaches a detection threshold.

Time line: test i (0-based) is the last thing in slot i of length 1 / tests_per_day days; its
experiment ends at day (i + 1) / tests_per_day, so with the defaults (40 days, 0.025 per day) the
last test sees scale 1.0, the dissertation's deposit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterator

import numpy as np

from .excitation import CHAPTER3
from .simulator import Record, SimConfig, Simulator
from .simulator import _check_finite as _finite
from .simulator import _check_load as _load
from .valve import DEFAULT_CONTAMINATION, DEFAULT_VALVE, Contamination, ValveParams, delta_f, f0

__all__ = ["DepositGrowthConfig", "DailyTest", "scale_at", "n_tests", "schedule_days", "dispatch_load",
           "daily_test", "daily_tests", "true_max_dpsi", "true_crossing_day", "SECONDS_PER_DAY"]

SECONDS_PER_DAY = 86400.0
_U_GRID = np.linspace(0.0, 100.0, 200001)   # dense tabulation of f0 for its inverse
_DAY_STEP = 1.0 / 1440.0                    # coarse grid of true_crossing_day: one minute


def _at_least(name: str, v: float, low: float, strict: bool = False) -> float:
    fv = _finite(name, v)
    if fv < low or (strict and fv == low):
        raise ValueError(f"{name} = {fv} must be {'>' if strict else '>='} {low}")
    return fv


def _int(name: str, v: int, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
        raise ValueError(f"{name} must be an int >= {low}, got {v!r}")
    return int(v)


@dataclass(frozen=True)
class DepositGrowthConfig:
    """The growing-deposit scenario; validated at construction (ValueError with the reason).

    Growth (3.38 scale): s(t) = scale_per_day τ + acceleration τ² with τ = t - start [days],
    start = onset_day, or clean_day once the valve has been cleaned (s drops to 0 there and
    grows again at the same rate); s = 0 before onset_day.  deposit gives the shape (κ, c, σ) at
    unit scale; valve the nominal map f0 of the simulated unit.

    Tests: tests_per_day (may be fractional, 0.5 = every other day) over `days`; test i's
    dispatch load is drawn uniformly from dispatch_loads by the seed.  approach_s is the whole
    approach (hold_s at the dispatch load, the ramp at ramp_per_s [1/s] to test_load, settling);
    the ramp must end inside it, and one test must fit in its slot.
    """

    days: float = 40.0
    tests_per_day: float = 1.0
    scale_per_day: float = 0.025
    acceleration: float = 0.0
    onset_day: float = 0.0
    clean_day: float | None = None
    test_load: float = 0.7
    dispatch_loads: tuple[float, float] = (0.5, 0.9)
    approach_s: float = 120.0
    hold_s: float = 20.0
    ramp_per_s: float = 0.005
    n_samples: int = 8192
    sample_rate_hz: float = 10.0
    seed: int = 0
    deposit: Contamination = DEFAULT_CONTAMINATION
    valve: ValveParams = DEFAULT_VALVE

    def __post_init__(self) -> None:
        self._check_growth()
        self._check_loads()
        self._check_timing()
        _int("DepositGrowthConfig.seed", self.seed, 0)
        if not isinstance(self.deposit, Contamination) or self.deposit.scale != 1.0:
            raise ValueError("DepositGrowthConfig.deposit must be a Contamination at scale 1.0 (the shape)")
        if not isinstance(self.valve, ValveParams):
            raise ValueError("DepositGrowthConfig.valve must be a ValveParams")

    def _check_growth(self) -> None:
        days = _at_least("DepositGrowthConfig.days", self.days, 0.0, strict=True)
        _at_least("DepositGrowthConfig.scale_per_day", self.scale_per_day, 0.0)
        _at_least("DepositGrowthConfig.acceleration", self.acceleration, 0.0)
        onset = _at_least("DepositGrowthConfig.onset_day", self.onset_day, 0.0)
        if onset >= days:
            raise ValueError(f"DepositGrowthConfig.onset_day = {onset} must lie before the end (day {days})")
        if self.clean_day is not None:
            clean = _finite("DepositGrowthConfig.clean_day", self.clean_day)
            if not onset < clean < days:
                raise ValueError(f"DepositGrowthConfig.clean_day = {clean} must lie after onset_day ({onset}) "
                                 f"and before the end (day {days})")

    def _check_loads(self) -> None:
        _load("DepositGrowthConfig.test_load", self.test_load)
        if len(self.dispatch_loads) != 2:
            raise ValueError("DepositGrowthConfig.dispatch_loads must be (low, high)")
        low = _load("DepositGrowthConfig.dispatch_loads[0]", self.dispatch_loads[0])
        high = _load("DepositGrowthConfig.dispatch_loads[1]", self.dispatch_loads[1])
        if low > high:
            raise ValueError(f"DepositGrowthConfig.dispatch_loads = {self.dispatch_loads}: low above high")

    def _check_timing(self) -> None:
        per_day = _at_least("DepositGrowthConfig.tests_per_day", self.tests_per_day, 0.0, strict=True)
        fs = _finite("DepositGrowthConfig.sample_rate_hz", self.sample_rate_hz)
        if not 4.0 <= fs <= 10.0:
            raise ValueError(f"DepositGrowthConfig.sample_rate_hz = {fs} outside [4, 10] Hz")
        n = _int("DepositGrowthConfig.n_samples", self.n_samples, 1)
        ramp = _at_least("DepositGrowthConfig.ramp_per_s", self.ramp_per_s, 0.0, strict=True)
        hold = _at_least("DepositGrowthConfig.hold_s", self.hold_s, 0.0)
        approach = _at_least("DepositGrowthConfig.approach_s", self.approach_s, 0.0)
        ramp_s = _longest_ramp(self.test_load, self.dispatch_loads) / ramp
        if hold + ramp_s > approach:
            raise ValueError(f"DepositGrowthConfig: hold_s ({hold}) + the longest ramp ({ramp_s:.1f} s) exceed "
                             f"approach_s ({approach}); the experiment would start on the ramp")
        if approach + n / fs > SECONDS_PER_DAY / per_day:
            raise ValueError("DepositGrowthConfig: one test (approach + experiment) is longer than its slot")
        if math.floor(self.days * per_day + 1e-9) < 1:
            raise ValueError("DepositGrowthConfig: days * tests_per_day gives no test")

    @property
    def dt(self) -> float:
        """Sample period of the tests [s]."""
        return 1.0 / self.sample_rate_hz


def _longest_ramp(test_load: float, loads: tuple[float, float]) -> float:
    """Largest load change from a dispatch load to the test load (fraction of Ω_MAX)."""
    return max(abs(float(test_load) - float(x)) for x in loads)


@dataclass(frozen=True, eq=False)
class DailyTest:
    """One identification experiment of the scenario and its truth.

    day and t_s locate the experiment's end (days, seconds since the scenario start); scale is
    scale_at(cfg, day), held over the test.  record is the experiment alone (n_samples at the
    test load, chapter-3 excitation; its t counts from the test's own start), approach the
    hold + ramp + settling before it when asked for.
    """

    index: int
    day: float
    t_s: float
    scale: float
    dispatch_load: float
    record: Record
    approach: Record | None = None


def scale_at(cfg: DepositGrowthConfig, t_days: float | np.ndarray) -> float | np.ndarray:
    """True deposit scale s(t) of (3.38) at t_days (scalar or array); the scenario's only truth."""
    t = np.asarray(t_days, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError("scale_at: t_days must be finite")
    start = np.full_like(t, float(cfg.onset_day))
    if cfg.clean_day is not None:
        start = np.where(t >= cfg.clean_day, float(cfg.clean_day), start)
    tau = np.maximum(t - start, 0.0)
    s = cfg.scale_per_day * tau + cfg.acceleration * tau * tau
    return float(s) if s.ndim == 0 else s


def n_tests(cfg: DepositGrowthConfig) -> int:
    """Number of tests in the scenario: whole slots of 1 / tests_per_day days within `days`."""
    return int(math.floor(cfg.days * cfg.tests_per_day + 1e-9))


def schedule_days(cfg: DepositGrowthConfig) -> np.ndarray:
    """Day of each test's experiment end, (i + 1) / tests_per_day for i = 0 .. n_tests - 1."""
    return np.arange(1, n_tests(cfg) + 1, dtype=float) / cfg.tests_per_day


def _streams(cfg: DepositGrowthConfig, index: int) -> tuple[np.random.Generator, int]:
    """(dispatch-load generator, simulator seed) of test `index`: a child of cfg.seed per test, so
    each test is reproducible on its own and independent of the others."""
    child = np.random.SeedSequence(int(cfg.seed), spawn_key=(int(index),))
    s_load, s_sim = child.spawn(2)
    return np.random.Generator(np.random.PCG64(s_load)), int(s_sim.generate_state(1, dtype=np.uint32)[0])


def dispatch_load(cfg: DepositGrowthConfig, index: int) -> float:
    """Load the unit runs at before test `index` (uniform on dispatch_loads, from the seed)."""
    low, high = cfg.dispatch_loads
    return float(_streams(cfg, _int("index", index, 0))[0].uniform(low, high))


def _simulator(cfg: DepositGrowthConfig, index: int, load: float, scale: float) -> Simulator:
    """Fresh simulator trimmed at `load` with the deposit at `scale` (None if clean)."""
    cont = replace(cfg.deposit, scale=scale) if scale > 0.0 else None
    seed = _streams(cfg, index)[1]
    return Simulator(SimConfig(sample_rate_hz=cfg.sample_rate_hz, load_fraction=load, seed=seed,
                               contamination=cont, valve=cfg.valve))


def _approach(sim: Simulator, cfg: DepositGrowthConfig) -> Record:
    """Hold at the dispatch load, ramp to the test load, settle: approach_s in all."""
    n_hold = int(round(cfg.hold_s * cfg.sample_rate_hz))
    n_all = int(round(cfg.approach_s * cfg.sample_rate_hz))
    hold = sim.run(n_hold)
    sim.set_load(cfg.test_load, cfg.ramp_per_s)
    return Record.concat([hold, sim.run(n_all - n_hold)])


def daily_test(cfg: DepositGrowthConfig, index: int, keep_approach: bool = False) -> DailyTest:
    """Simulate test `index` alone (same result as the index-th item of daily_tests)."""
    i = _int("index", index, 0)
    if i >= n_tests(cfg):
        raise ValueError(f"index {i} beyond the scenario's {n_tests(cfg)} tests")
    day = (i + 1) / cfg.tests_per_day
    scale = float(scale_at(cfg, day))
    load = dispatch_load(cfg, i)
    sim = _simulator(cfg, i, load, scale)
    approach = _approach(sim, cfg)
    sim.set_excitation(CHAPTER3)
    rec = sim.run(cfg.n_samples)
    return DailyTest(i, day, day * SECONDS_PER_DAY, scale, load, rec, approach if keep_approach else None)


def daily_tests(cfg: DepositGrowthConfig, keep_approach: bool = False) -> Iterator[DailyTest]:
    """All tests in order, one at a time (a generator: memory stays at one test)."""
    for i in range(n_tests(cfg)):
        yield daily_test(cfg, i, keep_approach)


def _unit_distortion(v: np.ndarray, valve_params: ValveParams, deposit: Contamination) -> np.ndarray:
    """-Δf(f0⁻¹(v)) at unit scale; f0 inverted by dense tabulation (independent of any fit)."""
    x = np.asarray(v, dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError("v must be a non-empty array of finite flow areas")
    table = f0(_U_GRID, valve_params)
    if x.min() < table[0] or x.max() > table[-1]:
        raise ValueError(f"v outside the valve's flow-area range [{table[0]:.4f}, {table[-1]:.4f}]")
    return -delta_f(np.interp(x, table, _U_GRID), replace(deposit, scale=1.0))


def true_max_dpsi(v: np.ndarray, scale: float, valve_params: ValveParams = DEFAULT_VALVE,
                  deposit: Contamination = DEFAULT_CONTAMINATION) -> float:
    """max over v of |-Δf(f0⁻¹(v))| for the (3.38) deposit at `scale`: the true local distortion
    a chapter-3 health comparison over the flow-area cells v (midpoints) should report."""
    s = _at_least("scale", scale, 0.0)
    return s * float(np.max(np.abs(_unit_distortion(v, valve_params, deposit))))


def _day_grid(cfg: DepositGrowthConfig, after: float) -> np.ndarray:
    """Days from `after` to cfg.days in steps of a minute, with the growth's kinks as nodes, so
    that s(t) is continuous and non-decreasing between neighbours."""
    n = max(int(math.ceil((cfg.days - after) / _DAY_STEP)), 1)
    nodes = [d for d in (cfg.onset_day, cfg.clean_day) if d is not None and after < d < cfg.days]
    return np.unique(np.concatenate([np.linspace(after, cfg.days, n + 1), nodes]))


def true_crossing_day(cfg: DepositGrowthConfig, v: np.ndarray, tau: float,
                      after_day: float | None = None) -> float:
    """First day >= after_day at which true_max_dpsi over v reaches tau; NaN if not by cfg.days.

    after_day defaults to the last cleaning (clean_day, else 0): the crossing that matters is the
    one of the deposit in place.  Found on a one-minute day grid, then by bisection.
    """
    tau = _at_least("tau", tau, 0.0, strict=True)
    last_clean = cfg.clean_day if cfg.clean_day is not None else 0.0
    after = last_clean if after_day is None else _finite("after_day", after_day)
    if not 0.0 <= after <= cfg.days:
        raise ValueError(f"after_day = {after} outside the scenario [0, {cfg.days}]")
    unit = true_max_dpsi(v, 1.0, cfg.valve, cfg.deposit)
    grid = _day_grid(cfg, after)
    hit = np.nonzero(unit * scale_at(cfg, grid) >= tau)[0]
    if hit.size == 0:
        return float("nan")
    j = int(hit[0])
    if j == 0:
        return float(grid[0])
    lo, hi = float(grid[j - 1]), float(grid[j])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if unit * float(scale_at(cfg, mid)) >= tau:
            hi = mid
        else:
            lo = mid
    return hi
