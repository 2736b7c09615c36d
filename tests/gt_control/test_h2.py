"""Discrete H2 synthesis (5.3.1): assumptions, optimality, cross-checks with SLICOT, the h2syn trap."""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg as sla
import slycot
from slycot.exceptions import SlycotArithmeticError

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_plants as sp  # noqa: E402

from gt_control.h2 import (H2Plant, H2AssumptionError, closed_loop_matrices,  # noqa: E402
                           h2_norm_gramian, h2syn_discrete, hinf_norm, is_schur, lft_lower)
from gt_control.weights import DesignWeights, augment  # noqa: E402


@pytest.fixture(scope="module")
def design_plant() -> H2Plant:
    return augment(sp.plant(0.6), DesignWeights())


@pytest.fixture(scope="module")
def design(design_plant):
    return h2syn_discrete(design_plant)


def scalar_plant(a=0.5, b1=(1.0, 0.0), b2=1.0, c1=(1.0, 0.0), c2=1.0, d12=(0.0, 1.0), d21=(0.0, 1.0),
                 d11=0.0, d22=0.0, dt=0.1) -> H2Plant:
    return H2Plant(A=np.array([[a]]), B1=np.array([b1]), B2=np.array([[b2]]),
                            C1=np.array(c1, float).reshape(2, 1), C2=np.array([[c2]]),
                            D11=np.full((2, 2), d11), D12=np.array(d12, float).reshape(2, 1),
                            D21=np.array([d21]), D22=np.array([[d22]]), dt=dt)


# ------------------------------------------------------------------ structure of the result

def test_controller_is_discrete_with_direct_term_and_stabilises(design, design_plant):
    K = design.controller
    assert K.dt == design_plant.dt == sp.TS
    assert (K.noutputs, K.ninputs) == (2, 1)            # SIMO: y1 -> [fuel, VIGV]
    assert K.nstates == design_plant.n
    assert np.max(np.abs(K.D)) > 1e-3                   # the discrete optimum has a direct term
    assert np.max(np.abs(design.closed_loop_poles)) < 1.0
    assert is_schur(design_plant.A + design_plant.B2 @ design.F)
    assert is_schur(design_plant.A + design.L @ design_plant.C2)


def test_riccati_solutions_satisfy_the_dares(design, design_plant):
    P, X, Y = design_plant, design.X, design.Y
    R = P.B2.T @ X @ P.B2 + P.D12.T @ P.D12
    S = P.A.T @ X @ P.B2 + P.C1.T @ P.D12
    resX = P.A.T @ X @ P.A - X - S @ np.linalg.solve(R, S.T) + P.C1.T @ P.C1
    V = P.C2 @ Y @ P.C2.T + P.D21 @ P.D21.T
    T = P.A @ Y @ P.C2.T + P.B1 @ P.D21.T
    resY = P.A @ Y @ P.A.T - Y - T @ np.linalg.solve(V, T.T) + P.B1 @ P.B1.T
    assert np.max(np.abs(resX)) < 1e-9 * max(1, np.max(np.abs(X)))
    assert np.max(np.abs(resY)) < 1e-9 * max(1, np.max(np.abs(Y)))


def test_h2_norm_equals_closed_loop_gramians(design, design_plant):
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(design_plant, design.controller.A, design.controller.B,
                                              design.controller.C, design.controller.D)
    ctrb = h2_norm_gramian(Acl, Bcl, Ccl, Dcl)
    Q = sla.solve_discrete_lyapunov(Acl.T, Ccl.T @ Ccl)           # observability Gramian
    obsv = np.sqrt(np.trace(Bcl.T @ Q @ Bcl + Dcl.T @ Dcl))
    # impulse response energy, truncated
    x, e = Bcl.copy(), float(np.sum(Dcl ** 2))
    for _ in range(40000):
        e += float(np.sum((Ccl @ x) ** 2))
        x = Acl @ x
    assert design.h2_norm == pytest.approx(ctrb, rel=1e-9)
    assert design.h2_norm == pytest.approx(obsv, rel=1e-9)
    assert design.h2_norm == pytest.approx(np.sqrt(e), rel=1e-6)
    assert 0.01 < design.h2_norm < 10.0


def test_random_stabilising_perturbations_are_never_better(design, design_plant):
    rng = np.random.default_rng(7)
    K = design.controller
    base = [np.asarray(M, float) for M in (K.A, K.B, K.C, K.D)]
    n_stable = 0
    for scale in (1e-4, 1e-3, 1e-2, 1e-1):
        for _ in range(40):
            pert = [M + scale * rng.standard_normal(M.shape) * max(1.0, np.max(np.abs(M))) for M in base]
            cl = closed_loop_matrices(design_plant, *pert)
            if not is_schur(cl[0]):
                continue
            n_stable += 1
            assert h2_norm_gramian(*cl) >= design.h2_norm * (1 - 1e-10)
    assert n_stable > 60


def test_strictly_proper_estimator_controller_is_worse(design, design_plant):
    """Dropping the direct term (D_K = 0, u = F x_hat) loses optimality in discrete time."""
    P, F, L = design_plant, design.F, design.L
    Ak = P.A + P.B2 @ F + L @ P.C2
    cl = closed_loop_matrices(P, Ak, -L, F, np.zeros((P.n_u, P.n_y)))
    assert is_schur(cl[0])
    assert h2_norm_gramian(*cl) > design.h2_norm * 1.001


def test_scalar_case_matches_lqg_by_hand():
    """Scalar plant: X, Y from the scalar DAREs, and the cost formula vs the Gramian."""
    P = scalar_plant(a=0.9, b1=(1.0, 0.0), d21=(0.0, 0.5), d12=(0.0, 0.3))
    d = h2syn_discrete(P)
    # control DARE, scalar: X = a^2 X - a^2 X^2 b^2/(b^2 X + r) + q
    a, b, q, r = 0.9, 1.0, 1.0, 0.09
    X = np.roots([b ** 2, (1 - a ** 2) * r - q * b ** 2, -q * r]).max()
    assert d.X[0, 0] == pytest.approx(X, rel=1e-10)
    cl = closed_loop_matrices(P, d.controller.A, d.controller.B, d.controller.C, d.controller.D)
    assert d.h2_norm == pytest.approx(h2_norm_gramian(*cl), rel=1e-10)


# ------------------------------------------------------------------ cross-check with SLICOT sb10dd

def test_sb10dd_with_large_gamma_converges_to_h2_optimum(design, design_plant):
    """The discrete central H-inf controller tends to the H2 optimum (with D_K) as gamma -> inf.

    The error in the controller's frequency response falls roughly like 1/gamma^2 until numerical
    conditioning of the gamma-dependent Riccati equations takes over (beyond gamma ~ 1e3 here)."""
    P = design_plant
    S = P.to_statespace()
    n, m, p = P.n, P.n_w + P.n_u, P.n_z + P.n_y
    K = design.controller
    zs = np.exp(1j * np.linspace(1e-3, np.pi, 60))
    Kf = np.array([K(z) for z in zs])
    errs, h2s = [], []
    for g in (10.0, 100.0, 1000.0):
        _, Ak, Bk, Ck, Dk = slycot.sb10dd(n, m, p, P.n_u, P.n_y, g, S.A, S.B, S.C, S.D)[:5]
        Kh = control.ss(Ak, Bk, Ck, Dk, P.dt)
        errs.append(np.max(np.abs(np.array([Kh(z) for z in zs]) - Kf)) / np.max(np.abs(Kf)))
        h2s.append(h2_norm_gramian(*closed_loop_matrices(P, Ak, Bk, Ck, Dk)))
        dks = np.max(np.abs(Dk - K.D)) / np.max(np.abs(K.D))
    assert dks < 1e-5                                   # direct terms agree at gamma = 1e3
    assert errs[0] > 30 * errs[1] and errs[1] > 5 * errs[2]   # ~1/gamma^2, then conditioning
    assert errs[2] < 1e-5
    assert all(h >= design.h2_norm * (1 - 1e-10) for h in h2s)
    assert h2s[2] == pytest.approx(design.h2_norm, rel=1e-9)


# ------------------------------------------------------------------ python-control h2syn trap

def test_python_control_h2syn_is_wrong_on_a_discrete_plant():
    """control.h2syn solves the *continuous* problem (sb10hd) and ignores dt."""
    P = scalar_plant(a=0.5)
    ours = h2syn_discrete(P)
    Kc = control.h2syn(P.to_statespace(), 1, 1)
    assert Kc.dt == 0                                   # continuous controller returned
    cl = closed_loop_matrices(P, Kc.A, Kc.B, Kc.C, Kc.D)
    rho = np.max(np.abs(np.linalg.eigvals(cl[0])))
    assert rho > 1.05                                   # it even destabilises the discrete plant
    assert np.max(np.abs(ours.closed_loop_poles)) < 0.9
    # on the turbine design plant it fails outright (continuous Riccati has no solution)
    with pytest.raises(SlycotArithmeticError):
        control.h2syn(augment(sp.plant(0.6), DesignWeights()).to_statespace(), 1, 2)


# ------------------------------------------------------------------ assumptions 7-11

@pytest.mark.parametrize("kwargs, match", [
    (dict(d11=0.1), "Assumption 7.*D11"),
    (dict(d22=0.1), "Assumption 7.*D22"),
    (dict(a=1.2, b2=0.0), "Assumption 8.*stabilizable"),
    (dict(a=1.2, c2=0.0, b1=(1.0, 0.0)), "Assumption 8.*detectable"),
    (dict(d12=(0.0, 0.0)), "Assumption 9.*D12"),
    (dict(d21=(0.0, 0.0)), "Assumption 9.*D21"),
    (dict(a=1.0, c1=(0.0, 0.0)), "Assumption 10.*column rank"),
    (dict(a=1.0, b1=(0.0, 0.0)), "Assumption 10.*row rank"),
    (dict(dt=0.0), "not discrete"),
    (dict(a=float("nan")), "NaN"),
])
def test_assumption_violations_raise_clear_errors(kwargs, match):
    with pytest.raises(H2AssumptionError, match=match):
        h2syn_discrete(scalar_plant(**kwargs))


def test_raw_identified_shape_violates_assumption_9_and_points_at_weights():
    raw = sp.plant(0.6).select_measurements([0])        # D12 = 0, D21 = 0
    with pytest.raises(H2AssumptionError, match="weights.py"):
        h2syn_discrete(raw)


def test_partition_mismatch_and_continuous_statespace_rejected():
    with pytest.raises(H2AssumptionError, match="partition"):
        H2Plant.from_matrices(np.eye(2), np.ones((2, 3)), np.ones((5, 2)), np.zeros((5, 3)),
                                       1, 2, 2, 2, 0.25)
    with pytest.raises(H2AssumptionError, match="not discrete"):
        H2Plant.from_statespace(control.ss(-np.eye(2), np.ones((2, 3)), np.ones((5, 2)),
                                                    np.zeros((5, 3))), 1, 2, 2, 3)


def test_lft_and_hinf_norm_against_frequency_sweep(design, design_plant):
    T = lft_lower(design_plant, design.controller)
    assert T.dt == design_plant.dt
    w = np.linspace(0, np.pi, 4001)
    peak = max(np.linalg.svd(T(np.exp(1j * x)), compute_uv=False)[0] for x in w)
    h = hinf_norm(T.A, T.B, T.C, T.D)
    assert peak <= h * (1 + 1e-8)
    assert h == pytest.approx(peak, rel=1e-3)
    assert hinf_norm(np.array([[1.01]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))) == np.inf
    # replace() keeps the dataclass frozen semantics: the plant is not modified by the design
    assert replace(design_plant).A is design_plant.A


def test_unchecked_degenerate_plant_gives_synthesis_error_not_a_crash():
    """With the checks skipped, a plant violating Assumption 10 has no stabilising DARE solution."""
    from gt_control.h2 import H2SynthesisError
    with pytest.raises(H2SynthesisError):
        h2syn_discrete(scalar_plant(a=1.0, c1=(0.0, 0.0)), check=False)
