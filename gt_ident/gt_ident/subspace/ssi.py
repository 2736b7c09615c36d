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

Order (``gt_ident.subspace.order``): ``order=None`` picks n at the largest ratio σ_k/σ_{k+1} of the weighted
singular values (values below 1e-12 σ_1 count as zero, so exact data give their true order),
1 <= n <= min((ℓ-1) n_y, 2ℓ-1, the largest order Sontag's bound lets the data carry); an integer overrides
it.  An order above the number of singular values standing above the noise floor (``supported_order``)
returns the model with an ``OrderWarning`` naming the excess and the supported order (also in
``SSIResult.notes``): the eigenvalues of Â outside the unit circle (which only the excess states produce)
are reflected into it (``order.stabilise``), the rank test (4.42) is run at the supported order, and B, D,
x0 come from the regularised regression (directions the data do not determine are dropped), so the model
is stable and its Markov parameters are those of the supported part; if even so no model can be fitted
the IdentifiabilityError names the supported order.

Bounds (``gt_ident.subspace.bounds``): integer order/rows, dt > 0, real data, rows and order vs the data,
and the memory estimate are checked before any work.  The data are scaled by powers of two (exact) per
group (inputs, outputs) so that denormal or huge values never reach the BLAS.

Identifiability: before any model is formed the rank tests of Theorem 1 ((4.41)-(4.42), window L = 2ℓ,
``identifiability``) are run on the concatenated data; failure raises ``IdentifiabilityError``.
``window_test`` runs the same window condition on given segments.
"""
from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import control
import numpy as np

from gt_ident.subspace.bounds import DEFAULT_MAX_MEMORY, check_dt, check_int, check_request, real_signal

from gt_ident.subspace.hankel import (as_signal, hankel_gram, hankel_r, merge_r, min_samples, segment_layout,
                             stacked_order)
from gt_ident.subspace.identifiability import (DEFAULT_RTOL, IdentifiabilityError, RankTest, rank_test,
                                               singular_values_from_gram, singular_values_from_r, theorem1_test)
from gt_ident.subspace.order import (OrderWarning, UnstableEstimateWarning, choose_order, order_excess, stabilise,
                                     supported_order)
from gt_ident.subspace.regression import regression_basis, regression_stats, solve_regression
from gt_ident.subspace.stacking import stack_segments

__all__ = ["METHODS", "OrderWarning", "SSIResult", "SubspaceStats", "choose_order", "data_order", "identify",
           "excess_states", "identify_stacked", "merge_subspace_stats", "scaled_stack", "order_notes", "subspace_rank_test", "subspace_stats",
           "system_from_stats", "validate_signals", "window_test"]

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
    "qr" (how the LQ factor was obtained); ``supported_order``: how many singular values stand above the
    noise floor (``order.supported_order``); ``notes``: warnings attached to the model (an order above the
    supported one); ``theorem1`` / ``segment_theorem1``: Theorem 1 as stated (ℓ = rows block rows, (4.42)
    noise-aware) for the concatenation and per segment, when per-segment tests were requested
    (``rank_test`` / ``segment_tests`` are the algorithm's own 2ℓ window condition).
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
    supported_order: int | None = None
    notes: tuple[str, ...] = ()
    theorem1: RankTest | None = None
    segment_theorem1: tuple[RankTest, ...] = field(default_factory=tuple)


class _IllConditioned(Exception):
    pass


def validate_signals(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, n_u), (N, n_y) float arrays with equal N and only finite values, else ValueError."""
    u = as_signal(real_signal(u, "u"), "u")
    y = as_signal(real_signal(y, "y"), "y")
    if u.shape[0] != y.shape[0]:
        raise ValueError(f"u has {u.shape[0]} samples but y has {y.shape[0]}")
    for name, a in (("u", u), ("y", y)):
        if a.size and np.isfinite(a.max()) and np.isfinite(a.min()):    # max/min propagate NaN: all finite
            continue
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


def window_test(segments: Sequence[object], n: int | None, rows: int, rtol: float = DEFAULT_RTOL) -> RankTest:
    """The algorithm's own window condition: (4.41) and rank(W̄_L) >= n_u L + n on L = 2*rows block rows
    (exactly what ``identify`` checks; ``subspace_rank_test`` on exact R factors)."""
    rows = check_int("rows", rows, 2)
    z, starts, lengths, n_u, _ = stack_segments(segments)
    short = np.flatnonzero(lengths < 2 * rows)
    if short.size:
        raise ValueError(f"segment {int(short[0])} has {int(lengths[short[0]])} samples, fewer than "
                         f"2*rows = {2 * rows}")
    return subspace_rank_test(subspace_stats(z, starts, lengths, rows, n_u, exact=True), n, rtol)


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


def system_from_stats(stats: SubspaceStats, order: int | None, method: str = "moesp",
                      sv_w: np.ndarray | None = None, n_cap: int | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Solve step of the subspace stage: (Â, Ĉ, σ, n) from merged statistics, (4.8)-(4.11).

    ``n_cap``: the largest order the data carry (Sontag's bound), caps the automatic choice."""
    l = _lower_factor(stats, sv_w)
    sv, u_, w1inv = _weighted_svd(l, stats.rows, stats.n_u, stats.n_y, method)
    n_max = max_order(stats.rows, stats.n_y)
    if order is None and n_cap is not None:
        n_max = max(1, min(n_max, n_cap))
    if order is None:
        n = choose_order(sv, n_max)
    else:
        n = int(order)
        if not 1 <= n <= n_max:
            raise ValueError(f"order {n} outside 1..{n_max} allowed by rows={stats.rows}, n_y={stats.n_y} (no "
                             f"model can be formed: raise rows; the singular values support order "
                             f"{supported_order(sv, n_max)})")
    gam = u_[:, :n] * np.sqrt(sv[:n])[None, :]
    if w1inv is not None:
        gam = w1inv @ gam
    n_y = stats.n_y
    c = gam[:n_y].copy()
    a = np.linalg.lstsq(gam[:-n_y], gam[n_y:], rcond=None)[0]
    return a, c, sv, n


def identify_stacked(z: np.ndarray, starts: Sequence[int], lengths: Sequence[int], n_u: int,
                     order: int | None = None, rows: int = 10, method: str = "moesp", dt: float = 1.0,
                     rtol: float = DEFAULT_RTOL, factor: str = "auto", per_segment_tests: bool = False,
                     max_memory: int = DEFAULT_MAX_MEMORY, exponents: tuple[int, int] | None = None) -> SSIResult:
    """Core pipeline on segments stacked end to end in ``z = [u, y]`` ((N_total, n_u+n_y), finite, real).

    ``exponents`` (e_u, e_y): ``z`` is already scaled by 2^-e_u (inputs) and 2^-e_y (outputs), as
    ``scaled_stack`` returns it; None scales it here (``_pow2_scaled``)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if factor not in ("auto", "gram", "qr"):
        raise ValueError("factor must be 'auto', 'gram' or 'qr'")
    rows = check_int("rows", rows, 2)
    order = None if order is None else check_int("order", order, 1)
    dt = check_dt(dt)
    if not 0.0 < float(rtol) < 1.0:
        raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
    z = as_signal(real_signal(z, "z"), "z")
    n_y = z.shape[1] - n_u
    if n_u < 1 or n_y < 1:
        raise ValueError("need at least one input and one output")
    st, ln = np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)
    n_cap = check_request(ln, n_u, n_y, rows, order, max_memory)
    zs, e_u, e_y = _pow2_scaled(z, n_u) if exponents is None else (z, *exponents)
    stats, used, a, c, sv, n, svs = _subspace_step(zs, st, ln, rows, n_u, order, method, rtol, factor, n_cap)
    supported, notes = order_notes(sv, order, rows, n_y)
    a, notes = excess_states(a, notes)
    a, unstable = (a, None) if notes else stabilise(
        a, "at a supported order (noise on lightly damped modes)", "B, D and x0 fitted for the reflected Â")
    try:
        _check_columns(ln, rows, n, n_u)
        test = subspace_rank_test(stats, supported if notes else n, rtol, svs)
        if not test.passes:
            raise IdentifiabilityError("data not identifiable: " + test.reason(), test)
        basis = regression_basis(a, c)
        sol = solve_regression(regression_stats(zs, st, ln, n_u, basis), basis, regularise=bool(notes))
    except ValueError as exc:
        if notes:
            raise IdentifiabilityError(f"{notes[0]}; at that order: {exc}") from exc
        if isinstance(exc, IdentifiabilityError) and "initial state" in str(exc):
            raise IdentifiabilityError(f"{exc}: {free_response_cause(a, ln)}", exc.test) from exc
        raise
    for msg in notes:
        warnings.warn(OrderWarning(msg), stacklevel=3)
    if unstable is not None:
        warnings.warn(UnstableEstimateWarning(unstable), stacklevel=3)
        notes = notes + (unstable,)
    fit = 100.0 * (1.0 - np.sqrt(sol.rss / np.where(sol.tss > 0, sol.tss, np.inf)))
    rms = np.ldexp(np.sqrt(sol.rss / sol.n_samples), e_y)
    seg_tests: tuple[RankTest, ...] = ()
    th1, seg_th1 = None, ()
    if per_segment_tests:
        seg_tests = tuple(subspace_rank_test(subspace_stats(zs, [s], [l_], rows, n_u, exact=(used == "qr")),
                                             n, rtol) for s, l_ in zip(st, ln))
        th1, seg_th1 = _theorem1_tests(zs, st, ln, n_u, n, rows, rtol)
    sys_, x0 = _unscaled_model(a, sol.b, c, sol.d, sol.x0, e_u, e_y, dt)
    return SSIResult(sys=sys_, order=n, rows=rows, method=method, singular_values=sv, x0=x0, fit=fit,
                     rms=rms, rank_test=test, segment_tests=seg_tests,
                     segments=tuple((int(s), int(l_)) for s, l_ in zip(st, ln)), factor=used,
                     regression_cond=sol.cond, supported_order=supported, notes=notes, theorem1=th1,
                     segment_theorem1=seg_th1)


def free_response_cause(a: np.ndarray, lengths: np.ndarray) -> str:
    """What makes a segment's free response C Â^t unfit to determine its initial state: a mode that grows or
    stays on the unit circle (its response dominates the Gram over N samples), else too few samples."""
    r = float(np.max(np.abs(np.linalg.eigvals(a)))) if np.size(a) else 0.0
    n_max = int(np.max(lengths))
    if r >= 1.0:
        return (f"Â has |λ| = {r:.6g} (largest), so its free response changes by |λ|^N = 10^{n_max * np.log10(r):.0f} "
                f"over the longest segment's {n_max} samples")
    return f"the segments ({n_max} samples at most) are too short for order {a.shape[0]}, or the order is too high"


def order_notes(sv: np.ndarray, order: int | None, rows: int, n_y: int) -> tuple[int, tuple[str, ...]]:
    """(supported order, notes): for a requested ``order`` above the supported one, the ``OrderWarning``
    sentence naming the excess and the supported order (``order.order_excess``)."""
    supported = supported_order(sv, max_order(rows, n_y))
    if order is None or order <= supported:
        return supported, ()
    return supported, (order_excess(sv, order, supported),)


def excess_states(a: np.ndarray, notes: tuple[str, ...]) -> tuple[np.ndarray, tuple[str, ...]]:
    """For an over-specified order (``notes`` from ``order_notes`` not empty): Â with the eigenvalues outside
    the unit circle reflected into it (``order.stabilise``) and the note saying so; else Â unchanged."""
    if not notes:
        return a, notes
    a2, note = stabilise(a)
    return a2, notes if note is None else notes + (note,)


def _exponent(*cols: np.ndarray) -> int:
    """e with max |x| over the arrays in [2^(e-1), 2^e) (flat reductions: fast on strided columns too)."""
    return int(np.frexp(max(max(float(c.max()), -float(c.min())) for c in cols))[1])


def _pow2_scaled(z: np.ndarray, n_u: int) -> tuple[np.ndarray, int, int]:
    """Inputs and outputs scaled by powers of two (exact) so that each group peaks in [0.5, 1): no denormal
    or huge values reach the BLAS; (z_scaled, e_u, e_y) with u = 2^e_u u_s, y = 2^e_y y_s."""
    e_u = _exponent(*(z[:, i] for i in range(n_u)))
    e_y = _exponent(*(z[:, i] for i in range(n_u, z.shape[1])))
    shift = np.where(np.arange(z.shape[1]) < n_u, -e_u, -e_y).astype(np.int32)
    return np.ldexp(z, shift[None, :]), e_u, e_y


def scaled_stack(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, int, int]:
    """``_pow2_scaled(np.hstack([u, y]))`` in one pass over the data: (z_scaled, e_u, e_y)."""
    e_u, e_y = _exponent(u), _exponent(y)
    zs = np.empty((u.shape[0], u.shape[1] + y.shape[1]))
    np.ldexp(u, -e_u, out=zs[:, :u.shape[1]])
    np.ldexp(y, -e_y, out=zs[:, u.shape[1]:])
    return zs, e_u, e_y


def _unscaled_model(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, x0: np.ndarray, e_u: int,
                    e_y: int, dt: float) -> tuple[control.StateSpace, np.ndarray]:
    """The model of the scaled data in the units of the data, the state in input units (x = 2^e_u x_s):
    B unchanged, C and D times 2^(e_y - e_u), x0 times 2^e_u."""
    c, d, x0 = np.ldexp(c, e_y - e_u), np.ldexp(d, e_y - e_u), np.ldexp(x0, e_u)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(d)) and np.all(np.isfinite(x0))):
        raise ValueError("the ratio of output to input magnitudes is outside the floating-point range")
    return control.ss(a, b, c, d, dt), x0


def _subspace_step(z: np.ndarray, st: np.ndarray, ln: np.ndarray, rows: int, n_u: int, order: int | None,
                   method: str, rtol: float, factor: str, n_cap: int
                   ) -> tuple[SubspaceStats, str, np.ndarray, np.ndarray, np.ndarray, int,
                              tuple[np.ndarray, np.ndarray]]:
    """Statistics, (4.41) on the window, and (Â, Ĉ, σ, n) plus the window's scaled singular values; falls
    back to the exact QR factor when needed."""
    stats = subspace_stats(z, st, ln, rows, n_u, exact=(factor == "qr"))
    used = "qr" if factor == "qr" else "gram"
    svs = _scaled_svs(stats)
    test0 = subspace_rank_test(stats, None, rtol, svs)
    if not test0.passes_u:
        raise IdentifiabilityError("data not identifiable: " + test0.reason(), test0)
    try:
        a, c, sv, n = system_from_stats(stats, order, method, svs[1], n_cap)
    except _IllConditioned:
        if factor == "gram":
            raise IdentifiabilityError("Gram matrix too ill-conditioned for the Cholesky route; use "
                                       "factor='qr' or 'auto'") from None
        stats = subspace_stats(z, st, ln, rows, n_u, exact=True)
        used = "qr"
        svs = _scaled_svs(stats)
        a, c, sv, n = system_from_stats(stats, order, method, svs[1], n_cap)
    return stats, used, a, c, sv, n, svs


def _theorem1_tests(z: np.ndarray, st: np.ndarray, ln: np.ndarray, n_u: int, n: int, rows: int,
                    rtol: float) -> tuple[RankTest | None, tuple[RankTest, ...]]:
    """Theorem 1 as stated at l = rows (needs rows > n) for the concatenation and each segment."""
    if rows <= n:
        return None, ()
    segs = [(z[s:s + l_, :n_u], z[s:s + l_, n_u:]) for s, l_ in zip(st.tolist(), ln.tolist())]
    return (theorem1_test(segs, n, rows, rtol=rtol),
            tuple(theorem1_test([g], n, rows, rtol=rtol) for g in segs))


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
             factor: str = "auto", max_memory: int = DEFAULT_MAX_MEMORY) -> SSIResult:
    """Identify (A, B, C, D, x0) from one contiguous record.

    u: (N, n_u) inputs, y: (N, n_y) outputs (1-D arrays are one channel), finite.  ``rows`` = ℓ block rows
    of the past and of the future Hankel matrices; ``order`` None chooses n from the singular values (see
    module docstring); ``method`` one of "moesp", "n4sid", "cva", "ivm"; ``dt`` the sample time of ``sys``.
    Raises ValueError for NaN/Inf, mismatched or too short data, a request the data or ``max_memory``
    cannot carry (``bounds``), dt <= 0; TypeError for non-integer order/rows and complex data;
    IdentifiabilityError (a ValueError) when the rank tests (4.41)/(4.42) fail (constant or otherwise
    unexciting input).  An order above what the singular values support returns a stable model with an
    ``OrderWarning`` naming the excess and the supported order (and ``notes``), see the module docstring.
    """
    u, y = validate_signals(u, y)
    starts, lengths = segment_layout([u.shape[0]])
    zs, e_u, e_y = scaled_stack(u, y)
    return identify_stacked(zs, starts, lengths, u.shape[1], order=order, rows=rows, method=method, dt=dt,
                            rtol=rtol, factor=factor, max_memory=max_memory, exponents=(e_u, e_y))
