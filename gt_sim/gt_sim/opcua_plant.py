"""The plant emulator: gt_sim's turbine behind a secured OPC UA server, as a unit's control system serves it.

    gt-opcua-plant --profile PROFILE --pki DIR --users USERS.yaml [--endpoint URL] [--real-time-factor F]
                   [--duration-s S] [--permissive | --no-permissive] [--lockstep] [--console] [--scenario FILE]
                   [--load L] [--seed N] [--fault] [--fault-scale S] [--excitation-r-e-amp-pct A] ...

asyncua, no ROS. It serves the tags of `gt_sim.plant_tags` (the profile's ``opcua:`` layout) at the endpoint
(default: the profile's), secured by `gt_plant.security.secure_server`: the profile's policy in
SignAndEncrypt, ``DIR/server_cert.der`` + ``DIR/server_key.pem``, clients trusted from ``DIR/server_trusted``
(``gt-plant certs DIR``), the users of USERS.yaml. Each sample period of simulated time it is the DCS:
`gt_sim.dcs.DcsGate` turns what gt wrote (offsets, heartbeat, active) and the permissive into the offsets
applied (clamped and rate limited to ``opcua.limits``; ramped to zero by the plant when gt is not active, the
permissive is off or the heartbeat stalled longer than ``opcua.heartbeat_timeout_s`` of simulated time), the
Simulator steps once with them (with its own speed and T5 controllers), every read tag gets the sample's value
with SourceTimestamp = epoch + t (epoch: the wall clock at the first sample minus its t, whole milliseconds,
so at real time a sample is stamped with the wall time it was served), the echo tags the offsets
applied to this sample, and last ``SimTime`` = t. A command written after sample k is applied to k + 1.

``--real-time-factor``: simulated per wall second (1: real time at 10 Hz, 0: as fast as possible).
``--lockstep``: after each sample wait at most ``--lockstep-timeout-s`` wall seconds for gt's next heartbeat
(the first time ``--lockstep-start-timeout-s``); a partner that misses it lets the plant run on at the
real-time factor until its next heartbeat. The scenario flags and ``--console`` lines: `gt_sim.plant_tags`.
``Gt.Permissive`` is the plant's: read-only over OPC UA, set by ``--permissive`` (default on) or the console.
The verdict written to ``Gt.ValveVerdict`` drives the alarm condition ``Gt.ValveFault`` (OffNormalAlarmType,
severity 800, its Message the ``Gt.ValveMessage`` text gt wrote with it; `gt_sim.plant_alarm`): a FAULT raises it,
a HEALTHY verdict clears it, and a window gt could not judge (INVALID, NO_BASELINE) leaves it as it is; the
plant's operators acknowledge and shelve it (``--console``: ``ack``, ``shelve``, ``unshelve``; over OPC UA the
users of role operate), a timed shelve ends on the simulated clock.
SIGINT/SIGTERM: exit 0 (the run's figures on stderr); a configuration that cannot be used: exit 2, one line.
"""
from __future__ import annotations

import asyncio
import copy
import json
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Any, Sequence

from asyncua import Server, ua
from asyncua.common.callback import CallbackType
from asyncua.server.monitored_item_service import MonitoredItemValues

from gt_plant.errors import PlantError
from gt_plant.security import PlantUser, load_users, secure_server
from gt_unit.errors import GtError, ProfileError
from gt_unit.opcua import OpcUaSection
from gt_unit.profile import load_profile

from . import plant_tags as tags
from .dcs import DcsGate
from .plant_alarm import OPERATOR_METHODS, PlantAlarm
from .simulator import SimConfig, Simulator

__all__ = ["PlantOptions", "PlantServer", "main", "options_from_args"]

PROG = "gt-opcua-plant"
_log = logging.getLogger(PROG)
_VARIANT = {"Double": ua.VariantType.Double, "Boolean": ua.VariantType.Boolean, "UInt32": ua.VariantType.UInt32,
            "Int32": ua.VariantType.Int32, "String": ua.VariantType.String}
_INITIAL = {"Double": math.nan, "Boolean": False, "UInt32": 0, "Int32": -1, "String": ""}
_HEALTHY, _FAULT = 0, 1    # ValveHealth.VERDICT_HEALTHY, VERDICT_FAULT


@dataclass(frozen=True)
class PlantOptions:
    """Everything a run depends on, checked: the profile's section, the endpoint, the server's PKI, the users,
    the simulator's configuration and the pace."""

    section: OpcUaSection
    endpoint: str
    server_cert: Path
    server_key: Path
    server_trusted: Path
    users: tuple[PlantUser, ...]
    sim: SimConfig
    real_time_factor: float = 1.0
    duration_s: float = 0.0
    permissive: bool = True
    lockstep: bool = False
    lockstep_timeout_s: float = 1.0
    lockstep_start_timeout_s: float = 30.0
    console: bool = False


class PlantServer:
    """The emulator's server and its stepping (see the module docstring); `start`, `run`, `stop`."""

    def __init__(self, options: PlantOptions) -> None:
        self.options = options
        self.sim = Simulator(options.sim)
        self.dt = self.sim.dt
        self.gate = DcsGate(options.section.limits, self.dt, options.section.heartbeat_timeout_s)
        self.permissive = options.permissive
        self.epoch = _whole_ms(datetime.now(timezone.utc))   # set again at the first sample (`step`)
        self.server = Server()
        self._ids = {t.name: ua.NodeId.from_string(t.node_id) for t in tags.all_tags()}
        self._heartbeat_seen = asyncio.Event()
        self._heartbeats = 0
        self._verdict = -1
        self.alarm = PlantAlarm(self.server, lambda: self.sim.t, lambda: self.epoch)
        self.samples = 0
        self.lockstep_timeouts = 0
        self._bad: dict[str, int] = {}     # role -> samples still to serve Bad (console ``bad``)

    # -- server ------------------------------------------------------------------------------------
    async def start(self) -> None:
        """Secure, build the address space and listen (CertificateError / PlantUsersError / OSError)."""
        o, s = self.options, self.server
        shallow_value_copies()
        await s.init()
        s.set_endpoint(o.endpoint)
        s.set_server_name("gt_sim plant emulator")
        await secure_server(s, policy=o.section.policy, certificate=o.server_cert, private_key=o.server_key,
                            trusted=o.server_trusted, users=o.users, operator_methods=OPERATOR_METHODS)
        idx = await s.register_namespace(tags.NAMESPACE_URI)
        if idx != tags.NAMESPACE_INDEX:
            raise PlantError(f"namespace {tags.NAMESPACE_URI} got index {idx}, not {tags.NAMESPACE_INDEX}")
        await self._build()
        s.subscribe_server_callback(CallbackType.PostWrite, self._after_write)
        await s.start()
        await self._write(tags.PERMISSIVE, self.permissive)
        _log.info("serving %s (%s SignAndEncrypt), %g Hz, rtf %g%s", o.endpoint, o.section.policy, 1.0 / self.dt,
                  o.real_time_factor, ", lockstep" if o.lockstep else "")

    async def _build(self) -> None:
        """The unit's object with the read tags and SimTime; in it ``Gt`` (an event notifier) with the rest and
        the alarm condition."""
        objects = self.server.nodes.objects
        unit = await objects.add_object(ua.NodeId(tags.PREFIX, tags.NAMESPACE_INDEX), tags.PREFIX)
        gt = await unit.add_object(ua.NodeId.from_string(tags.node_id(tags.ALARM_SOURCE)), tags.ALARM_SOURCE)
        await gt.set_event_notifier([ua.EventNotifier.SubscribeToEvents])
        writable = {t.name for t in (*tags.WRITE.values(), *tags.EXPORT.values())}
        for tag in tags.all_tags():
            parent = gt if tag.name.startswith(tags.ALARM_SOURCE + ".") else unit
            node = await parent.add_variable(self._ids[tag.name], tag.name.rsplit(".", 1)[-1],
                                             _INITIAL[tag.kind], _VARIANT[tag.kind])
            if tag.name in writable:
                await node.set_writable()
        await self.alarm.build(gt)

    async def _write(self, tag: tags.Tag, value: Any, source: datetime | None = None, bad: bool = False) -> None:
        now = datetime.now(timezone.utc)
        dv = ua.DataValue(ua.Variant(value, _VARIANT[tag.kind]), SourceTimestamp=source or now, ServerTimestamp=now,
                          StatusCode=ua.StatusCode(ua.StatusCodes.BadSensorFailure if bad else ua.StatusCodes.Good))
        await self.server.write_attribute_value(self._ids[tag.name], dv)

    def _read(self, tag: tags.Tag) -> Any:
        """The tag's value as it is now (None when a client wrote a Bad status)."""
        dv = self.server.read_attribute_value(self._ids[tag.name])
        return None if dv.Value is None else dv.Value.Value

    async def _after_write(self, event: Any, _dispatcher: Any) -> None:
        """A client's write went through: note a heartbeat (lockstep), hand a new verdict to the alarm."""
        written = {w.NodeId for w in event.request_params.NodesToWrite}
        if self._ids[tags.WRITE["heartbeat"].name] in written:
            self._heartbeats += 1
            self._heartbeat_seen.set()
        verdict = self._read(tags.EXPORT["verdict"])
        if verdict != self._verdict and verdict in (_FAULT, _HEALTHY):    # not judged: the alarm stays
            self._verdict = verdict
            e = tags.EXPORT
            await self.alarm.on_verdict(verdict == _FAULT, str(self._read(e["message"]) or ""),
                                        _number(self._read(e["max_abs_dpsi"])), _number(self._read(e["location_pct"])))

    # -- stepping ----------------------------------------------------------------------------------
    async def step(self) -> float:
        """One sample: the gate's applied offsets, the simulator step, the row written, SimTime last."""
        w = tags.WRITE
        following = self.gate.following
        out = self.gate.step(self.sim.t, self._read(w["fuel_offset"]), self._read(w["vigv_offset"]),
                             self._read(w["active"]), self.permissive, self._read(w["heartbeat"]))
        if out.following != following:
            _log.info("t %.1f s: %s", self.sim.t, "following gt's offsets" if out.following
                      else f"not following gt's offsets ({out.reason}): ramping to zero")
        s = self.sim.step(out.fuel_offset, out.vigv_offset)
        if self.samples == 0:
            self.epoch = _whole_ms(datetime.now(timezone.utc)) - timedelta(seconds=s.t)
        ts = self.epoch + timedelta(seconds=s.t)
        for role, value in tags.sample_values(s, self.sim.excitation.active).items():
            await self._write(tags.READ[role], value, ts, self._spoil(role))
        await self._write(tags.ECHO["fuel_offset"], out.fuel_offset, ts)
        await self._write(tags.ECHO["vigv_offset"], out.vigv_offset, ts)
        await self._write(tags.SIM_TIME, s.t, ts)
        await self.alarm.tick()
        self.samples += 1
        return s.t

    def _spoil(self, role: str) -> bool:
        """Whether this sample of ``role`` is served Bad (console ``bad``), counting it."""
        left = self._bad.get(role, 0)
        if left:
            self._bad[role] = left - 1
        return left > 0

    async def run(self, stop: asyncio.Event) -> dict:
        """Step until ``stop`` is set or ``duration_s`` of simulated time has passed; the run's figures."""
        o = self.options
        wall0 = time.monotonic()
        pace = (wall0, 0.0)
        partner, seen, t = o.lockstep, 0, math.nan
        while not stop.is_set():
            t = await self.step()
            if o.duration_s > 0.0 and t >= o.duration_s - 1e-9:
                break
            if o.lockstep:
                answered = self._heartbeats
                partner = partner or answered != seen         # a heartbeat since the last sample: it is back
                if partner:
                    first = self.samples == 1
                    ok = await self._heartbeat_after(answered, stop, o.lockstep_start_timeout_s if first
                                                     else o.lockstep_timeout_s)
                    if first or not ok or _due(pace, t + self.dt, o.real_time_factor) < time.monotonic():
                        pace = (time.monotonic(), t)      # no burst to catch up with the time waited
                    self.lockstep_timeouts += not ok
                    partner = ok
                seen = self._heartbeats
            await _wait(stop, max(_due(pace, t + self.dt, o.real_time_factor) - time.monotonic(), 0.0))
        wall = time.monotonic() - wall0
        return {"samples": self.samples, "sim_s": round(t, 6) if self.samples else None, "wall_s": round(wall, 3),
                "samples_per_s": round(self.samples / wall, 1) if wall > 0 else None,
                "lockstep_timeouts": self.lockstep_timeouts, "gate_drops": self.gate.drops}

    async def _heartbeat_after(self, count: int, stop: asyncio.Event, timeout: float) -> bool:
        """Wait (at most ``timeout`` wall seconds, or until ``stop``) for a heartbeat past the ``count``-th."""
        end = time.monotonic() + timeout
        while self._heartbeats <= count and not stop.is_set():
            self._heartbeat_seen.clear()
            left = end - time.monotonic()
            if left <= 0.0 or not await _wait(self._heartbeat_seen, left, stop):
                break
        return self._heartbeats > count

    async def stop(self) -> None:
        await self.server.stop()

    # -- the plant side ----------------------------------------------------------------------------
    async def set_permissive(self, on: bool) -> None:
        """The plant's consent to gt's offsets (the next sample's gate sees it)."""
        self.permissive = bool(on)
        await self._write(tags.PERMISSIVE, self.permissive)
        _log.info("permissive %s", "on" if on else "off")

    async def console(self, stop: asyncio.Event) -> None:
        """The operator console: one `gt_sim.plant_tags.console` line at a time from stdin, answered on stdout
        with ``ok: ...`` or ``refused: ...``; end of input ends the console, not the plant."""
        reader = asyncio.StreamReader()
        try:
            await asyncio.get_running_loop().connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
        except (OSError, ValueError) as exc:      # a regular file is no pipe: no console then
            _log.warning("no operator console: stdin cannot be read as a stream (%s)", exc)
            return
        while not stop.is_set() and (line := (await reader.readline()).decode(errors="replace")):
            if not line.strip():
                continue
            try:
                msg = await self.operate(line)
            except ValueError as exc:
                print(f"refused: {exc}", flush=True)
                continue
            print(f"ok: {msg}", flush=True)

    async def operate(self, line: str) -> str:
        """One console line applied (what was done); PlantError (a ValueError) says why it is refused."""
        bad = tags.bad_command(line)
        if bad is not None:
            self._bad[bad[0]] = bad[1]
            return f"{bad[0]}: the next {bad[1]} sample(s) served Bad"
        alarm = tags.alarm_command(line)
        if alarm is not None:
            return await self.alarm.console(alarm.verb, alarm.comment, alarm.seconds)
        msg, permissive = tags.console(self.sim, line)
        if permissive is not None:
            await self.set_permissive(permissive)
        return msg


def _keep_current(self: MonitoredItemValues, cur_val: ua.DataValue) -> None:
    """`MonitoredItemValues.set_current_datavalue` without its deep copy (see `shallow_value_copies`)."""
    self.old_dvalue = self.current_dvalue
    self.current_dvalue = copy.copy(cur_val)


def shallow_value_copies() -> None:
    """asyncua's server deep-copies every value it notifies a monitored item of, to compare the next one with
    it: a fifth of the emulator's CPU at 10 Hz. Its values are never changed once written (every sample is a
    new DataValue, every client write a newly decoded one), so a shallow copy compares the same; this sets it
    for the process's servers."""
    MonitoredItemValues.set_current_datavalue = _keep_current


def _whole_ms(t: datetime) -> datetime:
    return t.replace(microsecond=t.microsecond // 1000 * 1000)


def _due(pace: tuple[float, float], t: float, rtf: float) -> float:
    """The wall time (monotonic) sample time ``t`` is due at ``rtf`` from the anchor ``pace`` = (wall, sim)."""
    return pace[0] + (t - pace[1]) / rtf if rtf > 0.0 else -math.inf


async def _wait(event: asyncio.Event, timeout: float, stop: asyncio.Event | None = None) -> bool:
    """Wait for ``event`` (or ``stop``) at most ``timeout`` seconds; True when ``event`` is set. A timeout of 0
    still lets the server serve its clients once."""
    if timeout <= 0.0:
        await asyncio.sleep(0)
        return event.is_set()
    waits = [asyncio.ensure_future(e.wait()) for e in (event, stop) if e is not None]
    try:
        await asyncio.wait(waits, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for w in waits:
            w.cancel()
    return event.is_set()


def _number(x: Any) -> float:
    return float(x) if isinstance(x, (int, float)) else math.nan


# -- the command line --------------------------------------------------------------------------------
def _positive(name: str, value: float, zero_ok: bool = True) -> float:
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not zero_ok):
        raise PlantError(f"{name} must be a finite number {'>=' if zero_ok else '>'} 0, got {value}")
    return value


def options_from_args(argv: Sequence[str] | None = None) -> PlantOptions:
    """The run's options from the command line; GtError / ValueError / OSError say what cannot be used."""
    ns = tags.command_line(PROG).parse_args(argv)
    prof = load_profile(ns.profile)
    section = prof.opcua
    if section is None or section.limits is None:
        raise ProfileError(f"{ns.profile}: the emulator needs an opcua: section with a command path "
                           "(write, echo, permissive, limits)")
    sim = tags.scenario_config(vars(ns), ns.scenario.read_text() if ns.scenario else "", prof.sample_period_s)
    endpoint = ns.endpoint or section.endpoint
    if not endpoint.startswith("opc.tcp://"):
        raise PlantError(f"--endpoint must be opc.tcp://host:port/path, got {endpoint!r}")
    pki = ns.pki
    return PlantOptions(
        section, endpoint, pki / "server_cert.der", pki / "server_key.pem", pki / "server_trusted",
        load_users(ns.users), sim,
        _positive("--real-time-factor", ns.real_time_factor), _positive("--duration-s", ns.duration_s),
        ns.permissive, ns.lockstep, _positive("--lockstep-timeout-s", ns.lockstep_timeout_s, False),
        _positive("--lockstep-start-timeout-s", ns.lockstep_start_timeout_s, False), ns.console)


async def _serve(options: PlantOptions) -> int:
    plant = PlantServer(options)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await plant.start()
    except (GtError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    console = asyncio.ensure_future(plant.console(stop)) if options.console else None
    try:
        summary = await plant.run(stop)
    finally:
        if console is not None:
            console.cancel()
        await plant.stop()
    _log.info("finished: %s", json.dumps(summary))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``gt-opcua-plant``: 0 after SIGINT/SIGTERM or the duration, 2 with one line for a bad configuration."""
    logging.basicConfig(level=logging.INFO, format=f"[{PROG}] %(levelname)s %(message)s", stream=sys.stderr)
    logging.getLogger("asyncua").setLevel(logging.ERROR)
    try:
        options = options_from_args(argv)
    except (GtError, ValueError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    return asyncio.run(_serve(options))


if __name__ == "__main__":
    sys.exit(main())
