"""The fuel path of the running outer loop, as the valve monitor needs it (no ROS).

While ACTIVE, unsaturated and not rate limited, the fuel command of the scaled K_p (5.3, runtime.py) is an
LTI filter of the speed measurement at one design and schedule point:

    x+ = A x + b y_g,   fuel = g (c x + d y_g),   y_g = (speed - y_bar) / w_y,   g = sigma_fuel / w_u,fuel

(the fuel row of K_p with the output scaling (5.29) and the scalings (5.5)), with the VIGV row's limits: while
the VIGV command saturates or is rate limited, the loop the valve sees is not the design's. The chapter-3 valve
monitor puts it inside its known loop (gt_ident.hammerstein.outer_loop); the node publishes it as
gt_interfaces/OuterController whenever the design or the schedule point changes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .design import OuterLoopDesign
from .scaling import ScheduledPoint
from .supervisor import SupervisorConfig


@dataclass(frozen=True)
class FuelPath:
    """The fuel row of the running controller from the speed, with its scalings and limits."""

    a: tuple[float, ...]          # A, n_x * n_x row major
    b: tuple[float, ...]          # (n_x,)
    c: tuple[float, ...]          # (n_x,) fuel row of C
    d: float                      # fuel entry of D
    y_bar: float
    w_y: float
    gain: float                   # sigma_fuel / w_u,fuel
    dt: float
    hold_factor: int              # signal samples per controller step
    load_fraction: float          # where the schedule point was taken
    u_min: float
    u_max: float
    rate_max: float
    vigv_min: float = -math.inf   # the VIGV command's limits (inf: the controller has no VIGV row)
    vigv_max: float = math.inf
    vigv_rate_max: float = math.inf
    vigv_gain: float = math.nan   # sigma_VIGV / w_u,VIGV at this point (NaN: the controller has no VIGV row)

    @property
    def n_x(self) -> int:
        return len(self.b)


def fuel_path(design: OuterLoopDesign, point: ScheduledPoint, load_fraction: float, cfg: SupervisorConfig,
              hold_factor: int = 1) -> FuelPath | None:
    """The fuel path of ``design`` at schedule ``point``; None if the controller sees more than the speed
    (then its fuel is not a SISO filter of the speed and the valve monitor cannot use it)."""
    K = design.controller
    if K.ninputs != 1 or len(point.y_bar) != 1:
        return None
    A, B, C, D = (np.asarray(M, dtype=float) for M in (K.A, K.B, K.C, K.D))
    return FuelPath(a=tuple(A.ravel()), b=tuple(B[:, 0]), c=tuple(C[0]), d=float(D[0, 0]),
                    y_bar=float(point.y_bar[0]), w_y=float(point.w_y[0]),
                    gain=float(point.sigma[0]) / float(point.w_u[0]), dt=float(design.dt),
                    hold_factor=int(hold_factor), load_fraction=float(load_fraction),
                    u_min=-float(cfg.u_max[0]), u_max=float(cfg.u_max[0]), rate_max=float(cfg.rate_max[0]),
                    vigv_gain=float(point.sigma[1]) / float(point.w_u[1]) if len(point.sigma) > 1 else math.nan,
                    **_vigv_limits(K.noutputs, cfg))


def _vigv_limits(n_outputs: int, cfg: SupervisorConfig) -> dict[str, float]:
    """The VIGV row's saturation and rate limit (output 2 of K_p); none (inf) for a fuel-only controller."""
    if n_outputs < 2 or len(cfg.u_max) < 2 or len(cfg.rate_max) < 2:
        return {}
    return {"vigv_min": -float(cfg.u_max[1]), "vigv_max": float(cfg.u_max[1]), "vigv_rate_max": float(cfg.rate_max[1])}
