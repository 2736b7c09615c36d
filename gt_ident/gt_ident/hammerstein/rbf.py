"""Gaussian radial-basis parametrisation of the static nonlinearity delta(.) (dissertation 3.4.1).

delta_w(t) = rho(w(t))^T mu                                   (3.2), (3.8)
rho_j(w)   = exp(-(w - m_j)^2 / sigma^2)   on a uniform grid m (3.5), (3.6)
d rho / dw = -2/sigma^2 (w - m_j) rho_j(w)                     (3.31)
Omega      = [rho_j(m_i)]  (Gram matrix on the grid nodes)      (3.23)
mu <- mu - Omega^{-1} 1 delta(w_bar)   (offset correction)      (3.24)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gt_ident.hammerstein.errors import GridError


@dataclass(frozen=True)
class RBFBasis:
    """Uniform grid of Gaussian RBFs with a node exactly at the operating point ``w_bar``.

    ``centers`` are m_1 < ... < m_M (3.5); ``sigma`` is the common spread; ``i_bar`` indexes the
    node that equals ``w_bar`` (the constrained point delta(w_bar) = 0, section 3.5.2).
    """

    centers: np.ndarray
    sigma: float
    i_bar: int

    def __post_init__(self) -> None:
        c = np.asarray(self.centers, dtype=float)
        if c.ndim != 1 or c.size < 3 or not np.all(np.isfinite(c)) or np.any(np.diff(c) <= 0):
            raise GridError("centers must be a strictly increasing finite vector of >= 3 nodes")
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise GridError("sigma must be positive and finite")
        if not 0 <= self.i_bar < c.size:
            raise GridError("i_bar out of range")
        object.__setattr__(self, "centers", c)

    @property
    def M(self) -> int:
        return int(self.centers.size)

    @property
    def w_bar(self) -> float:
        return float(self.centers[self.i_bar])

    @property
    def spacing(self) -> float:
        return float(self.centers[1] - self.centers[0])

    @property
    def lo(self) -> float:
        return float(self.centers[0])

    @property
    def hi(self) -> float:
        return float(self.centers[-1])

    def rho(self, w: np.ndarray) -> np.ndarray:
        """Basis matrix rho(w) of shape (len(w), M), (3.6)."""
        w = np.asarray(w, dtype=float).reshape(-1, 1)
        return np.exp(-((w - self.centers) ** 2) / self.sigma**2)

    def drho(self, w: np.ndarray) -> np.ndarray:
        """Derivative d rho / dw of shape (len(w), M), (3.31)."""
        w = np.asarray(w, dtype=float).reshape(-1, 1)
        d = w - self.centers
        return (-2.0 / self.sigma**2) * d * np.exp(-(d**2) / self.sigma**2)

    def rho_drho(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rho(w), d rho / dw) with one evaluation of the exponentials."""
        w = np.asarray(w, dtype=float).reshape(-1, 1)
        d = w - self.centers
        E = np.exp(-(d**2) / self.sigma**2)
        return E, (-2.0 / self.sigma**2) * d * E

    def rho_drho_fast(self, w: np.ndarray, clip: float = 6.0) -> tuple[np.ndarray, np.ndarray]:
        """(rho, d rho/dw) with two exponentials per sample instead of M (uniform grid):
        rho_j = rho_0 Q^j exp(-j^2 s^2), Q = exp(2 s x), x = (w - m_1)/sigma, s = spacing/sigma.
        x is clipped to [-clip, (M-1)s + clip], where every basis value is below exp(-clip^2) of
        its peak (those tiny values are then not exact); inside, it equals :meth:`rho_drho` to
        rounding."""
        w = np.asarray(w, dtype=float).ravel()
        sg = self.sigma
        s = self.spacing / sg
        x = np.clip((w - self.centers[0]) / sg, -clip, (self.M - 1) * s + clip)
        E = np.empty((w.size, self.M))
        E[:, 0] = np.exp(-x * x)
        Q = np.exp(2.0 * s * x)
        for j in range(1, self.M):
            np.multiply(E[:, j - 1], Q, out=E[:, j])
            E[:, j] *= np.exp(-(2 * j - 1) * s * s)
        d = w[:, None] - self.centers
        return E, (-2.0 / sg**2) * d * E

    def delta(self, w: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """delta(w) = rho(w)^T mu, (3.8)."""
        return self.rho(w) @ np.asarray(mu, dtype=float)

    def omega(self) -> np.ndarray:
        """Gram matrix Omega on the grid nodes (3.23)."""
        return self.rho(self.centers)

    def offset_correction(self, mu: np.ndarray) -> np.ndarray:
        """Apply (3.24): shift delta by a (near-)constant so that delta(w_bar) = 0 exactly.

        Omega^{-1} 1 is the weight vector whose expansion equals 1 on every grid node, so the
        correction removes the value at w_bar from all nodes; at the node w_bar it is exact.
        """
        mu = np.asarray(mu, dtype=float)
        ones_w = np.linalg.solve(self.omega(), np.ones(self.M))
        d_bar = float(self.rho(np.array([self.w_bar]))[0] @ mu)
        return mu - ones_w * d_bar

    def covers(self, w: np.ndarray) -> bool:
        w = np.asarray(w, dtype=float)
        return bool(np.all(w >= self.lo) and np.all(w <= self.hi))


def make_grid(
    w_min: float, w_max: float, w_bar: float, M: int = 9, sigma_rel: float = 1.0, margin: float = 0.02
) -> RBFBasis:
    """Uniform grid m_1..m_M covering [w_min, w_max] with node index (M-1)//2 at w_bar (3.5), 3.5.2.

    The spacing is the smallest that covers the data on both sides of w_bar (plus a relative
    ``margin``); sigma = sigma_rel * spacing.
    """
    if M < 3:
        raise GridError("need M >= 3 basis functions")
    if not (np.isfinite(w_min) and np.isfinite(w_max) and np.isfinite(w_bar)):
        raise GridError("grid limits must be finite")
    if not (w_min < w_bar < w_max):
        raise GridError(f"w_bar={w_bar} must lie strictly inside the data range [{w_min}, {w_max}]")
    i_bar = (M - 1) // 2
    h = max((w_bar - w_min) / i_bar, (w_max - w_bar) / (M - 1 - i_bar)) * (1.0 + margin)
    centers = w_bar + h * (np.arange(M) - i_bar)
    return RBFBasis(centers=centers, sigma=float(sigma_rel * h), i_bar=i_bar)
