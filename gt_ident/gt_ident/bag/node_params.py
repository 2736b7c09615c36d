"""ROS parameters of the recorder and player (shell, rclpy): every parameter declared with a descriptor
(description, range or choices, read_only) and one on-set callback that applies a change or refuses it
with a reason -- never silently ignored.  Read-only and out-of-range values are refused by rclpy itself
from the descriptor; choices and the node's own checks are refused by the callback."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.node import Node

__all__ = ["Param", "declare_params", "check_choices", "on_set"]

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


@dataclass(frozen=True)
class Param:
    name: str
    default: object
    description: str
    read_only: bool = True
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


def _descriptor(p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(name=p.name, description=p.description, read_only=p.read_only)
    if isinstance(p.default, list):
        d.type = ParameterType.PARAMETER_STRING_ARRAY
    else:
        d.type = _TYPES[type(p.default)]
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    if p.lo is not None and isinstance(p.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi), step=0.0)]
    elif p.lo is not None and isinstance(p.default, int) and not isinstance(p.default, bool):
        d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
    return d


def declare_params(node: Node, params: Sequence[Param]) -> None:
    """Declare every parameter with its descriptor; ValueError (with the reason) when a value given at
    start is not one of its choices (rclpy checks ranges and types itself)."""
    for p in params:
        node.declare_parameter(p.name, p.default, _descriptor(p))
        why = check_choices(params, p.name, node.get_parameter(p.name).value)
        if why:
            raise ValueError(why)


def check_choices(params: Sequence[Param], name: str, value: object) -> str | None:
    """The reason a value is refused for its choices (None if it is one of them or there are none)."""
    spec = next((p for p in params if p.name == name), None)
    if spec is not None and spec.choices and value not in spec.choices:
        return f"{name} must be one of {list(spec.choices)}, got {value!r}"
    return None


def on_set(node: Node, params: Sequence[Param], check: Callable[[str, object], str | None],
           commit: Callable[[str, object], None]) -> None:
    """Register the on-set callback (after declaring): every change is checked first (``check`` returns
    None or the reason it refuses), then all are committed -- a refused set changes nothing."""

    def callback(changes) -> SetParametersResult:
        for c in changes:
            why = check_choices(params, c.name, c.value) or check(c.name, c.value)
            if why:
                node.get_logger().warn(f"parameter {c.name} := {c.value!r} refused: {why}")
                return SetParametersResult(successful=False, reason=why)
        for c in changes:
            commit(c.name, c.value)
            node.get_logger().info(f"parameter {c.name} := {c.value!r} applied")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
