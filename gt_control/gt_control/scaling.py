"""Output scaling sigma(Omega_bar) of the nominal controller (5.29) and its interpolation in load.

For every identified plant G_ell the nominal controller K_p (designed at Omega_bar = 0.6) is applied with
its outputs scaled, u = diag(sigma) K_p y, and

    sigma_ell = argmin_sigma || F_l(G_ell, diag(sigma) K_p) ||_inf      subject to internal stability.  (5.29)

The H-inf norm is evaluated on a dense frequency grid from precomputed responses of G_ell and K_p (the
closed loop for a new sigma then costs a few small complex products per frequency), stability by the
eigenvalues of the closed-loop state matrix; the optimum is polished by Nelder-Mead from the best point
of a coarse sigma grid and its norm is finally confirmed with SLICOT ab13dd (exact, not gridded).  Where
no sigma in the search box stabilises G_ell, or (by default) no stabilising sigma beats the existing
controllers alone (sigma = 0 in the output, i.e. ||G11||_inf), the outer loop is disabled at that load.

Robustness (beyond the paper): the identified G_ell are models.  Plain (5.29) drives sigma to the edge of
the stability region *of the model* (sigma_fuel ~ 4 on the COBRA models of gt_sim), and on the nonlinear
gt_sim those gains oscillate or diverge at loads 0.5-0.9 while sigma = 1 is fine.  The search is therefore
restricted to sigma for which the model loop is also stable with each output gain multiplied
*independently* by ``gain_margin`` or 1/``gain_margin`` (every corner of {1/g, g}^n_u; default g = 3,
~9.5 dB; ``gain_margin=1`` gives plain (5.29)).  Independently, because the fuel and VIGV paths can
cancel: on a family identified live from gt_sim at 0.1 s, sigma = (2.70, 1.36) at load 0.9 was stable
with both gains scaled together, while the fuel path alone (2.70, 0) was unstable on the model and the
VIGV path alone had a return-difference minimum of 0.09.  On the nonlinear simulator that loop cycled
between the VIGV limits (+-5 deg, about 25 s period) and raised the 5 % load-step speed peak from 0.865
to 1.29 %; with the per-channel check the same family gives sigma = (1.29, 0.94) and 0.61 %.

sigma is absorbed into the output map Pi_I of (5.8): the runtime applies u = W_u^-1 diag(sigma) K y_g.
"""
from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as so

import control

from .h2 import H2Plant, H2AssumptionError, closed_loop_matrices, hinf_norm


@dataclass(frozen=True)
class SigmaResult:
    """Outcome of (5.29) at one load."""

    omega_bar: float
    sigma: np.ndarray          # (n_u,) optimal output scaling (nan if disabled)
    enabled: bool
    reason: str                # "" if enabled, else why the outer loop is off at this load
    hinf_scaled: float         # ||F_l(G, diag(sigma) K)||_inf (ab13dd), inf if none stable
    hinf_nominal: float        # ||F_l(G, K)||_inf (sigma = 1), inf if unstable
    hinf_open: float           # ||G11||_inf: existing controllers alone
    spectral_radius: float     # of the scaled closed loop
    upper: float = float("inf")   # the search box's upper bound on each sigma_i

    @property
    def on_upper_bound(self) -> tuple[bool, ...]:
        """Per command: sigma_i at the search box's upper bound (the optimum may lie beyond it)."""
        return tuple(bool(self.enabled and v >= self.upper * (1.0 - 1e-6)) for v in np.asarray(self.sigma, float))


@dataclass(frozen=True)
class ScalingOptions:
    lower: float = 0.0         # search box for each sigma_i
    upper: float = 4.0
    coarse: int = 9            # coarse grid points per axis
    n_freq: int = 300          # frequency grid points on (0, pi]
    stability_margin: float = 1e-3   # required 1 - spectral radius
    gain_margin: float = 3.0         # the loop must also be stable with sigma_i * g_i, each g_i in
                                     # {1/gain_margin, gain_margin} independently (1 = plain (5.29))
    require_improvement: bool = True  # disable the load if no sigma beats ||G11||_inf ...
    min_improvement: float = 1e-3     # ... by at least this fraction


class _FreqLoop:
    """Frequency responses of G_ell (for y = the controller's measurements) and K on a grid."""

    def __init__(self, P: H2Plant, K: control.StateSpace, n_freq: int):
        w = np.concatenate([[0.0], np.logspace(-4, 0, n_freq - 1) * np.pi])
        self.zs = np.exp(1j * w)
        self.P, self.K = P, K
        G = self._resp(P.A, np.hstack([P.B1, P.B2]), np.vstack([P.C1, P.C2]),
                       np.block([[P.D11, P.D12], [P.D21, P.D22]]))
        nz, nw = P.n_z, P.n_w
        self.G11, self.G12 = G[:, :nz, :nw], G[:, :nz, nw:]
        self.G21, self.G22 = G[:, nz:, :nw], G[:, nz:, nw:]
        self.Kf = self._resp(K.A, K.B, K.C, K.D)
        self.eye = np.eye(P.n_y)

    def _resp(self, A, B, C, D) -> np.ndarray:
        n = A.shape[0]
        if n == 0:
            return np.broadcast_to(D, (self.zs.size,) + D.shape).astype(complex)
        lam, V = np.linalg.eig(A)
        Vi = np.linalg.solve(V, B)
        CV = C @ V
        inv = 1.0 / (self.zs[:, None] - lam[None, :])           # (N, n)
        return np.einsum("pn,fn,nm->fpm", CV, inv, Vi) + D[None]

    def hinf_grid(self, sigma: np.ndarray) -> float:
        SK = sigma[None, :, None] * self.Kf                       # (N, n_u, n_y)
        M = self.eye[None] - self.G22 @ SK
        T = self.G11 + self.G12 @ SK @ np.linalg.solve(M, self.G21)
        if T.shape[2] == 1:
            return float(np.max(np.linalg.norm(T[:, :, 0], axis=1)))
        return float(np.max(np.linalg.norm(T, ord=2, axis=(1, 2))))

    def closed_loop(self, sigma: np.ndarray):
        K = self.K
        S = np.diag(sigma)
        return closed_loop_matrices(self.P, K.A, K.B, S @ K.C, S @ K.D)

    def _affine(self) -> None:
        """With D22 = 0 the closed-loop state matrix is affine in sigma: A0 + sum_i sigma_i E_i."""
        P, K = self.P, self.K
        A0 = closed_loop_matrices(P, K.A, K.B, 0 * K.C, 0 * K.D)[0]
        Ux = np.hstack([np.asarray(K.D) @ P.C2, np.asarray(K.C)])        # u = S Ux [x; x_k]
        nk = K.nstates
        self._A0 = A0
        self._E = np.array([np.vstack([np.outer(P.B2[:, i], Ux[i]), np.zeros((nk, A0.shape[0]))])
                            for i in range(P.n_u)])

    def radius(self, sigma: np.ndarray) -> float:
        if not np.any(self.P.D22):
            if not hasattr(self, "_A0"):
                self._affine()
            Acl = self._A0 + np.tensordot(sigma, self._E, axes=1)
        else:
            Acl = self.closed_loop(sigma)[0]
        return float(np.max(np.abs(np.linalg.eigvals(Acl)))) if Acl.size else 0.0


def margin_corners(n_u: int, gain_margin: float) -> tuple[np.ndarray, ...]:
    """The per-channel gain perturbations the scaled loop must survive: every vector in
    {1/gain_margin, gain_margin}^n_u (none for gain_margin = 1)."""
    if not (math.isfinite(gain_margin) and gain_margin >= 1.0):
        raise ValueError(f"gain_margin must be finite and >= 1, got {gain_margin}")
    if gain_margin == 1.0:
        return ()
    return tuple(np.array(c) for c in itertools.product((1.0 / gain_margin, gain_margin), repeat=n_u))


def optimal_sigma(P: H2Plant, K: control.StateSpace, omega_bar: float,
                  opts: ScalingOptions = ScalingOptions()) -> SigmaResult:
    """Solve (5.29) for one plant.  P must already carry only the controller's measurements."""
    if K.ninputs != P.n_y or K.noutputs != P.n_u:
        raise H2AssumptionError(f"controller is {K.noutputs}x{K.ninputs}, plant needs "
                                f"{P.n_u}x{P.n_y} (select the controller's measurements first)")
    if K.dt != P.dt:
        raise H2AssumptionError(f"controller dt {K.dt} != plant dt {P.dt}")
    loop = _FreqLoop(P, K, opts.n_freq)
    nu = P.n_u
    limit = 1.0 - opts.stability_margin
    hinf_open = hinf_norm(P.A, P.B1, P.C1, P.D11)

    gm = float(opts.gain_margin)
    corners = margin_corners(nu, gm)

    def robust(s: np.ndarray) -> bool:
        return loop.radius(s) < limit and all(loop.radius(s * c) < limit for c in corners)

    def cost(s: np.ndarray) -> float:
        s = np.clip(s, opts.lower, opts.upper)
        if not robust(s):
            return np.inf
        return loop.hinf_grid(s)

    ones = np.ones(nu)
    nominal = closed_loop_matrices(P, K.A, K.B, K.C, K.D)
    hinf_nominal = hinf_norm(*nominal) if loop.radius(ones) < 1.0 else float("inf")

    axes = [np.linspace(opts.lower, opts.upper, opts.coarse)] * nu
    cands = np.array(np.meshgrid(*axes, indexing="ij")).reshape(nu, -1).T
    cands = np.vstack([ones, cands])
    costs = np.array([cost(c) for c in cands])
    if not np.any(np.isfinite(costs)):
        return SigmaResult(omega_bar, np.full(nu, np.nan), False,
                           f"no stabilising sigma in [{opts.lower}, {opts.upper}]^{nu} "
                           f"(with gain margin {gm:g})",
                           float("inf"), hinf_nominal, hinf_open, float("nan"))
    s0 = cands[int(np.argmin(costs))]
    res = so.minimize(cost, s0, method="Nelder-Mead",
                      options={"xatol": 1e-3, "fatol": 1e-6, "maxiter": 200,
                               "initial_simplex": s0 + 0.1 * (opts.upper - opts.lower)
                               * np.vstack([np.zeros(nu), np.eye(nu)]) * 0.5})
    s = np.clip(res.x, opts.lower, opts.upper)
    if not np.isfinite(cost(s)) or cost(s) > costs.min():
        s = s0
    rho = loop.radius(s)
    hs = hinf_norm(*loop.closed_loop(s))
    if opts.require_improvement and not hs < hinf_open * (1.0 - opts.min_improvement):
        return SigmaResult(omega_bar, s, False,
                           f"no improvement over the existing controllers "
                           f"(||T||inf {hs:.4g} >= {hinf_open:.4g})", hs, hinf_nominal, hinf_open, rho, opts.upper)
    return SigmaResult(omega_bar, s, True, "", hs, hinf_nominal, hinf_open, rho, opts.upper)


@dataclass(frozen=True)
class ScheduledPoint:
    """What the runtime needs at the current load: sigma and the (5.5) scalings of y and u."""

    sigma: tuple[float, ...]
    y_bar: tuple[float, ...]     # operating-point mean of the controller's measurements
    w_y: tuple[float, ...]       # W_y diagonal: y_g = (y - y_bar) / w_y
    w_u: tuple[float, ...]       # W_u diagonal: u - u_bar = u_g / w_u


@dataclass(frozen=True)
class Schedule:
    """sigma and scalings tabulated at the identified loads; piecewise-linear in Omega_bar.

    ``at`` clamps to the end points within ``margin`` of the identified range and returns None outside,
    for non-finite Omega_bar, or if a bracketing load is disabled (no interpolation towards a load where
    no stabilising sigma exists).
    """

    omega: np.ndarray            # (L,) increasing
    sigma: np.ndarray            # (L, n_u)
    enabled: np.ndarray          # (L,) bool
    y_bar: np.ndarray            # (L, n_m)
    w_y: np.ndarray              # (L, n_m)
    w_u: np.ndarray              # (L, n_u)
    margin: float = 0.02
    reasons: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        om = np.asarray(self.omega, dtype=float)
        if om.ndim != 1 or om.size < 1 or np.any(np.diff(om) <= 0) or not np.all(np.isfinite(om)):
            raise ValueError("schedule loads must be finite and strictly increasing")
        L = om.size
        for name in ("sigma", "y_bar", "w_y", "w_u"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.ndim != 2 or a.shape[0] != L:
                raise ValueError(f"schedule {name} must have {L} rows")
        if np.any(np.asarray(self.w_y) == 0) or np.any(np.asarray(self.w_u) == 0):
            raise ValueError("scalings W_y, W_u must be non-zero")
        # plain-Python copies for a fast ``at`` (called once per controller step)
        rows = tuple(tuple(tuple(float(v) for v in np.asarray(getattr(self, n), float)[i])
                           for n in ("sigma", "y_bar", "w_y", "w_u")) for i in range(L))
        object.__setattr__(self, "_om", [float(v) for v in om])
        object.__setattr__(self, "_en", [bool(v) for v in np.asarray(self.enabled)])
        object.__setattr__(self, "_rows", rows)

    @property
    def range(self) -> tuple[float, float]:
        return float(self.omega[0]), float(self.omega[-1])

    def at(self, omega_bar: float) -> ScheduledPoint | None:
        if not math.isfinite(omega_bar):
            return None
        om, lo, hi = self._om, self._om[0], self._om[-1]
        if omega_bar < lo - self.margin or omega_bar > hi + self.margin:
            return None
        x = min(max(omega_bar, lo), hi)
        j = bisect.bisect_right(om, x) - 1
        j = min(max(j, 0), len(om) - 1)
        if om[j] == x or j == len(om) - 1:
            i0 = i1 = j
            f = 0.0
        else:
            i0, i1 = j, j + 1
            f = (x - om[i0]) / (om[i1] - om[i0])
        if not (self._en[i0] and self._en[i1]):
            return None
        r0, r1 = self._rows[i0], self._rows[i1]
        g = 1.0 - f
        return ScheduledPoint(*(tuple(g * a + f * b for a, b in zip(v0, v1)) for v0, v1 in zip(r0, r1)))

    def why_not(self, omega_bar: float) -> str:
        """Human-readable reason for ``at(omega_bar) is None`` ("" if it is not None)."""
        if self.at(omega_bar) is not None:
            return ""
        if not np.isfinite(omega_bar):
            return "load fraction is not finite"
        lo, hi = self.range
        if omega_bar < lo - self.margin or omega_bar > hi + self.margin:
            return f"load {omega_bar:.3f} outside identified range [{lo:.2f}, {hi:.2f}]"
        off = [f"{o:.2f}" for o, e in zip(self.omega, self.enabled) if not e]
        return f"outer loop disabled near load {omega_bar:.3f} (disabled loads: {', '.join(off)})"
