"""Parameter covariance of the final closed-loop Hammerstein fit and its propagation to curves.

Beyond the dissertation (which gives no uncertainty for delta or Delta Psi): at the final estimate
the closed-loop prediction gradients Psi(theta) of Lemma 1 / Lemma 2 ((3.26)-(3.34)), stacked for
all parameters, give the usual prediction-error covariance

    Cov(p) ~ sigma_hat^2 (Psi^T Psi)^+,   sigma_hat^2 = ||E||^2 / (N - n_p)

(Ljung, System Identification, 9.3). ``p`` are the free parameters of the final model: the
coordinates z of mu = mu_hat + Z z in the null space of rho(w_bar)^T (delta(w_bar) = 0 stays exact),
a, b, and the estimated start values of y_hat (nuisance). The gain split between mu and b is not
identifiable, so Psi^T Psi is singular in exactly that direction; the pseudo-inverse gives the right
covariance of every quantity that does not depend on the split (delta in a fixed gain convention,
Delta Psi, poles, ...). Only the (z, a, b) block is kept.

A curve c(p) (e.g. Psi(v)) is propagated to first order by central differences along the columns
of a square root L (L L^T = Cov): F[:, k] = (c(p + eps L_k) - c(p - eps L_k)) / (2 eps), so that
Cov(c) ~ F F^T. F is what a baseline file stores (a few columns, not an R x R matrix).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.signal import fftconvolve

from gt_ident.hammerstein.model import HammersteinModel, IdentificationError


@dataclass(frozen=True)
class ParameterCovariance:
    """Covariance ``cov`` of p = [z, a, b] of ``HammersteinFit.model`` (z: mu = mu_hat + Z z),
    residual variance ``sigma2`` with ``dof`` degrees of freedom, ``rank`` of Psi^T Psi, and
    ``w_bar_std``, the standard deviation of the operating point w_bar = f0(mean u) (the anchor
    delta(w_bar) = 0 moves with the sample mean of u: a constant shift of delta, see
    :func:`operating_point_std`), and ``w_bar_dof``, the equivalent degrees of freedom of that estimate
    (:func:`equivalent_dof`; inf: known exactly). w_bar_std is itself a long-run variance estimate (Parzen, lags
    N / 4, nu ~ 7), so a record whose estimate came out low is over-trusted near w_bar unless its sampling
    distribution is accounted for (valve_health.simultaneous_z)."""

    cov: np.ndarray
    Z: np.ndarray
    sigma2: float
    dof: int
    rank: int
    w_bar_std: float = 0.0
    w_bar_dof: float = float("inf")

    def sqrt(self) -> np.ndarray:
        """L with L L^T = cov (eigen-decomposition; columns with zero variance dropped)."""
        w, V = np.linalg.eigh(0.5 * (self.cov + self.cov.T))
        keep = w > max(float(w.max()), 0.0) * 1e-12
        return V[:, keep] * np.sqrt(w[keep])


def parzen(L: int) -> np.ndarray:
    """Parzen lag window w(k), k = 0..L (its spectral window is non-negative)."""
    x = np.arange(L + 1) / (L + 1.0)
    return np.where(x <= 0.5, 1 - 6 * x**2 + 6 * x**3, 2 * (1 - x) ** 3)


def residual_acov(E: np.ndarray, lags: int) -> np.ndarray:
    """Parzen-windowed sample autocovariance r(k) w(k) of E, k = 0..lags."""
    n = E.size
    f = np.fft.rfft(E - E.mean(), 2 * n)
    r = np.fft.irfft(f * np.conj(f))[: lags + 1] / n
    return r * parzen(lags)


def parameter_covariance(S: np.ndarray, E: np.ndarray, n_keep: int, Z: np.ndarray,
                         lags: int = 0) -> ParameterCovariance:
    """Covariance of the prediction-error estimate from the stacked gradients S (N x n_p, columns
    [z, a, b, nuisance]) and residuals E; the leading ``n_keep`` x ``n_keep`` block is returned.

    ``lags = 0``: sigma_hat^2 (S^T S)^+ (white residuals). ``lags = L > 0``: the residuals of an
    output-error fit are coloured (process noise passes the loop), and the right covariance is the
    sandwich (S^T S)^+ S^T Lambda S (S^T S)^+ with Lambda the residual covariance (Ljung 9.3, eq.
    (9.42) form), here Toeplitz in the Parzen-windowed sample autocovariance up to lag L; it equals
    the first form for white residuals. sigma2 is reported with the dof correction either way."""
    n, n_p = S.shape
    if n <= n_p or not (np.all(np.isfinite(S)) and np.all(np.isfinite(E))):
        raise IdentificationError("covariance needs finite gradients and more samples than parameters")
    d = np.linalg.norm(S, axis=0)
    d[d == 0.0] = 1.0
    Ss = S / d
    G = Ss.T @ Ss
    Gp = np.linalg.pinv(G, rcond=1e-10, hermitian=True)
    rank = int(np.linalg.matrix_rank(G, tol=1e-10 * float(np.linalg.norm(G, 2)), hermitian=True))
    dof = n - rank
    sigma2 = float(E @ E) / dof
    if lags > 0:
        r = residual_acov(E, min(int(lags), n // 4)) * (n / dof)
        kern = np.concatenate([r[:0:-1], r])
        LS = fftconvolve(Ss, kern[:, None], mode="same", axes=0)
        Om = Ss.T @ LS
        C = Gp @ (0.5 * (Om + Om.T)) @ Gp
    else:
        C = sigma2 * Gp
    C = C / np.outer(d, d)
    return ParameterCovariance(cov=C[:n_keep, :n_keep], Z=Z, sigma2=sigma2, dof=dof, rank=rank)


def long_run_std_of_mean(x: np.ndarray, lags: int) -> float:
    """Standard deviation of mean(x) for a stationary, coloured x: sqrt(sum_k w(k) r(k) / N)
    over |k| <= lags (Parzen window), the long-run variance over N."""
    x = np.asarray(x, dtype=float)
    L = max(0, min(int(lags), x.size // 4))
    r = residual_acov(x, L) if L > 0 else np.array([float(np.var(x))])
    return float(np.sqrt(max(r[0] + 2.0 * float(np.sum(r[1:])), 0.0) / x.size))


def equivalent_dof(n: int, lags: int) -> float:
    """Equivalent degrees of freedom of a Parzen lag-window estimate of a spectrum at zero frequency (the
    long-run variance of :func:`long_run_std_of_mean`) from n samples: the estimate is ~ S chi2_nu / nu with
    nu = 2 S^2 / var, and at frequency zero var = 2 S^2 sum_{|k| <= L} w(k)^2 / n (twice the variance at
    other frequencies; Priestley, Spectral Analysis and Time Series, the window estimates' chi-square
    approximation), so nu = n / sum_{|k| <= L} w(k)^2 (L = ``lags``, clipped to n / 4 as the estimate is).
    About 7.4 at L = n / 4 whatever n (over 200 gt_sim records the w_bar_std it gives spreads by 0.25 of its
    mean: nu ~ 7.7); n - 1 for L = 0 (the sample variance of white data)."""
    n = int(n)
    L = max(0, min(int(lags), n // 4))
    if L == 0:
        return float(max(n - 1, 1))
    w = parzen(L)
    return float(n / (w[0] ** 2 + 2.0 * float(np.sum(w[1:] ** 2))))


def operating_point_std(u: np.ndarray, df0: Callable[[np.ndarray], np.ndarray], lags: int) -> float:
    """std of w_bar = f0(mean u): |f0'(mean u)| times the long-run std of mean(u). Under integral
    control the spectrum of u dips at zero frequency, so short lag windows overestimate it
    (about 3x at 200 lags on gt_sim's chapter-3 data); the fit uses lags = N / 4 (within ~20 % of
    the spread of mean(u) over 30 independent records)."""
    slope = float(np.abs(np.asarray(df0(np.array([float(np.mean(u))])), dtype=float))[0])
    return slope * long_run_std_of_mean(u, lags)


def perturbed(model: HammersteinModel, Z: np.ndarray, dp: np.ndarray) -> HammersteinModel:
    """``model`` with p = [z, a, b] moved by dp."""
    nz, na = Z.shape[1], model.n_a
    return model.with_params(mu=model.mu + Z @ dp[:nz], a=model.a + dp[nz:nz + na], b=model.b + dp[nz + na:])


def curve_factor(curve: Callable[[HammersteinModel], np.ndarray], model: HammersteinModel,
                 cov: ParameterCovariance, eps: float = 1e-3) -> np.ndarray:
    """F (len(curve) x rank) with Cov(curve(model)) ~ F F^T (first order, central differences
    of step eps standard deviations along each column of the covariance square root)."""
    L = cov.sqrt()
    cols = []
    for k in range(L.shape[1]):
        up = curve(perturbed(model, cov.Z, eps * L[:, k]))
        dn = curve(perturbed(model, cov.Z, -eps * L[:, k]))
        cols.append((up - dn) / (2.0 * eps))
    base = np.asarray(curve(model), dtype=float)
    return np.column_stack(cols) if cols else np.zeros((base.size, 0))
