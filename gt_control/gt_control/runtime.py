"""Outer-loop controller stepper: the scaled K_p of 5.3 at run time.

One step, at the controller's sample time dt, with the schedule point (sigma, y_bar, W_y, W_u) of the
current load (Pi_O, Pi_I of (5.8) with sigma of (5.29) absorbed):

    y_g = (y - y_bar) / w_y                  (5.5)
    v   = C x + D y_g ;  x+ = A x + B y_g    (K_p)
    u_r = sigma * v / w_u                    (u_g = diag(sigma) v, u - u_bar = W_u^-1 u_g)
    u   = rate_limit(saturate(u_r))          (|u| <= u_max, |u_k - u_{k-1}| <= rate * dt)

u is the *additive* outer-loop command on [fuel demand, VIGV command].  Plain Python floats (the
controller is ~7 states, 1 input, 2 outputs), so a step costs microseconds and allocates little.
No anti-windup: saturation and rate limit are safety limits, and the supervisor owns the transitions.
"""
from __future__ import annotations

import math
from operator import mul
from typing import Sequence

import control
import numpy as np


class ControllerRuntime:
    """Stateful stepper for a discrete controller with output scaling, saturation and rate limit."""

    def __init__(self, K: control.StateSpace, u_max: Sequence[float], rate_max: Sequence[float],
                 u_min: Sequence[float] | None = None):
        dt = K.dt
        if dt is None or dt is True or not dt or dt <= 0:
            raise ValueError("controller must be discrete-time with a positive dt")
        mats = [np.asarray(M, dtype=float) for M in (K.A, K.B, K.C, K.D)]
        if not all(np.all(np.isfinite(M)) for M in mats):
            raise ValueError("controller matrices contain NaN or Inf")
        A, B, C, D = mats
        self.dt = float(dt)
        self.n, self.m, self.p = A.shape[0], B.shape[1], C.shape[0]
        if len(u_max) != self.p or len(rate_max) != self.p:
            raise ValueError(f"need {self.p} saturation and rate limits")
        u_min = [-float(v) for v in u_max] if u_min is None else [float(v) for v in u_min]
        if any(not (lo < 0.0 < hi) for lo, hi in zip(u_min, u_max)) or \
                any(not (r > 0) for r in rate_max):
            raise ValueError("need u_min < 0 < u_max (additive command) and rate_max > 0")
        self._AB = [list(map(float, r)) for r in np.hstack([A, B])]   # x+ = [A B] [x; y_g]
        self._CD = [list(map(float, r)) for r in np.hstack([C, D])]   # v  = [C D] [x; y_g]
        self.u_min = tuple(u_min)
        self.u_max = tuple(float(v) for v in u_max)
        self.du_max = tuple(float(r) * self.dt for r in rate_max)
        self.x = [0.0] * self.n
        self.u = [0.0] * self.p
        self._y_bar = [0.0] * self.m
        self._inv_wy = [1.0] * self.m
        self._gain = [1.0] * self.p

    # ---------------------------------------------------------------- configuration
    def set_point(self, sigma: Sequence[float], y_bar: Sequence[float], w_y: Sequence[float],
                  w_u: Sequence[float]) -> None:
        """Scheduled scalings at the current load (see scaling.ScheduledPoint)."""
        self._y_bar = [float(v) for v in y_bar]
        self._inv_wy = [1.0 / float(v) for v in w_y]
        self._gain = [float(s) / float(w) for s, w in zip(sigma, w_u)]

    def reset(self) -> None:
        """Zero the controller state (the output keeps its value: transitions stay bumpless)."""
        self.x = [0.0] * self.n

    # ---------------------------------------------------------------- stepping
    def step(self, y: Sequence[float]) -> tuple[float, ...]:
        """One controller update; returns the additive command u (saturated and rate limited).

        Raises ValueError (state untouched) on a non-finite or wrongly sized measurement."""
        if len(y) != self.m or not all(math.isfinite(v) for v in y):
            raise ValueError(f"measurement must be {self.m} finite value(s), got {tuple(y)}")
        xy = self.x + [(y[j] - self._y_bar[j]) * self._inv_wy[j] for j in range(self.m)]
        v = [sum(map(mul, r, xy)) for r in self._CD]
        self.x = [sum(map(mul, r, xy)) for r in self._AB]
        return self._limit([g * vi for g, vi in zip(self._gain, v)])

    def ramp_to_zero(self) -> tuple[float, ...]:
        """Move the command towards 0 at the rate limit (fallback / bypass); state untouched."""
        return self._limit([0.0] * self.p)

    def _limit(self, target: list[float]) -> tuple[float, ...]:
        out = []
        for i, t in enumerate(target):
            if not math.isfinite(t):
                t = 0.0
            t = min(max(t, self.u_min[i]), self.u_max[i])
            prev = self.u[i]
            d = self.du_max[i]
            if abs(t - prev) > d * (1.0 + 1e-9):      # (tolerance: a ramp lands exactly on t)
                t = prev + d if t > prev else prev - d
            out.append(t)
        self.u = out
        return tuple(out)

    @property
    def at_zero(self) -> bool:
        return all(v == 0.0 for v in self.u)
