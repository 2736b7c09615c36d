"""Loop-shaping weights for the SIMO H2 design of 5.3 / 5.4.2 (y1 = N_GP -> [fuel, VIGV]).

The identified generalized plant G_ell is strictly proper from w and u (D12 = 0, D21 = 0), so it
violates Assumption 9 as it stands, and it does not say what the controller should trade.  The design
plant is therefore the identified plant augmented by the weights below (all static except the optional
disturbance shaping filter):

    z_aug = [ diag(q) z ; diag(rho) u ]         q   : performance weights on [speed error, T5 error]
                                                 rho : control penalties on [fuel, VIGV] -> D12 full
                                                       column rank (Assumption 9)
    y_aug = y[rows] + diag(mu) v                 rows: measurements the controller sees ((0,) = N_GP,
                                                       the SIMO controller of 5.4.2)
                                                 mu  : measurement-noise level -> D21 full row rank
    w     = W_d(z) w_s,  W_d = (1 - a)/(z - a)   optional low-pass disturbance model with pole a
                                                 (a -> 1: the H2 design sees step-like loads, which is
                                                 the objective of 5.3.2); None = white w.

With ``relative=True`` (default) the numbers are relative to the plant's own gains, which makes the
design invariant to the diagonal scalings W_w, W_u, W_z, W_y of (5.5) (whatever units the identification
chose, the same controller results up to those scalings):

    q_i   <- q_i / ||G11_{z_i}||_inf                          (z_i relative to its open-loop peak)
    rho_j <- rho_j * ||diag(q) G12_{:, u_j}||_inf             (penalty relative to u_j's authority)
    mu_k  <- mu_k * ||G21_{y_k}||_inf                          (noise relative to the w -> y_k gain)

with peak gains taken on a frequency grid (L_inf, defined for unstable models too).

The defaults (q = (1, 3), rho = (0.2, 0.2), mu = 0.02, a = 0.9) were chosen by grid searches
(q2 in {1,2,3,5,10}, rho in {0.05,0.1,0.2,0.5}, mu in {0.01,0.02,0.05,0.1}, a in {0.8,0.9,0.95}) on
COBRA families identified from gt_sim (the 5.4 experiment, order 6, two seeds; order 4 in the first
search) and on the synthetic family of tests/gt_control, scoring the step-peak changes of z1, z2 on
the identified plants with output scaling.  With the identification and simulator of 2026-12-12 15:20
they give mean peak reductions of about 66 % (speed) and 22-26 % (T5) with every load better than the
existing controllers; no combination of the grid reached the paper's 31 % on T5 (the SIMO loop acts
on T5 only through the speed measurement), smaller rho / mu buy speed but not T5, and mu = 0.01 is
fragile (on the synthetic family every load ends up disabled), a = 0.95 degrades T5.
The controller order is n + (1 if a is not None).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .h2 import H2Plant, H2AssumptionError


@dataclass(frozen=True)
class DesignWeights:
    q: tuple[float, ...] = (1.0, 3.0)         # speed error, T5 error (T5 overshoot is the priority)
    rho: tuple[float, ...] = (0.2, 0.2)       # fuel, VIGV
    mu: tuple[float, ...] = (0.02,)           # noise on each used measurement
    rows: tuple[int, ...] = (0,)              # y1 = N_GP only (SIMO)
    disturbance_pole: float | None = 0.9      # low-pass shaping of the load disturbance
    relative: bool = True                     # q, rho, mu relative to the plant's own gains

    def __post_init__(self) -> None:
        vals = list(self.q) + list(self.rho) + list(self.mu)
        if not all(np.isfinite(v) for v in vals):
            raise H2AssumptionError("design weights must be finite")
        if any(v <= 0 for v in self.rho) or any(v <= 0 for v in self.mu) or any(v < 0 for v in self.q):
            raise H2AssumptionError("rho and mu must be > 0 and q >= 0 (Assumption 9)")
        if len(self.mu) != len(self.rows):
            raise H2AssumptionError("need one noise level mu per used measurement row")
        a = self.disturbance_pole
        if a is not None and not (0.0 <= a < 1.0):
            raise H2AssumptionError("disturbance_pole must be in [0, 1) (a stable filter)")


def peak_gains(A, B, C, D, n_freq: int = 400) -> np.ndarray:
    """(p, m) array of max_omega |G_ij(e^{j omega})| on a grid of (0, pi] (plus omega = 0)."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    w = np.concatenate([[0.0], np.logspace(-4, 0, n_freq - 1) * np.pi])
    zs = np.exp(1j * w)
    n = A.shape[0]
    M = zs[:, None, None] * np.eye(n)[None] - A[None]
    H = C[None] @ np.linalg.solve(M, np.broadcast_to(B, (zs.size,) + B.shape)) + D[None]
    return np.max(np.abs(H), axis=0)


def effective_weights(P: H2Plant, W: DesignWeights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, rho, mu) actually used for P: W's numbers, made relative to P's gains if W.relative."""
    q, rho, mu = (np.asarray(v, dtype=float) for v in (W.q, W.rho, W.mu))
    if not W.relative:
        return q, rho, mu
    Ps = P.select_measurements(W.rows)
    g11 = peak_gains(Ps.A, Ps.B1, Ps.C1, Ps.D11)                    # (n_z, n_w)
    z_peak = np.sqrt(np.sum(g11 ** 2, axis=1))
    if np.any(~np.isfinite(z_peak)) or np.any(z_peak <= 0):
        raise H2AssumptionError(f"performance channel without disturbance gain (||G11|| = {z_peak})")
    q = q / z_peak
    g12 = peak_gains(Ps.A, Ps.B2, np.diag(q) @ Ps.C1, np.diag(q) @ Ps.D12)
    authority = np.sqrt(np.sum(g12 ** 2, axis=0))                  # per input
    if np.any(~np.isfinite(authority)) or np.any(authority <= 1e-12 * max(1.0, np.max(q))):
        raise H2AssumptionError(f"an input has no authority on z (||G12 column|| = {authority})")
    g21 = peak_gains(Ps.A, Ps.B1, Ps.C2, Ps.D21)
    y_peak = np.sqrt(np.sum(g21 ** 2, axis=1))
    if np.any(~np.isfinite(y_peak)) or np.any(y_peak <= 0):
        raise H2AssumptionError(f"measurement without disturbance gain (||G21|| = {y_peak})")
    return q, rho * authority, mu * y_peak


def augment(P: H2Plant, W: DesignWeights = DesignWeights()) -> H2Plant:
    """Design plant: P with performance/control weights, measurement noise and disturbance filter."""
    if len(W.q) != P.n_z or len(W.rho) != P.n_u:
        raise H2AssumptionError(f"weights sized for n_z={len(W.q)}, n_u={len(W.rho)}, "
                                f"plant has n_z={P.n_z}, n_u={P.n_u}")
    if any(r < 0 or r >= P.n_y for r in W.rows):
        raise H2AssumptionError(f"measurement rows {W.rows} outside 0..{P.n_y - 1}")
    Ps = P.select_measurements(W.rows)
    q, rho, mu = effective_weights(P, W)
    Q, Rho, Mu = np.diag(q), np.diag(rho), np.diag(mu)
    nm = len(W.rows)
    A, B1, C1, C2, D11, D21 = Ps.A, Ps.B1, Ps.C1, Ps.C2, Ps.D11, Ps.D21
    if W.disturbance_pole is not None:
        a = W.disturbance_pole
        nw = P.n_w
        # x_d+ = a x_d + (1 - a) w_s ;  w = x_d   (unit DC gain)
        A = np.block([[A, B1], [np.zeros((nw, P.n)), a * np.eye(nw)]])
        B1 = np.vstack([np.zeros((P.n, nw)), (1 - a) * np.eye(nw)])
        C1 = np.hstack([C1, D11])
        C2 = np.hstack([C2, D21])
        D11 = np.zeros_like(D11)
        D21 = np.zeros_like(D21)
        B2 = np.vstack([Ps.B2, np.zeros((nw, P.n_u))])
    else:
        B2 = Ps.B2
    nx = A.shape[0]
    C1a = np.vstack([Q @ C1, np.zeros((P.n_u, nx))])
    D12a = np.vstack([Q @ Ps.D12, Rho])
    B1a = np.hstack([B1, np.zeros((nx, nm))])
    D11a = np.vstack([np.hstack([Q @ D11, np.zeros((P.n_z, nm))]), np.zeros((P.n_u, P.n_w + nm))])
    D21a = np.hstack([D21, Mu])
    return H2Plant(A=A, B1=B1a, B2=B2, C1=C1a, C2=C2, D11=D11a, D12=D12a, D21=D21a,
                            D22=Ps.D22, dt=P.dt)
