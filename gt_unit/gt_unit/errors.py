"""What goes wrong in gt, as exceptions: one root, `GtError`, and the errors of gt_unit.

Every error gt raises on purpose is a `GtError` (a ValueError: the input, a file or a setting, cannot be
used as given), so a caller can catch all of gt's documented errors at once; each package and subpackage
defines its own in its ``errors`` module. Errors that say the environment failed (a server that cannot
start, a worker that died) are also RuntimeErrors.
"""
from __future__ import annotations

__all__ = ["FileRefused", "GtError", "ProfileError", "UnitError"]


class GtError(ValueError):
    """Root of every error gt raises on purpose: the message says what cannot be used and why."""


class ProfileError(GtError):
    """A unit profile that cannot be used; the message names the file and the offending key."""


class UnitError(GtError):
    """An unknown unit, a unit of the wrong quantity, or a relative unit without its rated value."""


class FileRefused(GtError):
    """A configured file (certificate, key, password file) that cannot be read: the message names it and why."""
