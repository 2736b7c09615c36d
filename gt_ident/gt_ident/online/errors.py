"""The errors of the online identification: every one a `gt_unit.errors.GtError`."""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["DecimationError", "WorkerDied"]


class DecimationError(GtError):
    """The model period cannot be reached from the signal period (see `gt_ident.online.decimate.rate_ratio`)."""


class WorkerDied(GtError, RuntimeError):
    """The worker process ended while a call was in flight (it is restarted for the next call)."""
