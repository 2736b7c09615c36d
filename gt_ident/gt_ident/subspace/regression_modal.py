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

__all__ = ["ModalBasis", "ModalStats", "modal_basis", "modal_stats", "output_stats"]

_CHUNK = 1 << 13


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
class ModalStats:
    """Sufficient statistics of the B, D, x_γ least squares for a batch of segments.

    ``s_aa`` (q, q): Gram over all samples of a = [g (n*n_u, input-major), u (n_u), y (n_y)];
    ``s_ha`` (K, n, q) and ``s_hh`` (K, n, n): per segment cross products of the free responses h;
    ``y_sum`` (K, n_y) and ``lengths`` (K,): per segment output sums and sample counts.
    """

    s_aa: np.ndarray
    s_ha: np.ndarray
    s_hh: np.ndarray
    y_sum: np.ndarray
    lengths: np.ndarray
    n_u: int
    n_y: int


def _real_coords(vals: np.ndarray, is_real: np.ndarray) -> np.ndarray:
    """Complex per-representative values (..., n_rep) -> real coordinates (..., n)."""
    parts = []
    for k, isr in enumerate(is_real):
        parts.append(vals[..., k].real[..., None])
        if not isr:
            parts.append(vals[..., k].imag[..., None])
    return np.concatenate(parts, axis=-1)


def modal_stats(z: np.ndarray, starts: np.ndarray, lengths: np.ndarray, n_u: int,
                     basis: ModalBasis, chunk: int = _CHUNK) -> ModalStats:
    """Map step: one pass over the stacked samples ``z = [u, y]`` (segments given by starts/lengths)."""
    n_tot, m = z.shape
    n_y = m - n_u
    n = basis.n
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    if n_tot != int(lengths.sum()) or np.any(starts != np.concatenate(([0], np.cumsum(lengths)[:-1]))):
        raise ValueError("regression_stats needs the segments stacked end to end")
    n_seg = starts.size
    q = n * n_u + n_u + n_y
    lam = basis.lam
    n_rep = lam.size
    logl = np.log(lam.astype(complex))
    s_aa = np.zeros((q, q))
    s_ha = np.zeros((n_seg, n, q))
    s_hh = np.zeros((n_seg, n, n))
    y_sum = np.zeros((n_seg, n_y))
    zi = np.zeros((n_rep, 1, n_u), dtype=complex)
    carry = np.zeros((n_seg, n_rep, n_u), dtype=complex)     # unreset filter value at each segment start
    seg_of = np.repeat(np.arange(n_seg), lengths)
    ends = np.cumsum(lengths)
    # real coordinates of g: the float view of g (c, n_u, n_rep) is [Re, Im] per rep; drop Im of real reps
    keep_rep = np.array([j for k, r in enumerate(basis.is_real) for j in ((2 * k,) if r else (2 * k, 2 * k + 1))])
    keep = None if np.all(~basis.is_real) else (np.arange(n_u)[:, None] * 2 * n_rep + keep_rep[None, :]).ravel()
    max_len = int(lengths.max())
    table = max_len <= 1 << 14        # short segments: λ^τ from a table, Σ h h^T from its running sum
    if table:
        ptab = np.exp(np.arange(max_len)[:, None] * logl[None, :])
        ptab[0] = 1.0
        htab = _real_coords(ptab, basis.is_real)
        hcum = np.cumsum(htab[:, :, None] * htab[:, None, :], axis=0)
        s_hh = hcum[lengths - 1].copy()
    cuts = [0]
    while cuts[-1] < n_tot:   # chunk ends on a segment end when one lies in the second half of the chunk
        c0 = cuts[-1]
        c1 = min(n_tot, c0 + chunk)
        if c1 < n_tot:
            k = int(np.searchsorted(ends, c1, side="right")) - 1
            if k >= 0 and ends[k] > c0 + chunk // 2:
                c1 = int(ends[k])
        cuts.append(c1)
    for c0, c1 in zip(cuts[:-1], cuts[1:]):
        zc = z[c0:c1]
        uc = zc[:, :n_u]
        sid = seg_of[c0:c1]
        tau = np.arange(c0, c1) - starts[sid]
        if tau[0] == 0:
            zi[:] = 0.0        # the chunk starts a segment: restart the filters exactly
        g = np.empty((c1 - c0, n_u, n_rep), dtype=complex)
        ucc = uc.astype(complex)
        for k in range(n_rep):
            out, zi[k] = ssig.lfilter([0.0, 1.0], [1.0, -lam[k]], ucc, axis=0, zi=zi[k])
            g[:, :, k] = out
        first = np.nonzero(tau == 0)[0]
        carry[sid[first]] = g[first].transpose(0, 2, 1)
        if table:
            pw, rh = ptab[tau], htab[tau]
        else:
            pw = np.exp(tau[:, None] * logl[None, :])              # (c, n_rep) λ^τ
            pw[first] = 1.0
            rh = _real_coords(pw, basis.is_real)                    # (c, n)
        # g is not reset at segment starts here: the reset (minus λ^τ carry) is applied to the statistics
        # after the pass, see _reset_correction
        a = np.empty((c1 - c0, q))
        gv = g.view(float).reshape(c1 - c0, -1)                     # (c, n_u * 2 n_rep): Re, Im per rep
        a[:, :n * n_u] = gv[:, keep] if keep is not None else gv
        a[:, n * n_u:] = zc
        s_aa += a.T @ a
        # per-segment pieces of this chunk (segments are contiguous runs of sid)
        cut = np.flatnonzero(np.diff(sid)) + 1
        bounds = np.concatenate(([0], cut, [c1 - c0]))
        yc = zc[:, n_u:]
        widths = np.diff(bounds)
        if widths.size > 8 and np.all(widths == widths[0]):   # many equal pieces: one batched product
            segs, w0 = sid[bounds[:-1]], int(widths[0])
            hp = rh.reshape(-1, w0, n).transpose(0, 2, 1)
            s_ha[segs] += hp @ a.reshape(-1, w0, q)
            if not table:
                s_hh[segs] += hp @ hp.transpose(0, 2, 1)
            y_sum[segs] += yc.reshape(-1, w0, n_y).sum(axis=1)
            continue
        for b0, b1 in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
            s = sid[b0]
            hp = rh[b0:b1]
            s_ha[s] += hp.T @ a[b0:b1]
            if not table:
                s_hh[s] += hp.T @ hp
            y_sum[s] += yc[b0:b1].sum(axis=0)
    s_aa, s_ha = _reset_correction(s_aa, s_ha, s_hh, carry, basis, n_u, q)
    if not (np.all(np.isfinite(s_aa)) and np.all(np.isfinite(s_ha)) and np.all(np.isfinite(s_hh))):
        raise ValueError("filtered regressors overflow: Â is unstable over these segment lengths")
    return ModalStats(s_aa=s_aa, s_ha=s_ha, s_hh=s_hh, y_sum=y_sum, lengths=lengths.copy(),
                           n_u=n_u, n_y=n_y)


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
    km = basis.k_maps
    s_aa = m.transpose(0, 2, 1) @ st.s_aa[None] @ m
    s_ha = np.einsum("orn,krq,oqp->konp", km, st.s_ha, m, optimize=True)
    s_hh = np.einsum("orn,krs,osm->konm", km, st.s_hh, km, optimize=True)
    return s_aa, s_ha, s_hh
