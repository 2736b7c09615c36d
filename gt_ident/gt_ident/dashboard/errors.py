"""The errors of the dashboard: every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["DashboardAccessError", "DashboardError", "DashboardServerError", "FleetError", "UsersFileError"]


class DashboardError(GtError):
    """A row that does not fit its stream (unknown stream or columns)."""


class DashboardServerError(GtError, RuntimeError):
    """The server could not start (e.g. the port is taken)."""


class FleetError(GtError):
    """Not a readable gt-fleet result folder."""


class DashboardAccessError(GtError):
    """The page may not be served as asked: an address off loopback without TLS and a login, a login
    without TLS, or a TLS / secret file that cannot be used. The message names what is missing."""


class UsersFileError(DashboardAccessError):
    """A users file (or cookie secret file) that cannot be used: readable by others than its owner, a
    malformed line, too few PBKDF2 iterations, or a user name / password that cannot be stored."""
