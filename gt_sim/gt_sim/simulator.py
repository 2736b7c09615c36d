"""Closed-loop gas-turbine simulator: valve, turbine, existing controllers, load, sensors.

Signal flow per sample k (sample period Ts = 1/sample_rate_hz, ZOH on all commands):

  measure y(k) at t_k  (N_GP, T5 thermocouple, P2, load, lube-oil pressure, bearings; + noise)
  u(k)   = ū + C11(q)(speed_ref + r_e - N_GP)(k) + u_e1(k) + outer_fuel(k)     (3.4), C11 strictly proper
  θc(k)  = θ̄ + C22(q)(T5_ref - T5)(k)  [regulating, Ω̄f > 50 %]  or  schedule(Ω̄f)  [below]
           + u_e2(k) + outer_vigv(k)
  w(k)   = f(u(k)) = f0(u) - Δf(u)    (3.38)  -- static, applied to the command
  [t_k, t_k+1):  positioner lag -> fuel-system lag -> combustor delay -> Wf = k_wf · (.)
                 VIGV actuator lag -> airflow -> compressor-discharge lag; shaft; T5 sensor lags
  load demand P_d = Ω̄_set + Ω_d(k)/Ω_MAX over the interval

Every lag/delay sits after the static map, so w -> N_GP is exactly "static nonlinearity, then
linear dynamics (locally)" as in Fig. 3.2; the known input delay of that path, counted in
samples, is `Simulator.input_delay_samples` = 1 + floor(t_d / Ts) (the 1 is the ZOH/sampling
delay; t_d = effective combustor delay; first nonzero response of N_GP to w(k) is at k + nk).

The inner step uses Python floats and exact exponential updates for the lags (fixed step
h = Ts / substeps; shaft by explicit Euler).  All randomness comes from numpy Generators
spawned from SimConfig.seed (one for excitation, one for sensor noise).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Sequence

import numpy as np

from .bearing import UNIT_BEARINGS, BearingParams, BearingStepper
from .controllers import C11_DESIGN, C22_DESIGN, PIStepper
from .excitation import EXCITATION_OFF, ExcitationConfig
from .turbine import DEFAULT_TURBINE, LOAD_MAX, LOAD_MIN, TrimPoint, TurbineParams, trim
from .valve import Contamination, ValveParams

__all__ = ["NoiseConfig", "NOISE_OFF", "SimConfig", "config_from_dict", "Sample", "Record", "Simulator", "simulate",
           "SAMPLE_FIELDS", "REAL_TIME_DAYS_PER_HOUR", "DAYS_PER_HOUR_MAX"]

_BLOCK = 1024  # random numbers are drawn in blocks of this many samples (deterministic)

#: Deposit days per simulated hour when the deposit grows in real time (no compression).
REAL_TIME_DAYS_PER_HOUR = 1.0 / 24.0
#: Largest deposit time compression: one deposit day per simulated second, so a deposit day still
#: spans 4..10 samples (rate_hz) and the scale (3.38) moves by at most growth/rate_hz per sample.
DAYS_PER_HOUR_MAX = 3600.0


def _check_finite(name: str, v: float) -> float:
    try:
        fv = float(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number, got {v!r}") from exc
    if not math.isfinite(fv):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return fv


def _check_load(name: str, v: float) -> float:
    fv = _check_finite(name, v)
    if not (LOAD_MIN - 1e-9 <= fv <= LOAD_MAX + 1e-9):
        raise ValueError(f"{name} = {fv} outside the operating range [{LOAD_MIN}, {LOAD_MAX}] (load fraction)")
    return fv


def _check_growth(growth_name: str, growth: float, days_name: str, days_per_hour: float, fault: bool) -> None:
    """A growing deposit (3.38): growth >= 0 per deposit day, compression 0..DAYS_PER_HOUR_MAX, growth
    only where there is a deposit to grow."""
    g = _check_finite(growth_name, growth)
    if g < 0.0:
        raise ValueError(f"{growth_name} = {g} must be >= 0 (a deposit does not shrink by itself)")
    d = _check_finite(days_name, days_per_hour)
    if not 0.0 <= d <= DAYS_PER_HOUR_MAX:
        raise ValueError(f"{days_name} = {d} outside [0, {DAYS_PER_HOUR_MAX:g}] deposit days per simulated hour "
                         "(at most one deposit day per simulated second)")
    if g > 0.0 and not fault:
        raise ValueError(f"{growth_name} = {g} needs a contamination to grow (the fault is off)")


@dataclass(frozen=True)
class NoiseConfig:
    """Gaussian sensor-noise standard deviations (0 switches a channel's noise off)."""

    speed_pct: float = 0.005
    t5_k: float = 0.3
    p2_kpa: float = 1.0
    load_mw: float = 0.005
    lube_kpa: float = 0.5
    bearing_k: float = 0.05

    def __post_init__(self) -> None:
        for f_ in fields(self):
            v = _check_finite(f"NoiseConfig.{f_.name}", getattr(self, f_.name))
            if v < 0.0:
                raise ValueError(f"NoiseConfig.{f_.name} is a standard deviation and must be >= 0")


NOISE_OFF = NoiseConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SimConfig:
    """Everything a run depends on; validated at construction (ValueError with the reason).

    sample_rate_hz in [4, 10]; substeps per sample (internal step <= 0.05 s); load_fraction Ω̄ in
    [0.4, 0.9]; seed drives all randomness; contamination (3.38) switches on at
    contamination_onset_s (0 = from the start, then the trim already accounts for it);
    bearing selects the unit (UNIT_BEARINGS[0..2]).

    A slowly growing deposit: from the onset the (3.38) scale grows by contamination_growth_per_day
    (>= 0, only with a contamination) per deposit day on top of contamination.scale, and
    deposit_days_per_hour (0..DAYS_PER_HOUR_MAX) deposit days pass per simulated hour, so
    scale(t) = contamination.scale + growth * (t - onset) * days_per_hour / 3600.  The default
    REAL_TIME_DAYS_PER_HOUR (1/24) is real time; 240 runs 240 deposit days per simulated hour (40
    days, 10 minutes).  Growth 0 is a constant deposit, sample for sample the same as without growth.
    """

    sample_rate_hz: float = 10.0
    substeps: int = 5
    load_fraction: float = 0.7
    seed: int = 0
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    excitation: ExcitationConfig = EXCITATION_OFF
    contamination: Contamination | None = None
    contamination_onset_s: float = 0.0
    contamination_growth_per_day: float = 0.0
    deposit_days_per_hour: float = REAL_TIME_DAYS_PER_HOUR
    speed_ref_pct: float = 100.0
    valve: ValveParams = field(default_factory=ValveParams)
    turbine: TurbineParams = DEFAULT_TURBINE
    bearing: BearingParams = UNIT_BEARINGS[0]

    def __post_init__(self) -> None:
        fs = _check_finite("SimConfig.sample_rate_hz", self.sample_rate_hz)
        if not (4.0 <= fs <= 10.0):
            raise ValueError(f"SimConfig.sample_rate_hz = {fs} outside [4, 10] Hz")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)):
            raise ValueError(f"SimConfig.substeps must be an int, got {self.substeps!r}")
        if not (1 <= int(self.substeps) <= 100):
            raise ValueError(f"SimConfig.substeps = {self.substeps} outside [1, 100]")
        _check_load("SimConfig.load_fraction", self.load_fraction)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"SimConfig.seed must be a non-negative int, got {self.seed!r}")
        onset = _check_finite("SimConfig.contamination_onset_s", self.contamination_onset_s)
        if onset < 0.0:
            raise ValueError("SimConfig.contamination_onset_s must be >= 0")
        ref = _check_finite("SimConfig.speed_ref_pct", self.speed_ref_pct)
        if not (95.0 <= ref <= 105.0):
            raise ValueError(f"SimConfig.speed_ref_pct = {ref} outside [95, 105] %")
        for name, typ in (("noise", NoiseConfig), ("excitation", ExcitationConfig), ("valve", ValveParams),
                          ("turbine", TurbineParams), ("bearing", BearingParams)):
            if not isinstance(getattr(self, name), typ):
                raise ValueError(f"SimConfig.{name} must be a {typ.__name__}")
        if self.contamination is not None and not isinstance(self.contamination, Contamination):
            raise ValueError("SimConfig.contamination must be a Contamination or None")
        _check_growth("SimConfig.contamination_growth_per_day", self.contamination_growth_per_day,
                      "SimConfig.deposit_days_per_hour", self.deposit_days_per_hour, self.contamination is not None)
        h = 1.0 / fs / int(self.substeps)
        if h > 0.05 + 1e-12:
            raise ValueError(f"internal step {h:.3f} s coarser than 0.05 s; raise substeps")

    @property
    def dt(self) -> float:
        return 1.0 / self.sample_rate_hz


@dataclass(frozen=True)
class Sample:
    k: int                    # sample index
    t: float                  # s
    load_fraction: float      # Ω̄ = Ω / Ω_MAX (measured)
    n_gp: float               # % rated speed (measured)
    speed_ref: float          # % (set point r0; the controller sees speed_ref + r_e)
    t5: float                 # K (thermocouple, measured)
    t5_ref: float             # K (load-dependent reference; used only while t5_regulating)
    p2: float                 # kPa (measured)
    fuel_demand: float        # u, % span: C11 output + u_e1 + outer fuel, clipped to [0, 100]
    vigv_cmd: float           # deg: C22 or schedule + u_e2 + outer VIGV, clipped to limits
    load_power: float         # Ω, MW (measured)
    lube_oil_pressure: float  # kPa (measured)
    t_brg23: float            # K
    t_gpthrust: float         # K
    r_e: float                # % speed-reference excitation
    u_e1: float               # % span fuel excitation
    u_e2: float               # deg VIGV excitation
    omega_d: float            # MW load disturbance
    w: float                  # truth: effective flow area f(u(k)) (static map of the command)
    f0_u: float               # truth: f0(u(k))
    delta_f: float            # truth: Δf(u(k))
    t5_regulating: int        # 1 if the VIGV regulate T5 at this sample, 0 on schedule


SAMPLE_FIELDS: tuple[str, ...] = tuple(f_.name for f_ in fields(Sample))
_INT_FIELDS = ("k", "t5_regulating")


@dataclass(frozen=True, eq=False)
class Record:
    """Batch output: one ndarray per Sample field (same names) plus metadata."""

    k: np.ndarray
    t: np.ndarray
    load_fraction: np.ndarray
    n_gp: np.ndarray
    speed_ref: np.ndarray
    t5: np.ndarray
    t5_ref: np.ndarray
    p2: np.ndarray
    fuel_demand: np.ndarray
    vigv_cmd: np.ndarray
    load_power: np.ndarray
    lube_oil_pressure: np.ndarray
    t_brg23: np.ndarray
    t_gpthrust: np.ndarray
    r_e: np.ndarray
    u_e1: np.ndarray
    u_e2: np.ndarray
    omega_d: np.ndarray
    w: np.ndarray
    f0_u: np.ndarray
    delta_f: np.ndarray
    t5_regulating: np.ndarray
    dt: float
    input_delay_samples: int

    def __len__(self) -> int:
        return int(self.k.shape[0])

    @staticmethod
    def concat(records: Sequence["Record"]) -> "Record":
        if not records:
            raise ValueError("Record.concat needs at least one record")
        kw = {n: np.concatenate([getattr(r, n) for r in records]) for n in SAMPLE_FIELDS}
        return Record(**kw, dt=records[0].dt, input_delay_samples=records[0].input_delay_samples)


class Simulator:
    """Stateful closed-loop simulator.  See module docstring for the signal flow."""

    def __init__(self, config: SimConfig) -> None:
        if not isinstance(config, SimConfig):
            raise ValueError("Simulator needs a SimConfig")
        self.config = config
        self.reset()

    # ------------------------------------------------------------------ setup
    @property
    def dt(self) -> float:
        return self._dt

    @property
    def input_delay_samples(self) -> int:
        """Known input delay nk of w -> N_GP in samples (Assumption 4, chapter 3)."""
        return 1 + int(math.floor(self.combustor_delay_s / self._dt + 1e-9))

    @property
    def combustor_delay_s(self) -> float:
        """Effective combustor delay (configured delay rounded to whole internal steps)."""
        return self._nd * self._h

    @property
    def trim_point(self) -> TrimPoint:
        """Steady state the last reset() started from."""
        return self._trim

    @property
    def load_now(self) -> float:
        """Load set point in force now (moves along a ramp towards load_setpoint)."""
        return self._load_set

    @property
    def t5_regulating(self) -> bool:
        """True while the VIGV regulate T5 (filtered load above 50 %)."""
        return self._regulating

    @property
    def excitation(self) -> ExcitationConfig:
        """The excitation now in force."""
        return self._exc

    @property
    def contamination(self) -> Contamination | None:
        """The valve contamination (3.38) now in force, with the scale the last sample's valve map used
        (or the one set since); None = healthy, and a pending onset is not yet in force."""
        cont = self._cont
        if cont is None or not self._rate:
            return cont
        return replace(cont, scale=self._deposit_scale(self._dep_t))

    @property
    def deposit_scale(self) -> float | None:
        """The (3.38) scale of `contamination` as a float, without building a Contamination (per sample)."""
        if self._cont is None:
            return None
        return self._deposit_scale(self._dep_t) if self._rate else self._cont.scale

    @property
    def deposit_day(self) -> float | None:
        """Deposit days since the contamination now in force came into force (None = healthy)."""
        if self._cont is None:
            return None
        return self._deposit_day(self._dep_t)

    @property
    def contamination_growth_per_day(self) -> float:
        """Growth of the (3.38) scale per deposit day now in force (0 = a constant deposit)."""
        return self._growth

    @property
    def deposit_days_per_hour(self) -> float:
        """Deposit days per simulated hour now in force (the time compression of the growth)."""
        return self._days_per_hour

    @property
    def load_setpoint(self) -> float:
        """The load set point Omega-bar the simulator is moving to (step or ramp target)."""
        return self._load_target

    def reset(self) -> None:
        """Start at the trimmed steady state at config.load_fraction, t = 0, k = 0, fresh seeds."""
        cfg = self.config
        tp = cfg.turbine
        self._dt = 1.0 / cfg.sample_rate_hz
        self._s = int(cfg.substeps)
        self._h = self._dt / self._s
        h = self._h
        self._nd = int(round(tp.combustor_delay_s / h))
        self._a_pos = 1.0 - math.exp(-h / cfg.valve.tau_pos_s)
        self._a_fs = 1.0 - math.exp(-h / tp.tau_fuel_s)
        self._a_v = 1.0 - math.exp(-h / tp.tau_vigv_s)
        self._a_cd = 1.0 - math.exp(-h / tp.tau_cd_s)
        self._a_sh = 1.0 - math.exp(-h / tp.tau_shield_s)
        self._a_tc = 1.0 - math.exp(-h / tp.tau_tc_s)
        self._a_lf = 1.0 - math.exp(-self._dt / tp.tau_load_filter_s)

        ss = np.random.SeedSequence(int(cfg.seed))
        s_exc, s_noise = ss.spawn(2)
        self._rng_exc = np.random.Generator(np.random.PCG64(s_exc))
        self._rng_noise = np.random.Generator(np.random.PCG64(s_noise))
        self._blk_i = _BLOCK
        self._exc_blk: list = []
        self._noise_blk: list = []

        self._exc = cfg.excitation
        self._cont_pending = cfg.contamination if cfg.contamination_onset_s > 0.0 else None
        self._cont = None if self._cont_pending is not None else cfg.contamination
        self._onset = cfg.contamination_onset_s
        self._set_growth_rates(cfg.contamination_growth_per_day, cfg.deposit_days_per_hour)
        self._dep_t0 = self._dep_t = self._onset   # the deposit has scale self._cont.scale at _dep_t0
        self._dep_day0 = 0.0                       # ... and is that many deposit days old there

        load = float(cfg.load_fraction)
        tr = trim(load, tp, cfg.valve, self._cont)
        self._trim = tr
        self._ref_trim = tr   # trim at the current load set point (excitation amplitudes)
        self.t = 0.0
        self.k = 0
        self._n = 1.0
        self._pos = tr.w
        self._fs = tr.w
        self._ring = [tr.w] * self._nd
        self._ri = 0
        self._wf = tp.k_wf * tr.w
        self._theta = tr.theta_deg
        self._wa_l = tr.wa
        self._sh = tr.t5_k
        self._tc = tr.t5_k
        self._load_f = load
        self._load_set = load
        self._load_target = load
        self._ramp = 0.0
        self._regulating = tr.regulating
        self._c11 = PIStepper(C11_DESIGN, self._dt)
        self._c22 = PIStepper(C22_DESIGN, self._dt)
        self._bias1 = tr.u
        self._bias2 = tr.theta_deg
        self._th_base = tr.theta_deg      # VIGV command before excitation / outer loop
        self._sched_off = 0.0             # bumpless hand-back offset, decays on the schedule
        self._a_sched = math.exp(-self._dt / 10.0)
        self._speed_ref = float(cfg.speed_ref_pct)
        pl0 = tp.lube_nominal_kpa
        self._bear = BearingStepper(cfg.bearing, self._dt, (100.0, tr.theta_deg, pl0))
        self._t5r0 = tp.t5_ref(tp.regulate_above)   # T5_ref(load) = t5r0 + slope (load - 0.5)

    # ------------------------------------------------------------------ commands
    def set_load(self, fraction: float, ramp_per_s: float | None = None) -> None:
        """New load set point (Ω̄ in [0.4, 0.9]); a step, or a ramp at ramp_per_s [1/s]."""
        target = _check_load("load set point", fraction)
        if ramp_per_s is not None:
            r = _check_finite("ramp_per_s", ramp_per_s)
            if r <= 0.0:
                raise ValueError("ramp_per_s must be > 0 (or None for a step)")
        self._ref_trim = trim(target, self.config.turbine, self.config.valve, self.contamination)
        self._load_target = target
        if ramp_per_s is None:
            self._load_set = target
            self._ramp = 0.0
        else:
            self._ramp = float(ramp_per_s)

    def step_load(self, delta_fraction: float) -> None:
        """Load step by delta (fraction of Ω_MAX); the result must stay in [0.4, 0.9]."""
        d = _check_finite("delta_fraction", delta_fraction)
        self.set_load(self._load_target + d)

    def set_fault(self, contamination: Contamination | None) -> None:
        """Switch valve contamination on (now) or off (None).

        A deposit set now is deposit day 0 at its own scale and grows from there at the growth in
        force; switching the fault off also ends the growth (there is nothing left to grow).
        """
        if contamination is not None and not isinstance(contamination, Contamination):
            raise ValueError("set_fault needs a Contamination or None")
        self._cont = contamination
        self._cont_pending = None
        self._dep_t0 = self._dep_t = self.t
        self._dep_day0 = 0.0
        if contamination is None:
            self._set_growth_rates(0.0, self._days_per_hour)

    def set_growth(self, growth_per_day: float, days_per_hour: float) -> None:
        """New growth of the (3.38) scale per deposit day and time compression, from now on.

        The deposit in force keeps its scale and its age: only the slope changes (no step in the
        valve map); a pending onset starts growing at the new rate.  Growth > 0 needs a fault.
        """
        _check_growth("growth_per_day", growth_per_day, "days_per_hour", days_per_hour,
                      self._cont is not None or self._cont_pending is not None)
        if self._cont is not None:
            t = self.t
            scale, day = self._deposit_scale(t), self._deposit_day(t)
            if scale != self._cont.scale:
                self._cont = replace(self._cont, scale=scale)
            self._dep_t0 = self._dep_t = t
            self._dep_day0 = day
        self._set_growth_rates(growth_per_day, days_per_hour)

    def _set_growth_rates(self, growth_per_day: float, days_per_hour: float) -> None:
        """Keep growth, compression and their product (the scale's slope per simulated second) together."""
        self._growth = float(growth_per_day)
        self._days_per_hour = float(days_per_hour)
        self._rate = self._growth * self._days_per_hour / 3600.0   # scale per simulated second

    def _deposit_scale(self, t: float) -> float:
        """(3.38) scale at simulated time t of the current growth: base + growth * deposit days since _dep_t0."""
        return self._cont.scale + self._rate * (t - self._dep_t0)

    def _deposit_day(self, t: float) -> float:
        """Deposit age at simulated time t: days since the deposit came into force, at the compression in force."""
        return self._dep_day0 + (t - self._dep_t0) * self._days_per_hour / 3600.0

    def set_excitation(self, excitation: ExcitationConfig, seed: int | None = None) -> None:
        """Change excitation amplitudes; optionally restart the excitation stream from `seed`."""
        if not isinstance(excitation, ExcitationConfig):
            raise ValueError("set_excitation needs an ExcitationConfig")
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"excitation seed must be a non-negative int, got {seed!r}")
            ss = np.random.SeedSequence([int(self.config.seed), int(seed)])
            self._rng_exc = np.random.Generator(np.random.PCG64(ss))
            if self._blk_i < _BLOCK:  # redraw the rest of the current block from the new stream
                rest = self._rng_exc.uniform(-1.0, 1.0, size=(_BLOCK - self._blk_i, 4)).tolist()
                self._exc_blk = self._exc_blk[: self._blk_i] + rest
        self._exc = excitation

    # ------------------------------------------------------------------ stepping
    def _refill(self) -> None:
        self._exc_blk = self._rng_exc.uniform(-1.0, 1.0, size=(_BLOCK, 4)).tolist()
        self._noise_blk = self._rng_noise.standard_normal(size=(_BLOCK, 7)).tolist()
        self._blk_i = 0

    def _advance(self, outer_fuel: float, outer_vigv: float) -> tuple:
        cfg = self.config
        tp = cfg.turbine
        nz = cfg.noise
        if self._blk_i >= _BLOCK:
            self._refill()
        ex_r = self._exc_blk[self._blk_i]
        nr = self._noise_blk[self._blk_i]
        self._blk_i += 1
        t = self.t
        if self._cont_pending is not None and t >= self._onset:
            self._cont = self._cont_pending
            self._cont_pending = None

        # load set point ramp
        if self._ramp > 0.0:
            step = self._ramp * self._dt
            diff = self._load_target - self._load_set
            self._load_set = self._load_target if abs(diff) <= step else self._load_set + math.copysign(step, diff)

        exc = self._exc
        ref = self._ref_trim
        r_e = exc.speed_ref * ex_r[0]
        u_e1 = exc.fuel * ref.u * ex_r[1]
        u_e2 = exc.vigv * ref.theta_deg * ex_r[2]
        omega_max = tp.omega_max_mw
        omega_d = exc.load * omega_max * ex_r[3]
        p_d = self._load_set + omega_d / omega_max

        # ---- measurements at t_k
        n = self._n
        n_meas = 100.0 * n + nz.speed_pct * nr[0]
        t5_meas = self._tc + nz.t5_k * nr[1]
        p2 = tp.p2(self._wf, self._wa_l) + nz.p2_kpa * nr[2]
        pe = p_d * (1.0 + tp.d_load * (n - 1.0))
        load_mw = pe * omega_max + nz.load_mw * nr[3]
        load_frac = load_mw / omega_max
        pl = tp.lube_nominal_kpa * n * n + nz.lube_kpa * nr[4]
        brg, thr = self._bear.output()
        brg += nz.bearing_k * nr[5]
        thr += nz.bearing_k * nr[6]

        # ---- filtered load -> VIGV mode, schedule, T5 reference
        self._load_f += self._a_lf * (load_frac - self._load_f)
        lf = self._load_f
        if self._regulating:
            if lf < tp.regulate_above - tp.regulate_hysteresis:
                self._regulating = False      # bumpless: start the schedule from the last angle
                self._sched_off = self._th_base - tp.schedule(lf)
        elif lf > tp.regulate_above + tp.regulate_hysteresis:
            self._regulating = True           # bumpless: C22 starts from the scheduled angle
            self._c22.reset()
            self._bias2 = self._th_base
        t5_ref = self._t5r0 + tp.t5_ref_per_load * (lf - tp.regulate_above)

        # ---- C11: speed -> fuel demand
        e1 = self._speed_ref + r_e - n_meas
        u_raw = self._bias1 + self._c11.output() + u_e1 + outer_fuel
        u = min(max(u_raw, 0.0), 100.0)
        sat1 = (u_raw > 100.0 and e1 > 0.0) or (u_raw < 0.0 and e1 < 0.0)
        self._c11.update(e1, sat1)

        # ---- C22: T5 -> VIGV (or schedule)
        vmin, vmax = tp.vigv_min_deg, tp.vigv_max_deg
        if self._regulating:
            e2 = t5_ref - t5_meas
            th_base = self._bias2 + self._c22.output()
            th_raw = th_base + u_e2 + outer_vigv
            th_c = min(max(th_raw, vmin), vmax)
            # C22 gain is negative: e2 < 0 opens the vanes
            sat2 = (th_raw > vmax and e2 < 0.0) or (th_raw < vmin and e2 > 0.0)
            self._c22.update(e2, sat2)
        else:
            self._sched_off *= self._a_sched
            th_base = tp.schedule(lf) + self._sched_off
            th_raw = th_base + u_e2 + outer_vigv
            th_c = min(max(th_raw, vmin), vmax)
        self._th_base = th_base

        # ---- static valve map on the command (3.38)
        x = u * 0.01
        a1, a2, a3, a4 = cfg.valve.alpha
        f0u = x * (a1 + x * (a2 + x * (a3 + x * a4)))
        cont = self._cont
        df = 0.0
        if cont is not None:
            for kk, cc, ss in zip(cont.kappa, cont.c, cont.sigma):
                df += kk * math.exp(-((u - cc) ** 2) / ss)
            self._dep_t = t
            rate = self._rate   # growing deposit: _deposit_scale(t), inlined (per sample)
            df *= cont.scale + rate * (t - self._dep_t0) if rate else cont.scale
        w = f0u - df
        if w < 0.0:
            w = 0.0

        # ---- integrate over the sample period (floats only)
        h = self._h
        a_pos, a_fs, a_v, a_cd = self._a_pos, self._a_fs, self._a_v, self._a_cd
        a_sh, a_tc = self._a_sh, self._a_tc
        pos, fs, theta, wa_l, sh, tc = self._pos, self._fs, self._theta, self._wa_l, self._sh, self._tc
        ring, ri, nd = self._ring, self._ri, self._nd
        k_wf, wf_nl, k_t, d_t, k_a = tp.k_wf, tp.wf_noload, tp.k_torque, tp.d_turb, tp.k_air_torque
        g_t = tp.torque_exp
        d_l, inv_m = tp.d_load, h / tp.m_s
        wa_min = tp.wa_min
        wa_span = (1.0 - wa_min) / (vmax - vmin)
        t5b, t5g, t5x = tp.t5_base_k, tp.t5_gain_k, tp.t5_exp
        k4, k5 = tp.shield_k4, tp.shield_k5
        wf = self._wf
        for _ in range(self._s):
            pos += a_pos * (w - pos)
            fs += a_fs * (pos - fs)
            if nd:
                wd = ring[ri]
                ring[ri] = fs
                ri += 1
                if ri == nd:
                    ri = 0
            else:
                wd = fs
            wf = k_wf * wd
            theta += a_v * (th_c - theta)
            wa = n * (wa_min + wa_span * (theta - vmin))
            wa_l += a_cd * (wa - wa_l)
            dwf = wf - wf_nl
            tau_m = (k_t * dwf ** g_t if dwf > 0.0 else 0.0) + d_t * (1.0 - n) + k_a * (1.0 - wa_l)
            n += inv_m * (tau_m - p_d * (1.0 + d_l * (n - 1.0)) / n)
            t5 = t5b + t5g * (wf / wa_l) ** t5x
            sh += a_sh * (t5 - sh)
            tc += a_tc * (k4 * t5 + k5 * sh - tc)
        self._pos, self._fs, self._theta, self._wa_l, self._sh, self._tc = pos, fs, theta, wa_l, sh, tc
        self._ri = ri
        self._wf = wf
        self._n = n
        if not math.isfinite(n) or n <= 0.2:
            raise RuntimeError(f"simulator diverged at t = {t:.2f} s (speed {n:.3f} pu)")

        self._bear.update(n_meas, th_c, pl)
        k = self.k
        self.k = k + 1
        self.t = (k + 1) * self._dt
        return (k, t, load_frac, n_meas, self._speed_ref, t5_meas, t5_ref, p2, u, th_c, load_mw, pl,
                brg, thr, r_e, u_e1, u_e2, omega_d, w, f0u, df, 1 if self._regulating else 0)

    def step(self, outer_fuel: float = 0.0, outer_vigv: float = 0.0) -> Sample:
        """Advance one sample period with additive outer-loop commands (% span, deg)."""
        of = _check_finite("outer_fuel", outer_fuel)
        ov = _check_finite("outer_vigv", outer_vigv)
        return Sample(*self._advance(of, ov))

    def run(self, n_samples: int, outer: np.ndarray | None = None) -> Record:
        """Advance n_samples from the current state; outer: None or array (n_samples, 2)."""
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
            raise ValueError(f"n_samples must be a non-negative int, got {n_samples!r}")
        n_samples = int(n_samples)
        if outer is not None:
            o = np.asarray(outer, dtype=float)
            if o.shape != (n_samples, 2):
                raise ValueError(f"outer must have shape ({n_samples}, 2), got {o.shape}")
            if not np.all(np.isfinite(o)):
                raise ValueError("outer contains NaN/Inf")
            ol = o.tolist()
        out = np.empty((n_samples, len(SAMPLE_FIELDS)), dtype=float)
        adv = self._advance
        if outer is None:
            for i in range(n_samples):
                out[i] = adv(0.0, 0.0)
        else:
            for i in range(n_samples):
                oi = ol[i]
                out[i] = adv(oi[0], oi[1])
        arr = out
        kw = {}
        for j, name in enumerate(SAMPLE_FIELDS):
            col = arr[:, j].copy()
            kw[name] = col.astype(np.int64) if name in _INT_FIELDS else col
        return Record(**kw, dt=self._dt, input_delay_samples=self.input_delay_samples)


def simulate(config: SimConfig, n_samples: int, outer: np.ndarray | None = None) -> Record:
    """Batch run from the trimmed steady state: Simulator(config).run(n_samples, outer)."""
    return Simulator(config).run(n_samples, outer)


def config_from_dict(d: dict) -> SimConfig:
    """Build a SimConfig from plain data (e.g. a scenario YAML), refusing unknown keys.

    Top-level keys are SimConfig fields, plus `unit` (0..2 -> UNIT_BEARINGS[unit]).  `noise` and
    `excitation` are dicts of their fields; `contamination` is None/False, True (defaults) or a
    dict of Contamination fields.  Raises ValueError with the offending key.
    """
    if not isinstance(d, dict):
        raise ValueError("config must be a mapping")
    allowed = {f_.name for f_ in fields(SimConfig)} - {"valve", "turbine", "bearing"} | {"unit"}
    unknown = set(d) - allowed
    if unknown:
        raise ValueError(f"unknown simulator setting(s): {sorted(unknown)}")
    kw = dict(d)

    def sub(name: str, cls, default):
        v = kw.get(name, None)
        if v is None:
            return default
        if not isinstance(v, dict):
            raise ValueError(f"{name} must be a mapping of {cls.__name__} fields")
        bad = set(v) - {f_.name for f_ in fields(cls)}
        if bad:
            raise ValueError(f"unknown {name} setting(s): {sorted(bad)}")
        return cls(**{k: (tuple(x) if isinstance(x, list) else x) for k, x in v.items()})

    kw["noise"] = sub("noise", NoiseConfig, NoiseConfig())
    kw["excitation"] = sub("excitation", ExcitationConfig, EXCITATION_OFF)
    c = kw.get("contamination", None)
    if c is True:
        kw["contamination"] = Contamination()
    elif c is None or c is False:
        kw["contamination"] = None
    else:
        kw["contamination"] = sub("contamination", Contamination, None)
    if "unit" in kw:
        unit = kw.pop("unit")
        if isinstance(unit, bool) or not isinstance(unit, int) or not 0 <= unit <= 2:
            raise ValueError(f"unit must be 0, 1 or 2, got {unit!r}")
        kw["bearing"] = UNIT_BEARINGS[unit]
    try:
        return SimConfig(**kw)
    except TypeError as exc:
        raise ValueError(str(exc)) from exc
