"""Synthetic discrete generalized plants of the (5.7) shape for tests and benches.

Until the COBRA identification (gt_ident.cobra) delivers identified G_ell, the gt_control tests run on
a small physical caricature of the closed loop "turbine + existing decentralized PI controllers",
linearised at the load fraction Omega_bar and discretised (ZOH) at Ts = 0.25 s (the paper's rate):

    states  v (fuel valve), n (shaft speed), T (T5), p (P2), xi1 (speed PI), xi2 (T5 PI)  [order 6]
            order 5 drops the valve lag (v = fuel demand), order 4 also drops the P2 dynamics
            (p becomes a static output).
    w  = load disturbance Omega_d       (n_w = 1)
    u  = additive fuel / VIGV commands  (n_u = 2)
    z  = [speed error, T5 error]        (n_z = 2)
    y  = [N_GP, T5, P2]                 (n_y = 3)

Gains and time constants depend on the load (e.g. the T5 sensitivity to fuel falls with load), so the
family has genuinely different off-design plants. D11 = D22 = 0, D12 = 0, D21 = 0 (strictly proper).
"""
from __future__ import annotations

import control
import numpy as np

import sys
from pathlib import Path
_ROOT = Path(__file__).resolve().parents[2]
if str(_ROOT / "gt_control") not in sys.path:
    sys.path.insert(0, str(_ROOT / "gt_control"))

from gt_control.h2 import H2Plant  # noqa: E402

TS = 0.25
LOADS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def continuous_plant(load: float, order: int = 6):
    """Continuous (A, B, C, D) of the closed loop at load fraction `load`."""
    g_n = 0.6 + 0.6 * load          # speed gain of fuel
    g_T = 1.6 - 0.9 * load          # T5 gain of fuel
    h_T = 0.5 + 0.6 * load          # T5 reduction by VIGV opening
    e_T = 0.3                       # T5 drop with speed
    d = 0.3 + 0.2 * load            # speed damping
    M = 4.0                         # inertia
    tau_T = 1.2 - 0.4 * load
    tau_v = 0.4
    tau_p = 0.6
    c_nv = 0.1 * load               # speed effect of VIGV
    kp1, ki1 = 1.2, 0.35            # existing speed PI (N_GP -> fuel)
    kp2, ki2 = 0.4, 0.25            # existing T5 PI (T5 -> VIGV)
    # state order: v, n, T, p, xi1, xi2
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))            # [w, u1, u2]
    # fuel demand = -kp1 n + xi1 + u1 ;  vigv = kp2 T + xi2 + u2
    fuel_row = np.array([0, -kp1, 0, 0, 1, 0.0])
    vigv_row = np.array([0, 0, kp2, 0, 0, 1.0])
    A[0] = fuel_row / tau_v
    A[0, 0] -= 1 / tau_v
    B[0, 1] = 1 / tau_v
    A[1] = (g_n * np.eye(6)[0] - d * np.eye(6)[1] + c_nv * vigv_row) / M
    B[1, 0] = -1.0 / M
    B[1, 2] = c_nv / M
    A[2] = (g_T * np.eye(6)[0] - h_T * vigv_row - e_T * np.eye(6)[1] - np.eye(6)[2]) / tau_T
    B[2, 2] = -h_T / tau_T
    A[3] = (0.8 * np.eye(6)[1] + 0.5 * vigv_row + 0.4 * np.eye(6)[0] - np.eye(6)[3]) / tau_p
    B[3, 2] = 0.5 / tau_p
    A[4, 1] = -ki1
    A[5, 2] = ki2
    C = np.zeros((5, 6))
    C[0, 1] = 1.0                   # z1 speed error
    C[1, 2] = 1.0                   # z2 T5 error
    C[2, 1] = 1.0                   # y1 N_GP
    C[3, 2] = 1.0                   # y2 T5
    C[4, 3] = 1.0                   # y3 P2
    D = np.zeros((5, 3))
    keep = list(range(6))
    if order <= 5:                  # no valve lag: v = fuel demand (algebraic)
        A, B = _eliminate(A, B, 0, fuel_row, np.array([0, 1.0, 0]))
        C = np.delete(C, 0, axis=1)
        keep.remove(0)
    if order <= 4:                  # P2 static: p = its steady-state value given the states
        i = keep.index(3)           # (the small direct VIGV term is dropped so that D22 = 0)
        row = -A[i] / A[i, i]
        row[i] = 0.0
        C = C + np.outer(C[:, i], row)
        A = np.delete(np.delete(A, i, 0), i, 1)
        B = np.delete(B, i, 0)
        C = np.delete(C, i, 1)
    return A, B, C, D


def _eliminate(A, B, i, row, brow):
    """Replace state i by the algebraic relation x_i = row @ x + brow @ inputs."""
    row = row.copy()
    row[i] = 0.0
    A2 = A + np.outer(A[:, i], row)
    B2 = B + np.outer(A[:, i], brow)
    A2 = np.delete(np.delete(A2, i, 0), i, 1)
    B2 = np.delete(B2, i, 0)
    return A2, B2


def plant(load: float, order: int = 6, dt: float = TS) -> H2Plant:
    """Discrete generalized plant G_ell at the given load (ZOH)."""
    A, B, C, D = continuous_plant(load, order)
    sysd = control.c2d(control.ss(A, B, C, D), dt, method="zoh")
    return H2Plant.from_statespace(sysd, n_w=1, n_u=2, n_z=2, n_y=3)


def family(order: int = 6, loads=LOADS) -> list[tuple[float, H2Plant]]:
    return [(float(L), plant(L, order)) for L in loads]
