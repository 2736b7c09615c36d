"""A node parameter as data, without ROS: the tables of every gt node are made of `ParamSpec`.

The shell (`gt_ros.params.descriptor`) turns a spec into the ROS descriptor the node declares it with, so
rclpy refuses a wrong type, a value out of range or a read-only change with its reason; `choice_refusal`
gives the reason a value outside the spec's choices is refused (a descriptor cannot express choices).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

__all__ = ["RESTART", "ParamSpec", "by_name", "choice_refusal", "description"]

#: Appended to the description of a read-only parameter whose spec asks for the restart note.
RESTART = " (read-only: needs a restart)"


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default, description, optional range (``lo``..``hi``, integer or floating point),
    read-only flag (a change needs a restart), the values a string may take (``choices``, empty: any) and
    whether the description of a read-only parameter gets the `RESTART` note."""

    name: str
    default: Any
    text: str
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False
    integer: bool = False
    choices: tuple[str, ...] = ()
    restart_note: bool = True

    def __post_init__(self) -> None:
        if (self.lo is None) != (self.hi is None):
            raise ValueError(f"parameter {self.name}: a range needs both lo and hi")


def description(spec: ParamSpec) -> str:
    """The description the parameter is declared with: its text, and the restart note if it has one."""
    return spec.text + (RESTART if spec.read_only and spec.restart_note else "")


def by_name(specs: Iterable[ParamSpec]) -> dict[str, ParamSpec]:
    """A table of specs keyed by name, in their order; ValueError if a name repeats."""
    table: dict[str, ParamSpec] = {}
    for s in specs:
        if s.name in table:
            raise ValueError(f"parameter {s.name} is specified twice")
        table[s.name] = s
    return table


def choice_refusal(spec: ParamSpec, value: object) -> str | None:
    """The reason ``value`` is refused for the spec's choices (None if it is one of them or there are none)."""
    if spec.choices and value not in spec.choices:
        return f"{spec.name} must be one of {list(spec.choices)}, got {value!r}"
    return None
