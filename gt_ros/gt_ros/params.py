"""Parameter descriptors: every gt parameter is declared with a description, its range and read-only flag."""
from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

#: Appended to the description of a parameter that needs a restart.
RESTART = " (read-only: needs a restart)"


def describe(text: str, lo: float | None = None, hi: float | None = None, read_only: bool = False,
             integer: bool = False) -> ParameterDescriptor:
    """A parameter descriptor: description, optional range (integer or floating point), read-only flag."""
    d = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None and hi is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d
