"""Fuel control valve: nominal static map f0, sulphur contamination Δf (3.38), f = f0 - Δf.

The valve command u is in % of span (0..100); the effective flow area w is normalised 0..1.
Only the *static* map lives here.  All dynamics (positioner, fuel-system lag, combustor
delay) are applied downstream of w in the simulator, so that the true structure seen by
chapter 3's identification is "static nonlinearity, then linear dynamics" (Hammerstein,
Fig. 3.2, (3.1)-(3.2)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ValveParams",
    "DEFAULT_VALVE",
    "Contamination",
    "DEFAULT_CONTAMINATION",
    "f0",
    "df0",
    "delta_f",
    "f",
    "f_scalar",
    "invert_f",
]


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(float(v)):
            raise ValueError(f"{name} must be finite, got {v!r}")


@dataclass(frozen=True)
class ValveParams:
    """Nominal valve f0(u) = sum_{p=1..4} alpha_p x^p with x = u/100 (3.38, top line).

    alpha are the coefficients on the normalised command x in [0, 1]; the defaults give
    f0(0) = 0, f0(100) = 1, slope 0.3 at x = 0, a shallow middle (0.8 near x = 0.55, where
    the 70 % load operating point sits) and 3.0 at x = 1.  With the dissertation's deposit
    (kappa = [0.02, 0.03], c = [55, 60], sigma = [20, 10]) this makes a ~10 % local loss of
    flow area and a near-flat stretch of f around 52..58 % span (Fig. 3.4's effect).
    tau_pos_s is the positioner time constant (applied after the static map).
    """

    alpha: tuple[float, float, float, float] = (0.3, 0.7886, -1.2747, 1.1861)
    tau_pos_s: float = 0.05

    def __post_init__(self) -> None:
        if len(self.alpha) != 4:
            raise ValueError("ValveParams.alpha needs exactly 4 coefficients (4th-order f0)")
        _finite("ValveParams.alpha", *self.alpha)
        _finite("ValveParams.tau_pos_s", self.tau_pos_s)
        if self.tau_pos_s <= 0.0:
            raise ValueError("ValveParams.tau_pos_s must be > 0")
        x = np.linspace(0.0, 1.0, 1001)
        a1, a2, a3, a4 = self.alpha
        slope = a1 + 2 * a2 * x + 3 * a3 * x**2 + 4 * a4 * x**3
        if np.any(slope <= 0.0):
            raise ValueError("ValveParams.alpha must give a strictly increasing f0 on [0, 100] % span")


DEFAULT_VALVE = ValveParams()


@dataclass(frozen=True)
class Contamination:
    """Local sulphur deposits: Δf(u) = scale * Σ_i κ_i exp(-(u - c_i)² / σ_i)   (3.38).

    c_i in % span, σ_i in (% span)² as written in (3.38) (the exponent divides by σ_i, not
    σ_i²), κ_i in units of normalised flow area.  Defaults are the dissertation's values.
    """

    kappa: tuple[float, ...] = (0.02, 0.03)
    c: tuple[float, ...] = (55.0, 60.0)
    sigma: tuple[float, ...] = (20.0, 10.0)
    scale: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "kappa", tuple(float(v) for v in self.kappa))
        object.__setattr__(self, "c", tuple(float(v) for v in self.c))
        object.__setattr__(self, "sigma", tuple(float(v) for v in self.sigma))
        n = len(self.kappa)
        if n == 0 or len(self.c) != n or len(self.sigma) != n:
            raise ValueError("Contamination: kappa, c and sigma must be non-empty and of equal length")
        _finite("Contamination.kappa", *self.kappa)
        _finite("Contamination.c", *self.c)
        _finite("Contamination.sigma", *self.sigma)
        _finite("Contamination.scale", self.scale)
        if any(k < 0.0 for k in self.kappa):
            raise ValueError("Contamination.kappa must be >= 0 (deposits reduce the flow area)")
        if any(s <= 0.0 for s in self.sigma):
            raise ValueError("Contamination.sigma (width) must be > 0")
        if self.scale < 0.0:
            raise ValueError("Contamination.scale must be >= 0")


DEFAULT_CONTAMINATION = Contamination()


def f0(u: np.ndarray | float, p: ValveParams = DEFAULT_VALVE) -> np.ndarray:
    """Nominal effective flow area f0(u), u in % span (vectorised)."""
    x = np.asarray(u, dtype=float) / 100.0
    a1, a2, a3, a4 = p.alpha
    return x * (a1 + x * (a2 + x * (a3 + x * a4)))


def df0(u: np.ndarray | float, p: ValveParams = DEFAULT_VALVE) -> np.ndarray:
    """Derivative df0/du per % span (vectorised)."""
    x = np.asarray(u, dtype=float) / 100.0
    a1, a2, a3, a4 = p.alpha
    return (a1 + x * (2 * a2 + x * (3 * a3 + x * 4 * a4))) / 100.0


def delta_f(u: np.ndarray | float, cont: Contamination | None = DEFAULT_CONTAMINATION) -> np.ndarray:
    """Contamination loss Δf(u) (3.38); zero if cont is None."""
    uu = np.asarray(u, dtype=float)
    out = np.zeros_like(uu)
    if cont is None:
        return out
    for k, c, s in zip(cont.kappa, cont.c, cont.sigma):
        out = out + k * np.exp(-((uu - c) ** 2) / s)
    return cont.scale * out


def f(u: np.ndarray | float, p: ValveParams = DEFAULT_VALVE,
      cont: Contamination | None = None) -> np.ndarray:
    """Actual static valve map f(u) = f0(u) - Δf(u) (3.38)."""
    return f0(u, p) - delta_f(u, cont)


def f_scalar(u: float, alpha: tuple[float, float, float, float],
             cont: Contamination | None) -> tuple[float, float]:
    """Fast scalar version for the simulator: returns (f0(u), Δf(u)) as Python floats."""
    x = u * 0.01
    a1, a2, a3, a4 = alpha
    nominal = x * (a1 + x * (a2 + x * (a3 + x * a4)))
    if cont is None:
        return nominal, 0.0
    d = 0.0
    for k, c, s in zip(cont.kappa, cont.c, cont.sigma):
        d += k * math.exp(-((u - c) ** 2) / s)
    return nominal, cont.scale * d


def invert_f(w: float, p: ValveParams = DEFAULT_VALVE, cont: Contamination | None = None) -> float:
    """Smallest u in [0, 100] with f(u) = w (used by the trim).  Raises if w is out of reach."""
    if not math.isfinite(w):
        raise ValueError(f"invert_f: w must be finite, got {w!r}")
    grid = np.linspace(0.0, 100.0, 20001)
    fv = f(grid, p, cont)
    idx = np.nonzero(fv >= w)[0]
    if w < fv[0] or idx.size == 0:
        raise ValueError(f"invert_f: flow area {w:.4f} outside the valve's range [{fv[0]:.4f}, {fv.max():.4f}]")
    i = int(idx[0])
    if i == 0:
        return 0.0
    lo, hi = grid[i - 1], grid[i]
    for _ in range(60):  # bisection on the bracketing cell
        mid = 0.5 * (lo + hi)
        fm = float(f(mid, p, cont))
        if fm >= w:
            hi = mid
        else:
            lo = mid
    return float(0.5 * (lo + hi))
