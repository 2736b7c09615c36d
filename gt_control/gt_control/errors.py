"""The errors of the outer loop: every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["H2AssumptionError", "H2SynthesisError", "PlantRecordError", "RateError"]


class H2AssumptionError(GtError):
    """The generalized plant violates one of Assumptions 7-11 (or is not a discrete plant)."""


class H2SynthesisError(GtError, RuntimeError):
    """A Riccati equation had no stabilizing solution (numerically)."""


class RateError(GtError):
    """The design period is not an integer multiple of the signal period."""


class PlantRecordError(GtError):
    """A plant record is malformed (shapes, non-finite values, bad partition)."""
