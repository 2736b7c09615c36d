"""High-order least-squares initial estimate and rank-one decomposition (dissertation 3.5.2-3.5.3).

theta = [a_1..a_na, b_0 mu^T, ..., b_nb mu^T]            (3.13)
phi(t) = [-y(t-1)..-y(t-na), rho(w(t-td))^T .. rho(w(t-td-nb))^T]   (3.14)-(3.16)

With measured y and w = f0(u) the regression is linear; it is solved in least squares with the
raised orders n_a* + n_e, n_b* + n_e, with delta(w_bar) = 0 imposed on every lag's row of Gamma
(see least_squares_theta: without it the rank-one split is poor; on gt_sim data V^N(theta_0)
drops from ~7e-2 to ~3e-5 with it). The non-minimal theta_b mu is split by the optimal rank-one
approximation of Gamma (3.22), the offset correction (3.24) enforces delta(w_bar) = 0 exactly and
b is re-estimated from Gamma row by row (3.25).
"""
from __future__ import annotations

import numpy as np

from gt_ident.hammerstein.model import IdentificationError
from gt_ident.hammerstein.rbf import RBFBasis


def _lagged(x: np.ndarray, lag: int) -> np.ndarray:
    if lag == 0:
        return x
    pad = np.zeros((lag,) + x.shape[1:])
    return np.concatenate([pad, x[: x.shape[0] - lag]], axis=0)


def regressor(y: np.ndarray, R: np.ndarray, n_a: int, n_b: int, td: int) -> np.ndarray:
    """phi^T(t) rows (3.14)-(3.16) built from measured y and rho(w)."""
    cols = [-_lagged(y, i)[:, None] for i in range(1, n_a + 1)]
    cols += [_lagged(R, td + j) for j in range(n_b + 1)]
    return np.hstack(cols)


def excitation_rank_ok(x: np.ndarray, n_lags: int, rtol: float = 1e-6) -> bool:
    """Persistence of excitation of order n_lags: the n_lags x n_lags sample covariance of the
    lagged (mean-removed) excitation must be well conditioned."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    if np.max(np.abs(x)) == 0.0:
        return False
    H = np.column_stack([_lagged(x, k) for k in range(n_lags)])[n_lags:]
    s = np.linalg.svd(H, compute_uv=False)
    return bool(s[-1] > rtol * s[0])


def least_squares_theta(
    y: np.ndarray,
    R: np.ndarray,
    n_a: int,
    n_b: int,
    td: int,
    Z: np.ndarray | None = None,
    intercept: bool = True,
    cond_max: float = 1e10,
) -> np.ndarray:
    """Least-squares theta_0 of (3.12), returned as [a, Gamma rows] (3.13).

    With ``Z`` (an M x (M-1) basis of the null space of rho(w_bar)^T) every row of Gamma is
    constrained to Gamma_i rho(w_bar) = 0, i.e. delta(w_bar) = 0 (section 3.5.2) is imposed in the
    regression itself. Without it the constant component of each lag's nonlinearity is free, and
    since sum_j rho_j(w) is nearly constant on the grid those components are collinear across the
    lags (only their sum is identifiable): Gamma is then far from rank one and the rank-one split
    (3.22) loses most of the fit. ``intercept`` adds a constant regressor (discarded).
    Raises IdentificationError if the regressor is rank deficient (not persistently exciting).
    """
    Rz = R if Z is None else R @ Z
    Phi = regressor(y, Rz, n_a, n_b, td)
    if intercept:
        Phi = np.hstack([Phi, np.ones((Phi.shape[0], 1))])
    n0 = n_a + td + n_b
    Phi, Y = Phi[n0:], y[n0:]
    scale = np.linalg.norm(Phi, axis=0)
    if np.any(scale == 0.0):
        raise IdentificationError("regressor has an all-zero column: data do not excite the model")
    Q = Phi / scale
    sol, _, _, s = np.linalg.lstsq(Q, Y, rcond=None)
    if s[-1] <= s[0] / cond_max:
        raise IdentificationError(
            f"regressor rank deficient (condition {s[0] / max(s[-1], 1e-300):.3g}): data not persistently exciting"
        )
    sol = sol / scale
    a = sol[:n_a]
    Xi = sol[n_a : n_a + (n_b + 1) * Rz.shape[1]].reshape(n_b + 1, Rz.shape[1])
    Gamma = Xi if Z is None else Xi @ Z.T
    return np.concatenate([a, Gamma.ravel()])


def decompose(theta: np.ndarray, n_a: int, n_b: int, basis: RBFBasis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split theta into (a, b, mu) with delta(w_bar) = 0, (3.22)-(3.25).

    mu_0 = s_1 v_1 and b_hat = u_1 from the optimal rank-one approximation s_1 u_1 v_1^T of Gamma
    (3.22): the split is normalised to ||b_hat|| = 1 (not the text's b_0 = 1, since the first row
    of Gamma is noise dominated when b_0 is small), signed so that the largest |b_hat_i| is positive.
    Then (3.24) shifts mu_0 so that delta(w_bar) = 0 and (3.25) gives b_i = mu^T Gamma_i / mu^T mu.
    """
    M = basis.M
    a = np.asarray(theta[:n_a], dtype=float)
    Gamma = np.asarray(theta[n_a:], dtype=float).reshape(n_b + 1, M)  # blockvec
    U, S, Vt = np.linalg.svd(Gamma, full_matrices=False)
    mu0 = S[0] * Vt[0]  # ||U[:, 0]|| = 1: the gain sits in mu0, ||b_hat|| = 1
    if float(U[np.argmax(np.abs(U[:, 0])), 0]) < 0:
        mu0 = -mu0
    mu = basis.offset_correction(mu0)
    nrm = float(mu @ mu)
    if not np.isfinite(nrm) or nrm == 0.0:
        raise IdentificationError("degenerate nonlinearity estimate (mu = 0)")
    b = Gamma @ mu / nrm
    return a, b, mu
