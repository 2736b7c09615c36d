"""The plant family the outer loop is designed on: one plant per load bin of the unit, at its design period
(no ROS).

A plant comes from ``/gt/ident/plant`` or a model file; a newer plant of a bin replaces the older one. A
plant outside the unit's operating range, or identified at another sample period than the loop's design
period, is refused with the reason (`PlantRecordError`).
"""
from __future__ import annotations

from pathlib import Path

from gt_unit.profile import UnitProfile

from .errors import PlantRecordError
from .plant_io import PlantRecord, load_family

__all__ = ["PlantFamily"]


class PlantFamily:
    """The plants kept, by the centre of their load bin."""

    def __init__(self, profile: UnitProfile, design_dt: float) -> None:
        self.profile = profile
        self.design_dt = design_dt
        self._plants: dict[float, PlantRecord] = {}

    def __len__(self) -> int:
        return len(self._plants)

    def records(self) -> list[PlantRecord]:
        """The plants kept, one per bin, in the order their bins were first filled."""
        return list(self._plants.values())

    def bin(self, load_fraction: float) -> float:
        """The centre of the load bin of ``load_fraction``; PlantRecordError outside the operating range."""
        b = self.profile.load_bin(float(load_fraction))
        if b is None:
            lo, hi = self.profile.operating_range
            raise PlantRecordError(f"load {load_fraction:.3f} outside the unit's operating range [{lo:g}, {hi:g}]")
        return b

    def is_new(self, load_fraction: float) -> bool:
        """True if no plant is kept in the bin of ``load_fraction`` (PlantRecordError outside the range)."""
        return self.bin(load_fraction) not in self._plants

    def keep(self, r: PlantRecord) -> None:
        """Keep ``r`` in its bin (replacing the plant there); PlantRecordError on another sample period or
        outside the operating range, and nothing changes."""
        if abs(r.dt - self.design_dt) > 1e-6 * self.design_dt:
            raise PlantRecordError(f"plant at load {r.load_fraction:.3f} has dt {r.dt:g} s, the outer loop is "
                                   f"designed at {self.design_dt:g} s (outer_loop_period_s)")
        self._plants[self.bin(r.load_fraction)] = r

    def load(self, path: str | Path) -> None:
        """Keep every plant of a model file (`plant_io.save_family`); PlantRecordError on the first one refused
        (those before it stay kept)."""
        for r in load_family(path):
            self.keep(r)
