"""The bridge's side of the command path: what gt writes to the plant's command tags each sample, and when.

`CommandGate.step` runs once per sample. It writes the outer loop's offsets (fuel %, VIGV deg) only while
the controller is ACTIVE, the plant's permissive is on, a request has been given, is finite and is fresh
(``request_age_s`` at most ``max_request_age_s``); each offset is clamped to +-its authority limit and its
change per sample to rate * period (a remaining change within 1e-9 of that is made in full, so a ramp
ends on its target, not one rounding error short). Only ``True`` counts as ACTIVE or permissive. Otherwise it writes zero offsets with ``active`` False and forgets the
last offset, so the next activation starts from zero and ramps up (bumpless: the plant, which ramps its
applied offsets to zero itself when ``active`` drops, sees a ramp either way). A NaN or Inf in either
request refuses the whole command: a controller that computes NaN has lost its footing on both axes.

The heartbeat counts every step, active or not (UInt32: 2**32 - 1 is followed by 0), so the plant's
watchdog sees a living bridge; a bridge that hangs stops it and the plant drops gt's authority by itself.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from gt_plant.errors import PlantError
from gt_unit.opcua import CommandLimits

__all__ = ["HEARTBEAT_MODULO", "CommandGate", "GateCounts", "GateOutput"]

HEARTBEAT_MODULO = 2 ** 32
#: Default freshness bound of a request, in sample periods.
MAX_AGE_SAMPLES = 5


@dataclass(frozen=True)
class GateOutput:
    """What to write this sample: the offsets, the active flag, the heartbeat; which offset was clamped; why.

    ``reason`` is "writing" while active, else what keeps gt from writing ("; "-joined when several).
    """

    fuel_offset: float
    vigv_offset: float
    active: bool
    heartbeat: int
    clamped_fuel: bool
    clamped_vigv: bool
    reason: str


@dataclass(frozen=True)
class GateCounts:
    """Steps, active steps, clamps of each kind (limit: magnitude, rate: change per sample), refused (NaN/Inf)
    and stale requests, and drops (active to not active), for /diagnostics."""

    steps: int
    active_steps: int
    limit_fuel: int
    limit_vigv: int
    rate_fuel: int
    rate_vigv: int
    refused: int
    stale: int
    drops: int


class CommandGate:
    """Decides, sample by sample, the offsets gt writes to the plant (see the module docstring)."""

    def __init__(self, limits: CommandLimits, sample_period_s: float, *, max_request_age_s: float | None = None,
                 heartbeat_start: int = 0) -> None:
        self._period = _positive(sample_period_s, "sample_period_s")
        self._limit = (_limit(limits, "fuel_offset_pct"), _limit(limits, "vigv_offset_deg"))
        rates = (_limit(limits, "fuel_rate_pct_per_s"), _limit(limits, "vigv_rate_deg_per_s"))
        self._step_max = (rates[0] * self._period, rates[1] * self._period)
        self._max_age = (MAX_AGE_SAMPLES * self._period if max_request_age_s is None
                         else _positive(max_request_age_s, "max_request_age_s"))
        if isinstance(heartbeat_start, bool) or not isinstance(heartbeat_start, int) \
                or not 0 <= heartbeat_start < HEARTBEAT_MODULO:
            raise PlantError(f"heartbeat_start must be a UInt32, got {heartbeat_start!r}")
        self._heartbeat = heartbeat_start
        self._last = (0.0, 0.0)
        self._active = False
        self._n = dict.fromkeys(GateCounts.__dataclass_fields__, 0)

    @property
    def counts(self) -> GateCounts:
        return GateCounts(**self._n)

    @property
    def heartbeat(self) -> int:
        """The heartbeat last written (``heartbeat_start`` before the first step)."""
        return self._heartbeat

    @property
    def active(self) -> bool:
        return self._active

    @property
    def step_max(self) -> tuple[float, float]:
        """The largest change per sample of the fuel and VIGV offsets (rate * period)."""
        return self._step_max

    def step(self, request_fuel: float | None, request_vigv: float | None, controller_active: bool,
             permissive: bool, *, request_age_s: float = 0.0) -> GateOutput:
        """One sample: the outer loop's latest request, whether gt_control is ACTIVE and the plant permits."""
        self._heartbeat = (self._heartbeat + 1) % HEARTBEAT_MODULO
        self._n["steps"] += 1
        why = self._refusals(request_fuel, request_vigv, controller_active, permissive, request_age_s)
        if why:
            self._n["drops"] += self._active
            self._active, self._last = False, (0.0, 0.0)
            return GateOutput(0.0, 0.0, False, self._heartbeat, False, False, "; ".join(why))
        fuel, fuel_clamped = self._bounded(0, float(request_fuel), "fuel")
        vigv, vigv_clamped = self._bounded(1, float(request_vigv), "vigv")
        self._active, self._last = True, (fuel, vigv)
        self._n["active_steps"] += 1
        return GateOutput(fuel, vigv, True, self._heartbeat, fuel_clamped, vigv_clamped, "writing")

    def _refusals(self, fuel: Any, vigv: Any, controller_active: bool, permissive: bool, age: Any) -> list[str]:
        why = []
        if controller_active is not True:
            why.append("controller not active")
        if permissive is not True:
            why.append("plant permissive off")
        if fuel is None or vigv is None:
            why.append("no request from the outer loop")
        elif not (_finite(fuel) and _finite(vigv)):
            why.append(f"refused a non-finite request (fuel {fuel!r}, vigv {vigv!r})")
            self._n["refused"] += 1
        elif not (_finite(age) and age <= self._max_age):
            why.append(f"stale request (age {age!r} s > {self._max_age:g} s)")
            self._n["stale"] += 1
        return why

    def _bounded(self, axis: int, request: float, name: str) -> tuple[float, bool]:
        limit, step_max, last = self._limit[axis], self._step_max[axis], self._last[axis]
        target = min(limit, max(-limit, request))
        by_limit = target != request
        by_rate = abs(target - last) > step_max * (1.0 + 1e-9)     # no leftover step of a rounding error
        value = (last + math.copysign(step_max, target - last)) if by_rate else target
        self._n[f"limit_{name}"] += by_limit
        self._n[f"rate_{name}"] += by_rate
        return value, by_limit or by_rate


def _finite(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)


def _positive(x: Any, name: str) -> float:
    if not _finite(x) or x <= 0:
        raise PlantError(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


def _limit(limits: Any, name: str) -> float:
    x = getattr(limits, name, None)
    if not _finite(x) or x < 0:
        raise PlantError(f"limits.{name} must be a finite number >= 0, got {x!r}")
    return float(x)
