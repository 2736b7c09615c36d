"""Fast path of the B/D/x_γ regressors (4.14)-(4.16) in the eigenbasis of Â, for well-conditioned Â only.

In the eigenbasis of Â (A = V Λ V^{-1}) the regressors are fixed linear maps of n*n_u first-order filtered
inputs g_{ik}(t) = Σ_τ λ_k^{t-τ-1} u_i(τ) and of the n free responses λ_k^t (real and imaginary parts of one
eigenvalue of each complex pair): one filter per eigenvalue (complex pairs share one), shared by all outputs.
The statistics are formed in those coordinates and mapped to the per-output layout of
``gt_ident.subspace.regression`` (``output_stats``).  Rounding errors grow like eps * cond(V)^2 through the
normal equations, so ``gt_ident.subspace.regression.regression_basis`` uses this path only when
cond(V) <= 1e3 and the exact Schur path otherwise (Jordan blocks, near-defective Â).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal as ssig

from gt_ident.subspace.stacking import chunk_cuts

__all__ = ["ModalBasis", "ModalStats", "SegmentStats", "modal_basis", "modal_stats", "output_stats"]

_CHUNK = 1 << 14


@dataclass(frozen=True)
class ModalBasis:
    """Eigen-decomposition of Â used for the filtered regressors (one eigenvalue per complex pair)."""

    lam: np.ndarray          # (n_rep,) complex representative eigenvalues
    is_real: np.ndarray      # (n_rep,) bool
    k_maps: np.ndarray       # (n_y, n, n) real: row-coordinates (Re/Im of reps) -> state columns, per output
    n: int


def modal_basis(a: np.ndarray, c: np.ndarray, max_cond: float = 1e3) -> ModalBasis:
    """Eigenbasis of Â and the maps K_o with  C x_t = Σ_coords r(t) K_o  (see module docstring).

    ValueError when cond(V) > ``max_cond`` (the caller then uses the Schur basis)."""
    n = a.shape[0]
    lam, v = np.linalg.eig(a)
    scale = max(1.0, float(np.abs(lam).max()))
    cond = np.linalg.cond(v)
    if not np.isfinite(cond) or cond > max_cond:
        raise ValueError(f"eigenvector condition {cond:.1e} of Â above {max_cond:.0e}: use the Schur basis")
    w = np.linalg.inv(v)
    ct = c @ v                                   # (n_y, n) complex
    reps, real = [], []
    used = np.zeros(n, dtype=bool)
    for k in range(n):
        if used[k]:
            continue
        used[k] = True
        if abs(lam[k].imag) <= 1e-13 * scale:
            reps.append(k)
            real.append(True)
            continue
        # find the conjugate partner
        cand = [i for i in range(n) if not used[i]]
        if not cand:
            raise ValueError("complex eigenvalue of Â without conjugate partner")
        p = cand[int(np.argmin([abs(lam[i] - np.conj(lam[k])) for i in cand]))]
        used[p] = True
        reps.append(k if lam[k].imag > 0 else p)
        real.append(False)
    n_y = c.shape[0]
    kmap = np.zeros((n_y, n, n))
    row = 0
    for k, isr in zip(reps, real):
        cw = ct[:, k][:, None] * w[k][None, :]  # (n_y, n): C̃_{ok} W_{kj}
        if isr:
            kmap[:, row, :] = cw.real
            row += 1
        else:
            kmap[:, row, :] = 2.0 * cw.real
            kmap[:, row + 1, :] = -2.0 * cw.imag
            row += 2
    lam_r = lam[reps].copy()
    real_a = np.array(real, dtype=bool)
    lam_r[real_a] = lam_r[real_a].real
    return ModalBasis(lam=lam_r, is_real=real_a, k_maps=kmap, n=n)


@dataclass(frozen=True)
class SegmentStats:
    """Sufficient statistics of the B, D, x_γ least squares for a batch of segments: Grams ``s_aa`` over all
    samples, per segment the cross products ``s_ha``, ``s_hh`` of the free responses, the output sums ``y_sum``
    (K, n_y) and sample counts ``lengths`` (K,). The layout of the Grams is the subclass's."""

    s_aa: np.ndarray
    s_ha: np.ndarray
    s_hh: np.ndarray
    y_sum: np.ndarray
    lengths: np.ndarray
    n_u: int
    n_y: int


@dataclass(frozen=True)
class ModalStats(SegmentStats):
    """`SegmentStats` in the eigenbasis of Â, shared by all outputs.

    ``s_aa`` (q, q): Gram over all samples of a = [g (n*n_u, input-major), u (n_u), y (n_y)];
    ``s_ha`` (K, n, q) and ``s_hh`` (K, n, n): per segment cross products of the free responses h.
    """


def _real_coords(vals: np.ndarray, is_real: np.ndarray) -> np.ndarray:
    """Complex per-representative values (..., n_rep) -> real coordinates (..., n)."""
    parts = []
    for k, isr in enumerate(is_real):
        parts.append(vals[..., k].real[..., None])
        if not isr:
            parts.append(vals[..., k].imag[..., None])
    return np.concatenate(parts, axis=-1)


_TINY = 1e-150            # |λ|^τ below this (relative to λ^0 = 1) is taken as 0: far below rounding


def _horizon(lam: np.ndarray) -> int | None:
    """Smallest τ with max_k |λ_k|^τ < _TINY (the free response is 0 to far below rounding from there on);
    None when some |λ_k| >= 1."""
    top = float(np.max(np.abs(lam))) if lam.size else 0.0
    if top >= 1.0:
        return None
    if top <= _TINY:
        return 1
    return int(np.ceil(np.log(_TINY) / np.log(top))) + 1


class _ModalFilters:
    """The n*n_u filtered inputs g_ik(t) = Σ_{τ<t} λ_k^{t-τ-1} u_i(τ) in real coordinates, chunk by chunk.

    A real λ: the first-order filter 1/(1 - λ q^-1) after one delay.  A complex pair: one real second-order
    filter s = u / ((1 - λ q^-1)(1 - conj(λ) q^-1)); then g(t) = s(t-1) - conj(λ) s(t-2), i.e.
    Re g = s(t-1) - Re(λ) s(t-2), Im g = Im(λ) s(t-2) (four times cheaper than a complex filter).  Filter
    states carry across chunks; ``restart`` zeroes them (a chunk that starts a segment)."""

    def __init__(self, basis: ModalBasis, n_u: int) -> None:
        self.lam, self.is_real, self.n, self.n_u = basis.lam, basis.is_real, basis.n, n_u
        self.den = [np.array([1.0, -lam.real]) if isr else np.array([1.0, -2.0 * lam.real, abs(lam) ** 2])
                    for lam, isr in zip(basis.lam, basis.is_real)]
        self.zi = [np.zeros((n_u, d.size - 1)) for d in self.den]
        self.prev = [np.zeros((n_u, 2)) for _ in self.den]       # s(t-2), s(t-1) before the chunk

    def run(self, ut: np.ndarray, restart: bool, out: np.ndarray) -> None:
        """Filter the chunk's inputs ``ut`` (n_u, c) into ``out`` (n*n_u, c), input-major rows."""
        blk = out.reshape(self.n_u, self.n, ut.shape[1])
        off = 0
        for k, (lam, isr, den) in enumerate(zip(self.lam, self.is_real, self.den)):
            if restart:
                self.zi[k][:] = 0.0
                self.prev[k][:] = 0.0
            if isr:
                blk[:, off], self.zi[k] = ssig.lfilter([0.0, 1.0], den, ut, axis=-1, zi=self.zi[k])
                off += 1
                continue
            sk, self.zi[k] = ssig.lfilter([1.0], den, ut, axis=-1, zi=self.zi[k])
            sp = np.concatenate([self.prev[k], sk], axis=1)
            self.prev[k] = sp[:, -2:].copy()
            np.subtract(sp[:, 1:-1], lam.real * sp[:, :-2], out=blk[:, off])
            np.multiply(sp[:, :-2], lam.imag, out=blk[:, off + 1])
            off += 2

    def values(self, at: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Complex g at chunk columns ``cols`` from the real rows of ``at``: (len(cols), n_rep, n_u)."""
        blk = at[: self.n * self.n_u].reshape(self.n_u, self.n, -1)[:, :, cols]     # (n_u, n, m)
        out = np.empty((cols.size, self.lam.size, self.n_u), dtype=complex)
        off = 0
        for k, isr in enumerate(self.is_real):
            out[:, k] = (blk[:, off] if isr else blk[:, off] + 1j * blk[:, off + 1]).T
            off += 1 if isr else 2
        return out


class _FreeResponse:
    """h(τ) = real coordinates of λ^τ (the free response (4.16) in the eigenbasis), for τ below the decay
    horizon only (``_horizon``); a table when that is short, else computed per chunk."""

    _TABLE = 1 << 14

    def __init__(self, basis: ModalBasis, lengths: np.ndarray) -> None:
        self.is_real = basis.is_real
        self.logl = np.log(basis.lam.astype(complex))
        hor = _horizon(basis.lam)
        self.limit = int(lengths.max()) if hor is None else min(int(lengths.max()), hor)
        self.table = self.coords(np.arange(self.limit)) if self.limit <= self._TABLE else None

    def coords(self, tau: np.ndarray) -> np.ndarray:
        """(len(tau), n) real coordinates of λ^τ (0^0 = 1)."""
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            pw = np.exp(tau[:, None] * self.logl[None, :])
        pw[tau == 0] = 1.0
        return _real_coords(pw, self.is_real)

    def at(self, tau: np.ndarray) -> np.ndarray:
        return self.table[tau] if self.table is not None else self.coords(tau)

    def s_hh(self, lengths: np.ndarray) -> np.ndarray | None:
        """Σ_{τ<N_γ} h h^T per segment from the table (None without a table): a running sum of the table's
        Gram over its pieces between the distinct segment lengths (all of them when there are many)."""
        if self.table is None:
            return None
        ends = np.minimum(lengths, self.limit)
        uniq, inv = np.unique(ends, return_inverse=True)
        if uniq.size > 64:
            hcum = np.cumsum(self.table[:, :, None] * self.table[:, None, :], axis=0)
            return hcum[ends - 1].copy()
        n = self.table.shape[1]
        out = np.empty((uniq.size, n, n))
        acc, prev = np.zeros((n, n)), 0
        for k, e in enumerate(uniq.tolist()):
            blk = self.table[prev:e]
            acc = acc + blk.T @ blk
            out[k], prev = acc, e
        return out[inv]


def modal_stats(z: np.ndarray, starts: np.ndarray, lengths: np.ndarray, n_u: int,
                basis: ModalBasis, chunk: int = _CHUNK) -> ModalStats:
    """Map step: one pass over the stacked samples ``z = [u, y]`` (segments given by starts/lengths).

    The filters run over the stacked samples without restarts inside a chunk; the restart at each segment
    start is applied to the statistics afterwards (``_reset_correction``).  Free-response products are
    formed only for τ below the decay horizon (beyond it h(τ) < 1e-150)."""
    n_tot, m = z.shape
    n_y = m - n_u
    n = basis.n
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    if (n_tot != int(lengths.sum()) or np.any(lengths < 1)
            or np.any(starts != np.concatenate(([0], np.cumsum(lengths)[:-1])))):
        raise ValueError("regression_stats needs non-empty segments stacked end to end")
    n_seg = starts.size
    q = n * n_u + n_u + n_y
    s_aa = np.zeros((q, q))
    s_ha = np.zeros((n_seg, n, q))
    free = _FreeResponse(basis, lengths)
    s_hh = free.s_hh(lengths)
    table = s_hh is not None
    if not table:
        s_hh = np.zeros((n_seg, n, n))
    carry = np.zeros((n_seg, basis.lam.size, n_u), dtype=complex)     # unreset filter value at each start
    filt = _ModalFilters(basis, n_u)
    seg_of = np.repeat(np.arange(n_seg), lengths)
    cuts = chunk_cuts(n_tot, np.cumsum(lengths), chunk)
    for c0, c1 in zip(cuts[:-1], cuts[1:]):
        sid = seg_of[c0:c1]
        tau = np.arange(c0, c1) - starts[sid]
        at = np.empty((q, c1 - c0))
        at[n * n_u:] = z[c0:c1].T
        filt.run(at[n * n_u:n * n_u + n_u], bool(tau[0] == 0), at[:n * n_u])
        s_aa += at @ at.T
        first = np.flatnonzero(tau == 0)
        carry[sid[first]] = filt.values(at, first)
        live = np.flatnonzero(tau < free.limit)
        if live.size == tau.size:
            _free_products(at, free.at(tau), sid, s_ha, None if table else s_hh)
        elif live.size:
            _free_products(at[:, live], free.at(tau[live]), sid[live], s_ha, None if table else s_hh)
    s_aa, s_ha = _reset_correction(s_aa, s_ha, s_hh, carry, basis, n_u, q)
    y_sum = np.add.reduceat(z[:, n_u:], starts, axis=0)
    if not (np.all(np.isfinite(s_aa)) and np.all(np.isfinite(s_ha)) and np.all(np.isfinite(s_hh))):
        raise ValueError("filtered regressors overflow: Â is unstable over these segment lengths")
    return ModalStats(s_aa=s_aa, s_ha=s_ha, s_hh=s_hh, y_sum=y_sum, lengths=lengths.copy(), n_u=n_u, n_y=n_y)


def _free_products(at: np.ndarray, rh: np.ndarray, sid: np.ndarray, s_ha: np.ndarray,
                   s_hh: np.ndarray | None) -> None:
    """Add Σ h a^T (and Σ h h^T when ``s_hh`` is given) per segment; ``at`` (q, c) and ``rh`` (c, n) are the
    chunk's live columns, segments contiguous runs of ``sid``."""
    n, c = rh.shape[1], rh.shape[0]
    bounds = np.concatenate(([0], np.flatnonzero(np.diff(sid)) + 1, [c]))
    widths = np.diff(bounds)
    if widths.size > 8 and np.all(widths == widths[0]):   # many equal pieces: one batched product
        segs, w0 = sid[bounds[:-1]], int(widths[0])
        hp = rh.reshape(-1, w0, n).transpose(0, 2, 1)                        # (K', n, w0)
        s_ha[segs] += hp @ at.reshape(at.shape[0], -1, w0).transpose(1, 2, 0)
        if s_hh is not None:
            s_hh[segs] += hp @ hp.transpose(0, 2, 1)
        return
    for b0, b1 in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        hp = rh[b0:b1]
        s_ha[sid[b0]] += hp.T @ at[:, b0:b1].T
        if s_hh is not None:
            s_hh[sid[b0]] += hp.T @ hp


def _reset_correction(s_aa: np.ndarray, s_ha: np.ndarray, s_hh: np.ndarray, carry: np.ndarray,
                      basis: ModalBasis, n_u: int, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Restart the filters at every segment start, on the statistics.

    The pass filters the stacked inputs without resets, so in segment γ the filtered inputs carry the
    extra free response λ_k^τ c_γ (c_γ the unreset value at the segment start).  In real coordinates that is
    a(t) -> a(t) - M_γ h(t), hence  s_ha,γ -= s_hh,γ M_γ^T  and
    s_aa -= Σ_γ M_γ s_ha,γ + s_ha,γ^T M_γ^T - M_γ s_hh,γ M_γ^T  (with the uncorrected s_ha,γ).
    """
    active = np.flatnonzero(np.any(carry != 0, axis=(1, 2)))
    if active.size == 0:
        return s_aa, s_ha
    n = basis.n
    cr = carry[active]                                   # (K', n_rep, n_u) complex
    mm = np.zeros((active.size, q, n))
    off = 0
    for k, isr in enumerate(basis.is_real):
        for i in range(n_u):
            cb = i * n + off
            c_k = cr[:, k, i]
            if isr:
                mm[:, cb, off] = c_k.real
            else:
                mm[:, cb, off], mm[:, cb, off + 1] = c_k.real, -c_k.imag
                mm[:, cb + 1, off], mm[:, cb + 1, off + 1] = c_k.imag, c_k.real
        off += 1 if isr else 2
    sha = s_ha[active]                                   # (K', n, q) uncorrected
    shh = s_hh[active]
    cross = np.einsum("kqn,knr->qr", mm, sha)
    s_aa = s_aa - cross - cross.T + np.einsum("kqn,knm,krm->qr", mm, shh, mm, optimize=True)
    s_ha = s_ha.copy()
    s_ha[active] = sha - shh @ mm.transpose(0, 2, 1)
    return s_aa, s_ha




def output_stats(st: ModalStats, basis: ModalBasis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map modal statistics to the per-output layout (s_aa (n_y, q, q), s_ha (K, n_y, n, q), s_hh (K, n_y, n, n))
    with a_o = [W_o (n*n_u), u, y_o] and h_o = c_o A^τ: W_o^(i) = g_i K_o, h_o = r K_o."""
    n, n_u, n_y = basis.n, st.n_u, st.n_y
    q_m = n * n_u + n_u + n_y
    q = n * n_u + n_u + 1
    m = np.zeros((n_y, q_m, q))
    for o in range(n_y):
        for i in range(n_u):
            m[o, i * n:(i + 1) * n, i * n:(i + 1) * n] = basis.k_maps[o]
        m[o, n * n_u:n * n_u + n_u, n * n_u:n * n_u + n_u] = np.eye(n_u)
        m[o, n * n_u + n_u + o, q - 1] = 1.0
    km = basis.k_maps                                                   # (n_y, n, n)
    kmt = km.transpose(0, 2, 1)
    s_aa = m.transpose(0, 2, 1) @ st.s_aa[None] @ m
    s_ha = kmt[None] @ st.s_ha[:, None] @ m[None]                       # (K, n_y, n, q)
    s_hh = kmt[None] @ st.s_hh[:, None] @ km[None]                      # (K, n_y, n, n)
    return s_aa, s_ha, s_hh
