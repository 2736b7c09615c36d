"""One (re)design of the outer loop on the plant family, as the node's design worker runs it (no ROS).

`redesign` designs on the kept plants -- on the plant of lowest family cost J (`nominal.best_nominal_design`)
or on the one nearest the nominal load (`design.design_outer_loop`) -- and finds how many signal samples each
controller step spans (`rate.hold_factor`). A design that fails, or a design period that is not an integer
multiple of the signal period, is no design, with the reason; `design_note` says what a design is.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from .design import OuterLoopDesign, design_outer_loop
from .errors import RateError
from .nominal import best_nominal_design
from .plant_io import PlantRecord
from .rate import hold_factor

__all__ = ["Redesign", "design_note", "redesign"]


@dataclass(frozen=True)
class Redesign:
    """A design and its hold factor (None: the signal period is not known yet), or why there is none."""

    design: OuterLoopDesign | None
    hold: int | None = None
    failure: str = ""


def redesign(records: Sequence[PlantRecord], nominal: float, from_family: bool,
             signal_dt: float | None) -> Redesign:
    """Design on ``records`` (at least one) around the load ``nominal``, for a stream at ``signal_dt``."""
    try:
        points = [r.to_operating_point() for r in records]
        design = best_nominal_design(points, nominal) if from_family else design_outer_loop(points, nominal)
    except (ValueError, RuntimeError, ArithmeticError) as exc:
        return Redesign(None, failure=f"design failed: {exc}")
    if signal_dt is None:
        return Redesign(design)
    try:
        return Redesign(design, hold_factor(signal_dt, design.dt))
    except RateError as exc:
        return Redesign(None, failure=f"model not used: {exc}")


def design_note(design: OuterLoopDesign, hold: int | None) -> str:
    """What the installed design is: its plant and how it was chosen, its period, its loads and sigma bounds."""
    loads = ", ".join(f"{s.omega_bar:.2f}{'' if s.enabled else '(off)'}" for s in design.sigmas)
    held = f" (every {hold} samples, held)" if hold is not None else ""
    return (f"designed on {design.nominal_omega:.2f}{_choice(design)} at {design.dt:g} s{held}; loads {loads}"
            + _bound_note(design))


def _bound_note(design: OuterLoopDesign) -> str:
    """Which loads' sigma sits on the search box's upper bound (the optimum of (5.29) may lie beyond it)."""
    hits = [f"{s.omega_bar:.2f} ({', '.join(n for n, b in zip(('fuel', 'VIGV'), s.on_upper_bound) if b)})"
            for s in design.sigmas if any(s.on_upper_bound)]
    if not hits:
        return ""
    return f"; sigma on its search bound {design.sigmas[0].upper:g} at {', '.join(hits)}"


def _choice(design: OuterLoopDesign) -> str:
    """How the design plant was chosen: the family costs J of the candidates ("" when not by the family)."""
    if not design.nominal_scores:
        return ""
    costs = ", ".join(f"{s.omega_bar:.2f}: {s.cost:.3f}" for s in design.nominal_scores)
    return f" (family cost J {costs})"

