"""The plant's (DCS) side of gt's command path, as the emulator runs it: which offsets the plant applies.

Every sample the DCS reads what gt wrote (fuel and VIGV offsets, the heartbeat, the active flag) and its
own permissive. The applied offsets follow the written ones, clamped to +-the authority limits, only while

* gt's active flag is true and the permissive is true (only ``True`` counts),
* the heartbeat changed less than ``heartbeat_timeout_s`` before now (a heartbeat unchanged for exactly
  the timeout, to a nanosecond, has stalled; any new value is a change, so 2**32 - 1 -> 0 is one; the
  first value seen is not a change: a heartbeat must move once before gt gets authority), and
* both written offsets are finite numbers.

Otherwise the applied offsets ramp to zero. Either way an applied offset moves by at most rate * period per
sample (a remaining change within 1e-9 of that is made in full), so no step is ever larger than the ramp
limit: losing authority, getting it back (from wherever the applied offset is then) and a jump of the
written value are all ramps. This is the plant's own watchdog, written apart from the bridge's
`gt_plant.command` on purpose: the plant's limits must not share the code they guard against.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from gt_plant.errors import PlantError
from gt_unit.opcua import CommandLimits

__all__ = ["DcsGate", "DcsOutput"]

_STALL_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class DcsOutput:
    """The offsets the plant applies this sample, whether they follow gt's and why (not).

    ``reason`` is "following" (", clamped to the limits" when a written offset was beyond them) or what
    keeps the plant from following ("; "-joined when several); ``clamped`` says a written offset was clamped.
    """

    applied_fuel: float
    applied_vigv: float
    following: bool
    reason: str
    clamped: bool = False

    @property
    def fuel_offset(self) -> float:
        """``applied_fuel`` (the name of the echo tag's quantity)."""
        return self.applied_fuel

    @property
    def vigv_offset(self) -> float:
        """``applied_vigv``."""
        return self.applied_vigv


class DcsGate:
    """The DCS's command gate and heartbeat watchdog (see the module docstring)."""

    def __init__(self, limits: CommandLimits, sample_period_s: float, heartbeat_timeout_s: float) -> None:
        period = _positive(sample_period_s, "sample_period_s")
        self._timeout = _positive(heartbeat_timeout_s, "heartbeat_timeout_s")
        self._limit = (_limit(limits, "fuel_offset_pct"), _limit(limits, "vigv_offset_deg"))
        self._step = (_limit(limits, "fuel_rate_pct_per_s") * period, _limit(limits, "vigv_rate_deg_per_s") * period)
        self._applied = (0.0, 0.0)
        self._following = False
        self._drops = 0
        self._t: float | None = None
        self._beat: int | None = None
        self._beat_t: float | None = None

    @property
    def applied(self) -> tuple[float, float]:
        """The applied fuel [%] and VIGV [deg] offsets of the last step."""
        return self._applied

    @property
    def following(self) -> bool:
        return self._following

    @property
    def drops(self) -> int:
        """How often the plant stopped following gt."""
        return self._drops

    @property
    def step_max(self) -> tuple[float, float]:
        """The largest change per sample of the applied fuel and VIGV offsets (rate * period)."""
        return self._step

    def step(self, t_s: float, written_fuel: Any, written_vigv: Any, active: Any, permissive: Any,
             heartbeat: Any) -> DcsOutput:
        """One sample at time ``t_s`` [s] (never going back) with the tag values as the DCS reads them."""
        if not _finite(t_s) or (self._t is not None and t_s < self._t):
            raise PlantError(f"t_s must be a finite time not before the previous step ({self._t}), got {t_s!r}")
        self._t = float(t_s)
        why = self._refusals(written_fuel, written_vigv, active, permissive, self._watch(self._t, heartbeat))
        following = not why
        targets, clamped = (0.0, 0.0), False
        if following:
            targets = tuple(min(lim, max(-lim, float(w))) for lim, w in zip(self._limit, (written_fuel, written_vigv)))
            clamped = targets != (float(written_fuel), float(written_vigv))
        self._applied = tuple(_ramp(a, g, s) for a, g, s in zip(self._applied, targets, self._step))
        self._drops += self._following and not following
        self._following = following
        reason = ("following, clamped to the limits" if clamped else "following") if following else "; ".join(why)
        return DcsOutput(self._applied[0], self._applied[1], following, reason, clamped)

    def _watch(self, t: float, heartbeat: Any) -> str | None:
        """Note a changed heartbeat; what is wrong with it, or None while it lives."""
        if isinstance(heartbeat, bool) or not isinstance(heartbeat, numbers.Integral):
            return f"heartbeat unreadable ({heartbeat!r})" if self._beat_t is None else self._stalled(t)
        heartbeat = int(heartbeat)
        if self._beat is not None and heartbeat != self._beat:
            self._beat_t = t
        self._beat = heartbeat
        return self._stalled(t)

    def _stalled(self, t: float) -> str | None:
        if self._beat_t is None:
            return "heartbeat never changed"
        age = t - self._beat_t
        if age + _STALL_TOLERANCE_S >= self._timeout:
            return f"heartbeat stalled for {age:.3f} s (timeout {self._timeout:g} s)"
        return None

    @staticmethod
    def _refusals(fuel: Any, vigv: Any, active: Any, permissive: Any, heartbeat: str | None) -> list[str]:
        why = []
        if active is not True:
            why.append("gt not active")
        if permissive is not True:
            why.append("permissive off")
        if heartbeat:
            why.append(heartbeat)
        if not (_finite(fuel) and _finite(vigv)):
            why.append(f"written offsets not finite (fuel {fuel!r}, vigv {vigv!r})")
        return why


def _ramp(applied: float, target: float, step: float) -> float:
    if abs(target - applied) <= step * (1.0 + 1e-9):
        return target
    return applied + math.copysign(step, target - applied)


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
