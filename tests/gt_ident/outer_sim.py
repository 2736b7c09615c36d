"""gt_sim at 10 Hz in closed loop with gt_control's outer loop (supervisor + runtime, as the node runs them),
for the chapter-3 tests with the outer loop ACTIVE: windows with the columns the ident node builds and the
fuel paths the control node publishes (tests only: imports gt_sim and gt_control)."""
from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np

from gt_control.design import OperatingPoint, OuterLoopDesign, design_outer_loop
from gt_control.fuel_path import fuel_path
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig
from gt_ident.cobra.experiment import family_signals
from gt_ident.cobra.family import IdentSettings, identify_family
from gt_ident.hammerstein import HammersteinConfig, KnownLoop, hammerstein_config, known_loop
from gt_ident.hammerstein.outer_loop import OuterFuelPath
from gt_ident.online.pipeline import EXCITATION_COLUMNS, OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN, SIGNAL_COLUMNS
from gt_ident.windows import Window
from gt_sim import valve
from gt_sim.excitation import CHAPTER3
from gt_sim.simulator import SimConfig, Simulator
from gt_unit.profile import UnitProfile, load_profile, shipped_profile_path

DT = 0.1
COLUMNS = SIGNAL_COLUMNS + EXCITATION_COLUMNS + (OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN)
#: the node's defaults (gt_control/node.py): u_max, rate_max, schedule_step; the load filter of the node
SUPERVISOR = SupervisorConfig(u_max=(5.0, 5.0), rate_max=(20.0, 20.0), dt=DT, schedule_step=0.02, recover_s=2.0)
LOAD_FILTER_S = 10.0


@lru_cache(maxsize=1)
def sim_profile() -> UnitProfile:
    """gt_sim's shipped unit profile: the known loop and the chapter-3 settings of these windows."""
    return load_profile(shipped_profile_path("gt_sim"))


def sim_loop() -> KnownLoop:
    """The known loop of gt_sim's profile (the ident node's, without the outer fuel path)."""
    return known_loop(sim_profile())


#: the chapter-3 configuration of gt_sim's profile (the ident node's)
CFG: HammersteinConfig = hammerstein_config(sim_profile())


@lru_cache(maxsize=2)
def family_points(loads: tuple[float, ...] = (0.6, 0.7, 0.8), seed: int = 0, rate_hz: float = 10.0,
                  n: int = 3000) -> tuple[OperatingPoint, ...]:
    """COBRA family (order 6, strictly proper) identified at 1/rate_hz from gt_sim's 5.4 experiment."""
    fam = identify_family(family_signals(loads=loads, seed=seed, n_samples=n, sample_rate_hz=rate_hz),
                          IdentSettings(order=6, feedthrough=False))
    return tuple(OperatingPoint.from_identified(g) for g in fam)


@lru_cache(maxsize=2)
def design_at_signal_rate() -> OuterLoopDesign:
    return design_outer_loop(list(family_points()), 0.6)


def to_outer_path(p, index: int, design_id: int, point_id: int) -> OuterFuelPath:
    """What the ident node makes of the OuterController message the control node publishes."""
    n = p.n_x
    return OuterFuelPath(a=np.asarray(p.a).reshape(n, n), b=p.b, c=p.c, d=p.d, y_bar=p.y_bar, w_y=p.w_y,
                         gain=p.gain, dt=p.dt, u_min=p.u_min, u_max=p.u_max, rate_max=p.rate_max,
                         sample_index=index, design_id=design_id, point_id=point_id, hold_factor=p.hold_factor,
                         vigv_min=p.vigv_min, vigv_max=p.vigv_max, vigv_rate_max=p.vigv_rate_max,
                         vigv_gain=p.vigv_gain)


def closed_loop_window(design: OuterLoopDesign | None, seed: int, load: float = 0.7, n: int = 8192,
                       n_pre: int = 600, scale: float | None = None, cfg: SupervisorConfig = SUPERVISOR,
                       hold: int = 1, r_e_amp: float = CHAPTER3.speed_ref
                       ) -> tuple[Window, tuple[OuterFuelPath, ...], float]:
    """One chapter-3 window (r_e ~ U[-r_e_amp, r_e_amp] %, default 4) of gt_sim at 10 Hz after ``n_pre``
    samples, the outer loop enabled on ``design`` (None: no outer loop) stepping every ``hold`` samples;
    returns the window, the fuel paths published up to its end and the share of window samples in which the
    loop was ACTIVE."""
    cont = None if scale is None else valve.Contamination(scale=scale)
    sim = Simulator(SimConfig(sample_rate_hz=1.0 / DT, load_fraction=load, seed=seed,
                              excitation=replace(CHAPTER3, speed_ref=r_e_amp),
                              contamination=cont))
    ol = None
    if design is not None:
        ol = OuterLoop(cfg, enabled=True)
        assert ol.set_model(design) == ""
    rows, paths = [], []
    u, mode, key, omega_f = (0.0, 0.0), 0.0, None, None
    for k in range(n_pre + n):
        s = sim.step(*u)
        rows.append((s.n_gp, s.speed_ref + s.r_e, s.fuel_demand, s.load_fraction, s.r_e, s.u_e1, u[0], mode, u[1]))
        if ol is None:
            continue
        omega_f = s.load_fraction if omega_f is None else \
            omega_f + (1.0 - math.exp(-DT / LOAD_FILTER_S)) * (s.load_fraction - omega_f)
        if k % hold == 0:
            c = ol.tick(s.t, Measurement(s.t, (s.n_gp,), omega_f))
            u, mode = c.u, 1.0 if c.mode == Mode.ACTIVE else 0.0
        if ol.point is not None and (ol.design_serial, ol.point_serial) != key:
            key = (ol.design_serial, ol.point_serial)
            paths.append(to_outer_path(fuel_path(ol.design, ol.applied_point, omega_f, cfg, hold), k, *key))
    data = np.array(rows[n_pre:], dtype=float)
    w = Window(start=n_pre, columns=COLUMNS, data=data)
    return w, tuple(p for p in paths if p.sample_index <= w.end), float(np.mean(w[OUTER_MODE_COLUMN]))


def redesign_record(offset: int = 20000) -> tuple[list[Window], list[OuterFuelPath]]:
    """Five windows with the outer loop ACTIVE throughout: 0 and 1 on design A (`design_at_signal_rate`), 2, 3
    and 4 on design B (designed at load 0.6 on the family of seed 2), the last with a fouled valve (scale
    1.0); window k and its fuel paths shifted by ``offset`` * k samples. Returns the windows and the paths."""
    a = design_at_signal_rate()
    b = design_outer_loop(list(family_points(seed=2)), 0.6)
    wins, paths = [], []
    for k, (design, seed, scale) in enumerate(((a, 30, None), (a, 31, None), (b, 41, None), (b, 42, None),
                                               (b, 53, 1.0))):
        w, ps, share = closed_loop_window(design, seed=seed, scale=scale)
        assert share == 1.0
        wins.append(Window(w.start + offset * k, w.columns, w.data))
        paths += [replace(p, sample_index=p.sample_index + offset * k) for p in ps]
    return wins, paths
