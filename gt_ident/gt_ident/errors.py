"""The errors of gt_ident's unit floor (its data): every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["DataError"]


class DataError(GtError):
    """A data file that cannot be used as the profile describes it (the message says why)."""
