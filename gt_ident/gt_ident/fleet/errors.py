"""The errors of gt-fleet: every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["EngineError", "FleetSpecError"]


class EngineError(GtError, RuntimeError):
    """The cluster cannot be reached or started."""


class FleetSpecError(GtError):
    """A fleet file that cannot be used."""
