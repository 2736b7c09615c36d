"""The errors of chapter 4 (segmented subspace identification): every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from typing import Any

from gt_unit.errors import GtError

__all__ = ["IdentifiabilityError"]


class IdentifiabilityError(GtError):
    """The data do not satisfy the rank conditions (4.41)/(4.42): no model is returned."""

    def __init__(self, message: str, test: Any = None) -> None:  # test: the failed identifiability.RankTest
        super().__init__(message)
        self.test = test
