"""Subspace state-space identification, single segment (4.3)-(4.22) and the shared core of the
multi-segment algorithm (4.25)-(4.36).

Algorithm (one code path for one or many segments):

1. Data: z_t = [u_t; y_t].  Past / future block-Hankel matrices with ``rows`` = ℓ block rows each
   (window L = 2ℓ), ordered H = [U_f; U_p; Y_p; Y_f] (W_p = [U_p; Y_p] are the instruments of IV-4SID).
   For several segments the Hankel matrices are concatenated column-wise (4.26)-(4.27): no column spans a
   gap.  Map step: the Gram H H^T of each batch of segments (``hankel.hankel_gram``, O(N m² L)); reduce: sum.
2. LQ factor of H without a j×j projector (4.6): H = L Q from the Cholesky factor of the Gram (channels scaled
   to unit RMS first); when the Gram is too ill-conditioned for that (noise-free or nearly collinear data),
   from an exact chunked QR of H^T instead.  With L = [[L11,0,0],[L21,L22,0],[L31,L32,L33]]:
   Y_f Π⊥_{U_f} P^T = L32 L22^T,  P Π⊥ P^T = L22 L22^T,  Y_f Π⊥ Y_f^T = L32 L32^T + L33 L33^T,  P P^T = L21 L21^T + L22 L22^T.
3. Weighted SVD (4.8) W1 (Y_f Π⊥ P^T) W2 (the weightings of Viberg's unifying framework):
   ``moesp``  W1 = I,                     W2 = (P Π⊥ P^T)^{-1/2}   ->  SVD(L32)
   ``n4sid``  W1 = I,                     oblique projection     ->  SVD(L32 L22^† [L21 L22])
   ``cva``    W1 = (Y_f Π⊥ Y_f^T)^{-1/2},   W2 = (P Π⊥ P^T)^{-1/2}
   ``ivm``    W1 = (Y_f Π⊥ Y_f^T)^{-1/2},   W2 = (P P^T)^{-1/2}
   Γ̂ = W1^{-1} U_1 Σ_1^{1/2} (4.9);  Ĉ = Γ̂(1:n_y, :) (4.10);  Â = (Γ̂^(1))^† Γ̂^(2) (4.11).
4. B, D and one initial state per segment by least squares (4.12)-(4.22), (4.33)-(4.36): ``ssi_regression``.

Order: ``order=None`` picks n at the largest ratio σ_k/σ_{k+1} of the weighted singular values (values
below 1e-12 σ_1 count as zero, so exact data give their true order), 1 <= n <= min((ℓ-1) n_y, 2ℓ-1);
an integer overrides it.

Identifiability: before any model is formed the rank tests of Theorem 1 ((4.41)-(4.42), window L = 2ℓ,
``identifiability``) are run on the concatenated data; failure raises ``IdentifiabilityError``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import control
import numpy as np

from gt_ident.subspace.hankel import (as_signal, hankel_gram, hankel_r, merge_r, min_samples, segment_layout,
                             stacked_order)
from gt_ident.subspace.identifiability import (DEFAULT_RTOL, IdentifiabilityError, RankTest, rank_test,
                                      singular_values_from_gram, singular_values_from_r)
from gt_ident.subspace.regression import regression_basis, regression_stats, solve_regression

__all__ = ["METHODS", "SSIResult", "SubspaceStats", "choose_order", "data_order", "identify",
           "identify_stacked", "merge_subspace_stats", "subspace_rank_test", "subspace_stats",
           "system_from_stats", "validate_signals"]

METHODS = ("moesp", "n4sid", "cva", "ivm")
_GRAM_COND_LIMIT = 1e-6      # smallest/largest scaled singular value of H accepted for the Cholesky route


@dataclass(frozen=True)
class SubspaceStats:
    """Map/reduce statistics of the subspace step for a batch of segments.

    ``gram``: H H^T in the order [U_f; U_p; Y_p; Y_f] (2ℓ(n_u+n_y) square); ``r``: an exact R factor
    (R^T R = gram) in the same order when computed with ``exact=True``, else None.  Merging adds Grams and
    re-triangularises stacked R factors.
    """

    rows: int
    n_u: int
    n_y: int
    gram: np.ndarray
    r: np.ndarray | None
    n_columns: int
    n_samples: int
    n_segments: int


@dataclass(frozen=True)
class SSIResult:
    """Identified model and diagnostics.

    ``sys``: discrete python-control StateSpace (dt as given); ``x0``: (n_segments, n) initial state of
    each segment at its first sample, in the coordinates of ``sys``; ``singular_values``: of the weighted
    matrix (4.8); ``fit``: per output, 100 (1 - ||y - ŷ|| / ||y - ȳ||) % on the identification data (ŷ
    simulated from each segment's x0, ȳ each segment's mean); ``rms``: per output RMS of y - ŷ;
    ``rank_test``: Theorem 1 for the concatenated data; ``segment_tests``: the same per segment (when
    requested); ``segments``: (start, length) of each segment in the stacked data; ``factor``: "gram" or
    "qr" (how the LQ factor was obtained).
    """

    sys: control.StateSpace
    order: int
    rows: int
    method: str
    singular_values: np.ndarray
    x0: np.ndarray
    fit: np.ndarray
    rms: np.ndarray
    rank_test: RankTest
    segment_tests: tuple[RankTest, ...] = field(default_factory=tuple)
    segments: tuple[tuple[int, int], ...] = field(default_factory=tuple)
    factor: str = "gram"
    regression_cond: float = float("nan")


class _IllConditioned(Exception):
    pass


def validate_signals(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, n_u), (N, n_y) float arrays with equal N and only finite values, else ValueError."""
    u = as_signal(u, "u")
    y = as_signal(y, "y")
    if u.shape[0] != y.shape[0]:
        raise ValueError(f"u has {u.shape[0]} samples but y has {y.shape[0]}")
    for name, a in (("u", u), ("y", y)):
        bad = ~np.isfinite(a)
        if bad.any():
            t = int(np.argwhere(bad)[0, 0])
            raise ValueError(f"{name} contains NaN/Inf (first at sample {t}); split the record at missing "
                             "samples (gt_ident.subspace.segments.split_record) instead of passing them")
    return u, y


def data_order(rows: int, n_u: int, n_y: int) -> np.ndarray:
    """Permutation from the interleaved 2ℓ-block-row Hankel of z = [u, y] to [U_f; U_p; Y_p; Y_f]."""
    st = stacked_order(2 * rows, [n_u, n_y])
    a = rows * n_u
    return np.concatenate([st[a:2 * a], st[:a], st[2 * a:]])


def subspace_stats(z: np.ndarray, starts: Sequence[int], lengths: Sequence[int], rows: int, n_u: int,
                   exact: bool = False) -> SubspaceStats:
    """Map step: Gram (and with ``exact`` the R factor) of the segments' past/future Hankel data."""
    z = as_signal(z, "z")
    n_y = z.shape[1] - n_u
    st, ln = np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)
    order = data_order(rows, n_u, n_y)
    if exact:
        r = hankel_r(z, 2 * rows, st, ln, order=order)
        gram = r.T @ r
    else:
        r = None
        gram = hankel_gram(z, 2 * rows, st, ln)[np.ix_(order, order)]
    return SubspaceStats(rows=rows, n_u=n_u, n_y=n_y, gram=gram, r=r,
                         n_columns=int(np.sum(ln - 2 * rows + 1)), n_samples=int(ln.sum()),
                         n_segments=int(st.size))


def merge_subspace_stats(parts: Sequence[SubspaceStats]) -> SubspaceStats:
    """Reduce step: add Grams; stack and re-triangularise R factors when every part has one."""
    if not parts:
        raise ValueError("nothing to merge")
    p0 = parts[0]
    if any((p.rows, p.n_u, p.n_y) != (p0.rows, p0.n_u, p0.n_y) for p in parts):
        raise ValueError("cannot merge statistics of different rows / channel counts")
    r = None
    if all(p.r is not None for p in parts):
        r = merge_r([p.r for p in parts])  # type: ignore[misc]
    return SubspaceStats(rows=p0.rows, n_u=p0.n_u, n_y=p0.n_y, gram=sum(p.gram for p in parts), r=r,
                         n_columns=sum(p.n_columns for p in parts), n_samples=sum(p.n_samples for p in parts),
                         n_segments=sum(p.n_segments for p in parts))


def _scales(gram: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.clip(np.diag(gram), 0.0, None))
    return np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 1.0)


def _scaled_svs(stats: SubspaceStats) -> tuple[np.ndarray, np.ndarray]:
    """Singular values of the channel-scaled Ū_{2ℓ} and W̄_{2ℓ} (scale: unit RMS per row)."""
    dsc = _scales(stats.gram)
    a2 = 2 * stats.rows * stats.n_u
    if stats.r is not None:
        rs = stats.r * dsc[None, :]
        return singular_values_from_r(rs[:a2, :a2]), singular_values_from_r(rs)
    gs = stats.gram * dsc[:, None] * dsc[None, :]
    return singular_values_from_gram(gs[:a2, :a2]), singular_values_from_gram(gs)


def subspace_rank_test(stats: SubspaceStats, n: int | None, rtol: float = DEFAULT_RTOL,
                       svs: tuple[np.ndarray, np.ndarray] | None = None) -> RankTest:
    """Theorem 1 ((4.41)-(4.42)) on the window L = 2ℓ of the data in ``stats`` (``svs``: cached
    ``(sv_u, sv_w)`` of the channel-scaled matrices)."""
    sv_u, sv_w = _scaled_svs(stats) if svs is None else svs
    return replace(rank_test(sv_u, sv_w, stats.n_u, 2 * stats.rows, n, rtol), columns=stats.n_columns)


def _lower_factor(stats: SubspaceStats, sv_w: np.ndarray | None = None) -> np.ndarray:
    """L with L L^T = gram (lower triangular); raises _IllConditioned when the Gram route is unsafe."""
    if stats.r is not None:
        return stats.r.T.copy()
    dsc = _scales(stats.gram)
    gs = stats.gram * dsc[:, None] * dsc[None, :]
    sv = singular_values_from_gram(gs) if sv_w is None else sv_w
    if sv[-1] < _GRAM_COND_LIMIT * sv[0]:
        raise _IllConditioned
    try:
        ls = np.linalg.cholesky(gs)
    except np.linalg.LinAlgError as exc:
        raise _IllConditioned from exc
    return ls / dsc[:, None]


def _psd_power(s: np.ndarray, p: float) -> np.ndarray:
    ev, vec = np.linalg.eigh(0.5 * (s + s.T))
    floor = max(ev.max(), 0.0) * 1e-12
    ev = np.maximum(ev, floor if floor > 0 else 1e-300)
    return (vec * ev ** p) @ vec.T


def _weighted_svd(l: np.ndarray, rows: int, n_u: int, n_y: int,
                  method: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(σ, U, W1^{-1}) of the weighted matrix (4.8) for ``method``."""
    a, b = rows * n_u, rows * (n_u + n_y)
    l21, l22 = l[a:a + b, :a], l[a:a + b, a:a + b]
    l32, l33 = l[a + b:, a:a + b], l[a + b:, a + b:]
    w1inv = None
    if method == "moesp":
        m = l32
    elif method == "n4sid":
        x = np.linalg.lstsq(l22.T, l32.T, rcond=None)[0].T        # L32 L22^†
        m = x @ np.hstack([l21, l22])
    elif method in ("cva", "ivm"):
        syy = l32 @ l32.T + l33 @ l33.T
        w1 = _psd_power(syy, -0.5)
        w1inv = _psd_power(syy, 0.5)
        if method == "cva":
            m = w1 @ l32
        else:
            spp = l21 @ l21.T + l22 @ l22.T
            m = w1 @ l32 @ l22.T @ _psd_power(spp, -0.5)
    else:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    u_, s, _ = np.linalg.svd(m, full_matrices=False)
    return s, u_, w1inv


def max_order(rows: int, n_y: int) -> int:
    """Largest order the shift-invariance step and Theorem 1 (L = 2ℓ > n) allow."""
    return max(1, min((rows - 1) * n_y, 2 * rows - 1))


def choose_order(sv: np.ndarray, n_max: int) -> int:
    """Order at the largest gap log(σ_k / σ_{k+1}), 1 <= k <= n_max (σ below 1e-12 σ_1 taken as 1e-12 σ_1)."""
    sv = np.asarray(sv, dtype=float)
    if sv.size == 0 or sv[0] <= 0:
        raise IdentifiabilityError("the projected output is zero: nothing to identify")
    k = min(n_max, sv.size - 1)
    if k < 1:
        return 1
    s = np.maximum(sv[: k + 1], 1e-12 * sv[0])
    return int(np.argmax(np.log(s[:-1] / s[1:])) + 1)


def system_from_stats(stats: SubspaceStats, order: int | None, method: str = "moesp",
                      sv_w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Solve step of the subspace stage: (Â, Ĉ, σ, n) from merged statistics, (4.8)-(4.11)."""
    l = _lower_factor(stats, sv_w)
    sv, u_, w1inv = _weighted_svd(l, stats.rows, stats.n_u, stats.n_y, method)
    n_max = max_order(stats.rows, stats.n_y)
    if order is None:
        n = choose_order(sv, n_max)
    else:
        n = int(order)
        if not 1 <= n <= n_max:
            raise ValueError(f"order {n} outside 1..{n_max} allowed by rows={stats.rows}, n_y={stats.n_y}")
    gam = u_[:, :n] * np.sqrt(sv[:n])[None, :]
    if w1inv is not None:
        gam = w1inv @ gam
    n_y = stats.n_y
    c = gam[:n_y].copy()
    a = np.linalg.lstsq(gam[:-n_y], gam[n_y:], rcond=None)[0]
    return a, c, sv, n


def identify_stacked(z: np.ndarray, starts: Sequence[int], lengths: Sequence[int], n_u: int,
                     order: int | None = None, rows: int = 10, method: str = "moesp", dt: float = 1.0,
                     rtol: float = DEFAULT_RTOL, factor: str = "auto",
                     per_segment_tests: bool = False) -> SSIResult:
    """Core pipeline on segments stacked end to end in ``z = [u, y]`` ((N_total, n_u+n_y), finite)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if factor not in ("auto", "gram", "qr"):
        raise ValueError("factor must be 'auto', 'gram' or 'qr'")
    if rows < 2:
        raise ValueError("rows must be >= 2")
    z = as_signal(z, "z")
    n_y = z.shape[1] - n_u
    if n_u < 1 or n_y < 1:
        raise ValueError("need at least one input and one output")
    st, ln = np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)
    win = 2 * rows
    if np.any(ln < win):
        k = int(np.argmin(ln))
        raise ValueError(f"segment {k} has {int(ln[k])} samples; each segment needs at least 2*rows = {win}")
    n_chk = 1 if order is None else int(order)
    _check_columns(ln, rows, n_chk, n_u)
    stats = subspace_stats(z, st, ln, rows, n_u, exact=(factor == "qr"))
    used = "qr" if factor == "qr" else "gram"
    svs = _scaled_svs(stats)
    test0 = subspace_rank_test(stats, None, rtol, svs)
    if not test0.passes_u:
        raise IdentifiabilityError("data not identifiable: " + test0.reason(), test0)
    try:
        a, c, sv, n = system_from_stats(stats, order, method, svs[1])
    except _IllConditioned:
        if factor == "gram":
            raise IdentifiabilityError("Gram matrix too ill-conditioned for the Cholesky route; use "
                                       "factor='qr' or 'auto'") from None
        stats = subspace_stats(z, st, ln, rows, n_u, exact=True)
        used = "qr"
        svs = _scaled_svs(stats)
        a, c, sv, n = system_from_stats(stats, order, method)
    _check_columns(ln, rows, n, n_u)
    test = subspace_rank_test(stats, n, rtol, svs)
    if not test.passes:
        raise IdentifiabilityError("data not identifiable: " + test.reason(), test)
    basis = regression_basis(a, c)
    reg = regression_stats(z, st, ln, n_u, basis)
    sol = solve_regression(reg, basis)
    fit = 100.0 * (1.0 - np.sqrt(sol.rss / np.where(sol.tss > 0, sol.tss, np.inf)))
    rms = np.sqrt(sol.rss / sol.n_samples)
    seg_tests: tuple[RankTest, ...] = ()
    if per_segment_tests:
        seg_tests = tuple(subspace_rank_test(subspace_stats(z, [s], [l_], rows, n_u, exact=(used == "qr")),
                                             n, rtol) for s, l_ in zip(st, ln))
    sys_ = control.ss(a, sol.b, c, sol.d, dt)
    return SSIResult(sys=sys_, order=n, rows=rows, method=method, singular_values=sv, x0=sol.x0, fit=fit,
                     rms=rms, rank_test=test, segment_tests=seg_tests,
                     segments=tuple((int(s), int(l_)) for s, l_ in zip(st, ln)), factor=used,
                     regression_cond=sol.cond)


def _check_columns(ln: np.ndarray, rows: int, n: int, n_u: int) -> None:
    """Sontag's bound j >= (L+n+1) n_u + L + n on the concatenated columns (L = 2ℓ), section 4.2.2."""
    win = 2 * rows
    need = min_samples(win, n, n_u) - win + 1
    have = int(np.sum(ln - win + 1))
    if have < need:
        raise ValueError(f"too little data: {have} Hankel columns but j >= (L+n+1)n_u + L + n = {need} are "
                         f"needed (L = 2*rows = {win}, n = {n}); a single segment needs >= "
                         f"{min_samples(win, n, n_u)} samples")


def identify(u: np.ndarray, y: np.ndarray, order: int | None = None, rows: int = 10,
             method: str = "moesp", dt: float = 1.0, rtol: float = DEFAULT_RTOL,
             factor: str = "auto") -> SSIResult:
    """Identify (A, B, C, D, x0) from one contiguous record.

    u: (N, n_u) inputs, y: (N, n_y) outputs (1-D arrays are one channel), finite.  ``rows`` = ℓ block rows
    of the past and of the future Hankel matrices; ``order`` None chooses n from the singular values (see
    module docstring); ``method`` one of "moesp", "n4sid", "cva", "ivm"; ``dt`` the sample time of ``sys``.
    Raises ValueError for NaN/Inf, mismatched or too short data, IdentifiabilityError (a ValueError) when
    the rank tests (4.41)/(4.42) fail (constant or otherwise unexciting input).
    """
    u, y = validate_signals(u, y)
    starts, lengths = segment_layout([u.shape[0]])
    return identify_stacked(np.hstack([u, y]), starts, lengths, u.shape[1], order=order, rows=rows,
                            method=method, dt=dt, rtol=rtol, factor=factor)
