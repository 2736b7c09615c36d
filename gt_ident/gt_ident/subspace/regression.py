"""Least squares for B, D and one initial state per segment, (4.12)-(4.22) and (4.33)-(4.36).

Given Â, Ĉ the output of segment γ is linear in θ = [vec(B); vec(D)] (shared) and x_γ (its own initial
state), (4.12)/(4.13):  y_t = Σ_{τ<t} C A^{t-τ-1} B u_τ + D u_t + C A^t x_γ  (t counted from the segment
start; the exponent t-τ+1 printed in (4.12)/(4.14) is a typo for t-τ-1, as (A.3) and the data equation show).

Direct regressors (4.14)-(4.16), computed exactly for any Â (defective / Jordan, near-defective, repeated
eigenvalues):

* φ_B (4.14): for input i and output o the row  W_o^(i)(t) = Σ_{τ<t} u_i(τ) c_o A^{t-τ-1}  (1 x n), so that
  the B part of output o is Σ_i W_o^(i)(t) B[:, i].  It obeys W(t+1) = W(t) A + u_i(t) C, W(s_γ) = 0.
* φ_D (4.15): u_t;  φ_x (4.16): the free response  H(t) = C A^{t - s_γ}, H(s_γ) = C.

Both recursions run in the complex Schur basis  Â = Q T Q^H  (Q unitary, T upper triangular; no
eigenvector matrix is ever inverted): with W̃ = W Q, column k of W̃ is a first-order filter with pole T_kk
driven by u_i c̃_k and by the columns j < k through T_jk (a triangular cascade), W = Re(W̃ Q^H).  The
filters run over the stacked samples without restarts and are restarted at every segment start exactly,
on the fly: a first-order filter restarted at s is the unrestarted one minus T_kk^{t-s} times its value
at s (linear in the input, so the cascade stays exact).

Map / reduce with the per-segment initial states eliminated (Schur complement of (4.34)):

* map (``regression_stats``): one pass over the raw samples; per output o the Gram of
  a_o = [W_o^(1..n_u), u, y_o] over all samples and, per segment, the cross products of the free
  response h_o = c_o A^τ with a_o and with itself: O(n_y n (n n_u + n_u + 1)) numbers per segment.
* reduce (``merge_regression_stats``): sums / concatenation.
* solve (``solve_regression``): normal equations of (4.34)/(4.36) with the block-diagonal x_γ part
  eliminated: (Σ_γ G_ss,γ - G_sx,γ G_xx,γ^{-1} G_xs,γ) θ = Σ_γ b_s,γ - G_sx,γ G_xx,γ^{-1} b_x,γ, then
  x_γ = G_xx,γ^{-1}(b_x,γ - G_xs,γ θ).  Cost linear in the number of segments.
* ``regression_rank_test``: the rank of the regressor Φ̄ (4.34) from the same statistics (Fig. 4.4, bottom).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.signal as ssig

from gt_ident.subspace.identifiability import DEFAULT_RTOL, IdentifiabilityError, numerical_rank
from gt_ident.subspace.regression_modal import ModalBasis, SegmentStats, modal_basis, modal_stats, output_stats
from gt_ident.subspace.stacking import chunk_cuts

__all__ = ["MODAL_MAX_COND", "ModalBasis", "RegressionBasis", "RegressionRankTest", "RegressionSolution",
           "RegressionStats", "SchurBasis", "merge_regression_stats", "regression_basis", "regression_rank_test",
           "regression_stats", "schur_basis", "solve_regression"]

MODAL_MAX_COND = 1e3     # eigenvector condition up to which the (faster) eigenbasis path is exact enough

_CHUNK = 1 << 14
_FULL_PHI_MAX = 1500          # columns of Φ̄ up to which its singular values are computed in full


@dataclass(frozen=True)
class SchurBasis:
    """Â = Q T Q^H (Schur form) and Ĉ Q: the basis of the direct regressors (4.14)-(4.16).

    Real Schur form (real arithmetic) when every eigenvalue of Â is real, else the complex Schur form."""

    a: np.ndarray            # (n, n) real Â
    c: np.ndarray            # (n_y, n) real Ĉ
    t: np.ndarray            # (n, n) upper triangular (float or complex)
    q: np.ndarray            # (n, n) orthogonal / unitary
    ct: np.ndarray           # (n_y, n) Ĉ Q
    n: int


def _checked(a: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Â, Ĉ as float arrays: Â square, Ĉ with as many columns, all finite; else ValueError."""
    a = np.asarray(a, dtype=float)
    c = np.asarray(c, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or c.ndim != 2 or c.shape[1] != a.shape[0]:
        raise ValueError(f"Â {a.shape} must be square and Ĉ {c.shape} must have as many columns")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(c))):
        raise ValueError("Â or Ĉ contains NaN/Inf")
    return a, c


def schur_basis(a: np.ndarray, c: np.ndarray) -> SchurBasis:
    """Schur form of Â (any Â: repeated, defective or nearly defective eigenvalues are fine)."""
    a, c = _checked(a, c)
    t, q = sla.schur(a, output="real")
    if np.any(np.diag(t, -1) != 0.0):          # a 2x2 block: complex pair
        t, q = sla.schur(a.astype(complex), output="complex")
    return SchurBasis(a=a, c=c, t=t, q=q, ct=c @ q, n=a.shape[0])


RegressionBasis = ModalBasis | SchurBasis


def regression_basis(a: np.ndarray, c: np.ndarray, max_cond: float = MODAL_MAX_COND) -> RegressionBasis:
    """The basis of the regressors for Â, Ĉ: the eigenbasis (one filter per eigenvalue, fastest) when its
    eigenvector matrix has condition <= ``max_cond``, else the Schur basis (exact for any Â).

    Rounding errors of the eigenbasis path grow like eps cond(V)^2 through the normal equations, so the
    default 1e3 keeps them near 1e-10; Jordan blocks and nearly defective Â take the Schur path."""
    a, c = _checked(a, c)
    try:
        return modal_basis(a, c, max_cond=max_cond)
    except ValueError:
        return schur_basis(a, c)


@dataclass(frozen=True)
class RegressionStats(SegmentStats):
    """`SegmentStats` per output, the layout ``solve_regression`` takes.

    ``s_aa`` (n_y, q, q): per output o the Gram over all samples of a_o = [W_o (n*n_u, input-major), u (n_u),
    y_o], q = n n_u + n_u + 1; ``s_ha`` (K, n_y, n, q) and ``s_hh`` (K, n_y, n, n): per segment the cross
    products of the free response h_o = c_o A^τ.
    """


class _Filters:
    """The triangular filter cascades of W̃ and H̃ with their state across chunks and segment restarts.

    Layout: column k of W̃ is ``wt[k]`` of shape (n_u*n_y, c) (input-major), of H̃ ``ht[k]`` (n_y, c);
    filtering runs along the last (contiguous) axis."""

    _TABLE = 1 << 16

    def __init__(self, basis: SchurBasis, n_u: int, lengths: np.ndarray) -> None:
        n, n_y = basis.n, basis.c.shape[0]
        self.b = basis
        self.dt = basis.t.dtype
        self.lam = np.diag(basis.t).copy()
        p = n_u * n_y
        self.zw = np.zeros((n, p, 1), dtype=self.dt)
        self.zh = np.zeros((n, n_y, 1), dtype=self.dt)
        self.carry_w = np.zeros((lengths.size, n, p), dtype=self.dt)
        self.carry_h = np.zeros((lengths.size, n, n_y), dtype=self.dt)
        self.h_last = np.zeros((n, n_y), dtype=self.dt)
        self.qh = basis.q.conj().T
        self.ctw = np.repeat(basis.ct[None], n_u, axis=0).reshape(p, n)     # row i*n_y+o: c̃_o
        max_len = int(lengths.max())
        self.ptab = self._powers(np.arange(max_len)) if max_len <= self._TABLE else None

    def _powers(self, tau: np.ndarray) -> np.ndarray:
        """λ_k^τ, shape (n, len(tau)), with 0^0 = 1 (nilpotent Â)."""
        with np.errstate(over="ignore", invalid="ignore"):
            return np.power(self.lam[:, None], tau[None, :])

    def run(self, u: np.ndarray, sid: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(W (n, n_u*n_y, c), H (n, n_y, c)) real for the chunk's inputs ``u`` (c, n_u)."""
        b, lam = self.b, self.lam
        n, n_y = b.n, b.ct.shape[0]
        c, n_u = u.shape
        first = np.flatnonzero(tau == 0)
        uw = np.repeat(u.T, n_y, axis=0)                                # (p, c): row i*n_y+o is u_i
        wt = np.empty((n,) + uw.shape, dtype=self.dt)
        ht = np.empty((n, n_y, c), dtype=self.dt)
        start = np.zeros(c)
        start[first] = 1.0
        rows = None                                                     # rows whose segment has a carry
        for k in range(n):
            den = [1.0, -lam[k]]
            xw = uw * self.ctw[:, k, None]
            xh = b.ct[:, k, None] * start[None, :]
            if k:
                xw = xw + np.tensordot(b.t[:k, k], wt[:k], axes=(0, 0))
                # H̃_k(t) = T_kk H̃_k(t-1) + Σ_{j<k} H̃_j(t-1) T_jk (no coupling into a segment's first sample)
                hprev = np.concatenate([self.h_last[:k, :, None], ht[:k, :, :-1]], axis=2)
                cp = np.tensordot(b.t[:k, k], hprev, axes=(0, 0))
                cp[:, first] = 0.0
                xh = xh + cp
            wt[k], self.zw[k] = ssig.lfilter([0.0, 1.0], den, xw, axis=-1, zi=self.zw[k])
            ht[k], self.zh[k] = ssig.lfilter([1.0], den, xh, axis=-1, zi=self.zh[k])
            self.carry_w[sid[first], k] = wt[k][:, first].T
            self.carry_h[sid[first], k] = (ht[k][:, first] - xh[:, first]).T
            if rows is None:
                rows = self._carried_rows(sid)
            if rows.size:
                pw = self.ptab[:, tau[rows]] if self.ptab is not None else self._powers(tau[rows])
                wt[k][:, rows] -= self.carry_w[sid[rows], k].T * pw[k][None, :]
                ht[k][:, rows] -= self.carry_h[sid[rows], k].T * pw[k][None, :]
        self.h_last = ht[:, :, -1].copy()
        w = np.tensordot(self.qh, wt, axes=(0, 0))
        h = np.tensordot(self.qh, ht, axes=(0, 0))
        return (w.real, h.real) if np.iscomplexobj(w) else (w, h)

    def _carried_rows(self, sid: np.ndarray) -> np.ndarray:
        """Rows of the chunk whose segment's unrestarted filters carry a nonzero value at its start."""
        live = np.any(self.carry_w != 0, axis=(1, 2)) | np.any(self.carry_h != 0, axis=(1, 2))
        return np.flatnonzero(live[sid])


def regression_stats(z: np.ndarray, starts: np.ndarray, lengths: np.ndarray, n_u: int,
                     basis: RegressionBasis, chunk: int = _CHUNK) -> RegressionStats:
    """Map step: one pass over the stacked samples ``z = [u, y]`` (segments given by starts/lengths)."""
    n_tot, m = z.shape
    n_y = m - n_u
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    if n_tot != int(lengths.sum()) or np.any(starts != np.concatenate(([0], np.cumsum(lengths)[:-1]))):
        raise ValueError("regression_stats needs the segments stacked end to end")
    rows_c = basis.k_maps.shape[0] if isinstance(basis, ModalBasis) else basis.c.shape[0]
    if rows_c != n_y:
        raise ValueError(f"Ĉ has {rows_c} rows but the data have {n_y} outputs")
    with np.errstate(over="ignore", invalid="ignore"):     # overflow (unstable Â) is checked on the result
        if isinstance(basis, ModalBasis):
            ms = modal_stats(z, starts, lengths, n_u, basis, chunk)
            s_aa, s_ha, s_hh = output_stats(ms, basis)
            st = RegressionStats(s_aa=s_aa, s_ha=s_ha, s_hh=s_hh, y_sum=ms.y_sum, lengths=ms.lengths, n_u=n_u,
                                 n_y=n_y)
        else:
            st = _schur_stats(z, starts, lengths, n_u, basis, chunk)
    if not (np.all(np.isfinite(st.s_aa)) and np.all(np.isfinite(st.s_ha)) and np.all(np.isfinite(st.s_hh))):
        raise ValueError("filtered regressors overflow: Â is unstable over these segment lengths")
    return st


def _schur_stats(z: np.ndarray, starts: np.ndarray, lengths: np.ndarray, n_u: int, basis: SchurBasis,
                 chunk: int) -> RegressionStats:
    """The Schur-basis pass (exact for any Â)."""
    n_tot, m = z.shape
    n_y = m - n_u
    n = basis.n
    n_seg = starts.size
    q = n * n_u + n_u + 1
    s_aa = np.zeros((n_y, q, q))
    s_ha = np.zeros((n_seg, n_y, n, q))
    s_hh = np.zeros((n_seg, n_y, n, n))
    y_sum = np.zeros((n_seg, n_y))
    seg_of = np.repeat(np.arange(n_seg), lengths)
    filt = _Filters(basis, n_u, lengths)
    cuts = chunk_cuts(n_tot, np.cumsum(lengths), chunk)
    for c0, c1 in zip(cuts[:-1], cuts[1:]):
        zc = z[c0:c1]
        sid = seg_of[c0:c1]
        w, h = filt.run(zc[:, :n_u], sid, np.arange(c0, c1) - starts[sid])
        a = np.empty((n_y, c1 - c0, q))
        # w[m, i*n_y + o, t] -> a[o, t, i*n + m]
        a[:, :, :n * n_u] = w.reshape(n, n_u, n_y, c1 - c0).transpose(2, 3, 1, 0).reshape(n_y, c1 - c0, n * n_u)
        a[:, :, n * n_u:n * n_u + n_u] = zc[None, :, :n_u]
        a[:, :, -1] = zc[:, n_u:].T
        s_aa += a.transpose(0, 2, 1) @ a
        _segment_products(a, h.transpose(1, 0, 2), zc[:, n_u:], sid, s_ha, s_hh, y_sum)
    if not (np.all(np.isfinite(s_aa)) and np.all(np.isfinite(s_ha)) and np.all(np.isfinite(s_hh))):
        raise ValueError("filtered regressors overflow: Â is unstable over these segment lengths")
    return RegressionStats(s_aa=s_aa, s_ha=s_ha, s_hh=s_hh, y_sum=y_sum, lengths=lengths.copy(),
                           n_u=n_u, n_y=n_y)


def _segment_products(a: np.ndarray, h: np.ndarray, yc: np.ndarray, sid: np.ndarray, s_ha: np.ndarray,
                      s_hh: np.ndarray, y_sum: np.ndarray) -> None:
    """Add the chunk's per-segment cross products; ``a`` (n_y, c, q), ``h`` (n_y, n, c); segments are
    contiguous runs of ``sid``."""
    n_y, c, q = a.shape
    n = h.shape[1]
    bounds = np.concatenate(([0], np.flatnonzero(np.diff(sid)) + 1, [c]))
    widths = np.diff(bounds)
    if widths.size > 8 and np.all(widths == widths[0]):       # many equal pieces: one batched product
        segs, w0 = sid[bounds[:-1]], int(widths[0])
        hp = h.reshape(n_y, n, -1, w0).transpose(2, 0, 1, 3)     # (K', n_y, n, w0)
        s_ha[segs] += hp @ a.reshape(n_y, -1, w0, q).transpose(1, 0, 2, 3)
        s_hh[segs] += hp @ hp.transpose(0, 1, 3, 2)
        y_sum[segs] += yc.reshape(-1, w0, n_y).sum(axis=1)
        return
    for b0, b1 in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        s = sid[b0]
        hp = h[:, :, b0:b1]
        s_ha[s] += hp @ a[:, b0:b1]
        s_hh[s] += hp @ hp.transpose(0, 2, 1)
        y_sum[s] += yc[b0:b1].sum(axis=0)


def merge_regression_stats(parts: list[RegressionStats]) -> RegressionStats:
    """Reduce step: Grams add up, per-segment blocks are concatenated (segment order is kept)."""
    if not parts:
        raise ValueError("nothing to merge")
    return RegressionStats(s_aa=sum(p.s_aa for p in parts), s_ha=np.concatenate([p.s_ha for p in parts]),
                           s_hh=np.concatenate([p.s_hh for p in parts]),
                           y_sum=np.concatenate([p.y_sum for p in parts]),
                           lengths=np.concatenate([p.lengths for p in parts]), n_u=parts[0].n_u,
                           n_y=parts[0].n_y)


@dataclass(frozen=True)
class RegressionSolution:
    """B, D, the initial state of each segment (rows of ``x0``), residual and total sums of squares."""

    b: np.ndarray
    d: np.ndarray
    x0: np.ndarray
    rss: np.ndarray      # per output
    tss: np.ndarray      # per output, about each segment's mean
    n_samples: int
    cond: float          # condition number of the reduced (Schur) normal matrix


def _phi_maps(n: int, n_u: int, n_y: int) -> np.ndarray:
    """P_o (n_y, q_x, p_s): regressor of output o on θ = [vec B; vec D] from the coordinates [W_o, u]."""
    q_x = n * n_u + n_u
    p_s = n * n_u + n_u * n_y
    p = np.zeros((n_y, q_x, p_s))
    for o in range(n_y):
        p[o, :n * n_u, :n * n_u] = np.eye(n * n_u)
        for i in range(n_u):
            p[o, n * n_u + i, n * n_u + i * n_y + o] = 1.0
    return p


@dataclass(frozen=True)
class _Normal:
    """Blocks of the normal equations of (4.34): θ part, per-segment x part and their coupling."""

    g_ss: np.ndarray        # (p_s, p_s)
    g_ss_o: np.ndarray      # (n_y, p_s, p_s)
    b_s: np.ndarray         # (p_s,)
    b_s_o: np.ndarray       # (n_y, p_s)
    g_xs: np.ndarray        # (K, n, p_s)
    g_xx: np.ndarray        # (K, n, n)
    b_x: np.ndarray         # (K, n)
    pm: np.ndarray          # (n_y, q_x, p_s)


def _normal(st: RegressionStats) -> _Normal:
    n_y, n_u = st.n_y, st.n_u
    q = st.s_aa.shape[1]
    n = (q - 1 - n_u) // n_u
    q_x = q - 1
    pm = _phi_maps(n, n_u, n_y)
    pmt = pm.transpose(0, 2, 1)
    g_ss_o = pmt @ (st.s_aa[:, :q_x, :q_x] @ pm)
    b_s_o = np.einsum("ops,op->os", pm, st.s_aa[:, :q_x, q_x])
    g_xs = np.einsum("konq,oqs->kns", st.s_ha[:, :, :, :q_x], pm)
    return _Normal(g_ss=g_ss_o.sum(axis=0), g_ss_o=g_ss_o, b_s=b_s_o.sum(axis=0), b_s_o=b_s_o, g_xs=g_xs,
                   g_xx=st.s_hh.sum(axis=1), b_x=st.s_ha[:, :, :, q_x].sum(axis=1), pm=pm)


def solve_regression(st: RegressionStats, basis: RegressionBasis, rcond: float = 1e-12,
                     regularise: bool = False) -> RegressionSolution:
    """Solve (4.36) with the x_γ eliminated per segment (Schur complement); linear in the segments.

    A free-response Gram or a reduced B/D normal matrix with an eigenvalue below ``rcond`` times its largest
    (columns scaled to unit norm) is refused with IdentifiabilityError, unless ``regularise``: then those
    directions are dropped (truncated pseudo-inverse, the minimum-norm solution in scaled coordinates).  That
    is the over-specified-order path (``gt_ident.subspace.order``), where the excess states carry regressors
    at the noise level that the data cannot determine; an exactly determined problem gives the same result
    either way."""
    n, n_u, n_y = basis.n, st.n_u, st.n_y
    q_x = n * n_u + n_u
    p_s = n * n_u + n_u * n_y
    ne = _normal(st)
    sol = _eliminate_states(ne, rcond, regularise)
    kx, ax = sol[:, :, :p_s], sol[:, :, p_s]
    g_red = ne.g_ss - np.einsum("kji,kjl->il", ne.g_xs, kx)
    r_red = ne.b_s - np.einsum("kji,kj->i", ne.g_xs, ax)
    theta, cond = _solve_theta(0.5 * (g_red + g_red.T), r_red, rcond, regularise)
    x0 = ax - np.einsum("kji,i->kj", kx, theta)
    b = theta[: n * n_u].reshape(n_u, n).T
    d = theta[n * n_u:].reshape(n_u, n_y).T
    rss = _rss(st, ne, theta, x0, q_x)
    tss = st.s_aa[:, q_x, q_x] - np.sum(st.y_sum ** 2 / st.lengths[:, None], axis=0)
    return RegressionSolution(b=b, d=d, x0=x0, rss=rss, tss=np.clip(tss, 0.0, None),
                              n_samples=int(st.lengths.sum()), cond=cond)


def _pinv_solve(g: np.ndarray, rhs: np.ndarray, rcond: float) -> np.ndarray:
    """g^+ rhs for symmetric PSD g (batched over leading axes), eigenvalues <= rcond * largest dropped."""
    ev, vec = np.linalg.eigh(g)
    keep = ev > rcond * np.maximum(ev[..., -1:], 0.0)
    inv = np.where(keep, 1.0 / np.where(keep, ev, 1.0), 0.0)
    return vec @ (inv[..., :, None] * (np.swapaxes(vec, -1, -2) @ rhs))


def _eliminate_states(ne: _Normal, rcond: float, regularise: bool) -> np.ndarray:
    """Per segment G_xx^{-1} [G_xs, b_x] (K, n, p_s + 1) of the Schur complement of (4.34)."""
    rhs = np.concatenate([ne.g_xs, ne.b_x[:, :, None]], axis=2)
    x_scale = np.sqrt(np.clip(np.einsum("kii->ki", ne.g_xx), 0.0, None))
    if regularise:
        xs = np.where(x_scale > 0.0, x_scale, 1.0)
        gx = ne.g_xx / xs[:, :, None] / xs[:, None, :]
        return _pinv_solve(gx, rhs / xs[:, :, None], rcond) / xs[:, :, None]
    if np.any(x_scale <= 0.0):
        k = int(np.argwhere(x_scale <= 0.0)[0, 0])
        raise IdentifiabilityError(f"segment {k}: the free response C A^t vanishes; its initial state is not "
                                   "determined (4.16)")
    gx = ne.g_xx / x_scale[:, :, None] / x_scale[:, None, :]
    ev_x = np.linalg.eigvalsh(gx)
    bad = np.flatnonzero(ev_x[:, 0] <= rcond * ev_x[:, -1])
    if bad.size:
        raise IdentifiabilityError(f"segment {int(bad[0])}: its initial state is not determined by the data "
                                   f"(free-response Gram condition {ev_x[bad[0], -1] / max(ev_x[bad[0], 0], 1e-300):.1e})")
    return np.linalg.solve(ne.g_xx, rhs)


def _solve_theta(g_red: np.ndarray, r_red: np.ndarray, rcond: float,
                 regularise: bool) -> tuple[np.ndarray, float]:
    """θ = [vec B; vec D] from the reduced normal equations and the condition of the scaled matrix."""
    dsc = np.sqrt(np.clip(np.diag(g_red), 0.0, None))
    if regularise:
        ds = np.where(dsc > 0.0, dsc, 1.0)
        gs = g_red / ds[:, None] / ds[None, :]
        ev = np.linalg.eigvalsh(gs)
        return _pinv_solve(gs, (r_red / ds)[:, None], rcond)[:, 0] / ds, float(ev[-1] / max(ev[0], 1e-300))
    if np.any(dsc <= 0.0):
        raise IdentifiabilityError("B/D regressors vanish after the initial states are eliminated: the input "
                                   "does not excite the model (4.34)")
    gs = g_red / dsc[:, None] / dsc[None, :]
    ev = np.linalg.eigvalsh(gs)
    cond = float(ev[-1] / max(ev[0], 1e-300))
    if ev[0] <= rcond * ev[-1]:
        raise IdentifiabilityError(f"the reduced regression for B, D is rank deficient (condition {cond:.1e}); "
                                   "the data do not determine B and D")
    return sla.solve(gs, r_red / dsc, assume_a="pos") / dsc, cond


def _rss(st: RegressionStats, ne: _Normal, theta: np.ndarray, x0: np.ndarray, q_x: int) -> np.ndarray:
    """Residual sum of squares per output, from the statistics only."""
    n_y = st.n_y
    rss = np.empty(n_y)
    for o in range(n_y):
        sh_x, sh_y = st.s_ha[:, o, :, :q_x], st.s_ha[:, o, :, q_x]
        t1 = -2.0 * np.sum(x0 * sh_y)
        t2 = 2.0 * np.sum(x0 * (sh_x @ (ne.pm[o] @ theta)))
        t3 = np.sum(x0 * np.einsum("krs,ks->kr", st.s_hh[:, o], x0))
        rss[o] = st.s_aa[o, q_x, q_x] - 2.0 * ne.b_s_o[o] @ theta + theta @ ne.g_ss_o[o] @ theta + t1 + t2 + t3
    return np.clip(rss, 0.0, None)


@dataclass(frozen=True)
class RegressionRankTest:
    """Rank of the regressor Φ̄ (4.34) for [vec B; vec D; x_1 .. x_K] (columns scaled to unit norm).

    ``sv``: its singular values (descending) when it has at most 1500 columns, else the union of the
    singular values of each segment's x block and of the reduced (Schur complement) θ block, which has the
    same rank; ``rank`` at ``rtol * sv[0]``; ``need`` = n n_u + n_u n_y + n K columns.
    """

    sv: np.ndarray
    rank: int
    need: int
    rtol: float
    full: bool

    @property
    def passes(self) -> bool:
        return self.rank >= self.need

    def reason(self) -> str:
        rel = ">=" if self.passes else "<"
        return (f"rank(Phi) = {self.rank} {rel} {self.need} = n*n_u + n_u*n_y + n*K (4.34): B, D and the "
                f"initial states are {'' if self.passes else 'not '}determined")


def regression_rank_test(st: RegressionStats, rtol: float = DEFAULT_RTOL) -> RegressionRankTest:
    """Fig. 4.4 (bottom): singular values and rank of Φ̄ (4.34) from the regression statistics."""
    ne = _normal(st)
    k, n = ne.g_xx.shape[:2]
    p_s = ne.g_ss.shape[0]
    need = p_s + k * n
    if need <= _FULL_PHI_MAX:
        g = np.zeros((need, need))
        g[:p_s, :p_s] = ne.g_ss
        for s in range(k):
            sl = slice(p_s + s * n, p_s + (s + 1) * n)
            g[sl, :p_s] = ne.g_xs[s]
            g[:p_s, sl] = ne.g_xs[s].T
            g[sl, sl] = ne.g_xx[s]
        sv = _gram_sv(g)
        full = True
    else:
        sol = np.linalg.solve(ne.g_xx, ne.g_xs)
        g_red = ne.g_ss - np.einsum("kji,kjl->il", ne.g_xs, sol)
        sv = np.sort(np.concatenate([_gram_sv(g_red)] + [_gram_sv(gx) for gx in ne.g_xx]))[::-1]
        full = False
    return RegressionRankTest(sv=sv, rank=numerical_rank(sv, rtol), need=need, rtol=rtol, full=full)


def _gram_sv(g: np.ndarray) -> np.ndarray:
    """Singular values of a matrix from its Gram, columns scaled to unit norm first."""
    d = np.sqrt(np.clip(np.diag(g), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    ev = np.linalg.eigvalsh(0.5 * (g + g.T) / d[:, None] / d[None, :])[::-1]
    return np.sqrt(np.clip(ev, 0.0, None))
