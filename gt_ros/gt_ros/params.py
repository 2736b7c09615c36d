"""Parameter descriptors: every gt parameter is declared with a description, its range and read-only flag."""
from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter

from gt_ros.spec import RESTART, ParamSpec, description

__all__ = ["RESTART", "describe", "descriptor"]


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


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The descriptor ``spec`` is declared with: `describe` of its description (with the restart note), range
    and read-only flag; its name; its choices as additional constraints; the type of its default (as rclpy
    infers it from the declared value)."""
    d = describe(description(spec), spec.lo, spec.hi, spec.read_only, spec.integer)
    d.name = spec.name
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.default is not None:
        d.type = Parameter.Type.from_parameter_value(spec.default).value
    return d
