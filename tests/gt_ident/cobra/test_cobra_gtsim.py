"""The 5.4 family experiment on the gt_sim turbine: Omega_bar = 0.9 ... 0.4, T_s = 0.25 s, 3000 samples
(1500 identification, 1500 validation), ~5 % uniform excitation on both controller outputs and the load.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

try:
    from gt_sim.excitation import ExcitationConfig
    from gt_sim.simulator import SimConfig, simulate
except ImportError as exc:  # pragma: no cover - only when the simulator package is missing
    pytest.skip(f"gt_sim not importable: {exc}", allow_module_level=True)

from gt_ident.cobra import CobraError
from gt_ident.cobra.experiment import FAMILY_LOADS, family_signals
from gt_ident.cobra.family import (IdentSettings, eigenvalue_table, identify_family,
                                   identify_generalized_plant, lag_window_study, peak_spread,
                                   sensitivity_spread, step_w_to_z)
from gt_ident.cobra.generalized_plant import GeneralizedPlantError, ScalingSchedule, signals_from_record


@pytest.fixture(scope="module")
def signals():
    return family_signals(FAMILY_LOADS, seed=0)


@pytest.fixture(scope="module")
def family(signals):
    fam = {n: identify_family(signals, IdentSettings(order=n)) for n in (4, 5, 6)}
    fam["raw"] = identify_family(signals, IdentSettings(order=6, scaling="unit", normalise_gains=False))
    fam["per_unit"] = identify_family(signals, IdentSettings(order=6, normalise_gains=False))
    return fam


def test_experiment_matches_section_5_4(signals):
    assert sorted(signals, reverse=True) == list(FAMILY_LOADS)
    for load, s in signals.items():
        assert s.dt == 0.25 and s.eta.shape == (3000, 3) and s.nu.shape == (3000, 5)
        assert s.omega_bar == pytest.approx(load, abs=0.02)
        # ~5 % uniform excitation: half-width / steady value of the fuel and VIGV commands, load / Omega_max
        half = np.abs(s.eta).max(axis=0)
        np.testing.assert_allclose(half[1:] / np.abs(s.u_operating), 0.05, rtol=0.05)
        assert half[0] / s.omega_max == pytest.approx(0.05, rel=0.05)


def test_every_model_stable_and_order_6_fits_best(family):
    for n in (4, 5, 6):
        assert all(g.stable and g.max_abs_eig < 1.0 for g in family[n]), n
    fit6 = np.array([g.fit_z for g in family[6]])
    fit4 = np.array([g.fit_z for g in family[4]])
    assert np.all(fit6[:, 0] > 75.0), fit6          # z1 speed error, Figs 5.4-5.6
    assert np.all(fit6[:, 1] > 65.0), fit6          # z2 T5 error
    assert fit6.mean() > fit4.mean() + 5.0, (fit6.mean(), fit4.mean())
    table = eigenvalue_table(family[6])             # Table 5.1
    assert table.shape == (6, 6) and np.all(table < 1.0) and np.all(table[:, -1] > 0.5)


def test_scaling_makes_the_family_alike(family):
    """Fig. 5.7 / 5.8 claim: after Pi_I, Pi_O the family is alike; without scaling it is not.

    Spread = max/min over the six loads of the step-response peak of w -> z (1 = identical).  The
    output gains are normalised on the w -> nu peak gain, so the peak spread is close to 1 largely by
    construction; the non-trivial checks are the unscaled spread (the gain variation that the scaling
    must absorb), the shape (sensitivity) spread, and the held-out loads of the next test.
    Measured over simulator seeds 0-4: unscaled peaks z1 1.37-1.62, z2 1.9-2.3; scaled 1.05-1.13;
    sensitivity spread z2 0.27-0.36 unscaled, 0.15-0.17 scaled (z1 0.18-0.21 vs 0.15-0.18).
    Removing the scaling fails every assertion below.
    """
    scaled, raw = family[6], family["raw"]
    peaks_s, peaks_r = peak_spread(scaled), peak_spread(raw, physical=True)
    assert np.all(peaks_s < 1.2), peaks_s
    assert peaks_r[1] > 1.8 and peaks_r[0] > 1.3, peaks_r
    assert np.all(peaks_s - 1.0 < 0.4 * (peaks_r - 1.0)), (peaks_s, peaks_r)
    sens_s, sens_r = sensitivity_spread(scaled), sensitivity_spread(raw, physical=True)
    assert sens_s[1] < 0.7 * sens_r[1] and sens_s[0] < sens_r[0] + 0.02, (sens_s, sens_r)


def test_normalising_on_the_control_channels_does_not_make_the_family_alike(signals):
    """Finding: per unit, the gains from u and from w change differently with load, so an output
    scaling fitted on the control channels leaves the disturbance responses apart (spread > 1.7)."""
    fam_u = identify_family(signals, IdentSettings(order=6, normalise_columns="u"))
    assert np.all(peak_spread(fam_u) > 1.7), peak_spread(fam_u)


def test_scaling_schedule_predicts_held_out_loads(family):
    """W_I, W_O as static functions of Omega_bar: built from 0.9, 0.7, 0.5, 0.4, used at 0.8 and 0.6.

    Held-out peaks within 15 % of the family mean (measured over seeds 0-4: within 10 %), while the
    unscaled family spans a factor > 1.8 in z2.
    """
    fit_loads = (0.9, 0.7, 0.5, 0.4)
    sched = ScalingSchedule.from_plants([g for g in family[6] if round(g.omega_bar, 1) in fit_loads])
    ref = np.array([np.abs(step_w_to_z(g)).max(axis=0) for g in family[6]]).mean(axis=0)
    for g in family["per_unit"]:
        if round(g.omega_bar, 1) in (0.8, 0.6):
            peak = np.abs(step_w_to_z(g.rescaled(sched.at(g.omega_bar)))).max(axis=0)
            np.testing.assert_allclose(peak, ref, rtol=0.15, err_msg=f"load {g.omega_bar}")


def test_partition_and_message_fields(family):
    g = family[6][3]
    from gt_ident.cobra.lag import lag_candidates

    assert round(g.omega_bar, 1) == 0.6 and g.order == 6 and g.lag_window in lag_candidates(g.dt, 1000, 10)
    b = g.blocks()
    assert b["B1"].shape == (6, 1) and b["B2"].shape == (6, 2) and b["C1"].shape == (2, 6) \
        and b["C2"].shape == (3, 6)
    assert g.dt == 0.25 and len(g.fit_z) == 2 and len(g.fit_y) == 3
    assert g.scaling.W_I.shape == (3, 3) and g.scaling.W_O.shape == (5, 5)
    # strictly proper by default (y sampled before u, w act): Assumption 7 D11 = D22 = 0 holds exactly
    assert np.all(b["D11"] == 0.0) and np.all(b["D22"] == 0.0)
    assert len(g.fit_pct) == 5 and g.method == "cobra"


def test_informative_lag_inside_the_100_window(signals):
    """Fig. 5.3 reading: the cross-covariance reaches the noise floor well inside |tau| = 100."""
    from gt_ident.cobra.family import informative_lag

    lags = [informative_lag(s) for s in signals.values()]
    assert all(10 <= t < 100 for t in lags), lags


def test_lag_window_study_reported(signals):
    rows = lag_window_study(signals[0.4], [(-100, 100), (-400, 400)])
    (w1, st1, eig1, fit1), (w2, st2, eig2, fit2) = rows
    assert w1 == (-100, 100) and st1 and eig1 < 1.0 and fit1 > 70.0
    assert w2 == (-400, 400) and np.isfinite(eig2)


def _record(fraction=0.6, **exc):
    cfg = SimConfig(sample_rate_hz=4.0, load_fraction=fraction, seed=3, excitation=ExcitationConfig(**exc))
    return simulate(cfg, 3000)


def test_no_excitation_gives_error_not_model():
    s = signals_from_record(_record())
    with pytest.raises(CobraError, match="no excitation"):
        identify_generalized_plant(s)
    # load disturbance off only: w not excited -> error too
    s = signals_from_record(_record(fuel=0.05, vigv=0.05))
    with pytest.raises(CobraError, match="excitation|not excited"):
        identify_generalized_plant(s)


def test_nan_and_short_records_rejected():
    rec = _record(fuel=0.05, vigv=0.05, load=0.05)
    t5 = rec.t5.copy()
    t5[1234] = np.nan
    with pytest.raises(GeneralizedPlantError, match="NaN"):
        signals_from_record(dataclasses.replace(rec, t5=t5))
    s = signals_from_record(rec, stop=400)
    with pytest.raises(CobraError, match="too few samples"):
        identify_generalized_plant(s, IdentSettings(n_ident=200))


def test_cobra_against_open_loop_subspace_on_gt_sim(signals):
    """Same closed-loop turbine data: COBRA vs MOESP / N4SID (gt_ident.subspace.ssi) on (eta, nu), n = 6,
    validation fit of z.  Measured (seed 0): COBRA mean z fit ~92/82 %, MOESP ~91/81 %."""
    from gt_ident.cobra.family import open_loop_comparison

    for method in ("moesp", "n4sid"):
        rows = [open_loop_comparison(signals[L], IdentSettings(order=6), method) for L in (0.9, 0.6, 0.4)]
        c = np.array([r.fit_z_cobra for r in rows])
        o = np.array([r.fit_z_open_loop for r in rows])
        assert np.all(np.isfinite(o)) and all(r.max_abs_eig_cobra < 1.0 for r in rows)
        assert c.mean() > o.mean() - 3.0, (method, c, o)


def test_report_writes_figures_and_table(signals, tmp_path):
    from gt_ident.cobra.report import write_report

    paths = write_report(signals, tmp_path)
    names = {p.name for p in paths}
    assert {"fig5_3_cross_covariance_0.4.png", "fig5_6_prediction_error.png", "fig5_7_step_w_to_z.png",
            "fig5_8_sensitivity.png", "table5_1_eigenvalues.csv", "fig5_7_step_shape_physical.png"} <= names
    for p in paths:
        assert p.exists() and p.stat().st_size > (100 if p.suffix == ".csv" else 5000), p
    rows = (tmp_path / "table5_1_eigenvalues.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 6
    mags = [float(v) for v in rows[-1].split(",")[2].split()]
    assert len(mags) == 6 and all(0.0 <= m < 1.0 for m in mags) and mags == sorted(mags)


def _linear_truth(load: float):
    """gt_sim's local linearisation, reordered to [omega_d, fuel, vigv] -> [n_gp, t5, p2]."""
    import control

    from gt_sim.linearize import linearize

    t = linearize(SimConfig(sample_rate_hz=4.0, load_fraction=load)).to_ss()
    cols = [2, 0, 1]
    return control.ss(t.A, np.asarray(t.B)[:, cols], np.asarray(t.C)[:3], np.asarray(t.D)[:3][:, cols], t.dt)


def test_bias_against_the_simulator_linearisation(signals):
    """Bias on the turbine itself: relative frequency-response error of the physical y rows against
    gt_sim's exact local linearisation (order 12-14), n = 6.  Measured, seed 0 (speed, T5, P2):
    COBRA +-100 at 0.9: 0.05/0.26/0.42, 0.6: 0.15/0.29/0.36, 0.4: 0.12/0.09/0.22; MOESP similar
    (0.09-0.22 on speed); the +-400 window is not better (mean 0.222 vs 0.215)."""
    import dataclasses

    from gt_ident.cobra.family import make_scaling, truth_error
    from gt_ident.subspace.ssi import identify

    e100, e400, e_mo = [], [], []
    for load in (0.9, 0.6, 0.4):
        truth = _linear_truth(load)
        g = identify_generalized_plant(signals[load], IdentSettings(order=6, lag_window=(-100, 100)))
        e100.append(truth_error(g, truth))
        g400 = identify_generalized_plant(signals[load], IdentSettings(order=6, lag_window=(-400, 400)))
        e400.append(truth_error(g400, truth))
        sc = make_scaling(signals[load], 1500, "per_unit")
        eta_g, nu_g = sc.scale_eta(signals[load].eta), sc.scale_nu(signals[load].nu)
        r = identify(eta_g[:1500], nu_g[:1500], order=6, rows=10, method="moesp", dt=0.25)
        e_mo.append(truth_error(dataclasses.replace(g, system=r.sys, scaling=sc), truth))
    e100, e400, e_mo = np.array(e100), np.array(e400), np.array(e_mo)
    assert np.all(e100[:, 0] < 0.2) and np.all(e100[:, 1] < 0.35) and np.all(e100[:, 2] < 0.5), e100
    assert e100.mean() < e_mo.mean() + 0.05, (e100.mean(), e_mo.mean())
    assert e100.mean() < e400.mean() + 0.01, (e100.mean(), e400.mean())


def test_family_compared_on_physical_outputs_alike_in_shape_not_in_time_scale(family):
    """Fig. 5.7 without the output normalisation (physical W_O G W_I, per-unit identification): the claim
    "similar in time scale and shape" tested with a gain-free metric on models that were not normalised.

    Finding (seeds 0, 2): the shapes are alike (shape spread z1 0.17-0.19, z2 0.13-0.14) and a plant with
    twice slower dynamics added to the family is detected (spread > 0.25 / 0.2); but the time to peak grows
    from 0.9 to 0.4 load by 35-75 % (z1 2.0 -> 2.75 s, z2 ~5 -> 7.8 s), so "same time scale" holds only
    roughly; the physical peak gains differ by 1.2-1.9x (what the scaling absorbs).
    """
    import control
    import scipy.linalg as sla

    from gt_ident.cobra.family import family_shape

    pu = family["per_unit"]
    assert [round(g.omega_bar, 1) for g in pu] == [0.9, 0.8, 0.7, 0.6, 0.5, 0.4]
    fs = family_shape(pu)
    assert np.all(fs.shape_spread < [0.21, 0.16]), fs.shape_spread
    assert np.all(fs.peak_gain_spread > 1.15), fs.peak_gain_spread
    t = fs.t_peak_s
    assert np.all(np.diff(t, axis=0) >= 0.0) and np.all(t[-1] / t[0] > 1.2), t
    g = pu[3]
    a_half = np.real(sla.fractional_matrix_power(np.asarray(g.system.A), 0.5))
    slow = dataclasses.replace(g, system=control.ss(a_half, g.system.B, g.system.C, g.system.D, g.dt))
    assert np.all(family_shape(list(pu) + [slow]).shape_spread > [0.25, 0.2])
    with pytest.raises(CobraError, match="two plants"):
        family_shape(pu[:1])


def test_lag_window_400_claim_of_5_4_1(signals):
    """5.4.1: with tau in [-400, 400] "the estimated models often displayed significant bias as well as
    produced unstable plant realizations while [-100, 100] consistently yielded stable" ones.

    Tested on all six loads (n = 6, 1500 identification samples) against gt_sim's linearisation.
    Finding (seeds 0-5): not reproduced as stated.  Every +-400 model is stable (36 of 36 over the seeds);
    +-400 is not better: mean error (speed, T5, P2) 0.10/0.23/0.42 vs 0.09/0.23/0.38 at seed 0, the P2 error
    larger in 6 of 6 seeds, the validation fit lower by 0.2-1 % - a small bias, not a significant one.
    """
    from gt_ident.cobra.family import truth_error

    e = {100: [], 400: []}
    fit = {100: [], 400: []}
    for load in FAMILY_LOADS:
        truth = _linear_truth(load)
        for w in e:
            g = identify_generalized_plant(signals[load], IdentSettings(order=6, lag_window=(-w, w)))
            assert g.stable and g.max_abs_eig < 0.99, (w, load, g.max_abs_eig)
            e[w].append(truth_error(g, truth))
            fit[w].append(np.mean(g.fit_z))
    m100, m400 = np.mean(e[100], axis=0), np.mean(e[400], axis=0)
    assert m400.mean() > m100.mean() - 0.005, (m100, m400)           # +-400 is not the better window
    assert m400[2] > m100[2], (m100, m400)                           # P2 bias larger with +-400
    assert np.all(m400 - m100 < 0.06), (m100, m400)                  # ... but not "significant"
    assert np.mean(fit[400]) <= np.mean(fit[100]) + 0.5, (fit[100], fit[400])


def test_automatic_order_agrees_with_validation_on_gt_sim(signals):
    """order=None (gt_ident.cobra.order): the singular-value-gap candidates scored on the last third of the
    identification samples.  The family's automatic order must be as good on the independent validation half
    (samples after n_ident, never seen by the choice) as the best fixed order 1..10, within 0.5 %-point, where
    the dominant gap alone (n = 2, the speed / T5 pair) is 35 points worse.  Measured (seed 0): candidates
    2, 5, 7, 14; held-out z fit 52.6 / 85.8 / 87.7 / 89.1 -> 7; validation z fit n = 6: 85.7, 7: 88.9, best
    (8): 89.0."""
    from gt_ident.cobra.family import family_order

    choice = family_order(signals)
    assert choice.gap_order == 2 and 2 in choice.candidates and choice.order in choice.candidates
    assert len(choice.holdout_fit) == len(choice.candidates)
    auto = identify_family(signals, IdentSettings())           # the family default is the automatic order
    assert all(g.order == choice.order for g in auto) and all(g.stable for g in auto)
    val = {n: float(np.mean([g.fit_z for g in identify_family(signals, IdentSettings(order=n))]))
           for n in range(1, 11)}
    fit_auto = float(np.mean([g.fit_z for g in auto]))
    assert fit_auto >= max(val.values()) - 0.5, (choice, val)
    assert fit_auto > val[choice.gap_order] + 30.0, (choice, val)
    assert fit_auto > val[6] + 2.0, (choice, val)               # and better than the old fixed default
    # one record alone (cobra(order=None) through identify_generalized_plant): a candidate, as good as 6
    one = identify_generalized_plant(signals[0.9], IdentSettings())
    six = identify_generalized_plant(signals[0.9], IdentSettings(order=6))
    assert one.order >= 5 and np.mean(one.fit_z) > np.mean(six.fit_z) - 1.0, (one.order, one.fit_z, six.fit_z)


def test_gap_candidates_and_pick_order():
    """The candidate rule on singular values built by hand, and the parsimony pick."""
    from gt_ident.cobra.order import gap_candidates, pick_order

    sv = np.array([1.0, 0.7, 0.2, 0.15, 0.12, 0.046, 0.03, 0.018, 0.0178, 0.0176, 0.0175])
    assert gap_candidates(sv, 9) == (2, 5, 7)          # local maxima of the log gaps >= 1/4 of the largest
    assert gap_candidates(np.array([3.0, 1.0, 1e-15, 1e-16]), 2) == (2,)
    assert pick_order((2, 5, 7, 14), (52.6, 85.8, 87.7, 89.1)) == 7
    assert pick_order((2, 5, 7), (52.6, float("-inf"), 60.0)) == 7
    with pytest.raises(CobraError, match="no candidate"):
        pick_order((2, 5), (float("-inf"), float("nan")))
