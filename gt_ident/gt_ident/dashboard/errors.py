"""The errors of the dashboard: every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["DashboardError", "DashboardServerError", "FleetError"]


class DashboardError(GtError):
    """A row that does not fit its stream (unknown stream or columns)."""


class DashboardServerError(GtError, RuntimeError):
    """The server could not start (e.g. the port is taken)."""


class FleetError(GtError):
    """Not a readable gt-fleet result folder."""
