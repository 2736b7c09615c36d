"""Closed-loop LTI data with exactly known generalized plant, for verifying COBRA.

A discrete plant P (inputs: fuel, VIGV, load; outputs: speed, T5, P2) is in feedback with a known
decentralised strictly proper controller diag(C11, C22) acting on the speed and T5 errors; additive
excitation u on the controller outputs and a load disturbance w drive the loop; measurement noise
(which the controllers see, so it is fed back) and coloured process noise are added.  The exact
generalized plant G0 from eta = [w; u] to nu = [z; y], z = -[y1; y2] (references are constant), is
returned together with the data.  Nothing here is used by the identification itself.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class SyntheticLoop:
    Ap: Array
    Bp: Array      # (n_p, 3): [fuel, vigv, load]
    Cp: Array      # (3, n_p)
    Ac: Array      # controller, block diagonal, input [e1, e2], output [u_c1, u_c2]
    Bc: Array
    Cc: Array

    def generalized_plant(self, dt: float = 1.0) -> control.StateSpace:
        """Exact closed loop eta=[w; u_e] -> nu=[z; y] with z = -y[:2] (noise free)."""
        n_c = self.Ac.shape[0]
        bu, bw = self.Bp[:, :2], self.Bp[:, 2:]
        A = np.block([[self.Ap, bu @ self.Cc], [-self.Bc @ self.Cp[:2], self.Ac]])
        B = np.block([[bw, bu], [np.zeros((n_c, 1)), np.zeros((n_c, 2))]])
        Cy = np.hstack([self.Cp, np.zeros((3, n_c))])
        C = np.vstack([-Cy[:2], Cy])
        return control.ss(A, B, C, np.zeros((5, 3)), dt)


def default_loop(gain: float = 1.0) -> SyntheticLoop:
    """4-state plant (poles 0.95, 0.85, 0.7 +- 0.2j) with two first-order lag controllers.

    `gain` multiplies the plant output matrix, standing in for a load-dependent plant gain.
    """
    lam = np.array([[0.95, 0, 0, 0], [0, 0.85, 0, 0], [0, 0, 0.7, 0.2], [0, 0, -0.2, 0.7]])
    T = np.array([[1.0, 0.3, 0.0, 0.1], [0.2, 1.0, 0.1, 0.0], [0.0, 0.2, 1.0, 0.3], [0.1, 0.0, 0.2, 1.0]])
    Ap = T @ lam @ np.linalg.inv(T)
    Bp = np.array([[0.5, 0.1, -0.4], [0.2, 0.4, -0.1], [0.1, -0.3, 0.2], [0.3, 0.2, -0.3]])
    Cp = gain * np.array([[1.0, 0.2, 0.0, 0.3], [0.1, 1.0, 0.4, 0.0], [0.5, 0.3, 0.2, 0.6]])
    Ac = np.diag([0.9, 0.8])
    Bc = np.eye(2)
    Cc = np.diag([0.12, 0.1]) / gain
    return SyntheticLoop(Ap, Bp, Cp, Ac, Bc, Cc)


def simulate_loop(loop: SyntheticLoop, n_samples: int, seed: int = 0, amp_u: float = 1.0,
                  amp_w: float = 1.0, meas_noise: float = 0.05, proc_noise: float = 0.05,
                  proc_pole: float = 0.9) -> tuple[Array, Array]:
    """eta (N, 3) = [w, u_e1, u_e2] uniform i.i.d.; nu (N, 5) = [z1, z2, y1, y2, y3] measured.

    Measurement noise (white, std meas_noise) is on y and enters the controllers; process noise is
    AR(1) with pole proc_pole on the plant state (std proc_noise of its driving noise).
    """
    rng = np.random.default_rng(seed)
    eta = np.column_stack([rng.uniform(-amp_w, amp_w, n_samples),
                           rng.uniform(-amp_u, amp_u, (n_samples, 2))])
    n_p, n_c = loop.Ap.shape[0], loop.Ac.shape[0]
    xp, xc, xn = np.zeros(n_p), np.zeros(n_c), np.zeros(n_p)
    e_m = meas_noise * rng.standard_normal((n_samples, 3))
    e_p = proc_noise * rng.standard_normal((n_samples, n_p))
    nu = np.empty((n_samples, 5))
    for t in range(n_samples):
        y = loop.Cp @ xp + e_m[t]
        nu[t, 2:] = y
        nu[t, :2] = -y[:2]
        uc = loop.Cc @ xc + eta[t, 1:]
        xc = loop.Ac @ xc + loop.Bc @ (-y[:2])
        xp = loop.Ap @ xp + loop.Bp[:, :2] @ uc + loop.Bp[:, 2] * eta[t, 0] + xn
        xn = proc_pole * xn + e_p[t]
    return eta, nu
