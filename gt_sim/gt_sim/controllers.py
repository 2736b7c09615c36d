"""Existing decentralised controllers C11 (speed -> fuel demand) and C22 (T5 -> VIGV).

Both are PI controllers with a first-order roll-off, discretised exactly (ZOH) so the
discrete controllers are strictly proper, as chapter 3 (3.4) and chapter 5 (Fig. 5.1)
assume:

    C(s) = Kp (1 + 1/(Ti s)) / (Tf s + 1) = Kp [ 1/(Ti s) + (1 - Tf/Ti)/(Tf s + 1) ]
    C(z) = Kp [ Ts/(Ti (z - 1)) + (1 - Tf/Ti)(1 - a)/(z - a) ],   a = exp(-Ts/Tf).

`c11(dt)` / `c22(dt)` return these as `control.TransferFunction` (needed by the
closed-loop identification, K(q) in (3.4)); `PIStepper` is the float-only stepper the
simulator runs, with exactly the same difference equations (integrator + filter states).
python-control is imported by `pi_tf` alone: the simulator node needs only the stepper, and python-control
(with the matplotlib it loads) would be most of the node's start-up time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import control

__all__ = ["PIDesign", "C11_DESIGN", "C22_DESIGN", "pi_tf", "c11", "c22", "PIStepper"]


@dataclass(frozen=True)
class PIDesign:
    """Continuous PI + roll-off design.  kp in output units per input unit."""

    kp: float
    ti_s: float
    tf_s: float

    def __post_init__(self) -> None:
        for name in ("kp", "ti_s", "tf_s"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"PIDesign.{name} must be finite")
        if self.ti_s <= 0.0 or self.tf_s <= 0.0:
            raise ValueError("PIDesign: ti_s and tf_s must be > 0")


# Speed governor: % span of fuel command per % speed error.  Crossover ~0.45 rad/s at 70 % load,
# phase margin ~50 deg: reasonable, deliberately not aggressive (leaves room for an outer loop).
C11_DESIGN = PIDesign(kp=1.2, ti_s=4.0, tf_s=0.2)
# T5 regulator: deg of VIGV per K of T5 error; negative because opening the vanes (more air)
# lowers T5.  Slow (thermocouple 2.5 s + radiation shield 15 s in the loop).
C22_DESIGN = PIDesign(kp=-0.25, ti_s=8.0, tf_s=0.5)


def _coeffs(d: PIDesign, dt: float) -> tuple[float, float, float]:
    """(integrator gain per sample, filter pole a, filter input gain) of the ZOH discretisation."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"sample time must be finite and > 0, got {dt!r}")
    a = math.exp(-dt / d.tf_s)
    gi = dt / d.ti_s
    gf = (1.0 - d.tf_s / d.ti_s) * (1.0 - a)
    return gi, a, gf


def pi_tf(d: PIDesign, dt: float) -> control.TransferFunction:
    """Discrete, strictly proper C(z) of a PIDesign (ZOH, see module docstring)."""
    import control

    gi, a, gf = _coeffs(d, dt)
    # Kp [ gi (z - a) + gf (z - 1) ] / ((z - 1)(z - a))
    num = [d.kp * (gi + gf), -d.kp * (gi * a + gf)]
    den = [1.0, -(1.0 + a), a]
    return control.TransferFunction(num, den, dt)


def c11(dt: float) -> control.TransferFunction:
    """C11(z): speed error [% rated] -> fuel demand [% span]; discrete, strictly proper."""
    return pi_tf(C11_DESIGN, dt)


def c22(dt: float) -> control.TransferFunction:
    """C22(z): T5 error (T5_ref - T5) [K] -> VIGV command [deg]; discrete, strictly proper."""
    return pi_tf(C22_DESIGN, dt)


class PIStepper:
    """Float-only realisation of `pi_tf`: y(k) = Kp (xi(k) + xf(k)), then states advance with e(k).

    Strict properness: `output()` at sample k depends only on e(0..k-1).  `update(e, freeze)`
    advances the states; freeze=True holds the integrator (anti-windup while saturated).
    """

    __slots__ = ("kp", "gi", "a", "gf", "xi", "xf")

    def __init__(self, d: PIDesign, dt: float) -> None:
        self.kp = d.kp
        self.gi, self.a, self.gf = _coeffs(d, dt)
        self.xi = 0.0
        self.xf = 0.0

    def reset(self) -> None:
        self.xi = 0.0
        self.xf = 0.0

    def output(self) -> float:
        return self.kp * (self.xi + self.xf)

    def update(self, e: float, freeze: bool = False) -> None:
        if not freeze:
            self.xi += self.gi * e
        self.xf = self.a * self.xf + self.gf * e
