"""The fuel path the control node publishes (gt_control.fuel_path) is what the supervisor really runs, and
the schedule point is held between switches (``schedule_step``), so the loop is LTI in between."""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_plants as sp  # noqa: E402

from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402
from gt_control.fuel_path import fuel_path  # noqa: E402
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig  # noqa: E402

DT = sp.TS
CFG = SupervisorConfig(u_max=(50.0, 50.0), rate_max=(500.0, 500.0), recover_s=0.0, dt=DT, schedule_step=0.02)


def _scaled(load: float, plant) -> OperatingPoint:
    p = OperatingPoint.unscaled(load, plant)
    return replace(p, y_bar=np.full(plant.n_y, 100.0 + 0.1 * load), w_y=np.full(plant.n_y, 2.0 + load),
                   w_u=np.array([0.5 + load, 1.5]))


@pytest.fixture(scope="module")
def design():
    return design_outer_loop([_scaled(L, P) for L, P in sp.family(6)])


def test_published_fuel_path_reproduces_the_runtime_command(design):
    """Replay x+ = A x + b y_g, fuel = g (c x + d y_g) from the published numbers on the same speeds: the
    commands the supervisor produced while ACTIVE at one schedule point."""
    ol = OuterLoop(CFG, enabled=True)
    assert ol.set_model(design) == ""
    rng = np.random.default_rng(0)
    speeds = 100.0 + 0.3 * rng.standard_normal(80)
    fuel, modes = [], []
    for k, s in enumerate(speeds):
        c = ol.tick(k * DT, Measurement(k * DT, (float(s),), 0.635 + 0.001 * np.sin(k)))
        fuel.append(c.u[0])
        modes.append(c.mode)
    assert all(m == Mode.ACTIVE for m in modes)
    assert ol.point_serial == 1 and ol.design_serial == 1      # one point: the load moved < schedule_step
    p = fuel_path(ol.design, ol.point, 0.64, CFG)
    n = p.n_x
    A, b, c = np.reshape(p.a, (n, n)), np.array(p.b), np.array(p.c)
    x = np.zeros(n)
    ref = []
    for s in speeds:                       # (recover_s = 0: ACTIVE from the first tick, from a zero state)
        yg = (s - p.y_bar) / p.w_y
        ref.append(p.gain * (c @ x + p.d * yg))
        x = A @ x + b * yg
    assert np.max(np.abs(np.array(fuel) - np.array(ref))) < 1e-9 * (1 + np.max(np.abs(ref)))
    assert np.ptp(fuel) > 1e-3
    # the scalings are those of the schedule at the load where the point was taken (independently interpolated)
    om = design.schedule.omega
    w_y = np.interp(0.64, om, design.schedule.w_y[:, 0])      # 0.635 rounded to the 0.02 grid
    sig = np.interp(0.64, om, design.schedule.sigma[:, 0])
    w_u = np.interp(0.64, om, design.schedule.w_u[:, 0])
    assert p.w_y == pytest.approx(w_y, rel=1e-3) and p.gain == pytest.approx(sig / w_u, rel=1e-3)
    assert (p.u_min, p.u_max, p.rate_max, p.dt, p.hold_factor) == (-50.0, 50.0, 500.0, DT, 1)
    assert (p.vigv_min, p.vigv_max, p.vigv_rate_max) == (-50.0, 50.0, 500.0)     # the VIGV row's limits too


def test_schedule_point_switches_only_after_the_step(design):
    ol = OuterLoop(CFG, enabled=True)
    ol.set_model(design)
    t = 0.0
    for om in (0.605, 0.61, 0.619, 0.581):
        ol.tick(t, Measurement(t, (100.0,), om))
        t += DT
    assert ol.point_serial == 1 and ol.point == design.schedule.at(0.60)     # taken on the 0.02 grid
    ol.tick(t, Measurement(t, (100.0,), 0.621))
    assert ol.point_serial == 2 and ol.point == design.schedule.at(0.62)
    ol.set_model(design)                       # a new design: a new point at the next tick
    ol.tick(t + DT, Measurement(t + DT, (100.0,), 0.621))
    assert (ol.design_serial, ol.point_serial) == (2, 3)


def test_continuous_schedule_without_a_step(design):
    ol = OuterLoop(replace(CFG, schedule_step=0.0), enabled=True)
    ol.set_model(design)
    for k, om in enumerate((0.60, 0.605, 0.61)):
        ol.tick(k * DT, Measurement(k * DT, (100.0,), om))
    assert ol.point_serial == 3
