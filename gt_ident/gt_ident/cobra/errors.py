"""The errors of chapter 5 (COBRA, generalized plants): every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["CobraError", "GeneralizedPlantError"]


class CobraError(GtError):
    """Data or settings from which COBRA cannot produce a trustworthy model."""


class GeneralizedPlantError(GtError):
    """Raised for data or parameters from which no generalized plant can be built."""
