"""The plant emulator's tag layout and what one simulator sample puts into it (no asyncua, no ROS).

One table is the layout of the emulator's address space and of the ``opcua:`` section of gt_sim's unit
profile (`gt_sim.unit_profile` builds the section from it, so the two cannot drift): every tag is a string
node id ``ns=2;s=gt_sim.<Name>`` in the namespace `NAMESPACE_URI`, which the emulator registers first so
that it gets index 2.

- read tags, one per role gt_sim publishes (`READ`): the sample's value, the same number the sim node puts
  into the message field of that role (`sample_values`; the speed reference includes r_e as on /gt/signals);
- the command path (`WRITE`): what gt writes (offsets, heartbeat, active flag); `ECHO`: the offsets the
  plant applied to the sample; `PERMISSIVE`: the plant's consent, set by the plant side only;
- exports (`EXPORT`): the valve verdict and the controller's mode gt writes for the plant's operators;
  ``alarm_source`` is the object ``gt_sim.Gt`` whose events are the alarms;
- `SIM_TIME`: the sample's simulated time [s], written after every other tag of the sample.

A `Tag` names its OPC UA built-in type (``Double``, ``Boolean``, ``UInt32``, ``Int32``) by name, so this
module needs no OPC UA library.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from .simulator import Sample

__all__ = ["ALARM_SOURCE", "ECHO", "EXPORT", "NAMESPACE_INDEX", "NAMESPACE_URI", "PERMISSIVE", "PREFIX", "READ",
           "SIM_TIME", "Tag", "WRITE", "node_id", "sample_values"]

#: The namespace of the emulator's tags, and the index it has (the first namespace a server registers).
NAMESPACE_URI = "urn:gt:plant:gt_sim"
NAMESPACE_INDEX = 2
#: Every tag's string identifier starts with it (the unit's name).
PREFIX = "gt_sim"


@dataclass(frozen=True)
class Tag:
    """One variable of the emulator: its name below `PREFIX` and its OPC UA built-in type."""

    name: str
    kind: str = "Double"

    @property
    def node_id(self) -> str:
        return node_id(self.name)


def node_id(name: str) -> str:
    """The node id of tag ``name`` (``"ns=2;s=gt_sim.<name>"``)."""
    return f"ns={NAMESPACE_INDEX};s={PREFIX}.{name}"


#: role -> tag of every signal gt_sim publishes (the roles of `gt_sim.unit_profile`).
READ: Mapping[str, Tag] = {
    "speed": Tag("Speed"),
    "speed_ref": Tag("SpeedRef"),
    "speed_excitation": Tag("SpeedExcitation"),
    "fuel_command": Tag("FuelCommand"),
    "fuel_excitation": Tag("FuelExcitation"),
    "t5": Tag("T5"),
    "t5_ref": Tag("T5Ref"),
    "p2": Tag("P2"),
    "vigv_command": Tag("VigvCommand"),
    "vigv_excitation": Tag("VigvExcitation"),
    "load_fraction": Tag("LoadFraction"),
    "load_power": Tag("LoadPower"),
    "load_disturbance": Tag("LoadDisturbance"),
    "lube_oil_pressure": Tag("LubeOilPressure"),
    "bearing_temperature_23": Tag("BearingT23"),
    "bearing_temperature_thrust": Tag("BearingTThrust"),
    "excitation_active": Tag("ExcitationActive", "Boolean"),
}
#: What gt writes (keys of the profile's ``opcua.write``).
WRITE: Mapping[str, Tag] = {
    "fuel_offset": Tag("Gt.FuelOffset"),
    "vigv_offset": Tag("Gt.VigvOffset"),
    "heartbeat": Tag("Gt.Heartbeat", "UInt32"),
    "active": Tag("Gt.Active", "Boolean"),
}
#: The offsets the plant applied (keys of ``opcua.echo``).
ECHO: Mapping[str, Tag] = {"fuel_offset": Tag("Gt.FuelOffsetApplied"), "vigv_offset": Tag("Gt.VigvOffsetApplied")}
PERMISSIVE = Tag("Gt.Permissive", "Boolean")
#: What gt exports to the plant (keys of ``opcua.export`` but ``alarm_source``).
EXPORT: Mapping[str, Tag] = {
    "verdict": Tag("Gt.ValveVerdict", "Int32"),
    "max_abs_dpsi": Tag("Gt.ValveMaxDpsi"),
    "location_pct": Tag("Gt.ValveLocationPct"),
    "band": Tag("Gt.ValveBand"),
    "mode": Tag("Gt.Mode", "Int32"),
}
#: The object the command and export tags sit in; the emulator's alarms are its events.
ALARM_SOURCE = "Gt"
SIM_TIME = Tag("SimTime")


def sample_values(s: Sample, excitation_active: bool) -> dict[str, float | bool]:
    """role -> value of sample ``s`` for every `READ` tag: what the sim node publishes in that role's field
    (gt_sim.messages), ``excitation_active`` being whether the simulator's excitation is on."""
    return {
        "speed": s.n_gp,
        "speed_ref": s.speed_ref + s.r_e,      # the reference C11 sees, as on /gt/signals
        "speed_excitation": s.r_e,
        "fuel_command": s.fuel_demand,
        "fuel_excitation": s.u_e1,
        "t5": s.t5,
        "t5_ref": s.t5_ref,
        "p2": s.p2,
        "vigv_command": s.vigv_cmd,
        "vigv_excitation": s.u_e2,
        "load_fraction": s.load_fraction,
        "load_power": s.load_power,
        "load_disturbance": s.omega_d,
        "lube_oil_pressure": s.lube_oil_pressure,
        "bearing_temperature_23": s.t_brg23,
        "bearing_temperature_thrust": s.t_gpthrust,
        "excitation_active": bool(excitation_active),
    }
