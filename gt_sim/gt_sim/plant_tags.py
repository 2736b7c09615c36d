"""The plant emulator without OPC UA: its tag layout, what one sample puts into it, its scenario flags and
its operator console (no asyncua, no ROS; the server is `gt_sim.opcua_plant`).

One table is the layout of the emulator's address space and of the ``opcua:`` section of gt_sim's unit
profile (`gt_sim.unit_profile` builds the section from it, so the two cannot drift): every tag is a string
node id ``ns=2;s=gt_sim.<Name>`` in the namespace `NAMESPACE_URI`, which the emulator registers first so
that it gets index 2.

- read tags, one per role gt_sim publishes (`READ`): the sample's value, the same number the sim node puts
  into the message field of that role (`sample_values`; the speed reference includes r_e as on /gt/signals);
- the command path (`WRITE`): what gt writes (offsets, heartbeat, active flag); `ECHO`: the offsets the
  plant applied to the sample; `PERMISSIVE`: the plant's consent, set by the plant side only;
- exports (`EXPORT`): the valve verdict, its text (``message``) and the controller's mode gt writes for the
  plant's operators;
  ``alarm_source`` is the object ``gt_sim.Gt`` whose events are the alarms;
- `SIM_TIME`: the sample's simulated time [s], written after every other tag of the sample.

A `Tag` names its OPC UA built-in type (``Double``, ``Boolean``, ``UInt32``, ``Int32``, ``String``) by name, so this
module needs no OPC UA library.

The simulator is configured as the sim node is: `add_scenario_flags` gives every scenario key of
`gt_sim.scenario` but the rate a flag (``--load``, ``--fault``, ``--fault-scale``, ``--excitation-r-e-amp-pct``,
...), `scenario_config` checks them on top of a scenario file with the profile's sample period.
`console` applies one line of the operator console: ``load L [RAMP_PER_S]``, ``fault on [SCALE]`` / ``fault
off``, ``excitation R_E_PCT FUEL VIGV LOAD`` / ``excitation off`` (as the sim node's services) and
``permissive on|off``; `alarm_command` reads the alarm lines ``ack [COMMENT]``, ``shelve [SECONDS]`` (timed, or
until the alarm clears without SECONDS) and ``unshelve`` (the plant's operator on the valve alarm,
`gt_sim.plant_alarm`); `bad_command` reads ``bad ROLE [N]``: the next N samples (default 1) of a read tag
are served with status Bad (a failed transmitter as the DCS reports it).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from gt_plant.errors import PlantError

from . import scenario as sc
from .parameters import SIM_PARAMETERS
from .simulator import Sample, SimConfig, Simulator

__all__ = ["ALARM_SOURCE", "ECHO", "EXPORT", "NAMESPACE_INDEX", "NAMESPACE_URI", "PERMISSIVE", "PREFIX", "READ",
           "SIM_TIME", "Tag", "WRITE", "AlarmLine", "add_scenario_flags", "alarm_command", "all_tags", "command_line",
           "console", "node_id", "sample_values", "scenario_config"]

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
    "message": Tag("Gt.ValveMessage", "String"),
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


def all_tags() -> tuple[Tag, ...]:
    """Every variable of the emulator."""
    return (*READ.values(), SIM_TIME, *WRITE.values(), *ECHO.values(), PERMISSIVE, *EXPORT.values())


def add_scenario_flags(parser: argparse.ArgumentParser) -> None:
    """A flag for every scenario key but ``rate_hz`` (``--load``, ``--fault``, else ``--<key-with-dashes>``);
    a flag not given leaves its key out of the parsed namespace."""
    for key, default in sc.PARAMETER_DEFAULTS.items():
        if key == "rate_hz":
            continue
        flag = {"load_fraction": "--load", "fault_enabled": "--fault"}.get(key, "--" + key.replace("_", "-"))
        kind: dict[str, Any] = ({"action": argparse.BooleanOptionalAction} if isinstance(default, bool) else
                                {"nargs": "+", "type": float} if isinstance(default, list) else
                                {"type": type(default)})
        text = SIM_PARAMETERS[key].text.replace("%", "%%")        # argparse formats help with %
        parser.add_argument(flag, dest=key, default=argparse.SUPPRESS, help=text, **kind)


def scenario_config(flags: Mapping[str, Any], scenario_text: str, sample_period_s: float) -> SimConfig:
    """The simulator's configuration: the scenario text, then the flags given, at the profile's sample period
    (ValueError with the reason)."""
    params = sc.parse_scenario(scenario_text)
    params.update({k: v for k, v in flags.items() if k in sc.PARAMETER_DEFAULTS})
    params["rate_hz"] = 1.0 / sample_period_s
    return sc.config_from_parameters(params)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:     # one line, exit 2 (argparse would print the usage first)
        self.exit(2, f"{self.prog}: error: {message}\n")


def command_line(prog: str) -> argparse.ArgumentParser:
    """The emulator's command line (`gt_sim.opcua_plant`); an error is one line and exit 2."""
    p = _Parser(prog=prog, description="gt_sim's turbine behind a secured OPC UA server (see gt_sim.opcua_plant).")
    p.add_argument("--profile", type=Path, required=True, help="unit profile with an opcua: section")
    p.add_argument("--pki", type=Path, required=True, help="folder of gt-plant certs (server_cert.der, "
                   "server_key.pem, server_trusted/)")
    p.add_argument("--users", type=Path, required=True, help="YAML users file (gt_plant.security.load_users)")
    p.add_argument("--endpoint", help="opc.tcp://host:port/path to listen on (default: the profile's)")
    p.add_argument("--real-time-factor", type=float, default=1.0, help="simulated / wall seconds (0: as fast as "
                   "possible)")
    p.add_argument("--duration-s", type=float, default=0.0, help="simulated seconds, then exit (0: forever)")
    p.add_argument("--permissive", action=argparse.BooleanOptionalAction, default=True,
                   help="the plant permits gt's offsets at start")
    p.add_argument("--lockstep", action="store_true", help="wait for gt's heartbeat after each sample")
    p.add_argument("--lockstep-timeout-s", type=float, default=1.0, help="wall seconds to wait for it")
    p.add_argument("--lockstep-start-timeout-s", type=float, default=30.0, help="... for the first one")
    p.add_argument("--console", action="store_true", help="read operator commands from stdin")
    p.add_argument("--scenario", type=Path, help="scenario YAML (gt_sim.scenario keys) applied first")
    add_scenario_flags(p)
    return p


def _switch(word: str) -> bool:
    if word not in ("on", "off"):
        raise PlantError(f"expected on or off, got {word!r}")
    return word == "on"


def console(sim: Simulator, line: str) -> tuple[str, bool | None]:
    """Apply one operator line to ``sim``: (what was done, the new permissive or None when the line was not
    about it). PlantError (a ValueError) says why a line is refused (the simulator is then unchanged)."""
    verb, *args = line.split()
    try:
        if verb == "permissive" and len(args) == 1:
            on = _switch(args[0])
            return f"permissive {args[0]}", on
        if verb == "load" and len(args) in (1, 2):
            return sc.apply_load(sim, float(args[0]), float(args[1]) if len(args) == 2 else 0.0), None
        if verb == "fault" and len(args) in (1, 2) and (args[0] == "on" or len(args) == 1):
            return sc.apply_fault(sim, _switch(args[0]), float(args[1]) if len(args) == 2 else 1.0, (), (), ()), None
        if verb == "excitation" and args == ["off"]:
            return sc.apply_excitation(sim, False, 0.0, 0.0, 0.0, 0.0, 0), None
        if verb == "excitation" and len(args) == 4:
            return sc.apply_excitation(sim, True, *(float(a) for a in args), 0), None
    except (TypeError, ValueError) as exc:
        raise PlantError(f"{line.strip()!r}: {exc}") from None
    raise PlantError(f"{line.strip()!r}: commands are permissive on|off, load L [RAMP_PER_S], fault on [SCALE], "
                     "fault off, excitation R_E_PCT FUEL VIGV LOAD, excitation off, ack [COMMENT], shelve [SECONDS], "
                     "unshelve, bad ROLE [N]")


@dataclass(frozen=True)
class AlarmLine:
    """An operator's line about the valve alarm: ``verb`` ack, shelve or unshelve, an acknowledge's comment,
    a timed shelve's seconds (None: until the alarm clears)."""

    verb: str
    comment: str = ""
    seconds: float | None = None


def alarm_command(line: str) -> AlarmLine | None:
    """The alarm line in ``line`` (None when it is not about the alarm); PlantError says why one is refused."""
    verb, _, rest = line.strip().partition(" ")
    rest = rest.strip()
    if verb == "ack":
        return AlarmLine("ack", rest)
    if verb == "unshelve" and not rest:
        return AlarmLine("unshelve")
    if verb == "shelve":
        try:
            return AlarmLine("shelve", seconds=float(rest) if rest else None)
        except ValueError:
            raise PlantError(f"{line.strip()!r}: shelve [SECONDS], SECONDS a number") from None
    if verb == "unshelve":
        raise PlantError(f"{line.strip()!r}: unshelve takes nothing")
    return None


#: Samples one ``bad`` line may spoil at most (an hour at 10 Hz).
MAX_BAD_SAMPLES = 36000


def bad_command(line: str) -> tuple[str, int] | None:
    """``bad ROLE [N]`` -> (role, N): the next N samples of `READ` tag ROLE served Bad (None when the line is
    another); PlantError says why one is refused (an unknown role, N not in 1..`MAX_BAD_SAMPLES`)."""
    verb, *args = line.split()
    if verb != "bad":
        return None
    if len(args) not in (1, 2) or args[0] not in READ:
        raise PlantError(f"{line.strip()!r}: bad ROLE [N], ROLE one of {', '.join(READ)}")
    try:
        n = int(args[1]) if len(args) == 2 else 1
    except ValueError:
        n = 0
    if not 1 <= n <= MAX_BAD_SAMPLES:
        raise PlantError(f"{line.strip()!r}: N must be a whole number in 1..{MAX_BAD_SAMPLES}")
    return args[0], n
