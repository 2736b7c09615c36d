"""The controller the valve monitor is told about: the fuel path in use, sent again whenever the design or
the schedule point changes (no ROS).

The supervisor counts the designs installed and the points taken (`OuterLoop.design_serial` /
``point_serial``); a (design, point) pair not sent yet is a change, and its fuel path (`fuel_path`) goes out
on ``/gt/control/controller`` for the valve monitor's known loop. A controller that sees more than the speed
has no such path: the change carries None, and the valve cannot be judged while the loop is ACTIVE.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .fuel_path import FuelPath, fuel_path
from .supervisor import OuterLoop, SupervisorConfig

__all__ = ["ControllerChange", "ControllerFeed"]


@dataclass(frozen=True)
class ControllerChange:
    """A (design, point) not sent yet, its fuel path (None: the controller sees more than the speed) and the
    VIGV guard's note if it is new since the last change ("" otherwise)."""

    key: tuple[int, int]
    path: FuelPath | None
    vigv_note: str = ""


class ControllerFeed:
    """Remembers the (design, point) last sent and the VIGV guard note last told."""

    def __init__(self, cfg: SupervisorConfig) -> None:
        self._cfg = cfg
        self.key: tuple[int, int] | None = None
        self._vigv_note = ""

    def change(self, loop: OuterLoop, hold: int, load_fraction: float | None) -> ControllerChange | None:
        """The change since the last one, right after a tick of ``loop`` (None: nothing new, or no design or
        point yet). ``hold`` is the signal samples per controller step, ``load_fraction`` the filtered load."""
        key = (loop.design_serial, loop.point_serial)
        if loop.design is None or loop.point is None or key == self.key:
            return None
        self.key = key
        load = load_fraction if load_fraction is not None else math.nan
        path = fuel_path(loop.design, loop.applied_point, load, self._cfg, hold)
        note = ""
        if loop.vigv_note and loop.vigv_note != self._vigv_note:
            note = self._vigv_note = loop.vigv_note
        return ControllerChange(key, path, note)
