"""The bridge node's parameters as data (no ROS): `gt_ros.spec.ParamSpec` rows the node declares with
`gt_ros.params.descriptor`, and the settings the session is built from.

No parameter holds a secret: the unit profile names the password's file or environment variable
(``opcua.user``), and the node reads it once at start (`gt_plant.security.password_of`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from gt_ros.spec import ParamSpec

__all__ = ["BRIDGE_PARAMETERS", "BridgeSettings", "UNIT_PROFILE", "settings"]

UNIT_PROFILE = ParamSpec(
    "unit_profile", "", "unit profile YAML (docs/guides/unit_profiles.md) with an opcua: section, or 'gt_sim' "
    "for the simulator's shipped profile: the endpoint, certificates, user, tags and the command path's limits",
    read_only=True, restart_note=False)

#: Declared once the profile is read, in this order.
BRIDGE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("connect_timeout_s", 4.0, "wall seconds one connection attempt (and any request) may take before "
              "it counts as failed", 0.2, 60.0, True),
    ParamSpec("command_max_age_s", 0.0, "wall seconds an /gt/outer_loop command is held for the samples that "
              "follow it when no newer one arrives (0 = the profile's opcua.heartbeat_timeout_s); older, the "
              "bridge writes zero offsets and drops its active flag", 0.0, 60.0, True),
    ParamSpec("diagnostics_period_s", 1.0, "wall seconds between /diagnostics messages", 0.1, 60.0, True),
)


@dataclass(frozen=True)
class BridgeSettings:
    """What the session needs from the parameters: request timeout, command hold time, diagnostics rate."""

    connect_timeout_s: float
    command_max_age_s: float
    diagnostics_period_s: float


def settings(values: Mapping[str, Any], heartbeat_timeout_s: float) -> BridgeSettings:
    """The settings from the declared parameter values (name -> value); ``command_max_age_s`` 0 becomes the
    profile's heartbeat timeout (a command older than the plant's own watchdog is never held)."""
    age = float(values["command_max_age_s"]) or float(heartbeat_timeout_s)
    return BridgeSettings(float(values["connect_timeout_s"]), age, float(values["diagnostics_period_s"]))
