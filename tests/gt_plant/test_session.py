"""The bridge's OPC UA session (gt_plant.session) against a real asyncua server on 127.0.0.1, secured as a plant
is (gt_plant.security: Basic256Sha256 SignAndEncrypt, trusted certificates, a writer user): rows with source
stamps and status codes, the command path's gate and heartbeat, a server stop and restart, shutdown.

`MiniPlant` is a unit's control system in miniature: a sample every ``period_s`` of its own time (real time
unless told), each read tag written with the sample's source timestamp and status, the sample-time tag last;
its DCS applies gt's offsets only while ``Gt.Active`` and the permissive are on, and echoes them.
"""
from __future__ import annotations

import asyncio
import datetime as dt
import logging
import math
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from gt_plant.errors import PlantConnectionError, PlantError
from gt_plant.security import secure_server
from gt_plant.session import PlantSession, SessionCallbacks, SessionThread, bad_quality_text
from gt_unit.profile import parse_profile
from rosharness import wait_until
from ports import free_port

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "gt_sim" / "profiles" / "gt_sim.yaml"
EPOCH_LAG_S = 2.5                    # the plant's clock runs this far behind the host's (for the skew)
PERIOD_S = 0.05
ROLES = {"speed": "Speed", "speed_ref": "SpeedRef", "fuel_command": "FuelCommand", "t5": "T5",
         "excitation_active": "ExcitationActive"}
GT = {"fuel_offset": ("FuelOffset", 0.0), "vigv_offset": ("VigvOffset", 0.0), "heartbeat": ("Heartbeat", "u32"),
      "active": ("Active", False), "echo_fuel": ("FuelOffsetApplied", 0.0), "echo_vigv": ("VigvOffsetApplied", 0.0),
      "permissive": ("Permissive", True), "verdict": ("ValveVerdict", "i32"), "mode": ("Mode", "i32"),
      "max_abs_dpsi": ("ValveMaxDpsi", 0.0), "message": ("ValveMessage", "")}
WRITABLE = ("fuel_offset", "vigv_offset", "heartbeat", "active", "verdict", "mode", "max_abs_dpsi", "message")


def nid(name: str) -> str:
    return f"ns=2;s=Unit.{name}"


def value_of(role: str, k: int) -> float:
    """What the plant measures at sample k (different per role, exact in binary)."""
    if role == "excitation_active":
        return float(k % 2)
    return {"speed": 100.0, "speed_ref": 101.0, "fuel_command": 40.0, "t5": 800.0}[role] + k / 8.0


class MiniPlant:
    """A secured asyncua server whose loop runs in a thread of its own (module docstring). ``bad`` maps a
    sample index to the roles it serves with a Bad status; `stop_server` / `start_server` take the server
    away and back while the plant's time goes on."""

    def __init__(self, pki: Any, users: Any, port: int, period_s: float = PERIOD_S, speed: float = 1.0):
        self.url = f"opc.tcp://127.0.0.1:{port}/gt/mini"
        self.pki, self.users, self.period, self.speed = pki, users, period_s, speed
        self.bad: dict[int, tuple[str, ...]] = {}
        self.permissive = True
        self.k = -1
        self.epoch = time.time() - EPOCH_LAG_S
        self.heartbeats: list[int] = []         # every value a client wrote to Gt.Heartbeat, in order
        self.writes: list[tuple[int, dict]] = []  # (plant sample, command tags) whenever Gt.Heartbeat is written
        self.served: list[int] = []             # sample indices written while the server was up
        self.server: Any = None
        self._nodes: dict[str, Any] = {}
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._stepper: Any = None

    def call(self, coro: Any, timeout_s: float = 20.0) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout_s)

    def start(self) -> None:
        self._thread.start()
        self.call(self._start(), 90.0)           # Server.init takes seconds on a loaded machine
        self._stepper = asyncio.run_coroutine_threadsafe(self._step_forever(), self._loop)

    def __enter__(self) -> "MiniPlant":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start_server(self) -> None:
        self.call(self._start(), 90.0)

    def reset(self) -> None:
        """The plant as a new test finds it: all Good, permissive on, no writes recorded, the server up."""
        self.bad, self.permissive = {}, True
        if self.server is None:
            self.start_server()
        self.heartbeats.clear()
        self.writes.clear()

    def stop_server(self) -> None:
        self.call(self._stop())

    def close(self) -> None:
        if self._stepper is not None:
            self._stepper.cancel()
        if self.server is not None:
            try:
                self.call(self._stop())
            except Exception:  # noqa: BLE001 - teardown goes on
                pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10.0)

    def value(self, key: str) -> Any:
        return self.call(self._nodes[key].read_value())

    async def _start(self) -> None:
        from asyncua import Server, ua

        server = Server()
        await server.init()
        server.set_endpoint(self.url)
        server.disable_clock()
        await secure_server(server, policy="Basic256Sha256", certificate=self.pki.server_cert,
                            private_key=self.pki.server_key, trusted=self.pki.server_trusted, users=self.users.users)
        idx = await server.register_namespace("urn:gt:test:mini")
        unit = await server.nodes.objects.add_object(idx, "Unit")
        nodes: dict[str, Any] = {"sim_time": await unit.add_variable(nid("SimTime"), "SimTime", 0.0)}
        for role, name in ROLES.items():
            start = False if role == "excitation_active" else 0.0
            nodes[role] = await unit.add_variable(nid(name), name, start)
        gt = await unit.add_object(nid("Gt"), "Gt")
        await gt.set_event_notifier([ua.EventNotifier.SubscribeToEvents])
        self._alarm = await server.get_event_generator(ua.ObjectIds.OffNormalAlarmType, gt)
        for key, (name, start) in GT.items():
            kind = {"u32": ua.Variant(0, ua.VariantType.UInt32), "i32": ua.Variant(0, ua.VariantType.Int32)}
            nodes[key] = await gt.add_variable(nid(f"Gt.{name}"), name, kind.get(start, start))
            if key in WRITABLE:
                await nodes[key].set_writable()
        await server.start()
        old = self._nodes
        self._nodes, self.server = nodes, server
        if old:                                     # the plant's state goes on across a server restart
            await self._write(nodes["permissive"], self.permissive)
        server.iserver.aspace.add_datachange_callback(nodes["heartbeat"].nodeid, ua.AttributeIds.Value,
                                                      self._on_heartbeat)
        server.iserver.aspace.add_datachange_callback(nodes["verdict"].nodeid, ua.AttributeIds.Value,
                                                      self._on_verdict)

    async def _on_verdict(self, handle: Any, dv: Any) -> None:  # noqa: ARG002
        """The plant's alarm system: a FAULT verdict raises an alarm (severity 800) from Gt."""
        if dv.Value is not None and dv.Value.Value == 1:
            self._alarm.event.Severity = 800
            await self._alarm.trigger(message="gt: fuel valve FAULT")

    async def _on_heartbeat(self, handle: Any, dv: Any) -> None:  # noqa: ARG002
        self.heartbeats.append(int(dv.Value.Value))
        self.writes.append((self.k, {k: await self._nodes[k].read_value()
                                     for k in ("fuel_offset", "vigv_offset", "active")}))

    async def _stop(self) -> None:
        server, self.server = self.server, None
        if server is not None:
            await server.stop()

    async def _write(self, node: Any, value: Any, status: int = 0, t: float | None = None) -> None:
        from asyncua import ua

        kind = ua.VariantType.Boolean if isinstance(value, bool) else ua.VariantType.Double
        src = None if t is None else dt.datetime.fromtimestamp(self.epoch + t, tz=dt.timezone.utc)
        dv = ua.DataValue(ua.Variant(None if status else value, ua.VariantType.Null if status else kind),
                          StatusCode=ua.StatusCode(status), SourceTimestamp=src,
                          ServerTimestamp=dt.datetime.now(dt.timezone.utc))
        await self.server.write_attribute_value(node.nodeid, dv)

    async def _step_forever(self) -> None:
        t0 = time.monotonic()
        self.epoch = time.time() - EPOCH_LAG_S          # sample 0 is now, on a clock EPOCH_LAG_S behind
        while True:
            self.k += 1
            k, t = self.k, self.k * self.period
            if self.server is not None:
                await self._sample(k, t)
            await asyncio.sleep(max(0.0, t0 + (k + 1) * self.period / self.speed - time.monotonic()))

    async def _sample(self, k: int, t: float) -> None:
        n = self._nodes
        active = bool(await n["active"].read_value()) and self.permissive
        applied = [float(await n[x].read_value()) if active else 0.0 for x in ("fuel_offset", "vigv_offset")]
        for role in ROLES:
            status = 0x80000000 if role in self.bad.get(k, ()) else 0
            v = value_of(role, k)
            await self._write(n[role], bool(v) if role == "excitation_active" else v, status, t)
        await self._write(n["echo_fuel"], applied[0], 0, t)
        await self._write(n["echo_vigv"], applied[1], 0, t)
        await self._write(n["permissive"], self.permissive, 0, t)
        await self._write(n["sim_time"], t, 0, t)
        self.served.append(k)


@pytest.fixture(scope="module")
def mini_plant(pki, plant_users):
    with MiniPlant(pki, plant_users, free_port()) as p:
        yield p


@pytest.fixture
def plant(mini_plant):
    """The module's plant, reset for this test (each test's session is stopped before the next starts)."""
    mini_plant.reset()
    return mini_plant


def profile_for(url: str, pki: Any, users: Any, tmp_path: Path, **opcua: Any):
    """gt_sim's profile at the mini plant's period with an opcua: section naming its tags."""
    doc = yaml.safe_load(SHIPPED.read_text())
    doc["sample_period_s"] = PERIOD_S
    section = {
        "endpoint": url, "security": {"policy": "Basic256Sha256", "mode": "SignAndEncrypt"},
        "certificate": str(pki.bridge_cert), "private_key": str(pki.bridge_key), "trusted": str(pki.trusted),
        "user": {"name": "gt-writer", "password_file": str(users.users_file.parent / "secrets" / "gt-writer")},
        "read": {role: nid(name) for role, name in ROLES.items()},
        "write": {"fuel_offset": nid("Gt.FuelOffset"), "vigv_offset": nid("Gt.VigvOffset"),
                  "heartbeat": nid("Gt.Heartbeat"), "active": nid("Gt.Active")},
        "echo": {"fuel_offset": nid("Gt.FuelOffsetApplied"), "vigv_offset": nid("Gt.VigvOffsetApplied")},
        "permissive": nid("Gt.Permissive"),
        "limits": {"fuel_offset_pct": 2.0, "vigv_offset_deg": 3.0, "fuel_rate_pct_per_s": 10.0,
                   "vigv_rate_deg_per_s": 100.0},
        "heartbeat_timeout_s": 1.0, "sim_time": nid("SimTime"),
        "export": {"verdict": nid("Gt.ValveVerdict"), "mode": nid("Gt.Mode"), "max_abs_dpsi": nid("Gt.ValveMaxDpsi"),
                   "message": nid("Gt.ValveMessage"), "alarm_source": nid("Gt")},
        "reconnect": {"initial_s": 0.1, "max_s": 0.4},
    }
    section.update(opcua)
    doc["opcua"] = section
    path = tmp_path / "unit.yaml"
    path.write_text(yaml.safe_dump(doc))
    return parse_profile(doc, str(path))


def started_session(prof: Any, password: str, callbacks: SessionCallbacks,
                    **kw: Any) -> tuple[PlantSession, SessionThread]:
    """A PlantSession on ``prof`` (``kw``: its other arguments) running in its SessionThread, which the caller
    stops."""
    s = PlantSession(prof, password, callbacks, **kw)
    th = SessionThread(s)
    th.start()
    return s, th


class Recorder:
    """The session's callbacks: rows, applied offsets and log lines, kept in order."""

    def __init__(self) -> None:
        self.rows: list[Any] = []
        self.applied: list[Any] = []
        self.logs: list[tuple[str, str]] = []

    def callbacks(self) -> SessionCallbacks:
        return SessionCallbacks(self.rows.append, self.applied.append, lambda lv, text: self.logs.append((lv, text)))


@pytest.fixture
def bridge(plant, pki, plant_users, tmp_path):
    """``bridge(**opcua)``: a started session on the mini plant and its recorder; stopped at the end."""
    threads: list[SessionThread] = []

    def make(**opcua: Any) -> tuple[PlantSession, Recorder]:
        rec = Recorder()
        prof = profile_for(plant.url, pki, plant_users, tmp_path, **opcua)
        s, th = started_session(prof, plant_users.passwords["gt-writer"], rec.callbacks(), connect_timeout_s=4.0)
        threads.append(th)
        return s, rec

    yield make
    for th in threads:
        assert th.stop(10.0), "the session did not stop within 10 s"


def test_rows_carry_source_stamps_values_and_the_indices_of_their_samples(plant, bridge):
    s, rec = bridge()
    assert wait_until(lambda: len(rec.rows) >= 30, 60.0), (rec.logs, s.stats())
    rows = rec.rows[:30]
    idx = [r.sample_index for r in rows]
    # one index per plant sample; a sample the bridge could not read in time (a loaded host) is a jump of the
    # index, counted as a gap, never a row out of place (the stamps below tie each index to its sample)
    jumps = sum(b - a > 1 for a, b in zip(idx, idx[1:]))
    assert all(b > a for a, b in zip(idx, idx[1:])) and idx[-1] - idx[0] - 29 <= 10
    assert idx[0] == 0                                  # the Assembler's epoch is the first row seen
    k0 = round((rows[0].stamp_s - plant.epoch) / PERIOD_S)
    for r in rows:
        k = k0 + r.sample_index
        assert r.stamp_s == pytest.approx(plant.epoch + k * PERIOD_S, abs=1e-3)     # the source timestamp
        assert r.values["speed"] == value_of("speed", k) and r.values["t5"] == value_of("t5", k)
        assert r.values["excitation_active"] == value_of("excitation_active", k)
        assert not r.bad and not r.missing
    st = s.stats()
    assert st.connected and st.connects == 1 and st.reconnects == 0 and st.gaps >= jumps
    # the skew from the newest row of each batch the plant's publish brought (one per row on a quiet host)
    assert st.skew_n >= 5 and st.skew_offset_s == pytest.approx(EPOCH_LAG_S, abs=0.25)


def test_bad_quality_is_nan_named_with_its_time(plant, bridge):
    s, rec = bridge()
    assert wait_until(lambda: len(rec.rows) >= 3, 60.0), rec.logs
    k_bad = plant.k + 10
    plant.bad = {k_bad: ("speed", "t5"), k_bad + 1: ("speed",)}
    k0 = round((rec.rows[0].stamp_s - plant.epoch) / PERIOD_S)
    assert wait_until(lambda: s.stats().bad_samples >= 2 and k0 + rec.rows[-1].sample_index >= k_bad + 2, 20.0), \
        s.stats()
    by_k = {k0 + r.sample_index: r for r in rec.rows}
    assert by_k[k_bad].bad == ("speed", "t5") and math.isnan(by_k[k_bad].values["speed"])
    assert math.isnan(by_k[k_bad].values["t5"]) and by_k[k_bad].values["fuel_command"] == value_of("fuel_command", k_bad)
    assert by_k[k_bad + 1].bad == ("speed",) and by_k[k_bad + 2].bad == ()
    st = s.stats()
    assert st.bad_samples == 2
    assert st.last_bad == bad_quality_text(plant.epoch + (k_bad + 1) * PERIOD_S, ("speed",))
    assert st.last_bad.startswith("bad quality from the plant at ") and st.last_bad.endswith(": speed")


def test_heartbeat_every_sample_and_no_write_without_an_active_controller(plant, bridge):
    s, rec = bridge()
    assert wait_until(lambda: len(rec.rows) >= 20 and len(plant.heartbeats) >= 19, 60.0), (rec.logs, s.stats())
    hb = list(plant.heartbeats)
    assert hb[:19] == list(range(1, 20))               # one write per row, counting up, none skipped
    assert all(w["fuel_offset"] == 0.0 and w["vigv_offset"] == 0.0 and w["active"] is False for _, w in plant.writes)
    # commands that arrive while the controller's status is not ACTIVE are not written
    for _ in range(10):
        n = len(rec.rows)
        s.offer_command(rec.rows[-1].sample_index, 1.0, 1.0, True)
        wait_until(lambda n=n: len(rec.rows) > n, 5.0)
    assert all(w["active"] is False and w["fuel_offset"] == 0.0 for _, w in plant.writes)
    st = s.stats()
    assert st.active is False and "controller not active" in st.reason
    # the counter the session shows is one it wrote (the plant may have the next one already)
    assert st.steps >= 19 and wait_until(lambda: st.heartbeat in plant.heartbeats, 2.0)


def answer(s: PlantSession, rec: Recorder, fuel: float, vigv: float, n: int, active: bool = True) -> None:
    """Answer the next ``n`` rows as a controller does (the command carries the row's index)."""
    seen = len(rec.rows)
    for _ in range(n):
        assert wait_until(lambda seen=seen: len(rec.rows) > seen, 5.0), "no row"
        seen = len(rec.rows)
        s.offer_command(rec.rows[-1].sample_index, fuel, vigv, active)


def test_command_path_clamps_ramps_and_obeys_the_permissive(plant, bridge):
    s, rec = bridge()
    assert wait_until(lambda: len(rec.rows) >= 3, 60.0), rec.logs
    s.offer_status(True, 1)
    answer(s, rec, 9.0, -1.0, 12)                      # fuel beyond its 2 % limit; ramp 10 %/s = 0.5 per sample
    assert wait_until(lambda: s.stats().fuel_offset == 2.0, 5.0), s.stats()
    fuel = [w["fuel_offset"] for _, w in plant.writes if w["active"]]
    assert fuel[:4] == [0.5, 1.0, 1.5, 2.0]             # bumpless from zero, never more than the ramp
    assert max(fuel) == 2.0 and all(abs(b - a) <= 0.5 + 1e-12 for a, b in zip([0.0] + fuel, fuel))
    vigv = [w["vigv_offset"] for _, w in plant.writes if w["active"]]
    assert set(vigv) == {-1.0}
    st = s.stats()
    assert st.rate_fuel >= 3 and st.limit_fuel >= 1 and st.limit_vigv == 0
    # the plant applied what gt wrote: the echo comes back as the command of the previous row
    assert wait_until(lambda: any(a.fuel == 2.0 and a.active for a in rec.applied), 5.0)
    plant.permissive = False
    answer(s, rec, 9.0, -1.0, 6)
    assert wait_until(lambda: not s.stats().permissive and s.stats().active is False, 5.0), s.stats()
    last = plant.writes[-1][1]
    assert last == {"fuel_offset": 0.0, "vigv_offset": 0.0, "active": False}
    assert "permissive off" in s.stats().reason
    plant.permissive = True
    answer(s, rec, 9.0, -1.0, 3)
    assert wait_until(lambda: s.stats().active, 5.0)
    again = [w["fuel_offset"] for _, w in plant.writes[-3:]]
    assert again[0] <= 0.5                              # re-activation ramps from zero again


def test_a_command_that_stops_coming_is_held_then_dropped(plant, bridge):
    s, rec = bridge(heartbeat_timeout_s=0.3)
    assert wait_until(lambda: len(rec.rows) >= 3, 60.0), rec.logs
    s.offer_status(True, 1)
    answer(s, rec, 0.5, 0.0, 3)
    assert wait_until(lambda: s.stats().active, 5.0)
    # the controller dies: the next rows hold its last command until it is older than 0.3 s, then zeros
    assert wait_until(lambda: s.stats().active is False, 5.0), s.stats()
    st = s.stats()
    assert st.held_steps >= 3 and st.stale_requests >= 1 and "stale request" in st.reason
    assert plant.writes[-1][1]["active"] is False


@pytest.mark.integration
def test_server_restart_reconnects_and_the_gap_is_a_jump(plant, bridge):
    s, rec = bridge()
    assert wait_until(lambda: len(rec.rows) >= 10, 60.0), rec.logs
    plant.stop_server()
    down_from = plant.k
    time.sleep(1.0)
    plant.start_server()
    up_at = plant.k
    assert wait_until(lambda: s.stats().reconnects == 1 and len(rec.rows) > 0
                      and rec.rows[-1].sample_index > up_at - down_from + 10, 60.0), (rec.logs, s.stats())
    idx = [r.sample_index for r in rec.rows]
    assert idx == sorted(set(idx))                      # strictly increasing: nothing repeated
    jumps = [(a, b) for a, b in zip(idx, idx[1:]) if b != a + 1]
    assert len(jumps) == 1
    a, b = jumps[0]
    assert b - a - 1 >= 0.8 / PERIOD_S                  # about a second of samples missing, none filled in
    k0 = round((rec.rows[0].stamp_s - plant.epoch) / PERIOD_S)
    for r in rec.rows:                                   # every row is one the plant served, with its values
        k = k0 + r.sample_index
        assert k in plant.served and r.values["speed"] == value_of("speed", k)
    st = s.stats()
    assert st.losses == 1 and st.connects == 2 and st.gaps == 1 and st.gap_samples == b - a - 1
    assert any(lv == "warn" and "lost the connection" in t for lv, t in rec.logs)
    assert any("reconnected" in t for _, t in rec.logs)


def test_stop_writes_zeros_and_drops_active(plant, bridge, pki, plant_users, tmp_path):
    rec = Recorder()
    prof = profile_for(plant.url, pki, plant_users, tmp_path)
    s, th = started_session(prof, plant_users.passwords["gt-writer"], rec.callbacks())
    try:
        assert wait_until(lambda: len(rec.rows) >= 3, 60.0), rec.logs
        s.offer_status(True, 1)
        answer(s, rec, 1.0, 1.0, 5)
        assert wait_until(lambda: plant.value("active") is True and plant.value("fuel_offset") > 0.0, 5.0)
    finally:
        assert th.stop(10.0)
    assert plant.value("fuel_offset") == 0.0 and plant.value("vigv_offset") == 0.0
    assert plant.value("active") is False
    assert any("wrote zero offsets" in t for _, t in rec.logs)
    assert s.stats().connected is False


def test_exports_are_written_and_typed(plant, bridge):
    s, rec = bridge()
    assert wait_until(lambda: len(rec.rows) >= 3, 60.0), rec.logs
    text = "gt valve health FAULT on unit1: max |dPsi| 0.031 at 40.0 % valve span, window samples 0..8191"
    s.offer_export({"verdict": 1, "max_abs_dpsi": 0.031, "location_pct": 40.0, "message": text},
                   alarm="gt valve health FAULT")
    s.offer_status(False, 2)
    assert wait_until(lambda: plant.value("verdict") == 1 and plant.value("mode") == 2, 5.0), rec.logs
    assert plant.value("max_abs_dpsi") == 0.031
    assert plant.value("message") == text                                  # a String tag takes the text
    s.offer_export({"verdict": 0, "message": "x" * 5000})                  # bounded
    assert wait_until(lambda: plant.value("verdict") == 0, 5.0), rec.logs
    assert plant.value("message") == "x" * 1000
    assert wait_until(lambda: s.stats().plant_alarms == 1, 5.0), rec.logs   # and the plant's alarm followed
    st = s.stats()
    assert st.exports >= 2 and st.alarms == 1 and st.write_failures == 0
    assert any("the plant raised an alarm (severity 800): gt: fuel valve FAULT" in t for _, t in rec.logs)


def test_the_password_is_never_shown(plant, bridge, plant_users, caplog):
    caplog.set_level(logging.DEBUG)
    s, rec = bridge()
    assert wait_until(lambda: len(rec.rows) >= 5, 60.0), rec.logs
    pw = plant_users.passwords["gt-writer"]
    texts = [repr(s), repr(s.stats()), *(t for _, t in rec.logs), caplog.text]
    assert not any(pw in t for t in texts)


def test_backoff_doubles_to_its_bound_and_failures_are_counted(pki, plant_users, tmp_path):
    attempts: list[float] = []

    async def refuse(section, password, timeout_s):  # noqa: ARG001
        attempts.append(time.monotonic())
        raise PlantConnectionError(f"cannot reach {section.endpoint}: refused")

    rec = Recorder()
    prof = profile_for("opc.tcp://127.0.0.1:1/none", pki, plant_users, tmp_path,
                       reconnect={"initial_s": 0.05, "max_s": 0.2})
    s, th = started_session(prof, plant_users.passwords["gt-writer"], rec.callbacks(), connect=refuse)
    try:
        assert wait_until(lambda: len(attempts) >= 6, 10.0)
    finally:
        assert th.stop(5.0)
    gaps = [b - a for a, b in zip(attempts, attempts[1:])][:5]
    for gap, least in zip(gaps, (0.05, 0.1, 0.2, 0.2, 0.2)):
        assert gap >= least * 0.95, gaps
    assert gaps[4] < 0.2 + 1.0                          # bounded by max_s (plus slack), not doubling on
    st = s.stats()
    assert st.connect_failures == len(attempts) and st.connects == 0 and not st.connected
    assert "refused" in st.last_error and all(lv == "warn" for lv, _ in rec.logs)
    assert plant_users.passwords["gt-writer"] not in " ".join(t for _, t in rec.logs)


def test_a_wrong_password_is_a_counted_failure_not_a_crash(plant, pki, plant_users, tmp_path):
    rec = Recorder()
    prof = profile_for(plant.url, pki, plant_users, tmp_path)
    s, th = started_session(prof, "not-the-password", rec.callbacks())
    try:
        assert wait_until(lambda: s.stats().connect_failures >= 2, 60.0), rec.logs
    finally:
        assert th.stop(10.0)
    assert th.error is None and not rec.rows
    assert "user name or password" in s.stats().last_error and "not-the-password" not in s.stats().last_error


def test_a_profile_without_opcua_is_refused(pki, plant_users, tmp_path):
    doc = yaml.safe_load(SHIPPED.read_text())
    doc.pop("opcua")
    with pytest.raises(PlantError, match="no opcua: section"):
        PlantSession(parse_profile(doc, str(SHIPPED)), "x", Recorder().callbacks())


def rows_match_the_plant(plant: MiniPlant, rows: list) -> None:
    """Every row is a sample the plant served, at its source time, with its values; indices increase."""
    idx = [r.sample_index for r in rows]
    assert idx == sorted(set(idx))
    k0 = round((rows[0].stamp_s - plant.epoch) / PERIOD_S) - rows[0].sample_index
    table = [(r.sample_index, (r.stamp_s - plant.epoch) / PERIOD_S, (r.values["speed"] - 100.0) * 8) for r in rows]
    for r in rows:
        k = k0 + r.sample_index
        assert r.stamp_s == pytest.approx(plant.epoch + k * PERIOD_S, abs=1e-3), table
        assert r.values["speed"] == value_of("speed", k) and r.values["fuel_command"] == value_of("fuel_command", k)


def test_polling_the_sample_time_tag_reads_each_sample_once(plant, bridge):
    s, rec = bridge(sampling="poll")
    assert wait_until(lambda: len(rec.rows) >= 20, 60.0), (rec.logs, s.stats())
    rows = rec.rows[:20]
    rows_match_the_plant(plant, rows)
    assert rows[-1].sample_index - rows[0].sample_index <= 21      # polled at half the period: hardly a miss


def test_monitored_items_without_a_sample_time_tag(plant, bridge):
    s, rec = bridge(sim_time=None, sampling="subscription")
    assert wait_until(lambda: len(rec.rows) >= 22, 60.0), (rec.logs, s.stats())
    rows = rec.rows[2:22]                                            # (the first may lack the first updates)
    rows_match_the_plant(plant, rows)
    assert all(not r.missing for r in rows) and rows[-1].sample_index - rows[0].sample_index == 19
    assert plant.heartbeats[:5] == [1, 2, 3, 4, 5]                   # the command path answers these rows too


def test_a_failing_callback_is_counted_and_the_command_path_goes_on(plant, pki, plant_users, tmp_path):
    seen: list[int] = []

    def broken(row: Any) -> None:
        seen.append(row.sample_index)
        raise RuntimeError("publisher gone")

    prof = profile_for(plant.url, pki, plant_users, tmp_path)
    s, th = started_session(prof, plant_users.passwords["gt-writer"], SessionCallbacks(broken))
    try:
        assert wait_until(lambda: len(seen) >= 10 and len(plant.heartbeats) >= 9, 60.0), s.stats()
    finally:
        assert th.stop(10.0)
    st = s.stats()
    assert th.error is None and st.callback_errors >= 10
    assert st.last_callback_error == "RuntimeError: publisher gone"
    assert plant.value("active") is False                           # the zeros on stop went out too


def test_a_monitoring_only_unit_never_writes(plant, pki, plant_users, tmp_path):
    prof = profile_for(plant.url, pki, plant_users, tmp_path)
    doc = yaml.safe_load(Path(prof.source).read_text())
    for key in ("write", "echo", "permissive", "limits", "export"):
        doc["opcua"].pop(key)
    prof = parse_profile(doc, prof.source)
    rec = Recorder()
    s, th = started_session(prof, plant_users.passwords["gt-writer"], rec.callbacks())
    try:
        assert wait_until(lambda: len(rec.rows) >= 10, 60.0), rec.logs
        s.offer_status(True, 1)
        s.offer_command(rec.rows[-1].sample_index, 1.0, 1.0, True)
        assert wait_until(lambda: len(rec.rows) >= 15, 10.0)
    finally:
        assert th.stop(10.0)
    assert plant.heartbeats == [] and rec.applied == []
    assert s.stats().writes == 0 and s.stats().samples >= 15


def test_the_subscription_pump_keeps_the_order_and_its_end_is_a_loss():
    """The session's subscription in asyncua's iterator mode: data changes (role by node id), events and a
    status change go into the session's queue in the order the subscription had them; when the subscription's
    iterator ends (deleted, closed) the queue gets a loss, so the session reconnects."""
    from types import SimpleNamespace

    from asyncua.common.subscription import DataChangeEvent, DataChangeNotif, OpcEvent, StatusChangeEvent
    from asyncua import ua

    from gt_plant.session import _pump

    speed, t5 = ua.NodeId("Speed", 2), ua.NodeId("T5", 2)
    roles = {speed: "speed", t5: "t5"}

    def change(nid: ua.NodeId, v: float) -> DataChangeEvent:
        item = ua.MonitoredItemNotification(ClientHandle=1, Value=ua.DataValue(ua.Variant(v, ua.VariantType.Double)))
        return DataChangeEvent(node=SimpleNamespace(nodeid=nid), value=v, data=DataChangeNotif(None, item))

    status = StatusChangeEvent(notification=ua.StatusChangeNotification(Status=ua.StatusCode(ua.StatusCodes.BadTimeout)))
    events = [change(speed, 1.0), change(t5, 2.0), OpcEvent(event="alarm"), change(ua.NodeId("Other", 2), 3.0),
              status]

    class Sub:
        def __aiter__(self):
            self._it = iter(events)
            return self

        async def __anext__(self):
            try:
                return next(self._it)
            except StopIteration:
                raise StopAsyncIteration from None

    async def go() -> list:
        q: asyncio.Queue = asyncio.Queue()
        await asyncio.wait_for(_pump(Sub(), q, roles), 5.0)
        return [q.get_nowait() for _ in range(q.qsize())]

    got = asyncio.run(go())
    assert [(g[0], g[1]) for g in got[:2]] == [("change", "speed"), ("change", "t5")]
    assert [g[2].Value.Value for g in got[:2]] == [1.0, 2.0]
    assert got[2] == ("event", "alarm") and got[3][:2] == ("change", None)      # a tag of no role: ignored later
    assert got[4][0] == "lost" and "BadTimeout" in str(got[4][1])
    assert got[5][0] == "lost" and "subscription ended" in str(got[5][1]) and len(got) == 6
