"""Segments and their stacked layout, the input form shared by the multi-segment routines.

A segment is ``(u, y)`` with u (N_k, n_u), y (N_k, n_y), or a ``Segment`` (which also carries its first row
in the original record).  ``stack_segments`` checks the segments and stacks them end to end in one array
z = [u, y] with ``starts`` / ``lengths``: the stacked layout of ``gt_ident.subspace.hankel``, in which no
Hankel column spans two segments (4.26)-(4.27).  Segments with NaN/Inf are refused
(``segments.split_record`` splits a record at missing samples).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gt_ident.subspace.bounds import real_signal
from gt_ident.subspace.hankel import segment_layout

__all__ = ["Segment", "chunk_cuts", "stack_segments"]


@dataclass(frozen=True)
class Segment:
    """A contiguous piece of a record: ``start`` is its first sample index in the original record."""

    start: int
    u: np.ndarray
    y: np.ndarray

    @property
    def length(self) -> int:
        return int(self.u.shape[0])


def _as_segment(s: object, k: int) -> Segment:
    """Shape checks only; finiteness is checked once on the stacked array."""
    if isinstance(s, Segment):
        u, y, start = s.u, s.y, s.start
    else:
        try:
            u, y = s  # type: ignore[misc]
        except (TypeError, ValueError) as exc:
            raise TypeError(f"segment {k}: expected (u, y) or Segment") from exc
        start = -1
    u = real_signal(u, f"segment {k}: u")
    y = real_signal(y, f"segment {k}: y")
    u = u[:, None] if u.ndim == 1 else u
    y = y[:, None] if y.ndim == 1 else y
    if u.ndim != 2 or y.ndim != 2 or u.shape[0] != y.shape[0]:
        raise ValueError(f"segment {k}: u {u.shape} and y {y.shape} must be (N, n_u) and (N, n_y)")
    return Segment(start, u, y)


def stack_segments(segments: Sequence[object]) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, list[Segment]]:
    """Validate segments and stack them end to end: (z = [u, y], starts, lengths, n_u, segments)."""
    if len(segments) == 0:
        raise ValueError("no segments given")
    segs = [_as_segment(s, k) for k, s in enumerate(segments)]
    n_u, n_y = segs[0].u.shape[1], segs[0].y.shape[1]
    for k, s in enumerate(segs):
        if s.u.shape[1] != n_u or s.y.shape[1] != n_y:
            raise ValueError(f"segment {k} has {s.u.shape[1]} inputs / {s.y.shape[1]} outputs, segment 0 has "
                             f"{n_u} / {n_y}")
    z = np.empty((sum(s.length for s in segs), n_u + n_y))
    starts, lengths = segment_layout([s.length for s in segs])
    for s, a in zip(segs, starts):
        z[a:a + s.length, :n_u] = s.u
        z[a:a + s.length, n_u:] = s.y
    bad = ~np.isfinite(z)
    if bad.any():
        t = int(np.argwhere(bad)[0, 0])
        k = int(np.searchsorted(starts, t, side="right")) - 1
        raise ValueError(f"segment {k} contains NaN/Inf (first at its sample {t - int(starts[k])}); split the "
                         "record at missing samples (split_record) instead of passing them")
    return z, starts, lengths, n_u, segs


def chunk_cuts(n_tot: int, ends: np.ndarray, chunk: int) -> list[int]:
    """Chunk boundaries of ``n_tot`` stacked rows (segments ending at ``ends``) for streaming sums; a chunk
    ends on a segment end when one lies in its second half."""
    cuts = [0]
    while cuts[-1] < n_tot:
        c0 = cuts[-1]
        c1 = min(n_tot, c0 + chunk)
        if c1 < n_tot:
            k = int(np.searchsorted(ends, c1, side="right")) - 1
            if k >= 0 and ends[k] > c0 + chunk // 2:
                c1 = int(ends[k])
        cuts.append(c1)
    return cuts
