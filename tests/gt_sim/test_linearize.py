"""Local linear models of the closed loop: agree with the nonlinear simulator, vary with load."""
from __future__ import annotations

import control
import numpy as np
import pytest

from gt_sim.linearize import INPUT_NAMES, OUTPUT_NAMES, linearize
from gt_sim.simulator import NOISE_OFF, SimConfig, Simulator


@pytest.fixture(scope="module")
def models():
    return {load: linearize(SimConfig(), load) for load in (0.4, 0.5, 0.6, 0.7, 0.8, 0.89, 0.9)}


def test_stable_and_structured(models):
    for load, lm in models.items():
        assert np.max(np.abs(lm.poles())) < 0.999
        assert lm.a.shape[0] == (15 if load > 0.5 else 13)      # C22 states only while regulating
        assert lm.d[OUTPUT_NAMES.index("fuel_demand"), INPUT_NAMES.index("outer_fuel")] == pytest.approx(1.0)
        assert lm.d[OUTPUT_NAMES.index("vigv_cmd"), INPUT_NAMES.index("outer_vigv")] == pytest.approx(1.0)
        assert lm.d[OUTPUT_NAMES.index("load_power"), INPUT_NAMES.index("omega_d")] == pytest.approx(1.0, abs=1e-6)
        assert np.allclose(lm.d[:2], 0.0, atol=1e-9)            # N_GP, T5: no feed-through
        # isochronous: a sustained load change leaves no speed error
        assert abs(lm.dc_gain()[0, 2]) < 1e-6


@pytest.mark.parametrize("load, channel, amp", [(0.7, 0, 0.2), (0.7, 2, 0.05), (0.4, 1, 0.2), (0.6, 1, 0.2),
                                               (0.89, 2, 0.05)])
def test_linear_model_predicts_small_steps(models, load, channel, amp):
    lm = models[load]
    n = 400
    v = np.zeros((n, 3))
    v[5:, channel] = amp
    sim = Simulator(SimConfig(load_fraction=load, noise=NOISE_OFF))
    y0 = None
    ys = []
    for k in range(n):
        if k == 5 and channel == 2:                            # load step of amp MW
            sim.step_load(amp / sim.config.turbine.omega_max_mw)
        s = sim.step(v[k, 0], v[k, 1])
        row = np.array([getattr(s, name) for name in OUTPUT_NAMES])
        y0 = row if y0 is None else y0
        ys.append(row - y0)
    ys = np.array(ys)
    lin = np.asarray(control.forced_response(lm.to_ss(), T=np.arange(n) * lm.dt, U=v.T).outputs).T
    for j in (0, 1, 2):                                        # N_GP, T5, P2
        peak = np.max(np.abs(ys[:, j]))
        assert peak > 0.0
        assert np.max(np.abs(ys[:, j] - lin[:, j])) < 0.03 * peak


def test_disturbance_gains_vary_with_load(models):
    """What chapter 5's operating-point scalings must absorb: ||T_zw||_inf over 0.4..0.9."""
    hinf = {L: [control.norm(m.to_ss()[j, 2], "inf") for j in (0, 1)] for L, m in models.items()}
    print("\n||omega_d -> N_GP||_inf, ||omega_d -> T5||_inf: "
          + ", ".join(f"{L}: {h[0]:.2f} %/MW, {h[1]:.1f} K/MW" for L, h in hinf.items()))
    assert hinf[0.4][0] / hinf[0.9][0] > 1.3
    assert hinf[0.4][1] / hinf[0.9][1] > 1.8
    speed = [hinf[L][0] for L in sorted(hinf) if L != 0.89]
    assert np.all(np.diff(speed) < 0)                          # monotonic in load


@pytest.mark.parametrize("contaminated", [False, True])
def test_closed_loop_frf_matches_true_hammerstein_plant(contaminated):
    """(3.39) on chapter-3 data equals the linear G(q) after the static map: the structure holds."""
    from scipy import signal

    from gt_sim.linearize import speed_plant_frf
    from gt_sim.scenarios import chapter3_experiment
    from gt_sim.valve import DEFAULT_CONTAMINATION

    rec = chapter3_experiment(contaminated)
    lm = linearize(SimConfig(contamination=DEFAULT_CONTAMINATION if contaminated else None), 0.7)
    fr, syw = signal.csd(rec.w, rec.n_gp - rec.speed_ref, fs=10.0, nperseg=512)
    _, sww = signal.welch(rec.w, fs=10.0, nperseg=512)
    band = (fr >= 0.04) & (fr <= 1.0)
    g_emp = syw[band] / sww[band]
    g_true = speed_plant_frf(lm, fr[band])
    rel = np.abs(g_emp - g_true) / np.abs(g_true)
    print(f"\nFRF w->y vs linear G (contaminated={contaminated}): median rel. error {np.median(rel):.3f}, "
          f"max {rel.max():.3f}; |G(0.05 Hz)| = {abs(speed_plant_frf(lm, [0.05])[0]):.1f} %/unit area")
    assert np.median(rel) < 0.03
    assert rel.max() < 0.15
