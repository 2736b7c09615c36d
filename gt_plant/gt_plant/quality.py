"""OPC UA status codes as gt reads them: Good, Uncertain or Bad, and whether a value may be used.

A status code is a UInt32 whose two top bits (30-31) give its severity: 00 Good, 01 Uncertain, 10 Bad
(11 is reserved and read as Bad, the safe side). The other bits (the sub-code, info bits, limit bits)
do not change whether gt uses a value. A DataValue without a status code is Good (OPC UA Part 4), so
``None`` reads as Good; an object with an int ``value`` (asyncua's ``ua.StatusCode``) reads as that int.
Uncertain values are used or treated as Bad by the profile's ``opcua.uncertain`` ("good" or "bad").
"""
from __future__ import annotations

import enum
from typing import Any

from gt_plant.errors import PlantError

__all__ = ["UNCERTAIN_POLICIES", "Quality", "code_of", "describe", "usable"]

#: What ``opcua.uncertain`` may say: Uncertain values count as "bad" (a missing sample) or as "good".
UNCERTAIN_POLICIES = ("bad", "good")
_MAX_CODE = 0xFFFFFFFF


def code_of(status: Any) -> int:
    """The status code as an int in [0, 2**32): an int, ``None`` (Good: 0) or an object with an int ``value``.

    Anything else (a negative or too large int, a bool, a float, a string) is a `PlantError`: a status
    code that cannot be read must not be guessed Good.
    """
    if status is None:
        return 0
    code = status if isinstance(status, int) else getattr(status, "value", status)
    if isinstance(code, bool) or not isinstance(code, int) or not 0 <= code <= _MAX_CODE:
        raise PlantError(f"an OPC UA status code is a UInt32, got {status!r}")
    return code


class Quality(enum.Enum):
    """The severity class of a status code; ``Quality(code)`` and ``Quality.of(code)`` both classify an int."""

    GOOD = "Good"
    UNCERTAIN = "Uncertain"
    BAD = "Bad"

    @classmethod
    def of(cls, status: Any) -> Quality:
        """The class of a status code (see `code_of` for what is accepted)."""
        severity = code_of(status) >> 30
        return cls.GOOD if severity == 0 else cls.UNCERTAIN if severity == 1 else cls.BAD

    @classmethod
    def _missing_(cls, value: object) -> Quality:
        return cls.of(value)


def usable(code: Any, uncertain: str) -> bool:
    """True when a value of this status may be used: Good always, Uncertain when ``uncertain`` is "good"."""
    if uncertain not in UNCERTAIN_POLICIES:
        raise PlantError(f"uncertain must be one of {list(UNCERTAIN_POLICIES)}, got {uncertain!r}")
    q = Quality.of(code)
    return q is Quality.GOOD or (q is Quality.UNCERTAIN and uncertain == "good")


def describe(code: Any) -> str:
    """The class and the code in hex, for logs and /diagnostics: ``"Bad (0x80000000)"``."""
    c = code_of(code)
    return f"{Quality.of(c).value} (0x{c:08X})"
