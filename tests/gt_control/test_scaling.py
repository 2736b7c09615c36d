"""Output scaling (5.29), the load schedule and the design pipeline on a synthetic plant family."""
from __future__ import annotations

import itertools
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_plants as sp  # noqa: E402

from gt_control.closed_loop import scaled_controller  # noqa: E402
from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402
from gt_control.h2 import H2AssumptionError, closed_loop_matrices, hinf_norm, is_schur  # noqa: E402
from gt_control.scaling import (Schedule, ScalingOptions, _FreqLoop,  # noqa: E402
                                optimal_sigma)
from gt_control.weights import DesignWeights  # noqa: E402


@pytest.fixture(scope="module")
def design():
    return design_outer_loop([OperatingPoint.unscaled(L, P) for L, P in sp.family(6)])


def exact_hinf(P, K, sigma):
    Ks = scaled_controller(K, sigma)
    return hinf_norm(*closed_loop_matrices(P, Ks.A, Ks.B, Ks.C, Ks.D))


def test_design_uses_nominal_plant_and_enables_all_loads(design):
    assert design.nominal_omega == 0.6
    assert design.controller.nstates == 7               # order 6 + disturbance filter
    assert [s.omega_bar for s in design.sigmas] == list(sp.LOADS)
    assert all(s.enabled for s in design.sigmas)
    assert design.schedule.range == (0.4, 0.9)


def robust_ok(P, K, sigma, gm=ScalingOptions().gain_margin, limit=1 - 1e-3):
    """Stable with each output gain scaled by 1, gm or 1/gm, every combination (eigenvalues of the
    state-space closed loop, not the frequency-grid helper the design uses)."""
    for g in itertools.product((1.0, gm, 1.0 / gm), repeat=len(sigma)):
        Ks = scaled_controller(K, np.asarray(sigma) * np.asarray(g))
        A = closed_loop_matrices(P, Ks.A, Ks.B, Ks.C, Ks.D)[0]
        if np.max(np.abs(np.linalg.eigvals(A))) >= limit:
            return False
    return True


@pytest.mark.parametrize("i", range(6))
def test_sigma_is_a_local_minimum_of_the_exact_hinf_norm(design, i):
    L, P = sp.family(6)[i]
    Pm = P.select_measurements([0])
    r = design.sigmas[i]
    K = design.controller
    assert r.hinf_scaled == pytest.approx(exact_hinf(Pm, K, r.sigma), rel=1e-9)
    assert r.hinf_scaled < r.hinf_open                   # better than the existing controllers
    assert r.spectral_radius < 1 - 1e-3
    assert robust_ok(Pm, K, r.sigma)                     # stable for each gain x3 or /3 as well
    if robust_ok(Pm, K, np.ones(2)):
        assert r.hinf_scaled <= r.hinf_nominal * (1 + 1e-6)
    n_feasible = 0
    for d in ([0.05, 0], [-0.05, 0], [0, 0.05], [0, -0.05]):
        s = r.sigma + np.array(d)
        if np.all(s >= 0) and robust_ok(Pm, K, s):      # feasible neighbours are not better
            n_feasible += 1
            assert exact_hinf(Pm, K, s) >= r.hinf_scaled * (1 - 2e-3)
    assert n_feasible >= 1


def test_gain_margin_constraint_costs_performance_on_the_model(design):
    P = sp.plant(0.4).select_measurements([0])
    K = design.controller
    plain = optimal_sigma(P, K, 0.4, ScalingOptions(gain_margin=1.0))
    robust = optimal_sigma(P, K, 0.4, ScalingOptions(gain_margin=3.0))
    assert plain.hinf_scaled <= robust.hinf_scaled * (1 + 1e-3)
    assert robust_ok(P, K, robust.sigma, gm=3.0)


def test_sigma_varies_with_load_and_nominal_is_not_trivially_one(design):
    sig = np.array([s.sigma for s in design.sigmas])
    assert np.ptp(sig[:, 1]) > 0.2                       # the VIGV channel is rescheduled with load
    assert np.all(sig > 0.1) and np.all(sig < 4.0)


def test_frequency_grid_norm_matches_ab13dd(design):
    P = sp.plant(0.4).select_measurements([0])
    loop = _FreqLoop(P, design.controller, 300)
    for s in ([1.0, 1.0], [2.0, 0.5], [0.3, 3.0]):
        s = np.array(s)
        g, e = loop.hinf_grid(s), exact_hinf(P, design.controller, s)
        assert g <= e * (1 + 1e-9)
        assert g == pytest.approx(e, rel=1e-2)


def test_no_stabilising_sigma_disables_the_load(design):
    """A plant with an unstable mode the outer loop cannot reach: every sigma leaves it unstable."""
    P = sp.plant(0.7).select_measurements([0])
    n = P.n
    A = np.block([[P.A, np.zeros((n, 1))], [np.zeros((1, n)), np.array([[1.05]])]])
    bad = replace(P, A=A, B1=np.vstack([P.B1, [[1.0]]]), B2=np.vstack([P.B2, [[0.0, 0.0]]]),
                  C1=np.hstack([P.C1, [[1.0], [0.0]]]), C2=np.hstack([P.C2, [[0.0]]]))
    r = optimal_sigma(bad, design.controller, 0.7)
    assert not r.enabled
    assert "no stabilising sigma" in r.reason
    assert np.all(np.isnan(r.sigma)) and r.hinf_scaled == np.inf


def test_outer_loop_without_authority_is_disabled_for_no_improvement(design):
    P = sp.plant(0.7).select_measurements([0])
    r = optimal_sigma(replace(P, B2=np.zeros_like(P.B2)), design.controller, 0.7)
    assert not r.enabled and "no improvement" in r.reason
    r2 = optimal_sigma(replace(P, B2=np.zeros_like(P.B2)), design.controller, 0.7,
                       ScalingOptions(require_improvement=False))
    assert r2.enabled


def test_unstable_identified_model_is_disabled_without_optimisation():
    pts = [OperatingPoint.unscaled(L, P) for L, P in sp.family(5)]
    pts[0] = replace(pts[0], stable=False)
    d = design_outer_loop(pts)
    assert not d.sigmas[0].enabled and "unstable" in d.sigmas[0].reason
    assert all(s.enabled for s in d.sigmas[1:])
    assert d.schedule.at(0.42) is None and d.schedule.at(0.5) is not None


def test_non_finite_model_disables_only_its_load():
    pts = [OperatingPoint.unscaled(L, P) for L, P in sp.family(6)]
    A = pts[5].plant.A.copy()
    A[0, 0] = np.nan
    pts[5] = replace(pts[5], plant=replace(pts[5].plant, A=A))
    pts[4] = replace(pts[4], w_y=np.array([np.inf, 1.0, 1.0]))
    d = design_outer_loop(pts)
    assert [s.enabled for s in d.sigmas] == [True] * 4 + [False, False]
    assert all("non-finite" in s.reason for s in d.sigmas[4:])
    assert d.schedule.at(0.75) is None and d.schedule.at(0.65) is not None
    assert np.all(np.isfinite(d.schedule.w_y))


def test_design_rejects_bad_families():
    with pytest.raises(H2AssumptionError, match="no identified plants"):
        design_outer_loop([])
    pts = [OperatingPoint.unscaled(L, P) for L, P in sp.family(4)]
    pts[1] = replace(pts[1], plant=replace(pts[1].plant, dt=0.1))
    with pytest.raises(H2AssumptionError, match="sample times"):
        design_outer_loop(pts)
    with pytest.raises(H2AssumptionError, match="no stable"):
        design_outer_loop([replace(p, stable=False) for p in pts[:1]])


def test_orders_4_and_5_also_design(design):
    for order in (4, 5):
        d = design_outer_loop([OperatingPoint.unscaled(L, P) for L, P in sp.family(order)])
        assert d.controller.nstates == order + 1
        assert all(s.enabled for s in d.sigmas)


def test_feedthrough_violates_assumption_7_unless_dropped_for_synthesis():
    pts = [OperatingPoint.unscaled(L, P) for L, P in sp.family(6)]
    d22 = [replace(p, plant=replace(p.plant, D22=np.full_like(p.plant.D22, 1e-3))) for p in pts]
    with pytest.raises(H2AssumptionError, match="Assumption 7.*D22"):
        design_outer_loop(d22)
    d = design_outer_loop(d22, drop_feedthrough=True)
    assert all(s.enabled for s in d.sigmas)              # scaling uses the full model (D22 != 0)
    d11 = [replace(p, plant=replace(p.plant, D11=np.full_like(p.plant.D11, 1e-3))) for p in pts]
    white = DesignWeights(disturbance_pole=None)
    with pytest.raises(H2AssumptionError, match="Assumption 7.*D11"):
        design_outer_loop(d11, weights=white)
    # with the disturbance filter, w is a filter state and D11 becomes part of C1 (no violation)
    assert design_outer_loop(d11).controller.nstates == 7


def test_weights_validation():
    with pytest.raises(H2AssumptionError):
        DesignWeights(rho=(0.0, 0.3))
    with pytest.raises(H2AssumptionError):
        DesignWeights(mu=(0.05, 0.05))
    with pytest.raises(H2AssumptionError):
        DesignWeights(disturbance_pole=1.0)
    with pytest.raises(H2AssumptionError):
        DesignWeights(q=(float("nan"), 1.0))


# ------------------------------------------------------------------ schedule

def make_schedule(enabled=(True, True, True)):
    return Schedule(omega=np.array([0.4, 0.6, 0.8]), sigma=np.array([[1.0, 2.0], [2.0, 1.0], [3.0, 3.0]]),
                    enabled=np.array(enabled), y_bar=np.array([[100.0], [101.0], [102.0]]),
                    w_y=np.array([[1.0], [2.0], [3.0]]), w_u=np.array([[1.0, 1.0], [1.0, 2.0], [1.0, 3.0]]))


def test_schedule_interpolates_piecewise_linearly():
    s = make_schedule()
    p = s.at(0.5)
    assert p.sigma == pytest.approx((1.5, 1.5))
    assert p.y_bar == pytest.approx((100.5,))
    assert p.w_y == pytest.approx((1.5,))
    assert s.at(0.75).sigma == pytest.approx((2.75, 2.5))
    assert s.at(0.6).sigma == pytest.approx((2.0, 1.0))
    assert s.at(0.8).w_u == pytest.approx((1.0, 3.0))


def test_schedule_clamps_inside_margin_and_returns_none_outside():
    s = make_schedule()
    assert s.at(0.39).sigma == pytest.approx((1.0, 2.0))     # within margin 0.02: clamped
    assert s.at(0.815).sigma == pytest.approx((3.0, 3.0))
    for bad in (0.37, 0.83, 1.2, -0.1, float("nan"), float("inf")):
        assert s.at(bad) is None
    assert "outside identified range" in s.why_not(0.95)
    assert "not finite" in s.why_not(float("nan"))
    assert s.why_not(0.5) == ""


def test_schedule_refuses_to_interpolate_towards_a_disabled_load():
    s = make_schedule(enabled=(True, False, True))
    assert s.at(0.4) is not None and s.at(0.8) is not None
    assert s.at(0.5) is None and s.at(0.6) is None and s.at(0.7) is None
    assert "0.60" in s.why_not(0.65)


def test_schedule_validation():
    with pytest.raises(ValueError, match="increasing"):
        Schedule(np.array([0.6, 0.4]), np.ones((2, 2)), np.array([True, True]), np.zeros((2, 1)),
                 np.ones((2, 1)), np.ones((2, 2)))
    with pytest.raises(ValueError, match="rows"):
        Schedule(np.array([0.4, 0.6]), np.ones((3, 2)), np.array([True, True]), np.zeros((2, 1)),
                 np.ones((2, 1)), np.ones((2, 2)))
    with pytest.raises(ValueError, match="non-zero"):
        Schedule(np.array([0.4, 0.6]), np.ones((2, 2)), np.array([True, True]), np.zeros((2, 1)),
                 np.zeros((2, 1)), np.ones((2, 2)))


def test_sigma_interpolated_between_loads_still_stabilises_neighbours(design):
    """Check the schedule between identified points on the neighbouring plants."""
    fam = dict(sp.family(6))
    K = design.controller
    for lo, hi in zip(sp.LOADS[:-1], sp.LOADS[1:]):
        sig = design.schedule.at(0.5 * (lo + hi)).sigma
        for L in (lo, hi):
            Ks = scaled_controller(K, sig)
            A = closed_loop_matrices(fam[L].select_measurements([0]), Ks.A, Ks.B, Ks.C, Ks.D)[0]
            assert is_schur(A)


def test_affine_closed_loop_radius_equals_the_general_construction(design):
    P = sp.plant(0.5).select_measurements([0])
    loop = _FreqLoop(P, design.controller, 50)
    for s in ([0.0, 0.0], [1.0, 1.0], [2.3, 0.4], [4.0, 0.1]):
        s = np.array(s)
        ref = np.max(np.abs(np.linalg.eigvals(loop.closed_loop(s)[0])))
        assert loop.radius(s) == pytest.approx(ref, rel=1e-10)
    P22 = replace(P, D22=np.full_like(P.D22, 1e-3))       # not affine: general path
    loop22 = _FreqLoop(P22, design.controller, 50)
    s = np.array([1.0, 1.0])
    assert loop22.radius(s) == pytest.approx(
        np.max(np.abs(np.linalg.eigvals(loop22.closed_loop(s)[0]))), rel=1e-12)
    assert loop22.radius(s) != pytest.approx(loop.radius(s), rel=1e-9)


def test_a_sigma_on_the_search_bound_is_reported(design):
    """With the box cut below the optimum found in [0, 4], sigma lands on the bound, and says so; with the full
    box it does not (the optimum found there is interior on this plant)."""
    P = sp.plant(0.4).select_measurements([0])
    K = design.controller
    free = optimal_sigma(P, K, 0.4)
    assert free.enabled and not any(free.on_upper_bound) and free.upper == 4.0
    cut = 0.8 * float(np.max(free.sigma))
    boxed = optimal_sigma(P, K, 0.4, ScalingOptions(upper=cut))
    worst = int(np.argmax(free.sigma))
    assert boxed.on_upper_bound[worst] and boxed.sigma[worst] == pytest.approx(cut)
    assert boxed.hinf_scaled >= free.hinf_scaled * (1 - 1e-6)
