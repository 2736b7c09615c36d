"""The errors of chapter 3 (closed-loop Hammerstein identification, valve health): every one a
`gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["GridError", "IdentificationError", "ReductionError", "SpectralError"]


class IdentificationError(GtError):
    """Raised for data or settings from which no trustworthy Hammerstein model can be built:
    too short, non-finite, controller output outside the basis grid, not persistently exciting
    (rank test), unstable/degenerate estimates. A model is never returned in these cases."""


class GridError(GtError):
    """The basis grid is malformed or does not cover the data."""


class ReductionError(GtError):
    """Model reduction impossible (e.g. more unstable poles than the target order)."""


class SpectralError(GtError):
    """Signals unusable for spectral estimation (too short, non-finite, mismatched, constant)."""
