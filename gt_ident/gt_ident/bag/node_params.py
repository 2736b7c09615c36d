"""ROS parameters of the recorder and player (shell, rclpy): every parameter declared with a descriptor
(description, range or choices, read_only) and one on-set callback that applies a change or refuses it
with a reason -- never silently ignored.  Read-only and out-of-range values are refused by rclpy itself
from the descriptor; choices and the node's own checks are refused by the callback."""
from __future__ import annotations

from typing import Callable, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from gt_ros.params import descriptor
from gt_ros.spec import ParamSpec, choice_refusal

__all__ = ["bag_param", "declare_params", "check_choices", "on_set"]


def bag_param(name: str, default: object, text: str, lo: float | None = None, hi: float | None = None, *,
              writable: bool = False, choices: tuple[str, ...] = ()) -> ParamSpec:
    """A recorder / player parameter: read at start (read-only, without the restart note) unless ``writable``;
    a range is an integer range for an integer default."""
    integer = isinstance(default, int) and not isinstance(default, bool)
    return ParamSpec(name, default, text, lo, hi, read_only=not writable, integer=integer, choices=choices,
                     restart_note=False)


def declare_params(node: Node, params: Sequence[ParamSpec]) -> None:
    """Declare every parameter with its descriptor; ValueError (with the reason) when a value given at
    start is not one of its choices (rclpy checks ranges and types itself)."""
    for p in params:
        node.declare_parameter(p.name, p.default, descriptor(p))
        why = check_choices(params, p.name, node.get_parameter(p.name).value)
        if why:
            raise ValueError(why)


def check_choices(params: Sequence[ParamSpec], name: str, value: object) -> str | None:
    """The reason a value is refused for its choices (None if it is one of them or there are none)."""
    spec = next((p for p in params if p.name == name), None)
    return None if spec is None else choice_refusal(spec, value)


def on_set(node: Node, params: Sequence[ParamSpec], check: Callable[[str, object], str | None],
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
