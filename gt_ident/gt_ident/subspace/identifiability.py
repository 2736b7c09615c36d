"""Identifiability rank tests of Theorem 1, (4.41)-(4.42), from data Gram matrices or R factors.

Theorem 1: for a window of ℓ > n block rows, the system is identifiable from the (concatenated,
non-contiguous) data if  rank(Ū_ℓ) = n_u ℓ  (4.41)  and  rank(W̄_ℓ) = n_u ℓ + n  (4.42), W̄ = [Ū; Ȳ] (4.40).

Two different questions are answered and reported separately:

* ``theorem1_test``: the theorem **as stated**, on ℓ block rows (default the smallest ℓ > n), kind
  ``"theorem1"``.  (4.42) is tested as an *equality* with a noise-aware rank: since
  rank(W̄) = rank(Ū) + rank(Ȳ Π⊥_Ū), the number of state directions is the number of singular values of
  Ȳ Π⊥_Ū above the noise floor (below).  Fewer than n: a state direction is not excited; more than n:
  the data carry more dynamics than order n.
* ``window_test`` / ``subspace_rank_test`` (in ``gt_ident.subspace.ssi``): the condition of the algorithm
  that runs, kind ``"window"``: the subspace step there uses past and future windows of ``rows`` block rows
  each, so it needs (4.41) on L = 2*rows (rank(W̄_L) >= n_u L + n is reported there, as a necessary condition).
  This is stricter than Theorem 1: data can satisfy the theorem and still be too short in excitation
  for the algorithm's window.
* ``regression_rank_test`` (in ``gt_ident.subspace.regression``): the rank of the regressor Φ̄ (4.34) for
  B, D and the initial states, as the bottom panel of Fig. 4.4.

Noise floor of the state directions (kind ``"theorem1"``): each channel is scaled first (inputs to unit
RMS; outputs by ``noise_std`` when given, else to unit RMS).  For white noise of standard deviation σ the
singular values of the p x j noise part (p = n_y ℓ rows, j columns) lie below σ(√j + √p)
(Marchenko-Pastur edge).  With ``noise_std`` given σ = 1; otherwise σ√j is estimated by the median of the
n_y ℓ - n trailing singular values of Ȳ Π⊥_Ū (always at least n_y of them since ℓ > n).  A state direction
counts when its singular value exceeds ``margin`` (default 1.5) times that edge and ``rtol`` times the
largest singular value of W̄.  Assumption: output noise white and of comparable size in the scaled
channels; give ``noise_std`` when that does not hold.

Numerical rank: a singular value counts if it exceeds ``tol = rtol * sigma_max`` of the same matrix.
The default ``rtol = 1e-7`` sits above the accuracy of singular values obtained from a Gram matrix
(about sqrt(machine eps) relative) so that exact rank deficiencies are seen as such; for noisy archival
data pass a larger ``rtol`` (for instance 1e-3) to demand input excitation clearly above the noise.
For the window test, with noise W̄ has full row rank, so it checks rank(W̄) >= n_u L + n only as a
necessary condition; the noise-aware equality is the Theorem 1 test.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gt_ident.subspace.bounds import check_int
from gt_ident.subspace.errors import IdentifiabilityError
from gt_ident.subspace.hankel import hankel_r, stacked_order
from gt_ident.subspace.stacking import stack_segments

__all__ = ["DEFAULT_MARGIN", "DEFAULT_RTOL", "IdentifiabilityError", "RankTest", "numerical_rank", "rank_test",
           "singular_values_from_gram", "singular_values_from_r", "state_rank_test", "theorem1_test"]

DEFAULT_RTOL = 1e-7
DEFAULT_MARGIN = 1.5


@dataclass(frozen=True)
class RankTest:
    """Outcome of the rank tests (4.41)-(4.42) for one data set (a segment or a concatenation).

    ``sv_u`` / ``sv_w``: singular values of Ū_L and W̄_L (descending); ``rank_u`` / ``rank_w``: numerical
    ranks at tolerance ``rtol * sigma_max``; ``need_u = n_u L``, ``need_w = n_u L + n`` (``n`` may be None
    when the order is not known yet, then only (4.41) is decided and ``passes_w`` is None).
    ``kind``: ``"theorem1"`` (ℓ block rows, (4.42) as a noise-aware equality; then ``sv_state`` are the
    singular values of Ȳ Π⊥_Ū, ``rank_state`` how many exceed ``noise_floor`` and ``rank_w`` =
    ``rank_u + rank_state``) or ``"window"`` (the algorithm's 2ℓ window, (4.42) as ">=").
    ``columns``: number of data columns j.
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
    kind: str = "window"
    sv_state: np.ndarray | None = None
    rank_state: int | None = None
    noise_floor: float = 0.0
    columns: int = 0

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
        if self.kind == "theorem1" and self.passes_u and self.passes_w is False:
            assert self.need_w is not None and self.rank_state is not None
            how = ("state directions not excited" if self.rank_state < (self.n or 0) else
                   f"the data carry {self.rank_state} state directions above the noise, more than n = {self.n}")
            parts.append(f"rank(W_{self.window}) = {self.rank_w} != n_u*l + n = {self.need_w} (4.42): {how}")
        elif self.passes_w is False:
            parts.append(f"rank(W_{self.window}) = {self.rank_w} < n_u*L + n = {self.need_w} (4.42): state "
                         "directions not excited")
        if parts:
            return "; ".join(parts)
        rel = "=" if self.kind == "theorem1" else ">="
        return (f"rank(U_{self.window}) = {self.rank_u} {rel} {self.need_u}, rank(W_{self.window}) = {self.rank_w}"
                + (f" {rel} {self.need_w}" if self.need_w is not None else ""))

    def as_dict(self) -> dict:
        """JSON-friendly summary (ranks, needs, verdicts, reason)."""
        return {"kind": self.kind, "window": self.window, "n": self.n, "rank_u": self.rank_u,
                "need_u": self.need_u, "rank_w": self.rank_w, "need_w": self.need_w,
                "rank_state": self.rank_state, "noise_floor": self.noise_floor, "columns": self.columns,
                "rtol": self.rtol, "passes_u": self.passes_u, "passes_w": self.passes_w,
                "passes": self.passes, "reason": self.reason()}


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


def state_rank_test(sv_u: np.ndarray, sv_w: np.ndarray, sv_state: np.ndarray, n_u: int, n_y: int, ell: int,
                    n: int, columns: int, noise_known: bool = False, rtol: float = DEFAULT_RTOL,
                    margin: float = DEFAULT_MARGIN) -> RankTest:
    """Theorem 1 as stated from singular values: (4.41) on Ū_ℓ and (4.42) as a noise-aware equality.

    ``sv_state``: singular values of Ȳ_ℓ Π⊥_Ū (scaled channels, see the module docstring); ``noise_known``:
    the outputs were scaled by their noise standard deviation (σ = 1), else σ√j is estimated from the
    trailing n_y ℓ - n values.
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"order n must be a positive integer, got {n!r}")
    if ell <= n:
        raise ValueError(f"Theorem 1 needs l > n block rows; got l = {ell}, n = {n}")
    sv_state = np.asarray(sv_state, dtype=float)
    p = n_y * ell
    ru = numerical_rank(sv_u, rtol)
    edge_unit = np.sqrt(columns) + np.sqrt(p)
    if noise_known:
        sigma = 1.0
    else:
        trailing = sv_state[n:]
        sigma = float(np.median(trailing)) / np.sqrt(columns) if trailing.size and columns > 0 else 0.0
    top = float(sv_w[0]) if np.size(sv_w) and np.isfinite(sv_w[0]) else 0.0
    floor = max(margin * sigma * edge_unit, rtol * top)
    rs = int(np.sum(sv_state > floor)) if top > 0 else 0
    need_u = n_u * ell
    passes_u = bool(ru >= need_u)
    return RankTest(window=ell, n_u=n_u, n=int(n), sv_u=np.asarray(sv_u), sv_w=np.asarray(sv_w), rank_u=ru,
                    rank_w=ru + rs, need_u=need_u, need_w=need_u + int(n), rtol=rtol, passes_u=passes_u,
                    passes_w=bool(passes_u and rs == n), kind="theorem1", sv_state=sv_state, rank_state=rs,
                    noise_floor=floor, columns=int(columns))


def _scaled_r(z: np.ndarray, starts: np.ndarray, lengths: np.ndarray, n_u: int, rows: int,
              noise_std: np.ndarray | None) -> np.ndarray:
    """Exact R factor (R^T R = W W^T, rows [U; Y]) of the channel-scaled concatenated Hankel data."""
    n_y = z.shape[1] - n_u
    rms = np.sqrt(np.mean(z ** 2, axis=0))
    scale = np.where(rms > 0, rms, 1.0)
    if noise_std is not None:
        scale[n_u:] = noise_std
    return hankel_r(z / scale, rows, starts, lengths, order=stacked_order(rows, [n_u, n_y]))


def _noise_vector(noise_std: object, n_y: int) -> np.ndarray | None:
    if noise_std is None:
        return None
    v = np.broadcast_to(np.asarray(noise_std, dtype=float), (n_y,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"noise_std must be positive and finite per output, got {noise_std!r}")
    return v


def theorem1_test(segments: Sequence[object], n: int, ell: int | None = None, noise_std: object = None,
                  rtol: float = DEFAULT_RTOL, margin: float = DEFAULT_MARGIN) -> RankTest:
    """Theorem 1 as stated, (4.41)-(4.42), on ℓ block rows of the concatenated segments (4.38)-(4.40).

    ``segments``: (u, y) pairs or ``Segment`` objects (finite); ``n``: the minimal order; ``ell``: block
    rows (default n + 1, the smallest the theorem allows; must exceed n); ``noise_std``: output noise
    standard deviation (scalar or per output) if known.  Returns a ``RankTest`` of kind "theorem1".
    """
    n = check_int("n", n, 1)
    ell = n + 1 if ell is None else check_int("ell", ell, 1)
    if ell <= n:
        raise ValueError(f"Theorem 1 needs l > n block rows; got l = {ell}, n = {n}")
    z, starts, lengths, n_u, _ = stack_segments(segments)
    n_y = z.shape[1] - n_u
    short = np.flatnonzero(lengths < ell)
    if short.size:
        raise ValueError(f"segment {int(short[0])} has {int(lengths[short[0]])} samples, fewer than l = {ell}")
    nv = _noise_vector(noise_std, n_y)
    r = _scaled_r(z, starts, lengths, n_u, ell, nv)
    a = n_u * ell
    return state_rank_test(singular_values_from_r(r[:a, :a]), singular_values_from_r(r),
                           singular_values_from_r(r[a:, a:]), n_u, n_y, ell, n,
                           int(np.sum(lengths - ell + 1)), noise_known=nv is not None, rtol=rtol, margin=margin)
