"""What a reader of one unit's source (bag, CSV, Parquet) hands to `gt_ident.data` (no ROS).

A reader finds the profile's roles in its source and returns them as `SourceColumns`: the raw values
by role in the profile's units, on the source's time stamps, with gt's sample index where the source has
one, the rows every role had a sample in (a join) and the problems the reader found. `gt_ident.data`
converts and checks them once (`gt_ident.data.assemble`). `DataError` and `DataIssue` live here so that
readers and `data` share them without importing each other.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
from gt_ident.errors import DataError

__all__ = ["DataError", "DataIssue", "SourceColumns"]


@dataclass(frozen=True)
class DataIssue:
    """One kind of problem found in the data: ``count`` occurrences, the first at time ``first_t`` [s]."""

    kind: str        # gap, duplicate, non_monotone, irregular, non_finite, out_of_range, unmatched
    role: str        # the signal role, or "time"
    count: int
    first_t: float
    detail: str

    def describe(self) -> str:
        return f"{self.kind} ({self.role}): {self.count}x, first at t = {self.first_t:.3f} s; {self.detail}"


@dataclass(frozen=True)
class SourceColumns:
    """A source's rows: ``t`` [s], ``raw`` role -> values in the profile's units, ``index`` gt's
    sample_index (None: segment by the stamps), ``issues`` the reader found, ``present`` the rows every role
    had a sample in (None: all)."""

    source: str
    t: np.ndarray
    raw: Mapping[str, np.ndarray]
    index: np.ndarray | None = None
    issues: tuple[DataIssue, ...] = ()
    present: np.ndarray | None = None
