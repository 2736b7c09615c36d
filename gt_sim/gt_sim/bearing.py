"""Bearing / lube-oil thermal sub-model for archival data (4.5.2).

Inputs  u = [N_GP (% rated), GV_C (VIGV command, deg), P_L (lube-oil pressure, kPa)]
Outputs y = [T_BRG23 (radial GP 2/3 bearing, K), T_GPTHRUST (GP thrust bearing, K)]

Linear, slow, coupled, third order (the dissertation identifies n = 3):
  x1' = (g_n N_GP - x1) / tau_s                                  frictional heating (hours)
  x2'' + 2 zeta omega x2' + omega^2 x2 = omega^2 (g_gv GV_C + g_pl P_L)
                                                                 oil-cooler / thrust-load loop,
                                                                 underdamped near 1e-4 rad/s
  T_BRG23    = T_amb + x1        + c12 x2
  T_GPTHRUST = T_amb + c21 x1    + x2
So N_GP dominates at low frequency while GV_C and P_L act through the underdamped mode
(Fig. 4.6).  `UNIT_BEARINGS` holds three units whose parameters differ.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

__all__ = ["BearingParams", "UNIT_BEARINGS", "continuous_ss", "discretize", "steady_state_x",
           "BearingStepper"]


@dataclass(frozen=True)
class BearingParams:
    t_amb_k: float = 313.0
    tau_s_h: float = 3.0          # heating time constant [h]
    omega_rad_s: float = 1.0e-4   # underdamped mode
    zeta: float = 0.3
    g_n: float = 0.5              # K per % N_GP
    g_gv: float = 0.25            # K per deg VIGV
    g_pl: float = -0.04           # K per kPa lube-oil pressure
    c12: float = 0.4
    c21: float = 0.7

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if not math.isfinite(float(v)):
                raise ValueError(f"BearingParams.{name} must be finite")
        if self.tau_s_h <= 0.0 or self.omega_rad_s <= 0.0:
            raise ValueError("BearingParams: tau_s_h and omega_rad_s must be > 0")
        if not (0.0 < self.zeta < 1.0):
            raise ValueError("BearingParams.zeta must be in (0, 1) (underdamped mode)")


UNIT_BEARINGS: tuple[BearingParams, BearingParams, BearingParams] = (
    BearingParams(),
    BearingParams(t_amb_k=316.0, tau_s_h=2.4, omega_rad_s=0.85e-4, zeta=0.22, g_n=0.55,
                  g_gv=0.30, g_pl=-0.05, c12=0.35, c21=0.8),
    BearingParams(t_amb_k=310.0, tau_s_h=4.0, omega_rad_s=1.25e-4, zeta=0.38, g_n=0.45,
                  g_gv=0.20, g_pl=-0.035, c12=0.5, c21=0.6),
)


def continuous_ss(p: BearingParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, y0) with x' = A x + B u, y = C x + y0 (time in seconds)."""
    ts = p.tau_s_h * 3600.0
    w, z = p.omega_rad_s, p.zeta
    a = np.array([[-1.0 / ts, 0.0, 0.0],
                  [0.0, 0.0, 1.0],
                  [0.0, -w * w, -2.0 * z * w]])
    b = np.array([[p.g_n / ts, 0.0, 0.0],
                  [0.0, 0.0, 0.0],
                  [0.0, w * w * p.g_gv, w * w * p.g_pl]])
    c = np.array([[1.0, p.c12, 0.0],
                  [p.c21, 1.0, 0.0]])
    y0 = np.array([p.t_amb_k, p.t_amb_k])
    return a, b, c, y0


def discretize(p: BearingParams, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation (Ad, Bd) for a step dt_s [s]."""
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError("discretize: dt_s must be finite and > 0")
    a, b, _, _ = continuous_ss(p)
    m = np.zeros((6, 6))
    m[:3, :3] = a * dt_s
    m[:3, 3:] = b * dt_s
    e = expm(m)
    return e[:3, :3], e[:3, 3:]


def steady_state_x(p: BearingParams, u: tuple[float, float, float]) -> np.ndarray:
    a, b, _, _ = continuous_ss(p)
    return np.linalg.solve(a, -b @ np.asarray(u, dtype=float))


class BearingStepper:
    """Float-only ZOH stepper used inside the turbine simulator (one call per sample)."""

    __slots__ = ("ad", "bd", "c", "y0", "x")

    def __init__(self, p: BearingParams, dt_s: float, u0: tuple[float, float, float]) -> None:
        ad, bd = discretize(p, dt_s)
        _, _, c, y0 = continuous_ss(p)
        self.ad = [list(map(float, r)) for r in ad]
        self.bd = [list(map(float, r)) for r in bd]
        self.c = [list(map(float, r)) for r in c]
        self.y0 = (float(y0[0]), float(y0[1]))
        self.x = [float(v) for v in steady_state_x(p, u0)]

    def output(self) -> tuple[float, float]:
        x, c = self.x, self.c
        return (self.y0[0] + c[0][0] * x[0] + c[0][1] * x[1],
                self.y0[1] + c[1][0] * x[0] + c[1][1] * x[1])

    def update(self, n: float, gv: float, pl: float) -> None:
        x, ad, bd = self.x, self.ad, self.bd
        self.x = [ad[i][0] * x[0] + ad[i][1] * x[1] + ad[i][2] * x[2]
                  + bd[i][0] * n + bd[i][1] * gv + bd[i][2] * pl for i in range(3)]
