"""Supervisor: BYPASS / ACTIVE / FALLBACK, every fallback path, bumpless ramps, re-arming."""
from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_plants as sp  # noqa: E402

from gt_control.closed_loop import scaled_controller, step_response  # noqa: E402
from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402
from gt_control.h2 import closed_loop_matrices  # noqa: E402
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig  # noqa: E402

DT = sp.TS
CFG = SupervisorConfig(u_max=(5.0, 3.0), rate_max=(2.0, 1.0), timeout_s=1.0, recover_s=2.0, dt=DT)
DU = (2.0 * DT, 1.0 * DT)


@pytest.fixture(scope="module")
def design():
    return design_outer_loop([OperatingPoint.unscaled(L, P) for L, P in sp.family(6)])


def meas(t, y=0.4, omega=0.6):
    return Measurement(stamp=t, y=(y,), omega_bar=omega)


def run_active(ol: OuterLoop, t0=0.0, n_arm=12, n_active=12, y=0.4):
    """Arm and run ACTIVE with a constant speed deviation so that the command is non-zero."""
    t = t0
    for _ in range(n_arm + n_active):
        c = ol.tick(t, meas(t, y))
        t += DT
    assert c.mode == Mode.ACTIVE and c.reason == ""
    assert max(abs(v) for v in c.u) > 2 * max(DU)       # a command worth ramping down
    return t, c


def assert_ramps_to_zero(cmds, u0):
    us = np.array([u0] + [c.u for c in cmds])
    assert np.all(np.abs(np.diff(us, axis=0)) <= np.array(DU) * (1 + 1e-9))
    n_needed = max(math.ceil(abs(a) / d - 1e-9) for a, d in zip(u0, DU))
    assert np.all(us[n_needed + 1:] == 0.0)              # exactly zero once the ramp is done
    assert np.all(np.abs(us[1:n_needed]).sum(axis=1) > 0)  # ... and not before (no jump)


def test_starts_in_bypass_when_disabled(design):
    ol = OuterLoop(CFG)
    ol.set_model(design)
    c = ol.tick(0.0, meas(0.0))
    assert c.mode == Mode.BYPASS and c.reason == "disabled" and c.u == (0.0, 0.0) and c.sigma is None


def test_enabled_without_model_is_fallback(design):
    ol = OuterLoop(CFG, enabled=True)
    c = ol.tick(0.0, meas(0.0))
    assert c.mode == Mode.FALLBACK and c.reason == "no model" and c.u == (0.0, 0.0)


def test_arming_takes_recover_s_then_active_with_scheduled_sigma(design):
    ol = OuterLoop(CFG, enabled=True)
    assert ol.set_model(design) == ""
    modes = []
    for k in range(12):
        c = ol.tick(k * DT, meas(k * DT, omega=0.55))
        modes.append(c.mode)
    first_active = modes.index(Mode.ACTIVE)
    assert first_active * DT == pytest.approx(CFG.recover_s)
    assert all(m == Mode.FALLBACK for m in modes[:first_active])
    assert c.sigma == pytest.approx(design.schedule.at(0.55).sigma)


def _inject(name, ol, design, t):
    """Apply fault `name` at time t; return the measurement to feed (or None)."""
    if name == "stale":
        return meas(t - 1.5)
    if name == "future":
        return meas(t + 0.5)
    if name == "nan_y":
        return meas(t, y=float("nan"))
    if name == "inf_y":
        return meas(t, y=float("inf"))
    if name == "nan_omega":
        return meas(t, omega=float("nan"))
    if name == "nan_stamp":
        return Measurement(float("nan"), (0.4,), 0.6)
    if name == "above_range":
        return meas(t, omega=0.97)
    if name == "below_range":
        return meas(t, omega=0.2)
    if name == "no_measurement":
        return None
    if name == "wrong_count":
        return Measurement(t, (0.4, 0.1), 0.6)
    if name == "model_withdrawn":
        ol.set_model(None)
    elif name == "model_flagged_unstable":
        ol.set_model(design, model_stable=False)
    elif name == "nominal_closed_loop_unstable":
        ol.set_model(replace(design, h2=replace(design.h2, closed_loop_poles=np.array([1.02, 0.5]))))
    elif name == "no_enabled_load":
        ol.set_model(replace(design, schedule=replace(design.schedule,
                                                      enabled=np.zeros(6, dtype=bool))))
    elif name == "dt_mismatch":
        ol.set_model(replace(design, controller=replace_dt(design.controller, 0.1)))
    elif name == "load_disabled":
        en = np.ones(6, dtype=bool)
        en[2] = False                                    # 0.6 disabled
        ol.set_model(replace(design, schedule=replace(design.schedule, enabled=en)))
    return meas(t)


def replace_dt(K, dt):
    import control
    return control.ss(K.A, K.B, K.C, K.D, dt)


FAULTS = {
    "stale": "stale measurement", "future": "from the future", "nan_y": "non-finite measurement",
    "inf_y": "non-finite measurement", "nan_omega": "non-finite load", "nan_stamp": "non-finite",
    "above_range": "outside identified range", "below_range": "outside identified range",
    "no_measurement": "no measurement", "wrong_count": "expected 1 measurement",
    "model_withdrawn": "no model", "model_flagged_unstable": "model unstable",
    "nominal_closed_loop_unstable": "model unstable", "no_enabled_load": "model unstable",
    "dt_mismatch": "sample time", "load_disabled": "disabled near load",
}


MODEL_FAULTS = ("model_withdrawn", "model_flagged_unstable", "nominal_closed_loop_unstable",
                "no_enabled_load", "dt_mismatch", "load_disabled")


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_every_fault_falls_back_bumpless_and_rate_limited_to_zero(design, fault):
    ol = OuterLoop(CFG, enabled=True)
    ol.set_model(design)
    t, c = run_active(ol)
    x_frozen = list(ol._runtime.x)
    model_fault = fault in MODEL_FAULTS
    cmds = []
    for k in range(30):
        # measurement faults persist; model faults are applied once, then good samples arrive
        m = _inject(fault, ol, design, t) if (k == 0 or not model_fault) else meas(t)
        cmds.append(ol.tick(t, m))
        t += DT
    assert all(cm.mode == Mode.FALLBACK for cm in cmds)
    assert all(FAULTS[fault] in cm.reason for cm in cmds), cmds[0].reason
    assert all(cm.sigma is None for cm in cmds)
    assert_ramps_to_zero(cmds, c.u)
    if fault in ("stale", "nan_y", "above_range", "no_measurement"):
        assert ol._runtime.x == x_frozen                 # controller state frozen in fallback


@pytest.mark.parametrize("fault", ["stale", "nan_y", "above_range", "model_withdrawn"])
def test_recovery_rearms_resets_state_and_starts_bumpless(design, fault):
    ol = OuterLoop(CFG, enabled=True)
    ol.set_model(design)
    t, _ = run_active(ol)
    for _ in range(12):                                  # fault long enough to reach zero
        ol.tick(t, _inject(fault, ol, design, t) if fault != "model_withdrawn" or _ == 0 else meas(t))
        t += DT
    assert ol.mode == Mode.FALLBACK and ol._u == (0.0, 0.0)
    if fault == "model_withdrawn":
        ol.set_model(design)
    cmds = []
    for _ in range(16):
        cmds.append(ol.tick(t, meas(t)))
        t += DT
    modes = [c.mode for c in cmds]
    k = modes.index(Mode.ACTIVE)
    assert k * DT == pytest.approx(CFG.recover_s)
    assert all("arming" in c.reason for c in cmds[:k])
    assert all(c.u == (0.0, 0.0) for c in cmds[:k])
    us = np.array([(0.0, 0.0)] + [c.u for c in cmds[k:]])
    assert np.all(np.abs(np.diff(us, axis=0)) <= np.array(DU) * (1 + 1e-9))
    assert np.any(us != 0.0)


def test_transient_fault_during_arming_restarts_the_timer(design):
    ol = OuterLoop(CFG, enabled=True)
    ol.set_model(design)
    t = 0.0
    for _ in range(5):
        ol.tick(t, meas(t))
        t += DT
    ol.tick(t, meas(t, y=float("nan")))
    t += DT
    t_ok = t
    modes = []
    for _ in range(12):
        modes.append(ol.tick(t, meas(t)).mode)
        t += DT
    assert modes.index(Mode.ACTIVE) * DT == pytest.approx(CFG.recover_s)   # counted from t_ok
    assert modes[round((CFG.recover_s - 0.0) / DT) - round(t_ok / DT)] == Mode.FALLBACK  # not from 0


def test_disable_goes_to_bypass_with_ramp_and_reenable_rearms(design):
    ol = OuterLoop(CFG, enabled=True)
    ol.set_model(design)
    t, c = run_active(ol)
    ol.set_enabled(False)
    cmds = []
    for _ in range(20):
        cmds.append(ol.tick(t, meas(t)))
        t += DT
    assert all(cm.mode == Mode.BYPASS and cm.reason == "disabled" for cm in cmds)
    assert_ramps_to_zero(cmds, c.u)
    ol.set_enabled(True)
    modes = []
    for _ in range(12):
        modes.append(ol.tick(t, meas(t)).mode)
        t += DT
    assert modes[0] == Mode.FALLBACK and Mode.ACTIVE in modes


def test_same_sample_twice_holds_the_command(design):
    ol = OuterLoop(CFG, enabled=True)
    ol.set_model(design)
    t, c = run_active(ol)
    m = meas(t)
    c1 = ol.tick(t, m)
    x = list(ol._runtime.x)
    c2 = ol.tick(t + 0.1, m)                              # timer fired, no new sample
    assert c2.u == c1.u and c2.mode == Mode.ACTIVE and ol._runtime.x == x
    c_old = ol.tick(t + 0.2, meas(t - 0.25))              # an out-of-order older sample: ignored
    assert c_old.u == c1.u and ol._runtime.x == x
    c3 = ol.tick(t + 1.2, m)                              # ... until it is stale
    assert c3.mode == Mode.FALLBACK and "stale" in c3.reason


def test_new_model_while_active_keeps_the_command_continuous(design):
    ol = OuterLoop(CFG, enabled=True)
    ol.set_model(design)
    t, c = run_active(ol)
    assert ol.set_model(design) == ""
    c2 = ol.tick(t, meas(t))
    assert c2.mode == Mode.ACTIVE
    assert np.all(np.abs(np.array(c2.u) - np.array(c.u)) <= np.array(DU) * (1 + 1e-9))


def test_closed_loop_through_the_supervisor_matches_the_linear_scaled_loop():
    """Plant + OuterLoop with non-trivial (5.5) scalings == F_l(G, diag(sigma) K) on a step of w."""
    y_bar, w_y, w_u = 100.0, 2.0, 0.5
    pts = [OperatingPoint(L, P, np.full(3, y_bar), np.full(3, w_y), np.full(2, w_u))
           for L, P in sp.family(6)]
    d = design_outer_loop(pts)
    cfg = replace(CFG, u_max=(1e6, 1e6), rate_max=(1e9, 1e9))
    ol = OuterLoop(cfg, enabled=True)
    ol.set_model(d)
    P = sp.plant(0.8)
    x = np.zeros(P.n)
    t = 0.0
    for _ in range(10):                                   # arm at rest (y = y_bar)
        ol.tick(t, Measurement(t, (y_bar,), 0.8))
        t += DT
    assert ol.mode == Mode.ACTIVE
    ol._runtime.reset()
    z = []
    n_steps = 200
    for k in range(n_steps + 1):
        y_phys = y_bar + w_y * float(P.C2[0] @ x)
        c = ol.tick(t, Measurement(t, (y_phys,), 0.8))
        u_g = w_u * np.array(c.u)
        z.append(P.C1 @ x + P.D12 @ u_g)
        x = P.A @ x + P.B1[:, 0] + P.B2 @ u_g
        t += DT
    Ks = scaled_controller(d.controller, d.schedule.at(0.8).sigma)
    ref = step_response(*closed_loop_matrices(P.select_measurements([0]), Ks.A, Ks.B, Ks.C, Ks.D),
                        n_steps=n_steps)
    # the loop above applies the step at k = 0 and reads z before the state update (same convention)
    assert np.max(np.abs(ref)) > 0.05
    assert np.allclose(np.array(z), ref, rtol=1e-9, atol=1e-12)
