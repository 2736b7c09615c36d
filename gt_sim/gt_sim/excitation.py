"""Identification excitation settings (uniform i.i.d., held over one sample period).

Chapter 3 (3.6.1): r_e(t) = i.i.d. U[-4, 4] % on the speed reference.
Chapter 5 (5.4): additive uniform excitation on both controller outputs (~5 % of their steady
value) and a load disturbance Ω_d (~5 % of maximum power).

Amplitudes are half-widths of the uniform distribution:
  speed_ref  [% rated speed]                      -> r_e  = speed_ref * U(-1, 1)
  fuel       [fraction of the steady fuel command] -> u_e1 = fuel * ū * U(-1, 1)      (% span)
  vigv       [fraction of the steady VIGV angle]   -> u_e2 = vigv * θ̄ * U(-1, 1)      (deg)
  load       [fraction of Ω_MAX]                   -> Ω_d  = load * Ω_MAX * U(-1, 1)  (MW)
ū, θ̄ are the trim values at the current load set point.  A zero amplitude switches a channel off.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ExcitationConfig", "EXCITATION_OFF", "CHAPTER3", "CHAPTER5"]


@dataclass(frozen=True)
class ExcitationConfig:
    speed_ref: float = 0.0
    fuel: float = 0.0
    vigv: float = 0.0
    load: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed_ref", "fuel", "vigv", "load"):
            v = getattr(self, name)
            if not math.isfinite(float(v)):
                raise ValueError(f"ExcitationConfig.{name} must be finite, got {v!r}")
            if v < 0.0:
                raise ValueError(f"ExcitationConfig.{name} is a half-width and must be >= 0, got {v}")
        if self.speed_ref > 10.0:
            raise ValueError("ExcitationConfig.speed_ref above 10 % of rated speed is not a safe experiment")
        for name in ("fuel", "vigv", "load"):
            if getattr(self, name) > 0.5:
                raise ValueError(f"ExcitationConfig.{name} above 0.5 (50 %) is not a safe experiment")

    @property
    def active(self) -> bool:
        return any(getattr(self, n) > 0.0 for n in ("speed_ref", "fuel", "vigv", "load"))


EXCITATION_OFF = ExcitationConfig()
CHAPTER3 = ExcitationConfig(speed_ref=4.0)
CHAPTER5 = ExcitationConfig(fuel=0.05, vigv=0.05, load=0.05)
