"""Closed-loop Hammerstein identification and valve health on gt_sim data (dissertation 3.6).

70 % load, chapter-3 excitation r_e ~ U[-4, 4] % on the speed reference, 10 Hz, N = 8192 for
identification and an independent 8192-sample record (other seed) for validation.
"""
from __future__ import annotations

import numpy as np
import pytest

from gt_sim import controllers, valve
from gt_sim.excitation import CHAPTER3
from gt_sim.simulator import SimConfig
from gt_sim.simulator import simulate as sim_run

from gt_ident.hammerstein.model import ClosedLoopData, IdentificationError, cost, known_loop_from_tf, predict
from gt_ident.hammerstein.fit import HammersteinConfig, fit_hammerstein
from gt_ident.hammerstein.report import write_hammerstein_report
from gt_ident.hammerstein.valve_health import compare, make_baseline

N = 8192
LOAD = 0.7
TAU = 0.02
U_GRID = np.linspace(0.0, 100.0, 20001)


def record(seed: int, scale: float | None = None, n: int = N):
    cont = None if scale is None else valve.Contamination(scale=scale)
    cfg = SimConfig(sample_rate_hz=10.0, load_fraction=LOAD, excitation=CHAPTER3, seed=seed, contamination=cont)
    return sim_run(cfg, n)


def fit_record(rec, n_e: int = 5):
    return fit_hammerstein(ClosedLoopData.from_record(rec), LOOP, HammersteinConfig(n_e=n_e, td=rec.input_delay_samples))


LOOP = known_loop_from_tf(controllers.c11(0.1), valve.f0, valve.df0)


def true_curve(v: np.ndarray, scale: float) -> np.ndarray:
    """-Delta_f(f0^{-1}(v)) of gt_sim's valve, f0 inverted by dense tabulation (independent of gt_ident)."""
    u_of_v = np.interp(v, valve.f0(U_GRID), U_GRID)
    return -valve.delta_f(u_of_v, valve.Contamination(scale=scale))


@pytest.fixture(scope="module")
def ident():
    return record(seed=1)


@pytest.fixture(scope="module")
def valid():
    return record(seed=101)


@pytest.fixture(scope="module")
def fits(ident):
    return {ne: fit_record(ident, ne) for ne in (1, 3, 5)}


@pytest.fixture(scope="module")
def baseline(fits):
    return make_baseline(fits[5].model, covariance=fits[5].covariance, f0=valve.f0)


@pytest.fixture(scope="module")
def contaminated():
    rec = record(seed=2, scale=1.0)
    return rec, fit_record(rec)


def test_delay_and_excitation_seen_by_the_fit(ident, fits):
    assert ident.input_delay_samples >= 1 and fits[5].model.td == ident.input_delay_samples
    assert np.ptp(ident.r_e) > 7.5  # U[-4, 4]
    lo, hi = fits[5].model.w_excited
    assert lo < valve.f0(np.mean(ident.fuel_demand)) < hi


def test_table_3_1_pattern(fits):
    for ne, fit in fits.items():
        assert fit.V < fit.V0, (ne, fit.V, fit.V0)  # final V^N below the high-order initial estimate
        assert fit.V < fit.V1
    # Table 3.1's point: the higher-order start ends at least as low
    assert fits[5].V <= 1.02 * fits[3].V and fits[5].V <= 1.02 * fits[1].V


def test_default_fit_converges_by_3_37_before_the_cap(fits):
    """The default LM converges by (3.37) well before its cap (the plain two-step scheme stopped at
    10 of 10 on this record, converging at ~19), and the converged model is a minimum: one more
    step of either block, re-run from scratch with a tighter tolerance, changes V^N by < 0.1 %."""
    fit = fits[5]
    cfg = HammersteinConfig()
    assert fit.status == "converged" and fit.converged
    assert fit.iterations < cfg.max_iter
    assert fit.iterations <= 20
    rec = record(seed=1)
    tight = fit_hammerstein(ClosedLoopData.from_record(rec), LOOP,
                            HammersteinConfig(td=rec.input_delay_samples, tol=1e-6, max_iter=80))
    assert fit.V <= tight.V * 1.001
    assert np.allclose(np.sort(np.abs(fit.model.poles())), np.sort(np.abs(tight.model.poles())), atol=0.02)


def test_reduced_model_predicts_validation_data(fits, valid):
    dv = ClosedLoopData.from_record(valid)
    fit = fits[5]
    n0 = 8  # same measured start for both models
    V_hi = cost(dv.y, predict(fit.model_high, LOOP, dv, n_init=n0).y)
    V_lo = cost(dv.y, predict(fit.model, LOOP, dv, n_init=n0).y)
    assert V_lo <= 1.1 * V_hi  # the (3, 2) model predicts as well as the (8, 7) start (or better)
    assert V_lo < 0.01 * 0.5 * np.var(dv.y)  # and explains > 99 % of the output variance
    assert np.all(np.abs(fit.model.poles()) < 1.0)


def test_window_that_starts_mid_experiment(fits, baseline):
    """The online node refits sliding windows: a window that does not start in steady state must
    give the same model (the predictor starts from the window's measured samples)."""
    rec = record(seed=1, n=N + 3000)
    fit = fit_hammerstein(ClosedLoopData.from_record(rec, 3000, 3000 + N), LOOP, HammersteinConfig(td=rec.input_delay_samples))
    assert fit.V < 1.3 * fits[5].V
    res = compare(fit.model, baseline, covariance=fit.covariance)
    assert not res.contaminated and res.max_abs < TAU / 10


def test_contamination_recovers_minus_delta_f(baseline, contaminated):
    """Fig. 3.9: Delta Psi ~ -Delta_f(f0^{-1}(v)) of the (3.38) deposit, in size, shape and place."""
    _, fit_c = contaminated
    res = compare(fit_c.model, baseline, covariance=fit_c.covariance, f0=valve.f0)
    truth = true_curve(res.v, 1.0)
    assert res.contaminated and res.exceeds_tau and res.significant
    assert res.max_abs == pytest.approx(np.max(np.abs(truth)), rel=0.2)
    assert np.corrcoef(res.delta_psi, truth)[0, 1] >= 0.95
    u_peak = float(np.interp(res.argmax_v, valve.f0(U_GRID), U_GRID))
    assert 52.0 <= u_peak <= 63.0 and abs(res.argmax_u - u_peak) < 0.05  # inside the deposit (c = 55, 60)


def test_no_false_alarm_in_ten_healthy_pairs():
    worst = 0.0
    for i in range(10):
        fa = fit_record(record(seed=200 + 2 * i))
        fb = fit_record(record(seed=201 + 2 * i))
        res = compare(fb.model, make_baseline(fa.model, covariance=fa.covariance), covariance=fb.covariance)
        assert not res.contaminated, (i, res.max_abs)
        worst = max(worst, res.max_abs)
    assert worst < TAU / 10


def test_half_deposit_is_significant_but_below_tau(baseline):
    """Local Delta Psi scales with the deposit: half the (3.38) deposit (true max 0.015) has the right
    size, lies outside the band, and is not a FAULT at tau = 0.02."""
    f = fit_record(record(seed=300, scale=0.5))
    res = compare(f.model, baseline, covariance=f.covariance)
    assert res.max_abs == pytest.approx(np.max(np.abs(true_curve(res.v, 0.5))), rel=0.2)
    assert res.significant and not res.exceeds_tau and not res.contaminated


def test_badly_fouled_valve_is_a_fault_at_the_deposit(baseline):
    """At 2 x (3.38) f = f0 - Delta_f is no longer monotone and the command at the same load rises by
    ~6.6 %, past the baseline's whole excited range. The fit still converges (Newton from rest fails on
    this non-monotone delta; the per-sample recursion starts it), and Delta Psi over the new range, with
    the healthy reference continued past the baseline's, is -Delta_f in size, shape and place; the
    shift is reported. Beyond max_extension baseline spans it is refused with the reason."""
    f = fit_record(record(seed=302, scale=2.0))
    assert f.converged
    res = compare(f.model, baseline, covariance=f.covariance, f0=valve.f0)
    truth = true_curve(res.v, 2.0)
    assert res.contaminated and res.extended_cells > res.v.size // 2
    assert res.max_abs == pytest.approx(np.max(np.abs(truth)), rel=0.2)
    assert np.corrcoef(res.delta_psi, truth)[0, 1] >= 0.95
    assert 52.0 <= res.argmax_u <= 63.0
    shift_true = float(np.mean(record(seed=302, scale=2.0).fuel_demand)) - float(np.interp(baseline.w_bar, valve.f0(U_GRID), U_GRID))
    assert res.shift_u == pytest.approx(shift_true, abs=0.1) and res.shift_u > 5.0
    with pytest.raises(IdentificationError, match="operating point moved"):
        compare(f.model, baseline, covariance=f.covariance, max_extension=0.5)


def test_badly_fouled_valve_window_is_a_fault_online(baseline):
    """The user's path (online node, gt-valve-health, gt-fleet): a window of the 2 x record through
    pipeline.refit is a FAULT at the deposit, and the reason gives the operating-point shift."""
    from gt_ident.online import pipeline
    from gt_ident.windows import Window

    rec = record(seed=303, scale=2.0)
    cols = pipeline.SIGNAL_COLUMNS + pipeline.EXCITATION_COLUMNS
    data = np.column_stack([rec.n_gp, rec.speed_ref + rec.r_e, rec.fuel_demand, np.full(N, LOAD), rec.r_e, rec.u_e1,
                            np.zeros(N)])  # TurbineSignals.speed_ref includes r_e
    res = pipeline.refit(Window(start=0, columns=cols, data=data), 0.1, LOOP,
                         HammersteinConfig(td=rec.input_delay_samples), baseline)
    assert res.verdict == pipeline.Verdict.FAULT, res.reason
    assert 52.0 <= res.health.argmax_u <= 63.0 and "operating point moved by +0.05" in res.reason
    assert f"u = {res.health.argmax_u:.2f} %" in res.reason


def test_report_figures(tmp_path, ident, fits, baseline, contaminated):
    rec_c, fit_c = contaminated
    res = compare(fit_c.model, baseline, covariance=fit_c.covariance, f0=valve.f0)
    u_of_v = np.interp(res.v, valve.f0(U_GRID), U_GRID)
    paths = write_hammerstein_report(
        tmp_path, fits[5], ClosedLoopData.from_record(ident), LOOP, w_true=ident.w,
        fit_contaminated=fit_c, baseline=baseline, health=res,
        true_dpsi=true_curve(res.v, 1.0),
        true_delta_f=valve.delta_f(u_of_v, valve.Contamination()),
    )
    names = sorted(p.name for p in paths)
    assert names == ["fig3_5_prediction.png", "fig3_6_frf.png", "fig3_7_coherence.png", "fig3_8_delta.png", "fig3_9_delta_psi.png"]
    for p in paths:
        assert p.stat().st_size > 10_000 and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
