"""What goes wrong between gt and a plant's OPC UA server, as `gt_unit.errors.GtError` subclasses."""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["PlantError", "CertificateError", "PlantConnectionError", "PlantUsersError"]


class PlantError(GtError):
    """A plant connection that cannot be used as configured; the message says which setting and why."""


class CertificateError(PlantError):
    """A certificate, key or trust list that cannot be used (missing, unreadable, not trusted, bad mode)."""


class PlantConnectionError(PlantError, RuntimeError):
    """The plant's server refused or lost the session (the environment failed, not the configuration alone)."""


class PlantUsersError(PlantError):
    """An OPC UA server's users file that cannot be used (bad entry, duplicate name, unreadable password)."""
