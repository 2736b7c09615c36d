"""Identifiability rank tests of Theorem 1, (4.41)-(4.42), from data Gram matrices or R factors.

Theorem 1: for a window of L > n block rows, the system is identifiable from the (concatenated,
non-contiguous) data if  rank(Ū_L) = n_u L  (4.41)  and  rank(W̄_L) = n_u L + n  (4.42), W̄ = [Ū; Ȳ] (4.40).

The subspace algorithm in ``gt_ident.subspace.ssi`` uses past and future windows of ``rows`` block rows each, so the
window it actually needs is L = 2*rows; the tests are applied to that window.

Numerical rank: a singular value counts if it exceeds ``tol = rtol * sigma_max`` of the same matrix.
The default ``rtol = 1e-7`` sits above the accuracy of singular values obtained from a Gram matrix
(about sqrt(machine eps) relative) so that exact rank deficiencies are seen as such; for noisy archival
data pass a larger ``rtol`` (for instance 1e-3) to demand input excitation clearly above the noise.
With noise W̄ has full row rank, so (4.42) is tested as rank(W̄) >= n_u L + n (the n state directions are
excited); the exact equality is what noise-free data show.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_RTOL", "IdentifiabilityError", "RankTest", "numerical_rank", "rank_test",
           "singular_values_from_gram", "singular_values_from_r"]

DEFAULT_RTOL = 1e-7


class IdentifiabilityError(ValueError):
    """The data do not satisfy the rank conditions (4.41)/(4.42): no model is returned."""

    def __init__(self, message: str, test: "RankTest | None" = None) -> None:
        super().__init__(message)
        self.test = test


@dataclass(frozen=True)
class RankTest:
    """Outcome of the rank tests (4.41)-(4.42) for one data set (a segment or a concatenation).

    ``sv_u`` / ``sv_w``: singular values of Ū_L and W̄_L (descending); ``rank_u`` / ``rank_w``: numerical
    ranks at tolerance ``rtol * sigma_max``; ``need_u = n_u L``, ``need_w = n_u L + n`` (``n`` may be None
    when the order is not known yet, then only (4.41) is decided and ``passes_w`` is None).
    """

    window: int
    n_u: int
    n: int | None
    sv_u: np.ndarray
    sv_w: np.ndarray
    rank_u: int
    rank_w: int
    need_u: int
    need_w: int | None
    rtol: float
    passes_u: bool
    passes_w: bool | None

    @property
    def passes(self) -> bool:
        """True when (4.41) holds and (4.42) holds (or is undecided because n is unknown)."""
        return self.passes_u and (self.passes_w is None or self.passes_w)

    def reason(self) -> str:
        """One line saying which condition failed (or that both hold)."""
        parts = []
        if not self.passes_u:
            parts.append(f"rank(U_{self.window}) = {self.rank_u} < n_u*L = {self.need_u} (4.41): input not "
                         "persistently exciting over the window")
        if self.passes_w is False:
            parts.append(f"rank(W_{self.window}) = {self.rank_w} < n_u*L + n = {self.need_w} (4.42): state "
                         "directions not excited")
        return "; ".join(parts) if parts else (
            f"rank(U_{self.window}) = {self.rank_u} >= {self.need_u}, rank(W_{self.window}) = {self.rank_w}"
            + (f" >= {self.need_w}" if self.need_w is not None else ""))


def singular_values_from_gram(gram: np.ndarray) -> np.ndarray:
    """Singular values of H from its Gram H H^T (descending, clipped at 0)."""
    ev = np.linalg.eigvalsh(0.5 * (gram + gram.T))[::-1]
    return np.sqrt(np.clip(ev, 0.0, None))


def singular_values_from_r(r: np.ndarray) -> np.ndarray:
    """Singular values of H from an R factor with R^T R = H H^T."""
    return np.linalg.svd(r, compute_uv=False)


def numerical_rank(sv: np.ndarray, rtol: float = DEFAULT_RTOL) -> int:
    """Number of singular values above ``rtol * max(sv)`` (0 for an all-zero matrix)."""
    sv = np.asarray(sv, dtype=float)
    if sv.size == 0 or sv[0] <= 0.0 or not np.isfinite(sv[0]):
        return 0
    return int(np.sum(sv > rtol * sv.max()))


def rank_test(sv_u: np.ndarray, sv_w: np.ndarray, n_u: int, window: int, n: int | None,
              rtol: float = DEFAULT_RTOL) -> RankTest:
    """Decide (4.41) and (4.42) from the singular values of Ū_L and W̄_L (L = ``window``)."""
    if n is not None and window <= n:
        raise ValueError(f"Theorem 1 needs a window L > n; got L = {window}, n = {n}")
    ru, rw = numerical_rank(sv_u, rtol), numerical_rank(sv_w, rtol)
    need_u = n_u * window
    need_w = None if n is None else need_u + n
    pw = None if need_w is None else bool(rw >= need_w and ru >= need_u)
    return RankTest(window=window, n_u=n_u, n=n, sv_u=np.asarray(sv_u), sv_w=np.asarray(sv_w),
                    rank_u=ru, rank_w=rw, need_u=need_u, need_w=need_w, rtol=rtol,
                    passes_u=bool(ru >= need_u), passes_w=pw)
