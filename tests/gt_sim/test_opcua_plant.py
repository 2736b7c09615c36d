"""gt_sim.opcua_plant over a real asyncua server on 127.0.0.1 (and gt_sim.plant_tags without one): the tags of
the profile with their types, one row per SimTime change, the DCS gate over OPC UA (applied within a sample,
clamped, rate limited, ramped to zero on a stalled heartbeat or without the permissive), the users' rights,
the alarm of a FAULT verdict, the command line's exits.

The server runs on an event loop in a thread of its own; a test steps it sample by sample (`Plant.step`), so
what is asserted is the sample, not a timing. Clients are `gt_plant.security.connect_client` sessions."""
from __future__ import annotations

import asyncio
import math
import os
import queue
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from datetime import timedelta, timezone
from pathlib import Path
from typing import Any, Awaitable, Callable, Sequence

import pytest
from asyncua import ua

from gt_plant.certs import make_pki
from gt_plant.security import connect_client
from gt_sim import plant_tags as tags
from gt_sim.opcua_plant import PlantOptions, PlantServer, main, options_from_args
from gt_sim.simulator import Simulator
from gt_unit.profile import load_profile
from ports import free_port

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "gt_sim" / "profiles" / "gt_sim.yaml"
TIMEOUT_S = 20.0
DT = 0.1
FUEL_STEP = 20.0 * DT        # the profile's rate limits per sample
VIGV_STEP = 20.0 * DT
TYPES = {"Double": ua.ObjectIds.Double, "Boolean": ua.ObjectIds.Boolean, "UInt32": ua.ObjectIds.UInt32,
         "Int32": ua.ObjectIds.Int32, "String": ua.ObjectIds.String}


def flat(pairs) -> list[float]:
    return [x for pair in pairs for x in pair]


def run_bounded(coro: Awaitable[Any], timeout_s: float = TIMEOUT_S) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


@pytest.fixture(scope="module")
def unit(tmp_path_factory):
    """gt_sim's profile copied next to a PKI in ``opcua/`` (its relative paths), a users file with a writer,
    a reader and the plant's operator (passwords in the environment), the passwords."""
    d = tmp_path_factory.mktemp("unit")
    shutil.copy(SHIPPED, d / "gt_sim.yaml")
    pki = make_pki(d / "opcua")
    passwords = {k: secrets.token_urlsafe(18) for k in ("GT_OPCUA_PASSWORD", "GT_TEST_READER_PASSWORD",
                                                         "GT_TEST_OPERATOR_PASSWORD")}
    (d / "users.yaml").write_text("users:\n"
                                  "  - {name: gt-writer, password_env: GT_OPCUA_PASSWORD, role: write}\n"
                                  "  - {name: gt-reader, password_env: GT_TEST_READER_PASSWORD, role: read}\n"
                                  "  - {name: plant-operator, password_env: GT_TEST_OPERATOR_PASSWORD, role: operate}\n")
    saved = {k: os.environ.get(k) for k in passwords}
    os.environ.update(passwords)
    try:
        yield {"dir": d, "profile": d / "gt_sim.yaml", "pki": pki, "users": d / "users.yaml", "passwords": passwords}
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class Plant:
    """A `PlantServer` on its own event loop in a thread; `step` steps it one sample, `call` runs a coroutine
    there."""

    def __init__(self, options: PlantOptions) -> None:
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="opcua-plant", daemon=True)
        self._thread.start()
        self.plant: PlantServer = self.call(self._make(options))

    @staticmethod
    async def _make(options: PlantOptions) -> PlantServer:
        plant = PlantServer(options)
        await plant.start()
        return plant

    def call(self, coro: Awaitable[Any], timeout_s: float = TIMEOUT_S) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout_s)

    def in_loop(self, coro: Awaitable[Any]) -> Awaitable[Any]:
        """``coro`` run in the plant's event loop, awaitable from another loop (a test's client)."""
        return asyncio.wrap_future(asyncio.run_coroutine_threadsafe(coro, self._loop))

    def step(self, n: int = 1) -> float:
        for _ in range(n):
            t = self.call(self.plant.step())
        return t

    def stop(self) -> None:
        try:
            self.call(self.plant.stop())
        finally:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(10.0)


def _options(unit, *extra: str) -> PlantOptions:
    url = f"opc.tcp://127.0.0.1:{free_port()}/gt/gt_sim"
    return options_from_args(["--profile", str(unit["profile"]), "--pki", str(unit["pki"].directory),
                              "--users", str(unit["users"]), "--endpoint", url, "--seed", "3", *extra])


@pytest.fixture
def plant(unit, request):
    extra = getattr(request, "param", ())
    p = Plant(_options(unit, *extra))
    try:
        yield p
    finally:
        p.stop()


def _section(plant: Plant, user: str = "gt-writer"):
    section = replace(plant.plant.options.section, endpoint=plant.plant.options.endpoint)
    return replace(section, user=replace(section.user, name=user))


async def _session(plant: Plant, user: str = "gt-writer"):
    env = {"gt-writer": "GT_OPCUA_PASSWORD", "gt-reader": "GT_TEST_READER_PASSWORD",
           "plant-operator": "GT_TEST_OPERATOR_PASSWORD"}[user]
    return await connect_client(_section(plant, user), os.environ[env])


def _dv(value: Any, kind: str) -> ua.DataValue:
    return ua.DataValue(ua.Variant(value, {"Double": ua.VariantType.Double, "Boolean": ua.VariantType.Boolean,
                                           "UInt32": ua.VariantType.UInt32}[kind]))


class Writer:
    """gt's side of the command path in its session: `send` writes offsets, heartbeat and active at once."""

    def __init__(self, client) -> None:
        self.client = client
        self.heartbeat = 0
        self.nodes = [client.get_node(tags.WRITE[k].node_id) for k in ("fuel_offset", "vigv_offset", "heartbeat",
                                                                       "active")]

    async def send(self, fuel: float, vigv: float, active: bool = True, beat: bool = True) -> None:
        self.heartbeat += beat
        await self.client.write_values(self.nodes, [_dv(fuel, "Double"), _dv(vigv, "Double"),
                                                    _dv(self.heartbeat, "UInt32"), _dv(active, "Boolean")])

    async def echo(self) -> tuple[float, float]:
        f, v = await self.client.read_values([self.client.get_node(tags.ECHO[k].node_id)
                                              for k in ("fuel_offset", "vigv_offset")])
        return f, v


# -- the layout ----------------------------------------------------------------------------------------

def test_tags_exist_with_the_profiles_node_ids_and_types(plant):
    section = load_profile(SHIPPED).opcua
    c = section.command
    expected = {nid: tags.READ[role].kind for role, nid in section.read.items()}
    expected |= {c.fuel_offset: "Double", c.vigv_offset: "Double", c.heartbeat: "UInt32", c.active: "Boolean",
                 c.echo_fuel_offset: "Double", c.echo_vigv_offset: "Double", c.permissive: "Boolean",
                 section.sim_time: "Double"}
    expected |= {section.export[k]: tags.EXPORT[k].kind for k in tags.EXPORT}
    writable = {c.fuel_offset, c.vigv_offset, c.heartbeat, c.active, *(section.export[k] for k in tags.EXPORT)}
    plant.step()

    async def go():
        client = await _session(plant, "gt-reader")
        try:
            assert await client.get_namespace_index(tags.NAMESPACE_URI) == 2
            found = {}
            for nid in expected:
                node = client.get_node(nid)
                dtype = await node.read_data_type()
                access = (await node.read_attribute(ua.AttributeIds.AccessLevel)).Value.Value
                found[nid] = (dtype.Identifier, bool(access & (1 << ua.AccessLevel.CurrentWrite)))
            source = client.get_node(section.export["alarm_source"])
            return found, await source.read_node_class(), await source.read_event_notifier()
        finally:
            await client.disconnect()

    found, node_class, notifier = run_bounded(go())
    assert found == {nid: (TYPES[kind], nid in writable) for nid, kind in expected.items()}
    assert len(found) == 17 + 7 + 1 + 6
    assert node_class == ua.NodeClass.Object and ua.EventNotifier.SubscribeToEvents in notifier


def test_sample_values_are_what_the_sim_node_publishes_in_each_field():
    msgs = pytest.importorskip("gt_sim.messages")
    prof = load_profile(SHIPPED)
    sim = Simulator(_options_config())
    for _ in range(5):
        s = sim.step(0.5, -0.25)
    m = msgs.sample_messages(s, 4, s.t, "gt_sim", DT, sim.excitation.active, None)
    by_topic = {"/gt/signals": m.signals, "/gt/excitation": m.excitation}
    values = tags.sample_values(s, sim.excitation.active)
    assert set(values) == set(prof.signals) == set(tags.READ)
    for role, spec in prof.signals.items():
        assert values[role] == getattr(by_topic[spec.topic], spec.field), role
    assert values["speed_ref"] == s.speed_ref + s.r_e and values["excitation_active"] is True


def _options_config():
    from gt_sim.excitation import CHAPTER3
    from gt_sim.simulator import SimConfig
    return SimConfig(excitation=CHAPTER3, seed=5)


# -- the rows ------------------------------------------------------------------------------------------

def _stepped(plant: Plant, n: int, read: Callable[[Any], Awaitable[Any]]) -> list:
    """Step the plant ``n`` times; after each step what ``read(client)`` returns, on a reader's session."""

    async def go():
        client = await _session(plant, "gt-reader")
        try:
            out = []
            for _ in range(n):
                await plant.in_loop(plant.plant.step())
                out.append(await read(client))
            return out
        finally:
            await client.disconnect()

    return run_bounded(go())


def test_every_simtime_is_one_row_one_period_after_the_last(plant):
    """Each step writes every read tag with SourceTimestamp = epoch + t and SimTime = t; the values are the
    simulator's (the same seed stepped by hand); nothing is written between steps."""
    section = plant.plant.options.section
    ref = Simulator(plant.plant.options.sim)
    roles = list(section.read)

    async def read_row(client):
        nodes = [client.get_node(section.read[r]) for r in roles] + [client.get_node(section.sim_time)]
        return await client.read_attributes(nodes)

    async def twice(client):
        return await read_row(client), await read_row(client)

    rows = _stepped(plant, 6, twice)
    epoch = plant.plant.epoch
    for k, (row, again) in enumerate(rows):
        s = ref.step(0.0, 0.0)
        assert [dv.Value.Value for dv in row] == [dv.Value.Value for dv in again]     # one row per SimTime
        values = tags.sample_values(s, False)
        assert [dv.Value.Value for dv in row[:-1]] == [values[r] for r in roles]
        assert row[-1].Value.Value == pytest.approx(k * DT, abs=1e-9)
        assert {dv.SourceTimestamp for dv in row} == {epoch + timedelta(seconds=s.t)}
        assert all(dv.StatusCode.is_good() for dv in row)
    stamps = [r[0][-1].SourceTimestamp for r in rows]
    assert [(b - a).total_seconds() for a, b in zip(stamps, stamps[1:])] == pytest.approx([DT] * 5, abs=1e-6)


def test_the_console_serves_the_next_samples_of_a_tag_bad(plant):
    """``bad speed 2``: the next two samples of Speed carry BadSensorFailure (stamped as always),
    the third is Good again, the other tags stay Good; a line that cannot be used is refused with the reason."""
    section = plant.plant.options.section
    speed, t5 = section.read["speed"], section.read["t5"]

    async def read(client):
        return await client.read_attributes([client.get_node(speed), client.get_node(t5)])

    assert plant.call(plant.plant.operate("bad speed 2")) == "speed: the next 2 sample(s) served Bad"
    rows = _stepped(plant, 3, read)
    codes = [(sp.StatusCode.value, t.StatusCode.value) for sp, t in rows]
    assert codes == [(ua.StatusCodes.BadSensorFailure, 0)] * 2 + [(0, 0)]
    assert all(sp.SourceTimestamp == t.SourceTimestamp for sp, t in rows)      # the sample's time
    assert math.isfinite(rows[2][0].Value.Value)
    for line, why in (("bad", "bad ROLE"), ("bad torque", "ROLE one of speed"), ("bad speed 0", "1..36000"),
                      ("bad speed x", "whole number"), ("bad speed 1 2", "bad ROLE")):
        with pytest.raises(ValueError, match=why):
            plant.call(plant.plant.operate(line))


# -- the command path ----------------------------------------------------------------------------------

def _commanded(plant: Plant, requests: Sequence[tuple], before_send: Callable[[Any, int], Awaitable[None]] | None = None
               ) -> list[tuple[float, float, float]]:
    """On a writer's session: each request ``Writer.send(*request)``, then a step of the plant; after each step
    the applied offsets (the echo) and the fuel command. ``before_send(client, i)`` runs before the i-th send."""
    fuel_tag = tags.READ["fuel_command"].node_id

    async def go():
        client = await _session(plant)
        w = Writer(client)
        out = []
        try:
            for i, request in enumerate(requests):
                if before_send is not None:
                    await before_send(client, i)
                await w.send(*request)
                await plant.in_loop(plant.plant.step())
                out.append((*await w.echo(), await client.get_node(fuel_tag).read_value()))
        finally:
            await client.disconnect()
        return out

    return run_bounded(go())


def test_written_offsets_are_applied_in_the_next_sample_clamped_and_rate_limited(plant):
    """Active + permissive + a fresh heartbeat: the request reaches the sample after it, at most
    rate * period further than the last applied value and at most the limit; the fuel command carries it."""
    ref = Simulator(plant.plant.options.sim)
    plant.step()
    ref.step(0.0, 0.0)
    out = _commanded(plant, ((12.0, -1.5), (12.0, -1.5), (12.0, -1.5), (12.0, -9.0), (12.0, -9.0), (-0.5, 0.0)))
    applied = [(f, v) for f, v, _ in out]
    assert flat(applied) == pytest.approx(flat([(2.0, -1.5), (4.0, -1.5), (5.0, -1.5), (5.0, -3.5), (5.0, -5.0),
                                                (3.0, -3.0)]), abs=1e-9)
    for (f, v, fuel_command) in out:
        assert fuel_command == ref.step(f, v).fuel_demand        # the simulator stepped with the applied offsets


def test_a_stalled_heartbeat_ramps_the_applied_offsets_to_zero(plant):
    """No heartbeat for more than heartbeat_timeout_s: the plant ramps to zero by itself within the timeout
    plus the ramp time, each step at most rate * period; a new heartbeat brings gt back from zero."""
    timeout_s = plant.plant.options.section.heartbeat_timeout_s
    beat, hung = (5.0, -5.0), (5.0, -5.0, True, False)    # hung: gt's same values, no new heartbeat
    # up to 5 % fuel, -5 deg VIGV; gt hangs; back: from zero at the rate limit
    out = _commanded(plant, [beat] * 4 + [hung] * 25 + [beat])
    trace = [(f, v) for f, v, _ in out[3:]]
    assert trace[0] == (5.0, -5.0)
    steps = [(abs(b[0] - a[0]), abs(b[1] - a[1])) for a, b in zip(trace, trace[1:-1])]
    assert max(f for f, _ in steps) <= FUEL_STEP + 1e-9 and max(v for _, v in steps) <= VIGV_STEP + 1e-9
    zero_at = next(i for i, (f, v) in enumerate(trace) if f == 0.0 and v == 0.0)
    ramp_s = max(5.0 / 20.0, 5.0 / 20.0)
    assert zero_at * DT <= timeout_s + ramp_s + DT + 1e-9
    assert trace[zero_at - 1] != (0.0, 0.0) and all(t == (0.0, 0.0) for t in trace[zero_at:-1])
    assert trace[5] == (5.0, -5.0)                  # held while the heartbeat is younger than the timeout
    assert list(trace[-1]) == pytest.approx([FUEL_STEP, -VIGV_STEP])


@pytest.mark.parametrize("plant", [("--no-permissive",)], indirect=True)
def test_without_the_permissive_no_offset_is_applied(plant):
    """The plant withholds its permissive: gt's requests are not applied (the fuel command is the simulator's
    without them) until the plant gives it, then they come in at the rate limit."""
    ref = Simulator(plant.plant.options.sim)

    async def permissive_from_the_fifth(client, i: int) -> None:
        if i == 0:
            assert await client.get_node(tags.PERMISSIVE.node_id).read_value() is False
        if i == 4:
            await plant.in_loop(plant.plant.set_permissive(True))
            assert await client.get_node(tags.PERMISSIVE.node_id).read_value() is True

    out = _commanded(plant, [(3.0, 1.0)] * 8, permissive_from_the_fifth)
    assert flat((f, v) for f, v, _ in out) == pytest.approx(flat([(0.0, 0.0)] * 4 + [(2.0, 1.0)] + [(3.0, 1.0)] * 3))
    assert [u for _, _, u in out] == [ref.step(f, v).fuel_demand for f, v, _ in out]


def test_the_reader_cannot_write_and_nobody_writes_the_permissive_or_a_measurement(plant):
    plant.step()

    async def go():
        reader = await _session(plant, "gt-reader")
        writer = await _session(plant)
        refused = []
        try:
            cases = ((reader, tags.WRITE["fuel_offset"].node_id, 1.0, "Double"),
                     (reader, tags.WRITE["heartbeat"].node_id, 7, "UInt32"),
                     (writer, tags.PERMISSIVE.node_id, False, "Boolean"),
                     (writer, tags.READ["speed"].node_id, 50.0, "Double"),
                     (writer, tags.ECHO["fuel_offset"].node_id, 5.0, "Double"))
            for client, nid, value, kind in cases:
                with pytest.raises(ua.UaStatusCodeError) as exc:
                    await client.get_node(nid).write_value(_dv(value, kind))
                refused.append(type(exc.value).__name__)
            permissive = await reader.get_node(tags.PERMISSIVE.node_id).read_value()
            await writer.get_node(tags.EXPORT["max_abs_dpsi"].node_id).write_value(_dv(0.01, "Double"))
        finally:
            await reader.disconnect()
            await writer.disconnect()
        return refused, permissive

    refused, permissive = run_bounded(go())
    assert refused == ["BadUserAccessDenied"] * 5
    assert permissive is True
    assert plant.plant.server.read_attribute_value(
        ua.NodeId.from_string(tags.EXPORT["max_abs_dpsi"].node_id)).Value.Value == 0.01


def test_a_fault_verdict_raises_an_alarm_from_gt(plant):
    class Handler:
        def __init__(self) -> None:
            self.events: list[Any] = []

        def event_notification(self, event: Any) -> None:
            self.events.append(event)

    async def go():
        client = await _session(plant)
        h = Handler()
        try:
            sub = await client.create_subscription(50, h)
            await sub.subscribe_events(client.get_node(tags.node_id(tags.ALARM_SOURCE)))
            for verdict in (0, 1, 1):          # HEALTHY, FAULT, FAULT again: one alarm
                await client.write_values([client.get_node(tags.EXPORT[k].node_id) for k in
                                           ("max_abs_dpsi", "location_pct", "verdict")],
                                          [_dv(0.031, "Double"), _dv(58.0, "Double"),
                                           ua.DataValue(ua.Variant(verdict, ua.VariantType.Int32))])
            end = time.monotonic() + 5.0
            while not h.events and time.monotonic() < end:
                await asyncio.sleep(0.05)
            await asyncio.sleep(0.3)
        finally:
            await client.disconnect()
        return h.events

    events = run_bounded(go())
    assert len(events) == 1
    assert events[0].Severity == 800 and "FAULT" in events[0].Message.Text and "0.0310" in events[0].Message.Text


# -- the valve alarm condition ------------------------------------------------------------------------

CONDITION = ua.NodeId.from_string(tags.node_id("Gt.ValveFault"))
SHELVING = ua.NodeId.from_string(tags.node_id("Gt.ValveFault.ShelvingState"))
ACK = ua.NodeId(ua.ObjectIds.AcknowledgeableConditionType_Acknowledge)
FAULT_TEXT = ("gt valve health FAULT on gt_sim: max |dPsi| 0.031 >= tau 0.02 at 58.0 % valve span, window samples "
              "8192..16384: deposit")
HEALTHY_TEXT = "gt valve health HEALTHY on gt_sim: max |dPsi| 0.004 (tau 0.02) at 40.0 % valve span"


class Events:
    """An event handler: `next` waits for the next event, `none_within` checks that none comes."""

    def __init__(self) -> None:
        self.queue: asyncio.Queue = asyncio.Queue()

    def event_notification(self, event: Any) -> None:
        self.queue.put_nowait(event)

    async def next(self, timeout_s: float = 5.0) -> Any:
        return await asyncio.wait_for(self.queue.get(), timeout_s)

    async def none_within(self, seconds: float = 0.6) -> bool:
        await asyncio.sleep(seconds)
        return self.queue.empty()


async def _alarm_events(client, *extra: int) -> Events:
    """A subscription to the events of ``Gt`` with every field of OffNormalAlarmType (and of ``extra`` types)."""
    h = Events()
    sub = await client.create_subscription(20, h)
    types = [client.get_node(ua.NodeId(t)) for t in (ua.ObjectIds.OffNormalAlarmType, *extra)]
    await sub.subscribe_events(client.get_node(tags.node_id(tags.ALARM_SOURCE)), types)
    h.subscription = sub
    return h


async def _verdict(client, verdict: int, text: str = "") -> None:
    """gt's export write: message, size, place and verdict in one Write (as the bridge's session does)."""
    keys = ("message", "max_abs_dpsi", "location_pct", "verdict")
    values = [ua.DataValue(ua.Variant(text, ua.VariantType.String)), _dv(0.031, "Double"), _dv(58.0, "Double"),
              ua.DataValue(ua.Variant(verdict, ua.VariantType.Int32))]
    await client.write_values([client.get_node(tags.EXPORT[k].node_id) for k in keys], values)


async def _ack(client, event_id: bytes, comment: str = "") -> None:
    await client.get_node(CONDITION).call_method(ACK, ua.Variant(event_id, ua.VariantType.ByteString),
                                                 ua.Variant(ua.LocalizedText(comment), ua.VariantType.LocalizedText))


def _console(plant: Plant, line: str) -> Awaitable[str]:
    return plant.in_loop(plant.plant.operate(line))


def _state(ev: Any) -> tuple:
    return (getattr(ev, "ActiveState/Id"), getattr(ev, "AckedState/Id"), ev.Retain)


def test_the_valve_alarm_is_a_condition_gts_users_cannot_acknowledge(plant):
    """FAULT with gt's text: an event of the condition (active, unacknowledged, retained, severity 800, gt's
    text); gt's users may not acknowledge, a wrong EventId is refused; the console's ack and the operator's
    Acknowledge acknowledge it; HEALTHY clears it and, acknowledged, it is no longer retained; the next FAULT is
    a new event; INVALID and NO_BASELINE after it leave it active, with no event."""

    async def go():
        writer, reader, operator = [await _session(plant, u) for u in ("gt-writer", "gt-reader", "plant-operator")]
        out: dict[str, Any] = {}
        try:
            h = await _alarm_events(reader)
            await _verdict(writer, 0, HEALTHY_TEXT)
            await _verdict(writer, 1, FAULT_TEXT)
            out["raised"] = raised = await h.next()
            out["refusals"] = []
            for client, eid in ((writer, raised.EventId), (reader, raised.EventId), (operator, b"not-an-event")):
                with pytest.raises(ua.UaStatusCodeError) as exc:
                    await _ack(client, eid, "tried")
                out["refusals"].append(type(exc.value).__name__)
            out["console"] = await _console(plant, "ack seen on the DCS")
            out["acked"] = await h.next()
            await _verdict(writer, 0, HEALTHY_TEXT)
            out["cleared"] = await h.next()
            await _verdict(writer, 1, FAULT_TEXT)
            out["again"] = again = await h.next()
            await _ack(operator, again.EventId, "valve team called")
            out["acked_over_ua"] = acked = await h.next()
            with pytest.raises(ua.UaStatusCodeError) as exc:
                await _ack(operator, acked.EventId)
            out["twice"] = type(exc.value).__name__
            for code in (3, 2):                 # INVALID, NO_BASELINE: not judged, the alarm stays as it is
                await _verdict(writer, code, "INVALID on gt_sim: gap in the signals")
            out["quiet"] = await h.none_within(0.3)
            out["still"] = await (await writer.get_node(CONDITION).get_child("0:ActiveState/0:Id")).read_value()
        finally:
            for c in (writer, reader, operator):
                await c.disconnect()
        return out

    out = run_bounded(go(), 40.0)
    raised = out["raised"]
    assert _state(raised) == (True, False, True)
    assert raised.Severity == 800 and raised.Message.Text == FAULT_TEXT and "window samples" in raised.Message.Text
    assert raised.NodeId == CONDITION and raised.ConditionName == "ValveFault" and raised.SourceName == "Gt"
    assert raised.SourceNode == ua.NodeId.from_string(tags.node_id(tags.ALARM_SOURCE))
    assert raised.EventType == ua.NodeId(ua.ObjectIds.OffNormalAlarmType) and raised.BranchId.is_null()
    assert getattr(raised, "EnabledState/Id") is True and raised.SuppressedOrShelved is False
    assert raised.Time == plant.plant.epoch and isinstance(raised.EventId, bytes) and raised.EventId
    assert out["refusals"] == ["BadUserAccessDenied", "BadUserAccessDenied", "BadEventIdUnknown"]
    assert out["console"] == "alarm acknowledged"
    acked = out["acked"]
    assert _state(acked) == (True, True, True) and acked.Comment.Text == "seen on the DCS"
    assert acked.ClientUserId == "console"
    cleared = out["cleared"]
    assert _state(cleared) == (False, True, False) and cleared.Message.Text == HEALTHY_TEXT
    again = out["again"]
    assert _state(again) == (True, False, True) and again.Comment.Text == ""
    ids = [out[k].EventId for k in ("raised", "acked", "cleared", "again", "acked_over_ua")]
    assert len(set(ids)) == 5
    assert _state(out["acked_over_ua"]) == (True, True, True)
    assert out["acked_over_ua"].ClientUserId == "plant-operator"
    assert out["acked_over_ua"].Comment.Text == "valve team called"
    assert out["twice"] == "BadConditionBranchAlreadyAcked" and out["quiet"] and out["still"] is True


def test_a_shelved_alarm_raises_no_event_until_unshelved_and_a_timed_shelve_ends_on_the_plants_clock(plant):
    async def go():
        writer, operator = await _session(plant), await _session(plant, "plant-operator")
        cond = writer.get_node(CONDITION)
        out: dict[str, Any] = {}
        try:
            h = await _alarm_events(writer)
            with pytest.raises(ua.UaStatusCodeError) as exc:
                await writer.get_node(SHELVING).call_method(ua.NodeId(ua.ObjectIds.ShelvedStateMachineType_OneShotShelve))
            out["writer"] = type(exc.value).__name__
            timed = ua.NodeId(ua.ObjectIds.ShelvedStateMachineType_TimedShelve)
            out["timed_refused"] = []
            for args in ((), (ua.Variant("1000", ua.VariantType.String),)):
                with pytest.raises(ua.UaStatusCodeError) as exc:
                    await operator.get_node(SHELVING).call_method(timed, *args)
                out["timed_refused"].append(type(exc.value).__name__)
            await operator.get_node(SHELVING).call_method(ua.NodeId(ua.ObjectIds.ShelvedStateMachineType_OneShotShelve))
            out["shelved"] = await h.next()
            await _verdict(writer, 1, FAULT_TEXT)
            out["silent"] = await h.none_within()
            out["vars"] = [await (await cond.get_child(p)).read_value() for p in
                           ("0:ActiveState/0:Id", "0:SuppressedOrShelved", "0:ShelvingState/0:CurrentState")]
            await operator.get_node(SHELVING).call_method(ua.NodeId(ua.ObjectIds.ShelvedStateMachineType_Unshelve))
            out["back"] = await h.next()
            out["timed"] = await _console(plant, "shelve 1")
            out["timed_event"] = await h.next()
            await _verdict(writer, 0, HEALTHY_TEXT)
            await _verdict(writer, 1, FAULT_TEXT)
            out["silent_timed"] = await h.none_within()
            await plant.in_loop(plant.plant.step())
            out["early"] = await h.none_within(0.2)
            for _ in range(10):                   # 1 s of the plant's clock
                await plant.in_loop(plant.plant.step())
            out["expired"] = await h.next()
            with pytest.raises(ua.UaStatusCodeError) as exc:
                await operator.get_node(SHELVING).call_method(ua.NodeId(ua.ObjectIds.ShelvedStateMachineType_Unshelve))
            out["not_shelved"] = type(exc.value).__name__
        finally:
            await writer.disconnect()
            await operator.disconnect()
        return out

    out = run_bounded(go(), 40.0)
    assert out["writer"] == "BadUserAccessDenied"
    assert out["timed_refused"] == ["BadArgumentsMissing", "BadInvalidArgument"], out["timed_refused"]
    shelved = out["shelved"]
    assert shelved.SuppressedOrShelved is True and getattr(shelved, "ShelvingState/CurrentState").Text == "OneShotShelved"
    assert out["silent"] and out["vars"][:2] == [True, True] and out["vars"][2].Text == "OneShotShelved"
    back = out["back"]
    assert _state(back) == (True, False, True) and back.SuppressedOrShelved is False
    assert out["timed"] == "alarm shelved for 1 s"
    assert getattr(out["timed_event"], "ShelvingState/CurrentState").Text == "TimedShelved"
    assert out["silent_timed"] and out["early"]
    expired = out["expired"]
    assert expired.SuppressedOrShelved is False and getattr(expired, "ShelvingState/CurrentState").Text == "Unshelved"
    assert _state(expired) == (True, False, True) and out["not_shelved"] == "BadConditionNotShelved"


def test_a_client_connecting_while_the_alarm_is_retained_sees_it(plant):
    """The state is readable under the condition node, and ConditionRefresh re-sends the retained condition's
    last event between RefreshStart and RefreshEnd (gt's reader may call it, nothing else)."""

    async def go():
        writer = await _session(plant)
        try:
            first = await _alarm_events(writer)
            await _verdict(writer, 1, FAULT_TEXT)
            raised = await first.next()
        finally:
            await writer.disconnect()
        late = await _session(plant, "gt-reader")
        try:
            cond = late.get_node(CONDITION)
            values = [await (await cond.get_child(p)).read_value() for p in
                      ("0:ActiveState/0:Id", "0:AckedState/0:Id", "0:Retain", "0:Message", "0:Severity", "0:EventId")]
            h = await _alarm_events(late, ua.ObjectIds.RefreshStartEventType, ua.ObjectIds.RefreshEndEventType)
            quiet = await h.none_within(0.3)
            await late.get_node(ua.NodeId(ua.ObjectIds.ConditionType)).call_method(
                ua.NodeId(ua.ObjectIds.ConditionType_ConditionRefresh),
                ua.Variant(h.subscription.subscription_id, ua.VariantType.UInt32))
            refreshed = [await h.next() for _ in range(3)]
            with pytest.raises(ua.UaStatusCodeError) as exc:
                await late.get_node(ua.NodeId(ua.ObjectIds.ConditionType)).call_method(
                    ua.NodeId(ua.ObjectIds.ConditionType_ConditionRefresh), ua.Variant(999999, ua.VariantType.UInt32))
        finally:
            await late.disconnect()
        return raised, values, quiet, refreshed, type(exc.value).__name__

    raised, values, quiet, refreshed, bad_sub = run_bounded(go(), 40.0)
    assert values[:3] == [True, False, True] and values[3].Text == FAULT_TEXT and values[4] == 800
    assert values[5] == raised.EventId and quiet
    assert [e.EventType for e in refreshed] == [ua.NodeId(ua.ObjectIds.RefreshStartEventType),
                                                ua.NodeId(ua.ObjectIds.OffNormalAlarmType),
                                                ua.NodeId(ua.ObjectIds.RefreshEndEventType)]
    assert refreshed[1].EventId == raised.EventId and _state(refreshed[1]) == (True, False, True)
    assert bad_sub == "BadSubscriptionIdInvalid"


def test_the_bridge_counts_the_plants_alarm_once_per_activation_and_learns_an_active_one_on_connecting(plant, unit):
    """The bridge's session: a FAULT it exports raises the condition (one plant alarm); acknowledging and
    clearing it are logged, not counted; a session connecting while it is active learns of it through
    ConditionRefresh (one alarm, not one per refresh); a new FAULT after the clear is a second alarm."""
    from gt_plant.session import PlantSession, SessionCallbacks, SessionThread

    prof = replace(load_profile(unit["profile"]), opcua=_section(plant))
    started = []

    def session() -> tuple[Any, list]:
        logs: list = []
        s = PlantSession(prof, os.environ["GT_OPCUA_PASSWORD"],
                         SessionCallbacks(lambda row: None, lambda a: None, lambda lv, text: logs.append(text)))
        th = SessionThread(s)
        th.start()
        started.append(th)
        return s, logs

    def until(pred, timeout_s: float = 10.0) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not pred():
            time.sleep(0.02)
        return pred()

    exports = {"max_abs_dpsi": 0.031, "location_pct": 58.0, "message": FAULT_TEXT}
    try:
        first, logs = session()
        assert until(lambda: first.stats().connected), first.stats()
        first.offer_export({**exports, "verdict": 1}, alarm=FAULT_TEXT)
        assert until(lambda: first.stats().plant_alarms == 1), (first.stats(), logs)
        assert plant.call(plant.plant.operate("ack seen by the desk")) and until(
            lambda: any("acknowledged" in t for t in logs)), logs
        second, logs2 = session()                          # connects while the alarm is active and retained
        assert until(lambda: second.stats().plant_alarms == 1), (second.stats(), logs2)
        first.offer_export({**exports, "verdict": 0, "message": "HEALTHY"})
        assert until(lambda: any("cleared" in t for t in logs)), logs
        first.offer_export({**exports, "verdict": 1}, alarm=FAULT_TEXT)
        assert until(lambda: first.stats().plant_alarms == 2 and second.stats().plant_alarms == 2), (
            first.stats(), second.stats())
        time.sleep(0.5)
        assert first.stats().plant_alarms == 2 and second.stats().plant_alarms == 2
        assert any(f"the plant raised an alarm (severity 800): {FAULT_TEXT}" in t for t in logs)
    finally:
        for th in started:
            assert th.stop(10.0)


def test_console_alarm_lines_are_read_or_refused():
    assert tags.alarm_command("ack seen it  \n") == tags.AlarmLine("ack", "seen it")
    assert tags.alarm_command("ack") == tags.AlarmLine("ack")
    assert tags.alarm_command("shelve") == tags.AlarmLine("shelve")
    assert tags.alarm_command("shelve 90") == tags.AlarmLine("shelve", seconds=90.0)
    assert tags.alarm_command("unshelve") == tags.AlarmLine("unshelve")
    assert tags.alarm_command("load 0.8") is None
    for bad, why in (("shelve soon", "SECONDS a number"), ("unshelve now", "takes nothing")):
        with pytest.raises(ValueError, match=why):
            tags.alarm_command(bad)
    with pytest.raises(ValueError, match="ack \\[COMMENT\\], shelve \\[SECONDS\\], unshelve"):
        tags.console(Simulator(_options_config()), "warp 9")


def test_console_alarm_lines_refused_by_the_condition_say_why(plant):
    for line, why in (("ack", "no alarm to acknowledge"), ("unshelve", "not shelved"),
                      ("shelve 0", "shelving time must be > 0")):
        with pytest.raises(ValueError, match=why):
            plant.call(plant.plant.operate(line))
    assert plant.call(plant.plant.operate("shelve")) == "alarm shelved until it clears"
    with pytest.raises(ValueError, match="already shelved"):
        plant.call(plant.plant.operate("shelve"))


def test_the_scenario_flags_configure_the_simulator_as_the_sim_node_parameters_do(unit):
    """The chapter-3 experiment (r_e = U[-4, 4] % at 70 % load) is the sim node's: the same SimConfig, so the
    same seed gives the same samples; the fault and load flags are the node's keys; the rate is the profile's."""
    from gt_sim import scenario as sc
    from gt_sim.excitation import CHAPTER3
    from gt_sim.simulator import SimConfig
    from gt_sim.valve import Contamination

    o = _options(unit, "--excitation-r-e-amp-pct", "4", "--seed", "1")
    assert o.sim == SimConfig(excitation=CHAPTER3, seed=1) == sc.config_from_parameters(
        {"excitation_r_e_amp_pct": 4.0, "seed": 1})
    o = _options(unit, "--load", "0.6", "--fault", "--fault-scale", "2", "--fault-onset-s", "60", "--fault-kappa",
                 "0.05", "--fault-c-pct", "50", "--fault-sigma", "15", "--noise-scale", "0")
    assert (o.sim.load_fraction, o.sim.contamination_onset_s, o.sim.sample_rate_hz) == (0.6, 60.0, 10.0)
    assert o.sim.contamination == Contamination(kappa=(0.05,), c=(50.0,), sigma=(15.0,), scale=2.0)
    assert o.sim.noise.speed_pct == 0.0 and o.sim.seed == 3
    scenario = unit["dir"] / "scenario.yaml"
    scenario.write_text("load_fraction: 0.5\nexcitation_fuel_amp: 0.05\n")
    o = _options(unit, "--scenario", str(scenario), "--load", "0.8")      # flags on top of the file
    assert (o.sim.load_fraction, o.sim.excitation.fuel) == (0.8, 0.05)
    assert (o.real_time_factor, o.permissive, o.lockstep, o.duration_s) == (1.0, True, False, 0.0)
    assert o.server_trusted == unit["pki"].server_trusted and o.section.limits.fuel_rate_pct_per_s == 20.0


# -- the operator console ------------------------------------------------------------------------------

def test_console_lines_change_the_simulator_or_are_refused_with_the_reason():
    sim = Simulator(_options_config())
    assert tags.console(sim, "permissive off\n") == ("permissive off", False)
    msg, perm = tags.console(sim, "load 0.8 0.01")
    assert perm is None and sim.load_setpoint == pytest.approx(0.8) and "ramp" in msg
    tags.console(sim, "fault on 2")
    assert sim.contamination is not None and sim.contamination.scale == 2.0
    tags.console(sim, "fault off")
    assert sim.contamination is None
    tags.console(sim, "excitation 0 0.05 0.05 0.05")
    assert (sim.excitation.speed_ref, sim.excitation.fuel, sim.excitation.load) == (0.0, 0.05, 0.05)
    tags.console(sim, "excitation off")
    assert not sim.excitation.active
    for bad, why in (("load 1.5", "outside the operating range"), ("load x", "could not convert"),
                     ("permissive maybe", "on or off"), ("fault off 3", "commands are"),
                     ("excitation 20 0 0 0", "not a safe experiment"), ("warp 9", "commands are")):
        with pytest.raises(ValueError, match=why):
            tags.console(sim, bad)
    assert sim.load_setpoint == pytest.approx(0.8) and not sim.excitation.active


# -- the command line ----------------------------------------------------------------------------------

def test_bad_configurations_exit_2_with_one_line(unit, tmp_path, capsys, monkeypatch):
    base = ["--pki", str(unit["pki"].directory), "--users", str(unit["users"])]
    no_opcua = tmp_path / "plain.yaml"
    no_opcua.write_text(unit["profile"].read_text().split("opcua:")[0])
    endpoint = ["--endpoint", f"opc.tcp://127.0.0.1:{free_port()}/gt/gt_sim"]
    cases = (
        (["--profile", str(tmp_path / "missing.yaml"), *base], "missing.yaml"),
        (["--profile", str(no_opcua), *base], "command path"),
        (["--profile", str(unit["profile"]), *base, "--load", "1.5"], "load_fraction"),
        (["--profile", str(unit["profile"]), *base, "--fault-growth-per-day", "0.1"], "needs fault_enabled"),
        (["--profile", str(unit["profile"]), *base, "--real-time-factor", "-1"], "--real-time-factor"),
        (["--profile", str(unit["profile"]), *base, "--endpoint", "http://127.0.0.1:1/x"], "opc.tcp://"),
        (["--profile", str(unit["profile"]), "--pki", str(tmp_path), "--users", str(unit["users"]), *endpoint],
         "server_cert.der"),
        (["--profile", str(unit["profile"]), *base, "--bogus"], "unrecognized arguments"),
        (["--pki", str(unit["pki"].directory)], "required"),
    )
    for args, why in cases:
        try:
            rc = main(args)
        except SystemExit as exc:         # argparse's own refusals
            rc = exc.code
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2, (args, err)
        assert len(err) == 1 and err[0].startswith("gt-opcua-plant: error:") and why in err[0], (args, err)
    pw = unit["passwords"]["GT_OPCUA_PASSWORD"]
    monkeypatch.setenv("GT_TEST_READER_PASSWORD", "")
    assert main(["--profile", str(unit["profile"]), *base]) == 2
    err = capsys.readouterr().err
    assert "GT_TEST_READER_PASSWORD" in err and pw not in err


@pytest.mark.integration
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_emulator_with_exit_0(unit, sig):
    """The console script's process: it listens, answers the operator console on stdout, and a signal ends it
    with exit 0, its figures on stderr, no traceback and no password."""
    url = f"opc.tcp://127.0.0.1:{free_port()}/gt/gt_sim"
    proc = subprocess.Popen([sys.executable, "-m", "gt_sim.opcua_plant", "--profile", str(unit["profile"]),
                             "--pki", str(unit["pki"].directory), "--users", str(unit["users"]), "--endpoint", url,
                             "--real-time-factor", "1", "--console"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        _wait_listening(url, proc, 90.0)
        proc.stdin.write("load 0.8 0.01\nfault sideways\n")
        proc.stdin.flush()
        lines = _lines(proc.stdout)
        answers = [lines.get(timeout=20.0), lines.get(timeout=20.0)]
        proc.send_signal(sig)
        proc.wait(timeout=30.0)              # its stderr is a few lines: the pipe does not fill
        err = proc.stderr.read()
        out = "\n".join(lines.queue)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10.0)
    assert answers[0] == "ok: load set point 0.800 (ramp 0.01/s)" and answers[1].startswith("refused: 'fault")
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "finished:" in err
    assert unit["passwords"]["GT_OPCUA_PASSWORD"] not in err + out


def _lines(stream) -> queue.Queue:
    """The lines of ``stream`` as they come (a reader thread; ``get(timeout=...)`` bounds each wait)."""
    q: queue.Queue = queue.Queue()

    def read() -> None:
        for line in stream:
            q.put(line.strip())

    threading.Thread(target=read, daemon=True).start()
    return q


def _wait_listening(url: str, proc: subprocess.Popen, timeout_s: float) -> None:
    host, port = url.split("//")[1].split("/")[0].split(":")
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, "the emulator ended before listening"
        try:
            with socket.create_connection((host, int(port)), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise AssertionError(f"nothing listens on {url} after {timeout_s} s")


# -- running -------------------------------------------------------------------------------------------

@pytest.mark.integration
def test_lockstep_with_a_partner_answering_every_sample(unit):
    """--lockstep at real-time factor 0: each sample waits for gt's heartbeat, so every command reaches the
    sample after it (the echo of row k is the request written after row k - 1)."""
    options = _options(unit, "--lockstep", "--real-time-factor", "0", "--duration-s", "3.0")
    p = Plant(options)
    rows: list[tuple[float, float]] = []

    async def partner(done: asyncio.Event):
        client = await _session(p)
        w = Writer(client)
        sim_time, echo = client.get_node(tags.SIM_TIME.node_id), client.get_node(tags.ECHO["fuel_offset"].node_id)
        last = -1.0
        try:
            while not done.is_set():
                t, f = await client.read_values([sim_time, echo])
                if t != last and not math.isnan(t):
                    last = t
                    rows.append((t, f))
                    await w.send(0.1 * (len(rows) % 3), 0.0)
                else:
                    await asyncio.sleep(0.002)
        finally:
            await client.disconnect()

    async def go():
        done = asyncio.Event()
        task = asyncio.ensure_future(partner(done))
        await asyncio.sleep(0.3)
        summary = await p.in_loop(p.plant.run(asyncio.Event()))
        await asyncio.sleep(0.2)
        done.set()
        await task
        return summary

    try:
        summary = run_bounded(go(), 60.0)
    finally:
        p.stop()
    assert summary["samples"] == 31 and summary["lockstep_timeouts"] == 0
    times = [t for t, _ in rows]
    assert times == pytest.approx([k * DT for k in range(len(times))]) and len(times) >= 30
    for k in range(1, len(rows)):
        assert rows[k][1] == pytest.approx(0.1 * (k % 3)), k       # request after row k-1 applied to row k


@pytest.mark.integration
def test_real_time_keeps_pace_at_10_hz_and_a_subscriber_sees_every_sample(unit):
    """Real-time factor 1: 2 s of simulated time take 2 s of wall time, and a SimTime subscription (what the
    bridge follows) sees every sample once, stamped epoch + k * period, the epoch the wall time of the first."""
    p = Plant(_options(unit, "--real-time-factor", "1", "--duration-s", "2.0"))
    seen: list[tuple[float, Any]] = []

    class Handler:
        def datachange_notification(self, node: Any, value: Any, data: Any) -> None:
            dv = data.monitored_item.Value
            if not math.isnan(value):
                seen.append((value, dv.SourceTimestamp, time.time()))

    async def go():
        client = await _session(p, "gt-reader")
        try:
            sub = await client.create_subscription(0, Handler())
            await sub.subscribe_data_change(client.get_node(tags.SIM_TIME.node_id))
            summary = await p.in_loop(p.plant.run(asyncio.Event()))
            await asyncio.sleep(0.5)
            return summary
        finally:
            await client.disconnect()

    try:
        summary = run_bounded(go(), 60.0)
    finally:
        p.stop()
    assert summary["samples"] == 21 and 1.9 <= summary["wall_s"] <= 2.6, summary
    assert [t for t, _, _ in seen] == pytest.approx([k * DT for k in range(21)])
    assert [ts for _, ts, _ in seen] == [p.plant.epoch + timedelta(seconds=k * DT) for k in range(21)]
    # at real time a sample's stamp is the wall time it was served: this client had it a few ms later
    lags = sorted(rx - ts.replace(tzinfo=timezone.utc).timestamp() for _, ts, rx in seen)
    assert -0.01 < lags[0] and lags[len(lags) // 2] < 0.1, lags


def test_the_help_shows_the_scenario_flags_units(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    assert "excitation half-width on the speed reference [% rated]" in " ".join(out.split())
    assert "option_strings" not in out
