"""Block-Hankel data matrices and their Gram / R factors (dissertation (4.3)-(4.4), (4.26)-(4.27)).

Shared subspace helpers (also used by COBRA, chapter 5).  Conventions used everywhere here:

* A signal is an array ``x`` of shape ``(N, m)``: N samples (time runs down the rows), m channels.
* ``block_hankel(x, rows)`` has shape ``(rows*m, j)`` with ``j = N - rows + 1`` columns; block row ``b``
  (rows ``b*m:(b+1)*m``) of column ``c`` is ``x[b + c]`` — exactly (4.3)/(4.4) with the segment start at 0.
* Several *segments* are given as one stacked array ``x`` of shape ``(sum N_k, m)`` plus ``starts`` /
  ``lengths``: the concatenated Hankel matrix (4.26) is the column-wise concatenation of the per-segment
  Hankel matrices, so **no column ever spans two segments** (a gap).
* The Gram ``G = H H^T`` of an interleaved Hankel matrix of ``z = [u, y]`` has shape ``(rows*m, rows*m)``;
  ``stacked_order`` gives the permutation that turns the interleaved row order ``[z_0; z_1; ...]`` into the
  usual stacked order ``[U_0..U_{rows-1}; Y_0..Y_{rows-1}]``.

The Gram is formed in O(N m^2 rows) instead of O(N (m rows)^2): block (a, b) of the Gram of a Hankel matrix is
the lag-(b-a) correlation over a window shifted by a, so only the first block row is formed from the data and
the others follow by adding/removing the boundary terms (a Toeplitz-like update).  The Gram squares the
condition number; ``hankel_r`` is the slower but exact R factor (chunked tall-skinny QR) for nearly
rank-deficient (for instance noise-free) data.
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import scipy.linalg as sla

__all__ = [
    "as_signal",
    "block_hankel",
    "hankel_columns",
    "hankel_gram",
    "hankel_r",
    "merge_r",
    "min_samples",
    "segment_layout",
    "stacked_order",
]

_CHUNK = 4096


def as_signal(x: np.ndarray, name: str = "signal") -> np.ndarray:
    """Return ``x`` as a float64 C-contiguous ``(N, m)`` array (a 1-D array is one channel)."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"{name} must have shape (N, m), got {a.shape}")
    return np.ascontiguousarray(a)


def min_samples(rows: int, n: int, n_u: int) -> int:
    """Minimum samples of one segment for a Hankel window of ``rows`` block rows and order ``n``.

    Sontag's bound on the number of columns, j >= (rows + n + 1) n_u + rows + n (section 4.2.2), plus the
    ``rows - 1`` samples that the first column uses: N = j + rows - 1.
    """
    j = (rows + n + 1) * n_u + rows + n
    return j + rows - 1


def segment_layout(lengths: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """``(starts, lengths)`` as int64 arrays for segments stacked end to end in one array."""
    lens = np.asarray(lengths, dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(lens)[:-1])).astype(np.int64)
    return starts, lens


def block_hankel(x: np.ndarray, rows: int, cols: int | None = None) -> np.ndarray:
    """Block-Hankel matrix (4.3): shape ``(rows*m, j)``, block row b of column c is ``x[b + c]``.

    ``j = N - rows + 1`` unless ``cols`` (<= that) is given.  Returns a new array (a copy).
    """
    x = as_signal(x)
    n_samp, m = x.shape
    j = n_samp - rows + 1 if cols is None else cols
    if rows < 1 or j < 1 or j > n_samp - rows + 1:
        raise ValueError(f"cannot build a {rows}-block-row Hankel matrix with {j} columns from {n_samp} samples")
    win = np.lib.stride_tricks.sliding_window_view(x[: j + rows - 1], rows, axis=0)  # (j, m, rows)
    return np.ascontiguousarray(win.transpose(2, 1, 0).reshape(rows * m, j))


def hankel_columns(x: np.ndarray, rows: int, starts: Sequence[int] | None = None,
                   lengths: Sequence[int] | None = None, chunk: int = _CHUNK) -> Iterator[np.ndarray]:
    """Yield the transposed Hankel columns, ``(c, rows*m)`` blocks, of every segment, never across segments."""
    x = as_signal(x)
    if starts is None:
        starts, lengths = np.array([0]), np.array([x.shape[0]])
    assert lengths is not None
    for s, n_k in zip(starts, lengths):
        j = int(n_k) - rows + 1
        for c0 in range(0, j, chunk):
            c1 = min(j, c0 + chunk)
            seg = x[int(s) + c0: int(s) + c1 + rows - 1]
            win = np.lib.stride_tricks.sliding_window_view(seg, rows, axis=0)  # (c, m, rows)
            yield win.transpose(0, 2, 1).reshape(c1 - c0, rows * x.shape[1])


def _check_segments(n_total: int, rows: int, starts: np.ndarray, lengths: np.ndarray) -> None:
    if np.any(lengths < rows):
        k = int(np.argmin(lengths))
        raise ValueError(f"segment {k} has {int(lengths[k])} samples, fewer than the {rows} Hankel block rows")
    if np.any(starts < 0) or np.any(starts + lengths > n_total):
        raise ValueError("segment layout does not fit the signal array")


def hankel_gram(x: np.ndarray, rows: int, starts: Sequence[int] | None = None,
                lengths: Sequence[int] | None = None) -> np.ndarray:
    """Gram ``H H^T`` (shape ``(rows*m, rows*m)``) of the concatenated interleaved block-Hankel matrix.

    ``H = [H<1> | H<2> | ...]`` (4.26) over the segments ``x[starts[k]:starts[k]+lengths[k]]`` (one segment
    spanning ``x`` if not given).  Cost O(N m^2 rows): the first block row from the data, the rest by the
    Toeplitz-like update  G(a, a+d) = G(a-1, a-1+d) - z_{s+a-1} z_{s+a-1+d}^T + z_{s+a-1+j} z_{s+a-1+j+d}^T
    summed over segments.
    """
    x = as_signal(x)
    n_total, m = x.shape
    if starts is None:
        st, ln = np.array([0], dtype=np.int64), np.array([n_total], dtype=np.int64)
    else:
        st, ln = np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)
    _check_segments(n_total, rows, st, ln)
    js = ln - rows + 1
    # valid: the samples that start a Hankel column
    if st.size == 1:
        valid = None
        lo, hi = int(st[0]), int(st[0] + js[0])
    else:
        valid = np.zeros(n_total, dtype=bool)
        valid[np.repeat(st, js) + (np.arange(int(js.sum())) - np.repeat(np.cumsum(js) - js, js))] = True
        lo, hi = 0, n_total
    base = _lag_products(x, valid, lo, hi, rows)   # base[d] = sum over column starts c of z_c z_{c+d}^T
    corr = _edge_corrections(x, st, js, rows)       # corr[a, d]: what the window shifted by a adds / drops
    a_i, d_i = np.nonzero(np.arange(rows)[:, None] + np.arange(rows)[None, :] < rows)
    blocks = np.empty((rows, rows, m, m))
    upper = base[d_i] + corr[a_i, d_i]
    blocks[a_i, a_i + d_i] = upper
    blocks[a_i + d_i, a_i] = upper.transpose(0, 2, 1)
    return blocks.transpose(0, 2, 1, 3).reshape(rows * m, rows * m)


def _edge_corrections(x: np.ndarray, st: np.ndarray, js: np.ndarray, rows: int) -> np.ndarray:
    """corr[a, d] = Σ_seg Σ_{a'<a} (z_{s+a'+j} z_{s+a'+j+d}^T - z_{s+a'} z_{s+a'+d}^T), shape (rows, rows, m, m):
    block (a, a+d) of the Gram is base[d] + corr[a, d] (the Toeplitz-like update, all a at once).  Only
    entries with a + d < rows are used; the others may read clipped (meaningless) samples."""
    n_total, m = x.shape
    ap = np.arange(rows - 1)
    lag = np.arange(rows)
    out = np.zeros((rows, rows, m, m))
    if rows < 2:
        return out
    prod = np.zeros((rows - 1, m, rows * m))
    batch = max(1, (1 << 16) // (rows * rows))                              # segments per gather
    for first, sign in ((st, -1.0), (st + js, 1.0)):
        for k0 in range(0, first.size, batch):
            i0 = first[k0:k0 + batch, None] + ap[None, :]                   # (K', rows-1)
            lead = x[i0].transpose(1, 2, 0)                                 # (rows-1, m, K')
            ahead = x[np.minimum(i0[:, :, None] + lag[None, None, :], n_total - 1)]   # (K', rows-1, rows, m)
            prod += sign * (lead @ ahead.transpose(1, 0, 2, 3).reshape(rows - 1, i0.shape[0], rows * m))
    out[1:] = np.cumsum(prod.reshape(rows - 1, m, rows, m).transpose(0, 2, 1, 3), axis=0)
    return out


def _lag_products(x: np.ndarray, valid: np.ndarray | None, lo: int, hi: int, rows: int,
                  blocks: int = 2048) -> np.ndarray:
    """base[d] = sum over column starts c in [lo, hi) with valid[c] of x_c x_{c+d}^T, d < rows.

    Large GEMMs on blocks of ``rows`` samples (views of x, no copy of the data): in-block pairs from
    X_b^T X_b, cross-block pairs from X_b^T X_{b+1}."""
    n_total, m = x.shape
    k = rows * m
    m0 = np.zeros((k, k))
    m1 = np.zeros((k, k))
    b_lo, b_hi = lo // rows, -(-hi // rows)
    for b0 in range(b_lo, b_hi, blocks):
        b1 = min(b_hi, b0 + blocks)
        r0, r1 = b0 * rows, b1 * rows
        if r1 + rows <= n_total:
            y01 = x[r0:r1 + rows]
        else:
            y01 = np.zeros((r1 + rows - r0, m))
            y01[:n_total - r0] = x[r0:]
        y0 = y01[: r1 - r0]
        t = np.arange(r0, r1)
        ok = (t >= lo) & (t < hi)
        if valid is not None:
            ok &= valid[np.minimum(t, n_total - 1)]
        xw = y0 if ok.all() else y0 * ok[:, None]
        xw = xw.reshape(-1, k)
        m0 += xw.T @ y0.reshape(-1, k)
        m1 += xw.T @ y01[rows:].reshape(-1, k)
    m0 = m0.reshape(rows, m, rows, m)
    m1 = m1.reshape(rows, m, rows, m)
    base = np.zeros((rows, m, m))
    for d in range(rows):
        i = np.arange(rows - d)
        base[d] = m0[i, :, i + d, :].sum(axis=0)
        if d:
            i = np.arange(rows - d, rows)
            base[d] += m1[i, :, i + d - rows, :].sum(axis=0)
    return base


def merge_r(factors: Sequence[np.ndarray]) -> np.ndarray:
    """Merge R factors of column blocks: R of ``[H1 | H2 | ...]`` from the R of each (stack + QR)."""
    stacked = np.vstack([np.asarray(f) for f in factors])
    r = sla.qr(stacked, mode="r", overwrite_a=True, check_finite=False)[0]
    k = r.shape[1]
    if r.shape[0] < k:
        r = np.vstack([r, np.zeros((k - r.shape[0], k))])
    return np.triu(r[:k])


def hankel_r(x: np.ndarray, rows: int, starts: Sequence[int] | None = None,
             lengths: Sequence[int] | None = None, order: np.ndarray | None = None,
             chunk: int = _CHUNK) -> np.ndarray:
    """Upper-triangular R with ``R^T R = H H^T`` from the QR of ``H^T`` (the LQ of H), exact to rounding.

    ``order`` permutes the rows of the interleaved Hankel matrix first (for instance ``stacked_order``), so
    that leading blocks of R are the R factors of leading row blocks.  Chunked tall-skinny QR: memory
    O(chunk * rows * m).
    """
    x = as_signal(x)
    k = rows * x.shape[1]
    r = np.zeros((0, k))
    for blk in hankel_columns(x, rows, starts, lengths, chunk):
        if order is not None:
            blk = blk[:, order]
        r = merge_r([r, blk])
    return r


def stacked_order(rows: int, sizes: Sequence[int]) -> np.ndarray:
    """Permutation from interleaved rows ``[z_0; ...; z_{rows-1}]``, z = [x1, x2, ...] with channel counts
    ``sizes``, to stacked rows ``[X1_0; ...; X1_{rows-1}; X2_0; ...]``."""
    m = int(sum(sizes))
    offs = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    out = [b * m + o + np.arange(s) for o, s in zip(offs, sizes) for b in range(rows)]
    return np.concatenate(out).astype(np.int64)
