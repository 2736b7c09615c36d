"""COBRA core on closed-loop LTI data whose generalized plant is known exactly (no simulator needed)."""
from __future__ import annotations

import control
import numpy as np
import pytest

from gt_ident.cobra import CobraError, cobra, validation_fit
from gt_ident.cobra.estimate import covariance_hankel, cross_covariance, fit_percent
from gt_ident.cobra.synthetic import default_loop, simulate_loop
from gt_ident.cobra.generalized_plant import freq_response

OMEGA = np.linspace(1e-3, np.pi, 200)


def _rel_freq_error(sys, truth) -> float:
    h, h0 = freq_response(sys, OMEGA), freq_response(truth, OMEGA)
    return float(np.abs(h - h0).max() / np.abs(h0).max())


def _eig_mags(sys) -> np.ndarray:
    return np.sort(np.abs(np.linalg.eigvals(np.asarray(sys.A))))


@pytest.fixture(scope="module")
def loop():
    return default_loop()


@pytest.fixture(scope="module")
def clean(loop):
    return simulate_loop(loop, 1500, seed=3, meas_noise=0.0, proc_noise=0.0)


@pytest.fixture(scope="module")
def noisy(loop):
    return simulate_loop(loop, 3000, seed=4, meas_noise=0.01, proc_noise=0.01)


def test_cross_covariance_matches_direct_sums():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((60, 2)), rng.standard_normal((60, 3))
    tq, tr = -7, 11
    got_b = cross_covariance(a, b, tq, tr, common=False)
    got_c = cross_covariance(a, b, tq, tr, common=True)
    t0, m = 7, 60 - 11 - 7
    for k, tau in enumerate(range(tq, tr + 1)):
        direct = sum(np.outer(a[t + tau], b[t]) for t in range(60) if 0 <= t + tau < 60) / 60
        common = sum(np.outer(a[t + tau], b[t]) for t in range(t0, t0 + m)) / m
        np.testing.assert_allclose(got_b[k], direct, atol=1e-12)
        np.testing.assert_allclose(got_c[k], common, atol=1e-12)


def test_covariance_hankel_layout():
    cov = np.arange(10 * 2 * 3, dtype=float).reshape(10, 2, 3)
    h = covariance_hankel(cov, rows=3, cols=4, first=1)
    assert h.shape == (6, 12)
    for r in range(3):
        for c in range(4):
            np.testing.assert_array_equal(h[2 * r:2 * r + 2, 3 * c:3 * c + 3], cov[1 + r + c])


@pytest.mark.parametrize("bd", ["covariance", "time"])
def test_noise_free_closed_loop_is_recovered_exactly(loop, clean, bd):
    eta, nu = clean
    truth = loop.generalized_plant()
    res = cobra(eta, nu, order=6, lag_window=(-100, 100), block_rows=10, bd=bd)
    np.testing.assert_allclose(_eig_mags(res.system), _eig_mags(truth), atol=1e-7)
    assert _rel_freq_error(res.system, truth) < 1e-7
    np.testing.assert_allclose(res.D, 0.0, atol=1e-8)
    # the order is visible in the singular values (5.22): a gap of > 1e8 after n = 6
    assert res.singular_values[6] < 1e-8 * res.singular_values[5]
    assert res.stable


def test_noisy_closed_loop_close_to_truth_and_fit_near_optimal(loop, noisy):
    eta, nu = noisy
    truth = loop.generalized_plant()
    res = cobra(eta[:1500], nu[:1500], order=6, lag_window=(-100, 100), block_rows=10)
    assert res.stable
    assert _rel_freq_error(res.system, truth) < 0.06
    # the two dominant slow pairs (0.920, 0.929) within 0.01 (the fast, weakly visible 0.688 pair
    # is covered by the frequency-response bound only)
    mags, mags0 = _eig_mags(res.system), _eig_mags(truth)
    np.testing.assert_allclose(mags[2:], mags0[2:], atol=0.01)
    fit, _ = validation_fit(res.system, eta[1500:], nu[1500:], eta_before=eta[:1500])
    fit0, _ = validation_fit(truth, eta[1500:], nu[1500:], eta_before=eta[:1500])
    assert np.all(fit > fit0 - 1.5), (fit, fit0)
    assert np.all(fit0 > 85)


def test_estimate_is_consistent_more_data_less_error(loop):
    truth = loop.generalized_plant()
    errs = []
    for n in (1000, 16000):
        eta, nu = simulate_loop(loop, n, seed=5, meas_noise=0.03, proc_noise=0.03)
        errs.append(_rel_freq_error(cobra(eta, nu, 6, lag_window=(-60, 60), block_rows=8).system, truth))
    assert errs[1] < 0.5 * errs[0], errs
    assert errs[1] < 0.04


def test_fit_percent_definition():
    y = np.column_stack([np.sin(np.arange(50.0)), np.cos(np.arange(50.0))])
    np.testing.assert_allclose(fit_percent(y, y), [100.0, 100.0])
    np.testing.assert_allclose(fit_percent(y, np.tile(y.mean(axis=0), (50, 1))), [0.0, 0.0], atol=1e-12)


# ----------------------------------------------------------------------------- bad data
@pytest.mark.parametrize("signal, at, value, match", [("nu", (100, 3), np.nan, "NaN"),
                                                      ("eta", (7, 0), np.inf, "NaN or Inf")])
def test_non_finite_data_is_rejected(clean, signal, at, value, match):
    data = dict(zip(("eta", "nu"), (a.copy() for a in clean)))
    data[signal][at] = value
    with pytest.raises(CobraError, match=match):
        cobra(data["eta"], data["nu"], 6)


def test_too_few_samples_for_window(clean):
    eta, nu = clean
    with pytest.raises(CobraError, match="too few samples"):
        cobra(eta[:300], nu[:300], 6, lag_window=(-100, 100))
    with pytest.raises(CobraError, match="too few samples"):
        cobra(eta[:1000], nu[:1000], 6, lag_window=(-400, 400))   # 200 common samples < 401
    cobra(eta, nu, 6, lag_window=(-400, 400))                     # 700 common samples: allowed


def test_no_excitation_is_rejected(clean):
    eta, nu = clean
    with pytest.raises(CobraError, match="no excitation"):
        cobra(eta, nu, 6, xi=np.zeros_like(eta))
    dead = eta.copy()
    dead[:, 2] = 0.0
    with pytest.raises(CobraError, match=r"channel\(s\) \[2\]"):
        cobra(dead, nu, 6)


def test_outputs_uncorrelated_with_instrument_rejected(clean):
    eta, _ = clean
    with pytest.raises(CobraError, match="no signal"):
        cobra(eta, np.zeros((eta.shape[0], 5)), 4)


def test_order_beyond_rank_and_bad_settings(clean):
    eta, nu = clean
    with pytest.raises(CobraError, match="numerical rank"):
        cobra(eta, nu, 9, block_rows=10)
    with pytest.raises(CobraError, match="tau_q < tau_r"):
        cobra(eta, nu, 4, lag_window=(10, 10))
    with pytest.raises(CobraError, match="block_rows"):
        cobra(eta, nu, 6, block_rows=1)
    with pytest.raises(CobraError, match="lengths differ"):
        cobra(eta, nu[:-1], 6)


# ------------------------------------------------------ against open-loop subspace (MOESP / N4SID)
def test_bias_against_open_loop_subspace_on_same_closed_loop_data(loop):
    """Same closed-loop data, eta = [w; u] exogenous: mean relative frequency-response error against
    the exact G0.  Measured (N=1500, 6 seeds, noise 0.02): COBRA 0.087, MOESP 0.065, N4SID 0.064; at
    N=30000: COBRA 0.018, MOESP 0.026, i.e. no systematic bias for either (PO-MOESP's past-output instruments are also valid
    here because eta is not fed back); COBRA's finite-sample error is somewhat larger."""
    from gt_ident.subspace.ssi import identify

    truth = loop.generalized_plant()
    errs = {"cobra": [], "moesp": [], "n4sid": []}
    for seed in range(6):
        eta, nu = simulate_loop(loop, 1500, seed=seed, meas_noise=0.02, proc_noise=0.02)
        errs["cobra"].append(_rel_freq_error(cobra(eta, nu, 6).system, truth))
        for m in ("moesp", "n4sid"):
            errs[m].append(_rel_freq_error(identify(eta, nu, order=6, rows=10, method=m).sys, truth))
    mean = {k: float(np.mean(v)) for k, v in errs.items()}
    assert mean["cobra"] < 0.12 and mean["moesp"] < 0.12, mean
    assert mean["cobra"] - mean["moesp"] < 0.04, mean
    eta, nu = simulate_loop(loop, 30000, seed=99, meas_noise=0.02, proc_noise=0.02)
    big_c = _rel_freq_error(cobra(eta, nu, 6).system, truth)
    big_m = _rel_freq_error(identify(eta, nu, order=6, rows=10, method="moesp").sys, truth)
    assert big_c < 0.04 and big_m < 0.04, (big_c, big_m)


def test_instrument_removes_bias_of_noisy_measured_inputs(loop):
    """Where the instrument matters: eta is only available as a noisy measurement (e.g. measured load
    power / actuator commands, noise std 50 % of the excitation) while xi is the known injected
    excitation.  COBRA with xi is consistent; MOESP on (eta_measured, nu) is biased (errors in
    variables).  Measured at N=30000: COBRA 0.053, MOESP 0.21 relative frequency-response error."""
    from gt_ident.subspace.ssi import identify

    truth = loop.generalized_plant()
    eta, nu = simulate_loop(loop, 30000, seed=1, meas_noise=0.01, proc_noise=0.01)
    eta_m = eta + 0.5 * eta.std(axis=0) * np.random.default_rng(51).standard_normal(eta.shape)
    e_cobra = _rel_freq_error(cobra(eta_m, nu, 6, xi=eta).system, truth)
    e_moesp = _rel_freq_error(identify(eta_m, nu, order=6, rows=10, method="moesp").sys, truth)
    assert e_cobra < 0.08, e_cobra
    assert e_moesp > 0.15 and e_moesp > 3 * e_cobra, (e_cobra, e_moesp)


def test_channels_by_samples_input_is_called_transposed(clean):
    eta, nu = clean
    with pytest.raises(CobraError, match="transposed"):
        cobra(eta.T, nu, 6)
    with pytest.raises(CobraError, match="transposed"):
        cobra(eta, nu.T, 6)


def test_order_from_singular_values_recovers_the_minimal_order_on_exact_data(loop, clean):
    eta, nu = clean
    truth = loop.generalized_plant()
    n_true = control.minreal(truth, verbose=False).nstates          # independent of COBRA
    res = cobra(eta, nu, None)
    assert res.order == n_true == 6
    assert _rel_freq_error(res.system, truth) < 1e-6
    # the chosen order sits at the largest drop of the singular values (5.22), computed here directly
    sv = res.singular_values
    assert sv[n_true] < 1e-9 * sv[0] and sv[n_true - 1] > 1e-3 * sv[0]
    with pytest.raises(CobraError, match="order"):
        cobra(eta, nu, 2.5)


def test_window_starting_at_lag_0_refused_in_covariance_domain_and_consistent_in_time_domain(loop):
    truth = loop.generalized_plant()
    errs = []
    for n in (6000, 48000):
        eta, nu = simulate_loop(loop, n, seed=5, meas_noise=0.03, proc_noise=0.03)
        with pytest.raises(CobraError, match="cannot be separated"):
            cobra(eta, nu, 6, lag_window=(0, 100), bd="covariance")
        res = cobra(eta, nu, 6, lag_window=(0, 100))                   # bd="auto"
        assert res.bd_used == "time"
        errs.append(_rel_freq_error(res.system, truth))
        assert cobra(eta, nu, 6, lag_window=(-100, 100)).bd_used == "covariance"
    assert errs[1] < 0.5 * errs[0] and errs[1] < 0.02, errs         # converges with N (~1/sqrt(N))


def test_bd_window_rule_matches_the_lag_where_the_input_covariance_peaks():
    from gt_ident.cobra import bd_window_ok
    r = np.zeros((201, 3, 3))
    r[100] = np.eye(3)                                  # white instrument = eta: peak at lag 0 (index 100)
    assert bd_window_ok(r, -100, 6)[0]
    r0 = r[100:]                                        # window (0, 100)
    ok, why = bd_window_ok(r0, 0, 6)
    assert not ok and "peaks at lag 0" in why
    assert bd_window_ok(r[94:], -6, 6)[0] and not bd_window_ok(r[95:], -5, 6)[0]
