"""Multi-segment subspace identification from non-contiguous records, (4.23)-(4.36).

Input forms:

* a list of segments, each ``(u, y)`` with u (N_k, n_u), y (N_k, n_y), or ``Segment`` objects;
* one time-stamped record ``(index, u, y)`` with gaps: a jump of the sample index (or of the time stamp by
  more than 1.5 sample periods) or a row with a NaN/Inf splits it (``split_record``).  Nothing is
  interpolated and no Hankel column ever spans a gap.

Map / reduce (the shape a distributed engine can run; ``identify_batches``):

1. map ``subspace_map(batch)`` -> ``SubspaceStats`` (Gram of the batch's concatenated Hankel columns);
   reduce ``merge_subspace_stats``; solve ``system_from_stats`` -> Â, Ĉ (needs no raw data).
2. map ``regression_map(batch, basis)`` -> ``RegressionStats`` (second and last read of the raw data, for the
   per-segment terms of (4.34)); reduce ``merge_regression_stats``; solve ``solve_regression`` with every
   x_γ eliminated by its own Schur complement, so the cost is linear in the number of segments.
"""
from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import control
import numpy as np

from gt_ident.subspace.bounds import DEFAULT_MAX_MEMORY, check_dt, check_int, check_request
from gt_ident.subspace.hankel import segment_layout
from gt_ident.subspace.identifiability import DEFAULT_RTOL, IdentifiabilityError
from gt_ident.subspace.stacking import Segment, stack_segments
from gt_ident.subspace.ssi import (OrderWarning, SSIResult, SubspaceStats, _check_columns, _IllConditioned,
                                   excess_states, identify_stacked, merge_subspace_stats, order_notes, subspace_rank_test,
                                   subspace_stats, system_from_stats)
from gt_ident.subspace.regression import (RegressionBasis, RegressionStats, merge_regression_stats, regression_basis,
                                     regression_stats, solve_regression)

__all__ = ["identify_batches", "identify_from_stats", "identify_record", "identify_segments", "regression_map",
           "split_record", "subspace_map"]


def split_record(u: np.ndarray, y: np.ndarray, index: np.ndarray | None = None, dt: float | None = None,
                 min_length: int = 1) -> list[Segment]:
    """Split a record into contiguous segments at gaps.

    ``index``: integer sample indices (a jump != 1 is a gap) or, with ``dt`` given, time stamps (a step
    > 1.5 dt is a gap; a step < 0.5 dt is an error).  A row with NaN/Inf in u or y is dropped and splits the
    record.  Pieces shorter than ``min_length`` are dropped.  ``Segment.start`` is the row in the record.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    u = u[:, None] if u.ndim == 1 else u
    y = y[:, None] if y.ndim == 1 else y
    if u.shape[0] != y.shape[0]:
        raise ValueError("u and y have different lengths")
    n = u.shape[0]
    ok = np.all(np.isfinite(u), axis=1) & np.all(np.isfinite(y), axis=1)
    brk = np.zeros(n, dtype=bool)     # brk[t]: a new segment starts at t (gap between t-1 and t)
    if index is not None:
        idx = np.asarray(index)
        if idx.shape[0] != n:
            raise ValueError("index and data have different lengths")
        step = np.diff(idx.astype(float))
        if dt is None:
            if np.any(step <= 0):
                raise ValueError("sample index is not increasing")
            brk[1:] = step != 1
        else:
            if np.any(step < 0.5 * dt):
                raise ValueError("time stamps closer than half a sample period (duplicates or reversed)")
            brk[1:] = step > 1.5 * dt
    out: list[Segment] = []
    start = None
    for t in range(n + 1):
        end_here = t == n or not ok[t] or brk[t]
        if start is not None and end_here:
            if t - start >= min_length:
                out.append(Segment(start, u[start:t].copy(), y[start:t].copy()))
            start = None
        if t < n and ok[t] and start is None:
            start = t
    return out


def identify_segments(segments: Sequence[object], order: int | None = None, rows: int = 10,
                      method: str = "moesp", dt: float = 1.0, rtol: float = DEFAULT_RTOL,
                      factor: str = "auto", per_segment_tests: bool = False,
                      max_memory: int = DEFAULT_MAX_MEMORY) -> SSIResult:
    """Identify one model (shared A, B, C, D) and one initial state per segment from several segments.

    ``segments``: list of (u, y) pairs or ``Segment``; each must be finite and have >= 2*rows samples;
    together they must satisfy Sontag's column bound and Theorem 1, else ValueError /
    IdentifiabilityError.  ``per_segment_tests`` also runs (4.41)-(4.42) on each segment alone
    (``SSIResult.segment_tests``, the algorithm's 2ℓ window) and Theorem 1 as stated at ℓ = rows
    (``SSIResult.theorem1`` / ``segment_theorem1``, as in Fig. 4.4).  Other arguments as
    ``gt_ident.subspace.ssi.identify``.
    """
    z, starts, lengths, n_u, _ = stack_segments(segments)
    return identify_stacked(z, starts, lengths, n_u, order=order, rows=rows, method=method, dt=dt, rtol=rtol,
                            factor=factor, per_segment_tests=per_segment_tests, max_memory=max_memory)


def identify_record(u: np.ndarray, y: np.ndarray, index: np.ndarray | None = None, dt: float = 1.0,
                    timestamps: bool = False, order: int | None = None, rows: int = 10,
                    method: str = "moesp", rtol: float = DEFAULT_RTOL) -> tuple[SSIResult, list[Segment]]:
    """Split a record with gaps (``split_record``; pieces shorter than 2*rows are dropped) and identify.

    ``index``: sample indices, or time stamps when ``timestamps`` (then gaps are steps > 1.5 dt).
    Returns the result and the segments used (their ``start`` is the row in the record).
    """
    segs = split_record(u, y, index, dt if timestamps else None, min_length=2 * rows)
    if not segs:
        raise ValueError(f"no gap-free piece of at least 2*rows = {2 * rows} samples in the record")
    return identify_segments(segs, order=order, rows=rows, method=method, dt=dt, rtol=rtol), segs


def subspace_map(batch: Sequence[object], rows: int, exact: bool = False) -> SubspaceStats:
    """Map step 1 for a batch of segments (read once): Gram (or R factor) of its Hankel columns."""
    z, starts, lengths, n_u, _ = stack_segments(batch)
    if np.any(lengths < 2 * rows):
        raise ValueError(f"every segment needs at least 2*rows = {2 * rows} samples")
    return subspace_stats(z, starts, lengths, rows, n_u, exact=exact)


def regression_map(batch: Sequence[object], basis: RegressionBasis) -> RegressionStats:
    """Map step 2 for a batch: per-segment statistics of the (4.34) least squares for given Â, Ĉ."""
    z, starts, lengths, n_u, _ = stack_segments(batch)
    return regression_stats(z, starts, lengths, n_u, basis)


def identify_batches(batches: Sequence[Sequence[object]], order: int | None = None, rows: int = 10,
                     method: str = "moesp", dt: float = 1.0, rtol: float = DEFAULT_RTOL,
                     exact: bool = False) -> SSIResult:
    """The map/reduce driver: ``batches`` is a re-iterable sequence of segment lists (e.g. one per worker).

    Each batch is read twice (map 1, then map 2 with the solved Â, Ĉ); only the small statistics travel.
    With ``exact`` the map returns R factors (merged by stacked QR) instead of Grams. The reduce is
    `identify_from_stats` (which a distributed engine calls with its own maps, ``gt_ident.fleet.ssi``).
    """
    rows = check_int("rows", rows, 2)
    lengths = np.concatenate([stack_segments(b)[2] for b in batches])
    first = stack_segments(batches[0])[4][0]
    check_request(lengths, first.u.shape[1], first.y.shape[1], rows, None if order is None else check_int(
        "order", order, 1))                      # refuse before reading the data (again in the reduce)
    stats = merge_subspace_stats([subspace_map(b, rows, exact) for b in batches])
    try:
        return identify_from_stats(stats, lengths, lambda basis: [regression_map(b, basis) for b in batches],
                                   order, method, dt, rtol)
    except _IllConditioned:  # the Gram route refused: map again, returning exact R factors
        return identify_batches(batches, order, rows, method, dt, rtol, exact=True)


def identify_from_stats(stats: SubspaceStats, lengths: Sequence[int],
                        regression: Callable[[RegressionBasis], Sequence[RegressionStats]], order: int | None = None,
                        method: str = "moesp", dt: float = 1.0, rtol: float = DEFAULT_RTOL) -> SSIResult:
    """The reduce of the map/reduce: one model from merged map-1 statistics (4.31)-(4.32) and the
    segment ``lengths`` they came from; ``regression(basis)`` runs map 2 ((4.34), per segment, for the
    solved Â, Ĉ) and returns its `RegressionStats` parts, merged and solved here (4.36).

    Checks the request (Sontag's bound, memory), the rank tests (4.41)-(4.42) before and after the order
    is chosen (IdentifiabilityError with the reason) and attaches the order notes. With Gram statistics
    (``stats.r`` None) that are too ill-conditioned for the Cholesky route it raises the private
    ``_IllConditioned`` -- `identify_batches` then maps again with ``exact=True``; exact statistics never do.
    """
    order = None if order is None else check_int("order", order, 1)
    dt = check_dt(dt)
    lengths = np.asarray(lengths, dtype=np.int64)
    n_cap = check_request(lengths, stats.n_u, stats.n_y, stats.rows, order)
    test0 = subspace_rank_test(stats, None, rtol)
    if not test0.passes_u:
        raise IdentifiabilityError("data not identifiable: " + test0.reason(), test0)
    a, c, sv, n = system_from_stats(stats, order, method, None, n_cap)
    rows = stats.rows
    supported, notes = order_notes(sv, order, rows, stats.n_y)
    a, notes = excess_states(a, notes)
    try:
        _check_columns(lengths, rows, n, stats.n_u)
        test = subspace_rank_test(stats, supported if notes else n, rtol)
        if not test.passes:
            raise IdentifiabilityError("data not identifiable: " + test.reason(), test)
        basis = regression_basis(a, c)
        sol = solve_regression(merge_regression_stats(list(regression(basis))), basis, regularise=bool(notes))
    except ValueError as exc:
        if notes:
            raise IdentifiabilityError(f"{notes[0]}; at that order: {exc}") from exc
        raise
    for msg in notes:
        warnings.warn(OrderWarning(msg), stacklevel=2)
    fit = 100.0 * (1.0 - np.sqrt(sol.rss / np.where(sol.tss > 0, sol.tss, np.inf)))
    starts, _ = segment_layout(lengths)
    return SSIResult(sys=control.ss(a, sol.b, c, sol.d, dt), order=n, rows=rows, method=method,
                     singular_values=sv, x0=sol.x0, fit=fit, rms=np.sqrt(sol.rss / sol.n_samples),
                     rank_test=test, segments=tuple((int(s), int(l_)) for s, l_ in zip(starts, lengths)),
                     factor="qr" if stats.r is not None else "gram", regression_cond=sol.cond,
                     supported_order=supported, notes=notes)
