"""Evaluation of the outer loop beyond the paper: 5 % load steps on the NONLINEAR gt_sim.

The dissertation judges K_p and its output scaling (5.29) on the identified models only (Figs 5.9-5.11,
mean peak improvements 14 % / 31 % nominal, 20 % / 31 % scaled).  Here the same three loops

    existing : the existing controllers C11, C22 alone (outer loop absent)
    nominal  : + K_p, the H2 design on the Omega_bar = 0.6 plant, sigma = 1 at every load
    scaled   : + diag(sigma(Omega_bar)) K_p, sigma from (5.29) interpolated in load (Schedule)

are run on the nonlinear simulator: from trim at Omega_bar = 0.4 ... 0.9, after ``n_pre`` samples at rest
the load set point steps by 5 % of maximum power (-5 % at 0.9, which cannot go up), 2 min follow; the outer
loop runs through ``OuterLoop.tick`` exactly as in the node, with the measured N_GP and load fraction.
Performance channels z1 = speed_ref - N_GP (% rated speed), z2 = T5_ref - T5 (K), taken as deviations from
their pre-step mean.  Reported per load: peak |z1|, |z2| after the step, the change w.r.t. the existing
controllers, whether the run settled (peak-to-peak over the last 10 s below ``SETTLE_TOL`` of the peak,
always judged on a noise-free run) and whether the supervisor stayed ACTIVE; and, on the identified
plants G_ell of the same family, ||T_{z_i w}||_inf and unit-step peaks per channel (closed_loop.py) and
the full ||T_zw||_inf of (5.29) (scaling.SigmaResult).

The plant family comes from the real COBRA identification (gt_ident.cobra.experiment /
gt_ident.cobra.family, order 6, strictly proper) on gt_sim's 5.4 experiment, imported lazily: this module
imports neither gt_sim nor gt_ident at import time and never rclpy. It lives in gt_bringup, the package that
runs the whole graph, because it needs the simulator and the identification; gt_control itself needs neither.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from gt_control.closed_loop import EvaluationSummary, LoadEvaluation, summarize
from gt_control.design import OperatingPoint, OuterLoopDesign, design_outer_loop
from gt_control.scaling import SigmaResult
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig

LOADS: tuple[float, ...] = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
STEP_FRACTION = 0.05                   # load step, fraction of maximum power
SAMPLE_RATE_HZ = 4.0                   # = 1 / dt of the identified plants
SETTLE_TOL = 0.02                      # tail peak-to-peak / peak below this = settled
TAIL_SAMPLES = 40                      # last 10 s at 4 Hz
# command limits wide enough never to bind on a 5 % step (the node's defaults are sized for it too)
SUPERVISOR = SupervisorConfig(dt=1.0 / SAMPLE_RATE_HZ, u_max=(20.0, 20.0), rate_max=(50.0, 50.0))
CASES: tuple[str, ...] = ("existing", "nominal", "scaled")


# ------------------------------------------------------------------------------ identification + design
def identify_points(seed: int = 0, order: int = 6) -> list[OperatingPoint]:
    """COBRA family (order ``order``, feedthrough=False) from gt_sim's 5.4 experiment, as OperatingPoints."""
    from gt_ident.cobra.experiment import family_signals
    from gt_ident.cobra.family import IdentSettings, identify_family
    fam = identify_family(family_signals(seed=seed), IdentSettings(order=order, feedthrough=False))
    return [OperatingPoint.from_identified(g) for g in fam]


def identified_design(seed: int = 0, **kwargs) -> tuple[list[OperatingPoint], OuterLoopDesign]:
    """Identified family and the outer-loop design on it (kwargs go to ``design_outer_loop``)."""
    pts = identify_points(seed)
    return pts, design_outer_loop(pts, **kwargs)


def nominal_only(design: OuterLoopDesign) -> OuterLoopDesign:
    """The same design with sigma = 1 everywhere (+ K_p without output scaling).

    Loads the design disabled stay disabled (the supervisor keeps the outer loop off there).
    """
    return replace(design, schedule=replace(design.schedule, sigma=np.ones_like(design.schedule.sigma)))


# ------------------------------------------------------------------------------ one nonlinear step run
@dataclass(frozen=True)
class StepRun:
    peak: np.ndarray        # (2,) max |speed error|, |T5 error| deviation after the step
    tail_p2p: np.ndarray    # (2,) peak-to-peak over the last 10 s (oscillation / not settled)
    modes: tuple            # supervisor modes after the step (empty without outer loop)
    commands: np.ndarray    # (N, 2) outer-loop commands [fuel % span, VIGV deg] (N = 0 without)
    t: np.ndarray | None = None   # (N,) s, relative to the load step
    z: np.ndarray | None = None   # (N, 2) [speed error %, T5 error K] minus their pre-step mean

    @property
    def settled(self) -> bool:
        return bool(np.all(np.isfinite(self.peak)) and np.all(self.tail_p2p < SETTLE_TOL * self.peak))

    @property
    def active(self) -> bool:
        """Never left ACTIVE after the step (True without an outer loop)."""
        return all(m == Mode.ACTIVE for m in self.modes)


def step_direction(load: float, delta: float = STEP_FRACTION) -> float:
    """+delta unless the step would leave gt_sim's load range (0.4..0.9), then -delta."""
    from gt_sim.turbine import LOAD_MAX
    return delta if load + delta <= LOAD_MAX + 1e-9 else -delta


def run_step(load: float, design: OuterLoopDesign | None, n_pre: int = 80, n_post: int = 480,
             noise: bool = False, cfg: SupervisorConfig = SUPERVISOR, seed: int = 0,
             delta: float = STEP_FRACTION, sample_rate_hz: float = SAMPLE_RATE_HZ,
             load_filter_s: float = 0.0) -> StepRun:
    """One load step of ``delta`` (sign by ``step_direction``) on gt_sim from trim at ``load``.

    ``sample_rate_hz`` is the simulator's (and so the controller's) rate; ``load_filter_s`` > 0 schedules
    on the measured load low-passed with that time constant, as the node does (its ``load_filter_s``).
    """
    from gt_sim import simulator
    if not (math.isfinite(load) and n_pre >= 5 and n_post >= TAIL_SAMPLES and sample_rate_hz > 0
            and math.isfinite(load_filter_s) and load_filter_s >= 0):
        raise ValueError(f"bad step run request: load={load}, n_pre={n_pre}, n_post={n_post}, "
                         f"rate={sample_rate_hz}, load_filter_s={load_filter_s}")
    sc = simulator.SimConfig(sample_rate_hz=sample_rate_hz, load_fraction=load, seed=seed,
                             **({} if noise else {"noise": simulator.NOISE_OFF}))
    sim = simulator.Simulator(sc)
    sim.reset()
    ol = None
    if design is not None:
        ol = OuterLoop(cfg, enabled=True)
        reason = ol.set_model(design)
        if reason:
            raise ValueError(f"design refused: {reason}")
    step = step_direction(load, delta)
    u, e, modes, cmds = (0.0, 0.0), [], [], []
    alpha = 1.0 - math.exp(-sim.dt / load_filter_s) if load_filter_s > 0 else 1.0
    omega = None
    for k in range(n_pre + n_post):
        if k == n_pre:
            sim.step_load(step)
        s = sim.step(*u)
        omega = s.load_fraction if omega is None else omega + alpha * (s.load_fraction - omega)
        if ol is not None:
            c = ol.tick(s.t, Measurement(s.t, (s.n_gp,), omega))
            u = c.u
            if k >= n_pre:
                modes.append(c.mode)
            cmds.append(c.u)
        e.append((s.speed_ref - s.n_gp, s.t5_ref - s.t5))
    e = np.array(e)
    base = e[n_pre - 5:n_pre].mean(axis=0)
    z = e - base
    dev = np.abs(z[n_pre:])
    peak = dev.max(axis=0) if np.all(np.isfinite(dev)) else np.full(2, np.inf)
    tail = e[-max(TAIL_SAMPLES, int(round(TAIL_SAMPLES * sample_rate_hz / SAMPLE_RATE_HZ))):]   # last 10 s
    t = (np.arange(n_pre + n_post) - n_pre) * sim.dt
    return StepRun(peak, tail.max(axis=0) - tail.min(axis=0), tuple(modes),
                   np.array(cmds, dtype=float).reshape(-1, 2), t, z)


def settled_and_active(r: StepRun) -> bool:
    return r.active and r.settled


# ------------------------------------------------------------------------------ the evaluation
@dataclass(frozen=True)
class CaseFigures:
    """One loop at one load on the nonlinear plant."""

    peak: np.ndarray            # (2,) peak |z1|, |z2| after the step
    change: np.ndarray          # (2,) peak / peak_existing - 1 (negative = better)
    stable: bool                # settled (noise-free run) and never left ACTIVE where enabled
    active: bool                # supervisor ACTIVE throughout after the step
    max_command: np.ndarray     # (2,) max |outer-loop command| [fuel % span, VIGV deg]


@dataclass(frozen=True)
class LoadRow:
    omega_bar: float                      # load of the nonlinear run
    step: float                           # signed load step (fraction of max power)
    sigma: np.ndarray                     # (2,) sigma of (5.29) at the nearest identified load (nan if off)
    enabled: bool                         # outer loop enabled there by the design
    reason: str
    existing: CaseFigures
    nominal: CaseFigures
    scaled: CaseFigures
    runs: tuple[StepRun, StepRun, StepRun]   # existing, nominal, scaled (for the plots)
    identified: LoadEvaluation | None     # the same three loops on the identified G_ell (closed_loop.py)
    hinf_total: np.ndarray                # (3,) full ||T_zw||_inf on G_ell: existing, nominal, scaled


@dataclass(frozen=True)
class CaseSummary:
    speed_peak_reduction_mean: float      # mean over loads of 1 - peak/peak_existing, z1
    temp_peak_reduction_mean: float       # same, z2
    worst_point_change: float             # max over loads and channels of peak/peak_existing - 1
    stable_all_loads: bool
    active_all_enabled: bool              # never fell back at a load where the design enabled it


@dataclass(frozen=True)
class Evaluation:
    seed: int                             # identification seed (gt_sim 5.4 experiment)
    noise: bool                           # sensor noise in the step runs (peaks); verdicts noise-free
    rows: tuple[LoadRow, ...]
    scaled: CaseSummary                   # nonlinear gt_sim, + scaled K_p
    nominal: CaseSummary                  # nonlinear gt_sim, + K_p (sigma = 1)
    identified: EvaluationSummary | None  # identified plants (Figs 5.9-5.11), None if loads do not match
    design: OuterLoopDesign
    points: tuple[OperatingPoint, ...]
    wall_s: float

    @property
    def loads(self) -> tuple[float, ...]:
        return tuple(r.omega_bar for r in self.rows)

    def figures(self) -> dict:
        """Flat JSON-able figures (the benchmark's keys)."""
        r4 = lambda v: round(float(v), 4)  # noqa: E731
        f = {"speed_peak_reduction_mean": r4(self.scaled.speed_peak_reduction_mean),
             "temp_peak_reduction_mean": r4(self.scaled.temp_peak_reduction_mean),
             "worst_point_change": r4(self.scaled.worst_point_change),
             "stable_all_loads": self.scaled.stable_all_loads,
             "active_all_enabled_loads": self.scaled.active_all_enabled,
             "nominal_speed_peak_reduction_mean": r4(self.nominal.speed_peak_reduction_mean),
             "nominal_temp_peak_reduction_mean": r4(self.nominal.temp_peak_reduction_mean),
             "nominal_worst_point_change": r4(self.nominal.worst_point_change),
             "nominal_stable_all_loads": self.nominal.stable_all_loads,
             # loads whose sigma of (5.29) sits on the search box's upper bound (its optimum may lie beyond)
             "sigma_on_bound_loads": [round(float(s.omega_bar), 2) for s in self.design.sigmas
                                      if any(s.on_upper_bound)]}
        if self.identified is not None:
            s = self.identified
            f.update({"identified_speed_peak_reduction_mean": r4(s.speed_peak_reduction_mean),
                      "identified_temp_peak_reduction_mean": r4(s.temp_peak_reduction_mean),
                      "identified_nominal_speed_peak_reduction_mean": r4(s.nominal_speed_peak_reduction_mean),
                      "identified_nominal_temp_peak_reduction_mean": r4(s.nominal_temp_peak_reduction_mean),
                      "identified_worst_point_change": r4(s.worst_point_change),
                      "identified_stable_all_loads": s.stable_all_loads})
        f["per_load"] = {f"{r.omega_bar:.2f}": {
            "sigma": [r4(v) for v in r.sigma] if r.enabled else None,
            "peak_existing": [r4(v) for v in r.existing.peak],
            "peak_nominal": [r4(v) for v in r.nominal.peak],
            "peak_scaled": [r4(v) for v in r.scaled.peak],
            "change_nominal": [r4(v) for v in r.nominal.change],
            "change_scaled": [r4(v) for v in r.scaled.change],
            "stable": [r.existing.stable, r.nominal.stable, r.scaled.stable],
            "hinf_identified_total": [r4(v) for v in r.hinf_total],
            **({} if r.identified is None else {
                "hinf_identified_z1": [r4(getattr(r.identified, c).hinf[0]) if getattr(r.identified, c)
                                       is not None else None for c in ("open", "nominal", "scaled")],
                "hinf_identified_z2": [r4(getattr(r.identified, c).hinf[1]) if getattr(r.identified, c)
                                       is not None else None for c in ("open", "nominal", "scaled")]})}
            for r in self.rows}
        return f


def _case(run: StepRun, verdict_run: StepRun, base: StepRun, enabled: bool) -> CaseFigures:
    change = run.peak / base.peak - 1.0
    active = verdict_run.active
    stable = verdict_run.settled and (active or not enabled)
    cmd = np.abs(run.commands).max(axis=0) if run.commands.size else np.zeros(2)
    return CaseFigures(run.peak, change, bool(stable), bool(active), cmd)


def _summary(rows: Sequence[LoadRow], which: str) -> CaseSummary:
    ch = np.array([getattr(r, which).change for r in rows])
    return CaseSummary(float(-ch[:, 0].mean()), float(-ch[:, 1].mean()), float(np.max(ch)),
                       all(getattr(r, which).stable for r in rows),
                       all(getattr(r, which).active for r in rows if r.enabled))


def _nearest(items, omega: float, key, tol: float = 0.02):
    best = min(items, key=lambda it: abs(key(it) - omega), default=None)
    return best if best is not None and abs(key(best) - omega) <= tol else None


def evaluate(seed: int = 0, loads: Sequence[float] = LOADS, noise: bool = False,
             points: Sequence[OperatingPoint] | None = None, design: OuterLoopDesign | None = None,
             n_pre: int = 80, n_post: int = 480, sim_seed: int = 0) -> Evaluation:
    """Run the three loops on gt_sim at every load and evaluate them on the identified plants.

    ``points`` / ``design`` default to ``identified_design(seed)`` (COBRA on the 5.4 experiment with that
    seed); pass them to reuse one identified family.  With ``noise`` the peaks come from runs with gt_sim's
    sensor noise (seed ``sim_seed``) and the stable/active verdicts from noise-free repeats.
    Raises ValueError for an empty or non-finite load list.
    """
    t0 = time.perf_counter()
    loads = tuple(float(v) for v in loads)
    if not loads or not all(math.isfinite(v) for v in loads):
        raise ValueError(f"loads must be a non-empty list of finite load fractions, got {loads}")
    if design is None:
        if points is None:
            points, design = identified_design(seed)
        else:
            design = design_outer_loop(points)
    elif points is None:
        raise ValueError("a design needs its identified points for the identified-plant figures")
    points = tuple(sorted(points, key=lambda p: p.omega_bar))
    nominal = nominal_only(design)
    from gt_control.control_report import evaluate_design
    ident = evaluate_design(points, design)
    rows = []
    kw = dict(n_pre=n_pre, n_post=n_post, seed=sim_seed)
    for load in loads:
        runs = tuple(run_step(load, d, noise=noise, **kw) for d in (None, nominal, design))
        verdict = tuple(run_step(load, d, noise=False, **kw) for d in (None, nominal, design)) \
            if noise else runs
        sres: SigmaResult | None = _nearest(design.sigmas, load, lambda s: s.omega_bar)
        enabled = bool(sres.enabled) if sres is not None else design.schedule.at(load) is not None
        le = _nearest(ident, load, lambda e: e.omega_bar)
        hinf_total = (np.array([sres.hinf_open, sres.hinf_nominal,
                                sres.hinf_scaled if sres.enabled else sres.hinf_open])
                      if sres is not None else np.full(3, np.nan))
        cases = [_case(runs[i], verdict[i], runs[0], enabled if i else True) for i in range(3)]
        rows.append(LoadRow(load, step_direction(load), np.asarray(sres.sigma if sres is not None
                                                                  else (np.nan, np.nan), float),
                            enabled, sres.reason if sres is not None else "no identified plant here",
                            *cases, runs, le, hinf_total))
    ident_summary = summarize([r.identified for r in rows]) if all(r.identified is not None for r in rows) \
        else None
    return Evaluation(int(seed), bool(noise), tuple(rows), _summary(rows, "scaled"),
                      _summary(rows, "nominal"), ident_summary, design, points,
                      time.perf_counter() - t0)
