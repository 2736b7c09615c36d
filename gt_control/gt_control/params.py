"""The control node's parameters as data, and what an accepted change does (no ROS).

Every parameter is a `gt_ros.spec.ParamSpec`: its name, default, description, range and whether a change
needs a restart; the node declares each with `gt_ros.params.descriptor`. Types, ranges and read-only are
refused by rclpy against those descriptors (with rclpy's reason), so every writable parameter takes any value
in its range and a change is applied as `effect` says. The limits ``u_max`` / ``rate_max`` are read-only and
checked once, when the node builds its `SupervisorConfig` (`supervisor_config`: ValueError with the reason).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from gt_ros.spec import ParamSpec

from .supervisor import SupervisorConfig

__all__ = ["CONTROL_PARAMETERS", "OUTER_LOOP_PERIOD", "ParameterEffect", "UNIT_PROFILE",
           "design_period", "effect", "limits", "supervisor_config"]


UNIT_PROFILE = ParamSpec(
    "unit_profile", "", "unit profile YAML (docs/guides/unit_profiles.md), or 'gt_sim' for the simulator's shipped "
    "profile: signal fields, load bins, the outer loop's design period", read_only=True, restart_note=False)
OUTER_LOOP_PERIOD = ParamSpec(
    "outer_loop_period_s", 0.0, "design period [s] of the outer loop (0 = the profile's "
    "models.outer_loop_period_s); plant families at another period are refused, and it must be an integer "
    "multiple of the signal period (the command is held between controller steps)", read_only=True,
    restart_note=False)

#: Declared once the profile is read, in this order.
CONTROL_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("enabled", False, "outer loop switched on (like ~/enable)"),
    ParamSpec("nominal_load_fraction", 0.6, "load whose plant the controller is designed on (with "
              "nominal_from_family: kept unless another plant is better; a change redesigns)", 0.4, 0.9),
    ParamSpec("nominal_from_family", True, "choose the design plant among the identified plants by the family "
              "cost J = mean over the loads of the predicted ||T_zw||inf / ||G11||inf (gt_control.nominal); "
              "false: the plant nearest nominal_load_fraction, as in the dissertation (a change redesigns)"),
    ParamSpec("model_file", "", "JSON plant family to start from", read_only=True),
    ParamSpec("u_max", [5.0, 5.0], "saturation |fuel| [% span], |VIGV| [deg]", read_only=True),
    ParamSpec("rate_max", [20.0, 20.0], "rate limits per second, fuel and VIGV (a chapter-3 experiment with the "
              "loop ACTIVE needs up to ~15 %/s of fuel at 0.1 s; a rate-limited window is not judged)",
              read_only=True),
    ParamSpec("timeout_s", 1.0, "max measurement age [s] before FALLBACK", 0.01, 60.0, True),
    ParamSpec("recover_s", 2.0, "healthy time before (re)activation [s]", 0.0, 600.0, True),
    ParamSpec("watchdog_wall_s", 1.0, "wall seconds without samples = stale measurement", 0.05, 60.0),
    ParamSpec("status_period_s", 0.5, "sim seconds between status messages", 0.0, 3600.0),
    ParamSpec("load_filter_s", 10.0, "low-pass time constant on the measured load for scheduling [s]", 0.0, 3600.0),
    ParamSpec("schedule_step", 0.02, "load change [fraction] after which a new schedule point (sigma, scalings) "
              "is taken; in between the loop is LTI, which the valve monitor needs to put it in its known loop",
              0.001, 0.2, True),
    ParamSpec("diagnostics_period_s", 1.0, "wall seconds between /diagnostics messages", 0.1, 60.0, True),
)


@dataclass(frozen=True)
class ParameterEffect:
    """What an accepted change does: the loop's new enabled flag (None: unchanged), whether the controller is
    redesigned, and the names for the log line."""

    enabled: bool | None
    redesign: bool
    applied: tuple[str, ...]


def effect(changed: Mapping[str, Any]) -> ParameterEffect:
    """The effect of the accepted new values ``changed`` (name -> value); the rest take effect where read."""
    enabled = bool(changed["enabled"]) if "enabled" in changed else None
    redesign = bool(set(changed) & {"nominal_load_fraction", "nominal_from_family"})
    return ParameterEffect(enabled, redesign, tuple(sorted(changed)))


def design_period(override_s: float, profile_s: float) -> float:
    """The outer loop's design period: ``outer_loop_period_s`` unless 0, else the profile's."""
    return float(override_s) or profile_s


def limits(name: str, value: Sequence[float]) -> tuple[float, ...]:
    """``u_max`` / ``rate_max`` as a tuple; ValueError unless two finite values > 0."""
    if len(value) != 2 or not all(math.isfinite(x) and x > 0 for x in value):
        raise ValueError(f"{name} must be two finite values > 0, got {list(value)}")
    return tuple(float(v) for v in value)


def supervisor_config(values: Mapping[str, Any]) -> SupervisorConfig:
    """The supervisor's configuration from the parameter values (ValueError naming a bad limit)."""
    u_max, rate_max = limits("u_max", values["u_max"]), limits("rate_max", values["rate_max"])
    return SupervisorConfig(u_max=u_max, rate_max=rate_max, timeout_s=float(values["timeout_s"]),
                            recover_s=float(values["recover_s"]), schedule_step=float(values["schedule_step"]))
