"""B/D/x0 regressions (4.12)-(4.22), (4.33)-(4.36) exact for any Â: Jordan blocks, near-defective, nilpotent.

The reference is an explicit regressor matrix Φ̄ built from matrix powers (4.14)-(4.16) and solved with
numpy's least squares: independent of the filter cascades and of the normal equations."""
from __future__ import annotations

import control
import numpy as np
import pytest

from gt_ident.subspace import identify, identify_segments
from gt_ident.subspace.invariants import compare_systems, simulate
from gt_ident.subspace.regression import (ModalBasis, SchurBasis, regression_basis, regression_rank_test,
                                          regression_stats, schur_basis, solve_regression)
from gt_ident.subspace.regression_modal import modal_basis


def _explicit_phi(a: np.ndarray, c: np.ndarray, segs: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Φ̄^T (4.34) and Ȳ (4.35) with θ = [vec B (column-major), vec D (column-major), x_1, ..., x_K]."""
    n, n_y = a.shape[0], c.shape[0]
    n_u = segs[0][0].shape[1]
    k_seg = len(segs)
    rows, ys = [], []
    for g, (u, y) in enumerate(segs):
        pw = [np.linalg.matrix_power(a, k) for k in range(u.shape[0] + 1)]
        for t in range(u.shape[0]):
            for o in range(n_y):
                r = np.zeros(n * n_u + n_u * n_y + n * k_seg)
                for tau in range(t):                               # (4.14): u_tau^T ⊗ c_o A^{t-tau-1}
                    r[:n * n_u] += np.kron(u[tau], c[o] @ pw[t - tau - 1])
                r[n * n_u:n * n_u + n_u * n_y] = np.kron(u[t], np.eye(n_y)[o])   # (4.15)
                r[n * n_u + n_u * n_y + g * n:n * n_u + n_u * n_y + (g + 1) * n] = c[o] @ pw[t]   # (4.16)
                rows.append(r)
                ys.append(y[t, o])
    return np.array(rows), np.array(ys)


def _stack(segs):
    z = np.vstack([np.hstack(s) for s in segs])
    lens = np.array([s[0].shape[0] for s in segs])
    return z, np.concatenate(([0], np.cumsum(lens)[:-1])), lens


SYSTEMS = {
    "jordan2": np.array([[0.9, 1.0], [0.0, 0.9]]),
    "nilpotent3": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]),
    "near_defective": np.array([[0.9, 1.0], [0.0, 0.9 + 1e-7]]),
    "complex_jordan4": np.block([[np.array([[0.6, 0.5], [-0.5, 0.6]]), np.eye(2)],
                                 [np.zeros((2, 2)), np.array([[0.6, 0.5], [-0.5, 0.6]])]]),
    "distinct": np.array([[0.5, 0.2, 0.0], [-0.3, 0.7, 0.1], [0.0, 0.0, -0.4]]),
}


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_regression_matches_explicit_phi(name):
    a = SYSTEMS[name]
    n = a.shape[0]
    rng = np.random.default_rng(7)
    c = rng.standard_normal((2, n))
    segs = [(rng.standard_normal((m, 2)), rng.standard_normal((m, 2))) for m in (13, 30, 21)]
    phi, yv = _explicit_phi(a, c, segs)
    ref = np.linalg.lstsq(phi, yv, rcond=None)[0]
    z, st, ln = _stack(segs)
    bases = [schur_basis(a, c)]
    try:
        bases.append(modal_basis(a, c, max_cond=1e3))
    except ValueError:
        assert name in ("jordan2", "nilpotent3", "near_defective", "complex_jordan4")
    for basis in bases:
        sol = solve_regression(regression_stats(z, st, ln, 2, basis, chunk=16), basis)   # chunks cut segments
        theta = np.concatenate([sol.b.T.ravel(), sol.d.T.ravel(), sol.x0.ravel()])
        np.testing.assert_allclose(theta, ref, atol=1e-9 * max(1.0, np.abs(ref).max()), err_msg=type(basis).__name__)
        np.testing.assert_allclose(sol.rss.sum(), np.sum((yv - phi @ ref) ** 2), rtol=1e-8)
        rk = regression_rank_test(regression_stats(z, st, ln, 2, basis), rtol=1e-10)
        np.testing.assert_allclose(rk.sv, np.linalg.svd(phi / np.linalg.norm(phi, axis=0), compute_uv=False),
                                   rtol=1e-6, atol=1e-9)
        assert rk.need == phi.shape[1] and rk.rank == np.linalg.matrix_rank(phi) and rk.passes


def test_basis_choice_follows_eigenvector_conditioning():
    c = np.array([[1.0, 0.5]])
    assert isinstance(regression_basis(SYSTEMS["jordan2"], c), SchurBasis)
    assert isinstance(regression_basis(SYSTEMS["near_defective"], c), SchurBasis)
    assert isinstance(regression_basis(np.diag([0.9, 0.5]), c), ModalBasis)
    with pytest.raises(ValueError, match="NaN"):
        regression_basis(np.array([[np.nan, 0.0], [0.0, 0.5]]), c)


@pytest.mark.parametrize("sep", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_jordan_and_near_defective_identified_exactly(sep):
    """Noise-free Jordan block A = [[0.9, 1], [0, 0.9]] (sep = 0) and its near-defective neighbours:
    Markov parameters to 1e-9 (the issue: the eigenbasis regression gave 2 % here)."""
    a = np.array([[0.9, 1.0], [0.0, 0.9 + sep]])
    true = control.ss(a, [[0.3], [1.0]], [[1.0, 0.2]], [[0.5]], 1.0)
    rng = np.random.default_rng(11)
    u = rng.standard_normal((600, 1))
    y = simulate(true, u, np.array([1.0, -2.0]))
    res = identify(u, y, order=2, rows=4)
    cmp = compare_systems(res.sys, true, n_markov=80)
    assert cmp.markov_max_abs < 1e-9 * np.abs(control.impulse_response(true, T=np.arange(80)).outputs).max()
    np.testing.assert_allclose(simulate(res.sys, u, res.x0[0]), y, atol=1e-9 * np.abs(y).max())


def test_repeated_complex_pair_multi_segment_exact():
    a = SYSTEMS["complex_jordan4"]
    rng = np.random.default_rng(5)
    true = control.ss(a, rng.standard_normal((4, 2)), rng.standard_normal((2, 4)), rng.standard_normal((2, 2)), 1.0)
    segs = []
    for m in (150, 220, 180):
        u = rng.standard_normal((m, 2))
        segs.append((u, simulate(true, u, 3.0 * rng.standard_normal(4))))
    res = identify_segments(segs, order=4, rows=5)
    assert isinstance(regression_basis(res.sys.A, res.sys.C), SchurBasis)
    cmp = compare_systems(res.sys, true, n_markov=60)
    assert cmp.markov_rel < 1e-9
    for (u, y), x0 in zip(segs, res.x0):
        np.testing.assert_allclose(simulate(res.sys, u, x0), y, atol=1e-8 * np.abs(y).max())
