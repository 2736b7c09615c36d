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

The default values were tuned on the synthetic closed-loop family of tests/gt_control (load 0.6): they
reduce the step peaks of both z1 and z2 without making the loop fragile at the other loads.  On the
identified COBRA plants the same weights apply to the scaled signals (5.5), which is what makes one set
of numbers meaningful across loads.  The controller order is n + (1 if a is not None).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .h2 import GeneralizedPlant, H2AssumptionError


@dataclass(frozen=True)
class DesignWeights:
    q: tuple[float, ...] = (1.0, 3.0)         # speed error, T5 error (T5 overshoot is the priority)
    rho: tuple[float, ...] = (0.3, 0.3)       # fuel, VIGV
    mu: tuple[float, ...] = (0.05,)           # noise on each used measurement
    rows: tuple[int, ...] = (0,)              # y1 = N_GP only (SIMO)
    disturbance_pole: float | None = 0.9      # low-pass shaping of the load disturbance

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


def augment(P: GeneralizedPlant, W: DesignWeights = DesignWeights()) -> GeneralizedPlant:
    """Design plant: P with performance/control weights, measurement noise and disturbance filter."""
    if len(W.q) != P.n_z or len(W.rho) != P.n_u:
        raise H2AssumptionError(f"weights sized for n_z={len(W.q)}, n_u={len(W.rho)}, "
                                f"plant has n_z={P.n_z}, n_u={P.n_u}")
    if any(r < 0 or r >= P.n_y for r in W.rows):
        raise H2AssumptionError(f"measurement rows {W.rows} outside 0..{P.n_y - 1}")
    Ps = P.select_measurements(W.rows)
    Q, Rho, Mu = np.diag(W.q), np.diag(W.rho), np.diag(W.mu)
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
    return GeneralizedPlant(A=A, B1=B1a, B2=B2, C1=C1a, C2=C2, D11=D11a, D12=D12a, D21=D21a,
                            D22=Ps.D22, dt=P.dt)
