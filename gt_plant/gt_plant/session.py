"""The bridge's OPC UA client side: an asyncio loop that reads the unit's rows, writes gt's command and the
exports, and reconnects with backoff when the plant's server goes away (asyncua; no ROS).

`PlantSession.run` connects with `gt_plant.security.connect_client` (the profile's policy in SignAndEncrypt,
certificates, user) and serves the connection until it is lost or the session is stopped:

- **Sampling** (``opcua.sampling`` and ``opcua.sim_time``): with a sample-time tag and ``subscription``, every
  tag of the row -- the ``read`` tags, the command path's echo, permissive and active tags and the sample-time
  tag -- is a monitored item reporting every write (value, status or timestamp; a queue of `QUEUE_SIZE`), and
  each change of the sample-time tag (which the plant writes last of its row, as gt_sim's emulator does) is one
  row into `gt_plant.sampler.Assembler.sample`, its time the tag's source timestamp, each tag the plant stamps
  with its rows' times at its newest value stamped at most half a period after it (a tag the plant did not
  write again keeps its value), any other tag at its newest value. Nothing is
  read on request, so a host that falls behind for a while gets every sample from the queues, in order,
  instead of the newest one, and a row costs no round trip. With
  ``poll`` a read of the whole row every half period (one Read request, with status codes and source and
  server timestamps), kept when the sample-time tag moved; a row torn by the plant's own update (a tag newer
  than the sample-time tag) is read again. Without a sample-time tag, ``subscription`` monitors every tag
  (`Assembler.update` per data change, rows when complete or late) and ``poll`` reads the row every sample
  period (its time: the server timestamp).
  Indices come from the Assembler: a gap (a lost connection, a sample the bridge could not read in time)
  is a jump of ``sample_index``, never filled in. Bad values (and Uncertain ones unless ``uncertain: good``)
  are NaN in the row and named in `SessionStats.last_bad`.
- **Command path** (a profile with ``write:``): every row is answered by one `gt_plant.command.CommandGate`
  step and one Write request of fuel offset, VIGV offset, active flag and heartbeat (last, so the plant sees
  a whole set when it changes) -- as soon as the /gt/outer_loop command answering the row arrives
  (`offer_command`), or, when it has not within half a sample period (or by the next row), with the newest
  command, which the gate refuses when older than ``command_max_age_s`` (zero offsets, active false). The
  gate writes only while the controller is ACTIVE (command and status) and the plant's permissive is true;
  a new connection starts a new gate (offsets from zero: bumpless). The echo tags come back with the next row
  as `Applied` (the command of the previous index, as the plant applied it). On stop it writes zero offsets
  and active false before closing.
- **Exports** (``export:``): the newest verdict values and controller mode are written when they change and
  again after a reconnect (`PlantSession.offer_export`, `offer_status`). A FAULT written to the verdict tag
  is what raises the plant's alarm: an OPC UA client cannot originate events, so the plant's alarm system
  raises its Alarms & Conditions alarm from the tag (gt_sim's emulator does: an OffNormalAlarmType condition
  under ``alarm_source``, severity 800, its message the ``message`` export). The session counts the FAULTs it
  exported (``alarms``) and the plant's alarms it saw raised (``plant_alarms``: a plain event of
  ``alarm_source``, or a condition becoming active; acknowledge, shelving and clearing are logged), and asks for
  the retained conditions on connecting (ConditionRefresh, where the plant offers it), so /diagnostics shows
  whether the plant's alarm followed, also for an alarm raised before the bridge came.
- **Reconnect**: a lost or refused connection is retried after ``reconnect_initial_s``, doubling up to
  ``reconnect_max_s``; every attempt, loss and reconnect is counted in `SessionStats`.

The node sees rows, applied offsets and log lines through `SessionCallbacks` (called on the loop's thread)
and the counters through `PlantSession.stats`; `SessionThread` runs the loop in a thread of its own. The
password is held for connecting only: no repr, log line, counter or exception of this module contains it.
"""
from __future__ import annotations

import asyncio
import datetime as dt
import itertools
import math
import threading
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Awaitable, Callable, Iterable, Mapping, Sequence

from asyncua import ua
from asyncua.common.subscription import DataChangeEvent, OpcEvent, OverflowPolicy

from gt_unit.profile import UnitProfile

from .command import CommandGate, GateOutput
from .errors import PlantError
from .quality import describe, usable
from .sampler import Assembler, Row
from .security import connect_client
from .skew import ClockSkew

__all__ = ["Applied", "Request", "PlantSession", "SessionCallbacks", "SessionStats", "SessionThread",
           "alarm_filter", "bad_quality_text", "every_write_items"]

#: What a lost connection looks like from asyncua (a refused or timed-out connect is a PlantError).
LOST = (ConnectionError, OSError, asyncio.TimeoutError, ua.UaError)
#: A service fault that refuses a request on a connection that stays up.
REFUSED = (ua.uaerrors.BadUserAccessDenied, ua.uaerrors.BadNotWritable, ua.uaerrors.BadWriteNotSupported)
#: The status of a value that is not a number (the plant served a string where a signal was expected).
BAD_TYPE = 0x80740000
#: The fields of the plant's alarm events the session reads: (type, browse path) of plain events (Part 5) and of
#: alarm conditions (Part 9); ``()`` is the condition's own node id (its ConditionId).
ALARM_FIELDS = (
    (ua.ObjectIds.BaseEventType, ("EventId",)), (ua.ObjectIds.BaseEventType, ("EventType",)),
    (ua.ObjectIds.BaseEventType, ("SourceNode",)), (ua.ObjectIds.BaseEventType, ("Time",)),
    (ua.ObjectIds.BaseEventType, ("Message",)), (ua.ObjectIds.BaseEventType, ("Severity",)),
    (ua.ObjectIds.ConditionType, ()), (ua.ObjectIds.ConditionType, ("Retain",)),
    (ua.ObjectIds.ConditionType, ("ClientUserId",)), (ua.ObjectIds.AcknowledgeableConditionType, ("AckedState", "Id")),
    (ua.ObjectIds.AlarmConditionType, ("ActiveState", "Id")), (ua.ObjectIds.AlarmConditionType, ("SuppressedOrShelved",)),
)
#: ConditionRefresh's RefreshStartEventType and RefreshEndEventType: markers, not alarms.
_REFRESH_MARKERS = (ua.NodeId(ua.ObjectIds.RefreshStartEventType), ua.NodeId(ua.ObjectIds.RefreshEndEventType))
#: The queue of each monitored item: samples a host that falls behind still gets, in order (10 s at 10 Hz).
QUEUE_SIZE = 100
#: Client handles of the row's monitored items start here (asyncua numbers its own from 201).
_FIRST_HANDLE = 1
#: OPC UA built-in type ids (ns=0) of the values gt writes.
_BUILTIN = {1: ua.VariantType.Boolean, 4: ua.VariantType.Int16, 5: ua.VariantType.UInt16,
            6: ua.VariantType.Int32, 7: ua.VariantType.UInt32, 8: ua.VariantType.Int64,
            9: ua.VariantType.UInt64, 10: ua.VariantType.Float, 11: ua.VariantType.Double,
            12: ua.VariantType.String}
_DEFAULT_KIND = {"fuel_offset": ua.VariantType.Double, "vigv_offset": ua.VariantType.Double,
                 "heartbeat": ua.VariantType.UInt32, "active": ua.VariantType.Boolean,
                 "verdict": ua.VariantType.Int32, "mode": ua.VariantType.Int32, "message": ua.VariantType.String}
#: The longest text written to a String export (a plant's string tags are bounded; the rest is cut).
MAX_TEXT = 1000


@dataclass(frozen=True)
class Applied:
    """What the plant applied for the command answering row ``index`` (the echo tags read with row
    ``index + 1``), its time, and whether gt's active flag is on at the plant."""

    index: int
    stamp_s: float
    fuel: float
    vigv: float
    active: bool


@dataclass(frozen=True)
class Request:
    """An /gt/outer_loop command as the gate takes it: the row it answers, the offsets, whether the
    controller said ACTIVE, and when it arrived (monotonic seconds)."""

    index: int
    fuel: float
    vigv: float
    active: bool
    arrived_s: float


@dataclass(frozen=True)
class SessionCallbacks:
    """How the session reaches the node: a row to publish, what the plant applied, a log line
    (level ``info`` / ``warn`` / ``error``, text)."""

    row: Callable[[Row], None]
    applied: Callable[[Applied], None] = lambda applied: None
    log: Callable[[str, str], None] = lambda level, text: None


@dataclass(frozen=True)
class SessionStats:
    """The session's counters for /diagnostics (a snapshot)."""

    connected: bool = False
    endpoint: str = ""
    connects: int = 0
    reconnects: int = 0
    connect_failures: int = 0
    losses: int = 0
    last_error: str = ""
    samples: int = 0
    bad_samples: int = 0
    missing_samples: int = 0
    gaps: int = 0
    gap_samples: int = 0
    stale_rows: int = 0
    torn_reads: int = 0
    last_index: int | None = None
    last_stamp_s: float | None = None
    last_bad: str = ""
    skew_offset_s: float = math.nan
    skew_spread_s: float = math.nan
    skew_n: int = 0
    writes: int = 0
    write_failures: int = 0
    last_write_error: str = ""
    held_steps: int = 0
    heartbeat: int = 0
    permissive: bool = False
    active: bool = False
    fuel_offset: float = 0.0
    vigv_offset: float = 0.0
    steps: int = 0
    limit_fuel: int = 0
    limit_vigv: int = 0
    rate_fuel: int = 0
    rate_vigv: int = 0
    refused_requests: int = 0
    stale_requests: int = 0
    drops: int = 0
    reason: str = ""
    exports: int = 0
    alarms: int = 0
    plant_alarms: int = 0
    callback_errors: int = 0
    last_callback_error: str = ""


def bad_quality_text(stamp_s: float, roles: Sequence[str]) -> str:
    """What a row with Bad values says: when (the plant's time, ISO 8601 UTC) and which roles."""
    when = dt.datetime.fromtimestamp(stamp_s, tz=dt.timezone.utc).isoformat(timespec="milliseconds")
    return f"bad quality from the plant at {when}: {', '.join(roles)}"


def seconds(t: Any) -> float | None:
    """An OPC UA timestamp (a datetime, naive = UTC) as POSIX seconds; None when there is none."""
    if not isinstance(t, dt.datetime):
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.timezone.utc)
    return t.timestamp()


def reading(dv: ua.DataValue) -> tuple[float, int]:
    """(value, status code) of a DataValue: booleans as 0/1, a missing or non-numeric value Bad."""
    code = 0 if dv.StatusCode is None else int(dv.StatusCode.value)
    v = None if dv.Value is None else dv.Value.Value
    if isinstance(v, bool):
        return float(v), code
    if isinstance(v, (int, float)):
        return float(v), code
    return math.nan, code if code >> 31 else BAD_TYPE


def _flag(dv: ua.DataValue, uncertain: str) -> bool:
    v, code = reading(dv)
    return bool(usable(code, uncertain) and math.isfinite(v) and v != 0.0)


def _number(dv: ua.DataValue, uncertain: str) -> float:
    v, code = reading(dv)
    return v if usable(code, uncertain) else math.nan


def _variant(value: float | int | bool | str, kind: ua.VariantType) -> ua.DataValue:
    """A value as the tag's type takes it (no timestamps: the server stamps what it accepts); a text for a
    String tag (at most `MAX_TEXT` characters), a number for any other (a text there is 0)."""
    if kind == ua.VariantType.String:
        return ua.DataValue(ua.Variant(str(value)[:MAX_TEXT], kind))
    if isinstance(value, str):
        value = 0
    if kind == ua.VariantType.Boolean:
        v: Any = bool(value)
    elif kind in (ua.VariantType.Float, ua.VariantType.Double):
        v = float(value)
    else:
        v = int(value) if math.isfinite(float(value)) else 0
    return ua.DataValue(ua.Variant(v, kind))


def alarm_filter() -> ua.EventFilter:
    """The event filter of `ALARM_FIELDS`, every event of the source (no where clause), made without browsing
    the plant's type tree (asyncua's own filter reads every field of the types: a hundred requests)."""
    f = ua.EventFilter()
    for type_id, path in ALARM_FIELDS:
        op = ua.SimpleAttributeOperand()
        op.TypeDefinitionId = ua.NodeId(type_id)
        op.BrowsePath = [ua.QualifiedName(name, 0) for name in path]
        op.AttributeId = ua.AttributeIds.Value if path else ua.AttributeIds.NodeId
        f.SelectClauses.append(op)
    return f


def every_write_items(ids: Iterable[ua.NodeId]) -> list[ua.MonitoredItemCreateRequest]:
    """Monitored items that report every write of a tag (value, status or source timestamp: a value the plant
    writes again unchanged is a sample too), each with a queue of `QUEUE_SIZE`."""
    trigger = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
    items = []
    for handle, nid in enumerate(ids, start=_FIRST_HANDLE):
        p = ua.MonitoringParameters(ClientHandle=handle, SamplingInterval=0.0, Filter=trigger, QueueSize=QUEUE_SIZE,
                                    DiscardOldest=True)
        items.append(ua.MonitoredItemCreateRequest(
            ItemToMonitor=ua.ReadValueId(NodeId=nid, AttributeId=ua.AttributeIds.Value),
            MonitoringMode=ua.MonitoringMode.Reporting, RequestedParameters=p))
    return items


def _read_params(nodeids: Sequence[ua.NodeId]) -> ua.ReadParameters:
    p = ua.ReadParameters()
    p.TimestampsToReturn = ua.TimestampsToReturn.Both
    for nid in nodeids:
        rv = ua.ReadValueId()
        rv.NodeId, rv.AttributeId = nid, ua.AttributeIds.Value
        p.NodesToRead.append(rv)
    return p


def _item(ev: Any, roles: Mapping[Any, str]) -> tuple:
    """A subscription's event as the session's queue takes it: a data change (role, DataValue), a plant event,
    or a status change (the subscription is gone: the connection is lost)."""
    if isinstance(ev, DataChangeEvent):
        return ("change", roles.get(ev.node.nodeid), ev.data.monitored_item.Value)
    if isinstance(ev, OpcEvent):
        return ("event", ev.event)
    code = getattr(getattr(ev, "notification", None), "Status", None)
    return ("lost", ConnectionError(f"subscription status {getattr(code, 'name', None) or ev}"))


async def _pump(sub: Any, queue: asyncio.Queue, roles: Mapping[Any, str]) -> None:
    """Move a subscription's events (asyncua's iterator mode: no task per event) into the session's queue, in
    order; the subscription's end is a loss."""
    async for ev in sub:
        queue.put_nowait(_item(ev, roles))
    queue.put_nowait(("lost", ConnectionError("the subscription ended")))


@dataclass
class _Conn:
    """What one connection holds: the client, the node ids and types, the gate, the queue, its tasks."""

    client: Any
    queue: asyncio.Queue
    gate: CommandGate | None
    kinds: dict[str, ua.VariantType] = field(default_factory=dict)
    tasks: set[asyncio.Task] = field(default_factory=set)
    last_sim: float | None = None
    latest: dict[str, ua.DataValue] = field(default_factory=dict)
    history: dict[str, list[tuple[float, ua.DataValue]]] = field(default_factory=dict)   # stamp, value per tag
    sample_stamps: dict[float, None] = field(default_factory=dict)   # the newest sample times (0.1 ms), in order
    due: asyncio.TimerHandle | None = None
    writing: asyncio.Lock = field(default_factory=asyncio.Lock)


class PlantSession:
    """The OPC UA client session of one unit (module docstring). ``connect`` is
    `gt_plant.security.connect_client` unless a test gives another; ``command_max_age_s`` defaults to the
    profile's heartbeat timeout."""

    def __init__(self, profile: UnitProfile, password: str, callbacks: SessionCallbacks, *,
                 connect_timeout_s: float = 4.0, command_max_age_s: float | None = None,
                 connect: Callable[..., Awaitable[Any]] = connect_client):
        if profile.opcua is None:
            raise PlantError(f"{profile.source}: the profile has no opcua: section")
        self._sec = profile.opcua
        self._secret = password
        self._cb = SessionCallbacks(*(self._guarded(f) for f in (callbacks.row, callbacks.applied, callbacks.log)))
        self._period = float(profile.sample_period_s)
        self._timeout = float(connect_timeout_s)
        self._max_age = float(command_max_age_s if command_max_age_s else self._sec.heartbeat_timeout_s)
        self._connect = connect
        self._roles = tuple(self._sec.read)
        self._assembler = Assembler(self._roles, self._period, self._sec.uncertain)
        self._skew = ClockSkew()
        tags = self._sec.command
        self._extras: tuple[str, ...] = (("sim_time",) if self._sec.sim_time else ()) + (
            ("echo_fuel", "echo_vigv", "permissive", "plant_active") if tags else ())
        self._ids = {**{r: ua.NodeId.from_string(n) for r, n in self._sec.read.items()}, **self._extra_ids()}
        self._lock = threading.Lock()
        self._stats = SessionStats(endpoint=self._sec.endpoint)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._early: list[tuple[Callable, tuple]] = []     # offers made before `run` has its loop
        self._stopping = threading.Event()
        self._wake: asyncio.Event | None = None
        self._conn: _Conn | None = None
        self._request: Request | None = None
        self._controller_active = False
        self._pending: int | None = None       # the row whose command step is still due
        self._exports: dict[str, float | int | str] = {}
        self._gate: CommandGate | None = None
        self._gate_base: dict[str, int] = {}
        self._alarms: list[str] = []
        self._conditions: dict[str, bool] = {}     # the plant's alarm conditions: active or not
        self._refresh_noted = False

    def _guarded(self, fn: Callable[..., None]) -> Callable[..., None]:
        """``fn`` such that an exception in it is counted, not raised: the node's publishing must never stop
        the command path (the zeros on stop included)."""
        def call(*args: Any) -> None:
            try:
                fn(*args)
            except Exception as exc:  # noqa: BLE001 - counted and shown on /diagnostics
                with self._lock:
                    self._stats = replace(self._stats, callback_errors=self._stats.callback_errors + 1,
                                          last_callback_error=f"{type(exc).__name__}: {_why(exc)}")
        return call

    def __repr__(self) -> str:
        return f"PlantSession({self._sec.endpoint!r}, user {self._sec.user.name!r})"

    def _extra_ids(self) -> dict[str, ua.NodeId]:
        t = self._sec.command
        out = {"sim_time": self._sec.sim_time} if self._sec.sim_time else {}
        if t is not None:
            out |= {"echo_fuel": t.echo_fuel_offset, "echo_vigv": t.echo_vigv_offset, "permissive": t.permissive,
                    "plant_active": t.active}
        return {k: ua.NodeId.from_string(v) for k, v in out.items()}

    # -- what the node calls (any thread) ---------------------------------------------------------
    def stats(self) -> SessionStats:
        """A snapshot of the counters (the clock skew as of the newest row)."""
        with self._lock:
            return self._stats

    def offer_command(self, index: int, fuel: float, vigv: float, active: bool) -> None:
        """An /gt/outer_loop command arrived (``active``: its mode is ACTIVE)."""
        self._soon(self._on_command, Request(int(index), float(fuel), float(vigv), bool(active), time.monotonic()))

    def offer_status(self, active: bool, mode: int) -> None:
        """The controller's status: ACTIVE or not, and its mode code for the ``mode`` export."""
        self._soon(self._on_status, bool(active), int(mode))

    def offer_export(self, values: Mapping[str, float | int | str], alarm: str | None = None) -> None:
        """New export values (keys of ``opcua.export``; others are ignored; ``message`` is a text) and, for a
        FAULT, its alarm text."""
        self._soon(self._on_export, dict(values), alarm)

    def request_stop(self) -> None:
        """End `run`: zero offsets and active false are written before the connection closes."""
        self._stopping.set()
        self._soon(self._wake_up)

    def _soon(self, fn: Callable, *args: Any) -> None:
        with self._lock:
            loop = self._loop
            if loop is None:                  # before `run`: kept (e.g. latched messages of the first spin)
                self._early.append((fn, args))
                return
        if not loop.is_closed():
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:          # the loop closed in between: nothing left to hand over
                pass

    def _count(self, **values: Any) -> None:
        with self._lock:
            self._stats = replace(self._stats, **values)

    def _add(self, **deltas: int) -> None:
        with self._lock:
            s = self._stats
            self._stats = replace(s, **{k: getattr(s, k) + v for k, v in deltas.items()})

    # -- the loop ---------------------------------------------------------------------------------
    async def run(self) -> None:
        """Connect, serve, reconnect with backoff, until `request_stop`."""
        self._wake = asyncio.Event()
        with self._lock:
            self._loop = asyncio.get_running_loop()
            early, self._early = self._early, []
        for fn, args in early:
            fn(*args)
        delay = self._sec.reconnect_initial_s
        while not self._stopping.is_set():
            try:
                client = await asyncio.wait_for(self._connect(self._sec, self._secret, self._timeout),
                                                self._timeout + 1.0)
            except (PlantError, *LOST) as exc:
                self._add(connect_failures=1)
                self._count(last_error=_why(exc))
                self._cb.log("warn", f"cannot connect to {self._sec.endpoint}: {_why(exc)}; next try in {delay:g} s")
                await self._sleep(delay)
                delay = min(2.0 * delay, self._sec.reconnect_max_s)
                continue
            if await self._serve(client):
                return
            delay = self._sec.reconnect_initial_s
            await self._sleep(delay)
            delay = min(2.0 * delay, self._sec.reconnect_max_s)

    async def _sleep(self, s: float) -> None:
        assert self._wake is not None
        try:
            await asyncio.wait_for(self._wake.wait(), s)
        except asyncio.TimeoutError:
            pass

    def _wake_up(self) -> None:
        if self._wake is not None:
            self._wake.set()
        if self._conn is not None:
            self._conn.queue.put_nowait(("stop", None))

    async def _serve(self, client: Any) -> bool:
        """Serve one connection; True when it ended because the session stops."""
        conn = _Conn(client, asyncio.Queue(), self._new_gate())
        reconnect = self._stats.connects > 0
        self._add(connects=1, reconnects=int(reconnect))
        self._count(connected=True, last_error="")
        self._cb.log("info", f"{'re' if reconnect else ''}connected to {self._sec.endpoint} as "
                             f"{self._sec.user.name}")
        self._conn, self._pending = conn, None
        try:
            await self._prepare(conn)
            await self._trigger(conn)
            await self._loop_rows(conn)
        except LOST as exc:
            self._add(losses=1)
            self._count(connected=False, last_error=_why(exc))
            self._cb.log("warn", f"lost the connection to {self._sec.endpoint}: {_why(exc)}")
        finally:
            self._conn = None
            if conn.due is not None:
                conn.due.cancel()
            for t in conn.tasks:
                t.cancel()
            stopping = self._stopping.is_set()
            if stopping:
                await self._write_zeros(conn)
            await self._close(conn)
            self._count(connected=False)
        return self._stopping.is_set()

    def _new_gate(self) -> CommandGate | None:
        """A gate for a new connection: offsets from zero, the heartbeat going on from the last one written,
        the counts of the gates before it kept."""
        if not self._sec.writes:
            return None
        old = self._gate
        if old is not None:
            self._gate_base = {k: self._gate_base.get(k, 0) + v for k, v in asdict(old.counts).items()}
        self._gate = CommandGate(self._sec.limits, self._period, max_request_age_s=self._max_age,
                                 heartbeat_start=0 if old is None else old.heartbeat)
        return self._gate

    async def _call(self, aw: Awaitable[Any]) -> Any:
        return await asyncio.wait_for(aw, self._timeout)

    async def _prepare(self, conn: _Conn) -> None:
        """Read the types of the tags gt writes (a plant may serve Float where gt_sim serves Double)."""
        names = self._write_names()
        if names:
            ids = [self._write_id(n) for n in names]
            dvs = await self._call(conn.client.uaclient.read_attributes(ids, ua.AttributeIds.DataType))
            for n, dv in zip(names, dvs):
                nid = getattr(dv.Value, "Value", None) if dv.StatusCode is None or dv.StatusCode.is_good() else None
                ident = nid.Identifier if isinstance(nid, ua.NodeId) and nid.NamespaceIndex == 0 else None
                conn.kinds[n] = _BUILTIN.get(ident, _DEFAULT_KIND.get(n, ua.VariantType.Double))
        await self._flush_exports(conn, everything=True)

    def _write_names(self) -> list[str]:
        cmd = ["fuel_offset", "vigv_offset", "heartbeat", "active"] if self._sec.writes else []
        return cmd + [k for k in self._sec.export if k != "alarm_source"]

    def _write_id(self, name: str) -> ua.NodeId:
        t = self._sec.command
        nid = getattr(t, name) if t is not None and name in ("fuel_offset", "vigv_offset", "heartbeat", "active") \
            else self._sec.export[name]
        return ua.NodeId.from_string(nid)

    async def _trigger(self, conn: _Conn) -> None:
        """Start what puts ticks (or data changes) into the queue, by ``sampling`` and ``sim_time``; watch the
        alarm source's events."""
        subscribe = self._sec.sampling == "subscription"
        monitored = [*self._roles, *self._extras] if subscribe else []
        ids = {self._ids[k]: k for k in monitored}
        alarms = self._sec.export.get("alarm_source")
        if ids or alarms:
            # a twentieth of the period (5..20 ms): a change reaches the bridge well within the sample
            interval_ms = max(5.0, min(20.0, 50.0 * self._period))
            # iterator mode, its queue bounded (every tag's monitored-item queue, and then some); a host so far
            # behind that it fills is disconnected and reconnects (a reported gap), never silently thinned out
            sub = await self._call(conn.client.create_subscription(
                interval_ms, None, queue_maxsize=QUEUE_SIZE * (len(ids) + 2), overflow=OverflowPolicy.DISCONNECT))
            sub.set_overflow_disconnect_handler(lambda: conn.queue.put_nowait(
                ("lost", ConnectionError("the host fell too far behind the plant's notifications"))))
            conn.tasks.add(asyncio.create_task(_pump(sub, conn.queue, ids)))
        if ids and self._sec.sim_time:
            res = await self._call(sub.create_monitored_items(every_write_items(ids)))
        elif ids:
            nodes = [conn.client.get_node(nid) for nid in ids]
            # per-tag items sampled at the sample period
            res = await self._call(sub.subscribe_data_change(nodes, sampling_interval=1000.0 * self._period,
                                                             queuesize=QUEUE_SIZE))
        if ids:
            bad = [k for k, r in zip(ids.values(), res) if isinstance(r, ua.StatusCode)]
            if bad:
                raise PlantError(f"the plant refused monitored items for {bad}")
        if alarms:
            try:
                await self._call(sub.subscribe_events(ua.NodeId.from_string(alarms), evfilter=alarm_filter()))
            except ua.UaStatusCodeError as exc:   # the plant's alarms are its own business: note it, go on
                self._cb.log("warn", f"cannot watch the events of {alarms}: {_why(exc)}")
            else:
                conn.tasks.add(asyncio.create_task(self._refresh_conditions(conn, sub)))
        if not subscribe:
            every = self._period / 2.0 if self._sec.sim_time else self._period
            conn.tasks.add(asyncio.create_task(self._ticker(conn.queue, every)))

    @staticmethod
    async def _ticker(queue: asyncio.Queue, every: float) -> None:
        nxt = time.monotonic()
        while True:
            queue.put_nowait(("tick", None, None))
            nxt += every
            await asyncio.sleep(max(0.0, nxt - time.monotonic()))

    async def _loop_rows(self, conn: _Conn) -> None:
        """Take what the queue brings until a stop or a loss; probe a quiet plant now and then."""
        quiet = max(1.0, 5.0 * self._period)
        params = _read_params([self._ids[k] for k in (*self._roles, *self._extras)])
        while not self._stopping.is_set():
            try:
                item = await asyncio.wait_for(conn.queue.get(), quiet)
            except asyncio.TimeoutError:
                await self._call(conn.client.nodes.server_state.read_value())   # raises when the plant is gone
                continue
            items = [item]
            while not conn.queue.empty():
                items.append(conn.queue.get_nowait())
            for kind, *rest in items:
                if kind == "stop":
                    return
                if kind == "lost":
                    raise rest[0]
                if kind == "event":
                    self._plant_alarm(rest[0])
            items = [i for i in items if i[0] != "event"]
            if not items:
                continue
            changes = [(r[0], r[1]) for k, *r in items if k == "change"]
            if self._sec.sim_time and self._sec.sampling == "subscription":
                self._take_timed(conn, changes)
            elif changes and not self._sec.sim_time:
                self._take_changes(conn, changes)
            else:
                await self._read_row(conn, params)

    async def _read_row(self, conn: _Conn, params: ua.ReadParameters) -> None:
        """Read the whole row (again when torn by the plant's own update) and hand it on."""
        for attempt in range(3):
            dvs = await self._call(conn.client.uaclient.read(params))
            host = time.time()
            got = dict(zip((*self._roles, *self._extras), dvs))
            t = self._row_time(got, host)
            if not self._torn(got, t) or attempt == 2:
                break
            self._add(torn_reads=1)
        if self._sec.sim_time:
            sim = reading(got["sim_time"])[0]
            if conn.last_sim is not None and sim == conn.last_sim:
                return                              # no new sample since the last read (polling)
            conn.last_sim = sim
        self._assembler.sample(t, {r: reading(got[r]) for r in self._roles})
        self._rows(conn, got, host)

    def _row_time(self, got: Mapping[str, ua.DataValue], host: float) -> float:
        if self._sec.sim_time:
            dv = got["sim_time"]
            return seconds(dv.SourceTimestamp) or seconds(dv.ServerTimestamp) or host
        first = got[self._roles[0]]
        return seconds(first.ServerTimestamp) or host

    def _torn(self, got: Mapping[str, ua.DataValue], t: float) -> bool:
        """A tag stamped after the sample-time tag: the read fell into the plant's update of the next row."""
        if not self._sec.sim_time:
            return False
        late = t + 0.5 * self._period
        return any((seconds(got[r].SourceTimestamp) or t) > late for r in self._roles)

    def _take_changes(self, conn: _Conn, changes: Sequence[tuple[str | None, ua.DataValue]]) -> None:
        """Per-tag data changes (no sample-time tag): into the Assembler, rows out when complete or late."""
        host = time.time()
        for role, dv in changes:
            if role in self._roles:
                v, code = reading(dv)
                self._assembler.update(role, v, seconds(dv.SourceTimestamp) or seconds(dv.ServerTimestamp) or host,
                                       code)
            elif role is not None:
                conn.latest[role] = dv
        self._rows(conn, conn.latest, host)

    def _take_timed(self, conn: _Conn, changes: Sequence[tuple[str | None, ua.DataValue]]) -> None:
        """Data changes of every tag of the row with a sample-time tag (a publish groups them by tag, not by
        time): each tag's values kept with their source stamps, then each change of the sample-time tag one row
        of the values at its time (`_value_at`), in the order the plant wrote them."""
        host = time.time()
        times = []
        for role, dv in changes:
            if role is None:
                continue
            ts = seconds(dv.SourceTimestamp) or seconds(dv.ServerTimestamp) or host
            if role != "sim_time":
                conn.history.setdefault(role, []).append((ts, dv))
            elif math.isfinite(reading(dv)[0]):                  # NaN: the plant has no sample yet
                times.append(ts)
        stamps = conn.sample_stamps
        stamps.update((round(t, 4), None) for t in times)
        for gone in list(itertools.islice(stamps, max(0, len(stamps) - QUEUE_SIZE))):
            del stamps[gone]
        released: dict[float, dict[str, ua.DataValue]] = {}
        for t in times:                    # the plant's order (a restart's step back is the Assembler's to see)
            got = {r: v for r in (*self._roles, *self._extras) if (v := self._value_at(conn, r, t)) is not None}
            self._assembler.sample(t, {r: reading(got[r]) for r in self._roles if r in got})
            released[t] = got
        if released:
            self._prune(conn, max(released))
            self._rows(conn, released[max(released)], host, released)

    def _value_at(self, conn: _Conn, role: str, t: float) -> ua.DataValue | None:
        """A tag's value in the row of sample time ``t``. A tag the plant stamps with its rows' times (its
        newest stamp is a sample time): the newest value stamped at most half a period after ``t`` (a tag the
        plant did not write again keeps its value). Any other (stamped on another clock, e.g. gt's own active
        flag or a permissive the plant stamps when it changes): its newest value."""
        h = conn.history.get(role)
        if not h:
            return None
        if round(h[-1][0], 4) not in conn.sample_stamps:
            return h[-1][1]
        for ts, dv in reversed(h):
            if ts <= t + 0.5 * self._period:
                return dv
        return None

    @staticmethod
    def _prune(conn: _Conn, last: float) -> None:
        """Keep each tag's values from the newest one stamped at or before ``last`` (the newest row's time) on,
        and at most `QUEUE_SIZE` of them."""
        for h in conn.history.values():
            keep = max((i for i, (ts, _) in enumerate(h) if ts <= last), default=0)
            del h[:max(keep, len(h) - QUEUE_SIZE)]

    def _rows(self, conn: _Conn, extras: Mapping[str, ua.DataValue], host: float,
              by_stamp: Mapping[float, Mapping[str, ua.DataValue]] | None = None) -> None:
        """Publish the rows the Assembler has ready, then the command step and what the plant applied (for each
        row whose tags ``by_stamp`` holds, else for the newest row with ``extras``)."""
        rows = [r for r in self._assembler.ready() if self._fresh(r)]
        if not rows:
            return
        newest = rows[-1]
        if conn.gate is not None:
            self._answer_now(conn)                  # the previous row's command did not come in time
            self._pending = newest.sample_index     # before publishing: its command may come back at once
            conn.due = asyncio.get_running_loop().call_later(0.5 * self._period, self._answer_due, conn,
                                                             newest.sample_index)
        for row in rows:
            self._emit(row, host, clock=row is newest)
        if conn.gate is None or not extras:
            return
        unc = self._sec.uncertain
        permissive = _flag(extras["permissive"], unc) if "permissive" in extras else False
        self._count(permissive=permissive)
        for row in rows if by_stamp is not None else [newest]:
            tags = by_stamp.get(row.stamp_s) if by_stamp is not None else extras
            if tags is None:
                continue
            self._cb.applied(Applied(row.sample_index - 1, row.stamp_s, _number(tags["echo_fuel"], unc)
                                     if "echo_fuel" in tags else math.nan,
                                     _number(tags["echo_vigv"], unc) if "echo_vigv" in tags else math.nan,
                                     _flag(tags["plant_active"], unc) if "plant_active" in tags else False))

    def _answer_due(self, conn: _Conn, index: int) -> None:
        """Half a period after row ``index`` went out without its command: step with the newest one."""
        if self._conn is conn and self._pending == index:
            self._answer_now(conn)

    def _answer_now(self, conn: _Conn) -> None:
        if conn.due is not None:
            conn.due.cancel()
            conn.due = None
        if self._pending is not None:
            self._pending = None
            self._add(held_steps=1)
            self._step(conn, self._request)

    def _fresh(self, row: Row) -> bool:
        last = self._stats.last_index
        if last is not None and row.sample_index <= last:
            self._add(stale_rows=1)
            return False
        return True

    def _emit(self, row: Row, host: float, clock: bool = True) -> None:
        """Publish one row; ``clock``: its arrival measures the clock skew (the newest row of a batch: the older
        ones waited in the plant's queue, which is no offset between the clocks)."""
        last = self._stats.last_index
        jump = 0 if last is None else row.sample_index - last - 1
        if clock:
            self._skew.add(row.stamp_s, host)
        text = bad_quality_text(row.stamp_s, row.bad) if row.bad else self._stats.last_bad
        with self._lock:
            s = self._stats
            self._stats = replace(s, samples=s.samples + 1, bad_samples=s.bad_samples + int(bool(row.bad)),
                                  missing_samples=s.missing_samples + int(bool(row.missing)),
                                  gaps=s.gaps + int(jump > 0), gap_samples=s.gap_samples + max(0, jump),
                                  last_index=row.sample_index, last_stamp_s=row.stamp_s, last_bad=text,
                                  skew_offset_s=self._skew.offset_s, skew_spread_s=self._skew.spread_s,
                                  skew_n=self._skew.n)
        if jump > 0:
            self._cb.log("warn", f"gap: {jump} sample(s) missing before sample {row.sample_index}")
        self._cb.row(row)

    # -- command path -----------------------------------------------------------------------------
    def _on_command(self, req: Request) -> None:
        self._request = req
        conn = self._conn
        if conn is not None and conn.gate is not None and self._pending is not None and req.index >= self._pending:
            self._pending = None
            if conn.due is not None:
                conn.due.cancel()
                conn.due = None
            self._step(conn, req)

    def _on_status(self, active: bool, mode: int) -> None:
        self._controller_active = active
        if "mode" in self._sec.export and self._exports.get("mode") != mode:
            self._on_export({"mode": mode}, None)

    def _step(self, conn: _Conn, req: Request | None) -> None:
        """One gate step (now, in order) and its write (queued behind any write still under way)."""
        assert conn.gate is not None
        active = req is not None and req.active and self._controller_active
        age = 0.0 if req is None else time.monotonic() - req.arrived_s
        out = conn.gate.step(None if req is None else req.fuel, None if req is None else req.vigv, active,
                             self._stats.permissive, request_age_s=age)
        self._spawn(conn, self._write_command(conn, out))

    def _spawn(self, conn: _Conn, coro: Awaitable[None]) -> None:
        task = asyncio.ensure_future(coro)
        conn.tasks.add(task)
        task.add_done_callback(conn.tasks.discard)

    async def _write_command(self, conn: _Conn, out: GateOutput) -> None:
        try:
            await self._write_gate(conn, out)
        except LOST as exc:
            conn.queue.put_nowait(("lost", exc))

    async def _write_gate(self, conn: _Conn, out: GateOutput) -> None:
        names = ("fuel_offset", "vigv_offset", "active", "heartbeat")     # the heartbeat last: the set is whole
        values = (out.fuel_offset, out.vigv_offset, out.active, out.heartbeat)
        res = await self._write(conn, names, values)
        self._count(heartbeat=out.heartbeat, active=out.active, fuel_offset=out.fuel_offset,
                    vigv_offset=out.vigv_offset, reason=out.reason, **self._gate_counts(conn))
        self._note_write(names, res)

    def _gate_counts(self, conn: _Conn) -> dict[str, int]:
        """The gates' counts (every connection's) as `SessionStats` fields."""
        n = dict(self._gate_base)
        if conn.gate is not None:
            n = {k: n.get(k, 0) + v for k, v in asdict(conn.gate.counts).items()}
        return {"steps": n.get("steps", 0), "limit_fuel": n.get("limit_fuel", 0),
                "limit_vigv": n.get("limit_vigv", 0), "rate_fuel": n.get("rate_fuel", 0),
                "rate_vigv": n.get("rate_vigv", 0), "refused_requests": n.get("refused", 0),
                "stale_requests": n.get("stale", 0), "drops": n.get("drops", 0)}

    async def _write(self, conn: _Conn, names: Sequence[str], values: Sequence[Any]) -> list[Any]:
        """One Write request; one at a time, in the order asked (a command never overtakes the one before)."""
        ids = [self._write_id(n) for n in names]
        dvs = [_variant(v, conn.kinds.get(n, _DEFAULT_KIND.get(n, ua.VariantType.Double)))
               for n, v in zip(names, values)]
        async with conn.writing:
            return await self._call(conn.client.uaclient.write_attributes(ids, dvs, ua.AttributeIds.Value))

    def _note_write(self, names: Sequence[str], results: Sequence[Any]) -> None:
        bad = [f"{n}: {describe(r)}" for n, r in zip(names, results) if (r.value >> 30) != 0]
        self._add(writes=1, write_failures=int(bool(bad)))
        if bad:
            text = "the plant refused " + ", ".join(bad)
            if text != self._stats.last_write_error:
                self._cb.log("warn", text)
            self._count(last_write_error=text)

    async def _write_zeros(self, conn: _Conn) -> None:
        """Zero offsets and active false as the connection closes (bounded; a dead plant gets nothing)."""
        if conn.gate is None:
            return
        try:
            out = conn.gate.step(None, None, False, False)
            await self._write_gate(conn, out)
            self._cb.log("info", "wrote zero offsets and active false to the plant")
        except (*LOST, asyncio.CancelledError) as exc:
            self._cb.log("warn", f"could not write zero offsets on stop: {_why(exc)}")

    # -- exports ----------------------------------------------------------------------------------
    def _on_export(self, values: Mapping[str, float | int | str], alarm: str | None) -> None:
        self._exports.update({k: v for k, v in values.items() if k in self._sec.export and k != "alarm_source"})
        if alarm and "verdict" in self._sec.export:
            self._alarms.append(alarm)
        conn = self._conn
        if conn is not None:
            self._spawn(conn, self._export_task(conn, list(values)))

    async def _export_task(self, conn: _Conn, keys: list[str]) -> None:
        try:
            await self._flush_exports(conn, keys=keys)
        except LOST as exc:
            conn.queue.put_nowait(("lost", exc))

    async def _flush_exports(self, conn: _Conn, keys: Sequence[str] = (), everything: bool = False) -> None:
        names = [k for k in self._exports if everything or k in keys]
        if names:
            try:
                res = await self._write(conn, names, [self._exports[n] for n in names])
            except REFUSED as exc:          # the whole Write refused (e.g. a read-only user): not a lost link
                self._add(writes=1, write_failures=1)
                text = f"the plant refused the exports {names}: {type(exc).__name__}"
                if text != self._stats.last_write_error:
                    self._cb.log("warn", text)
                self._count(last_write_error=text)
                return
            self._note_write(names, res)
            self._add(exports=1)
        while self._alarms:
            text = self._alarms.pop(0)
            self._add(alarms=1)
            self._cb.log("warn", f"valve FAULT exported to the plant: {text}")

    async def _refresh_conditions(self, conn: _Conn, sub: Any) -> None:
        """Ask the plant to send its retained conditions again (Part 9 ConditionRefresh), beside the rows, so a
        bridge that (re)connects while the plant's alarm is active learns of it. A plant that refuses it or
        does not answer within the connect timeout does not offer it: noted once, the connection goes on (a lost
        one is the row loop's to find)."""
        try:
            await self._call(conn.client.get_node(ua.NodeId(ua.ObjectIds.ConditionType)).call_method(
                ua.NodeId(ua.ObjectIds.ConditionType_ConditionRefresh),
                ua.Variant(sub.subscription_id, ua.VariantType.UInt32)))
        except (*LOST, ua.UaStatusCodeError) as exc:
            if not self._refresh_noted:
                self._refresh_noted = True
                self._cb.log("info", f"the plant does not refresh its alarm conditions: {_why(exc)}")

    def _plant_alarm(self, event: Any) -> None:
        """An event of the alarm source. A plain event: the plant raised an alarm. An alarm condition's event
        (Part 9: its ActiveState/Id): counted when the condition becomes active (per condition, across
        reconnects, so a refresh of an active one is not a new alarm); acknowledge, shelving and clearing are
        logged only. The refresh markers are not alarms."""
        if getattr(event, "EventType", None) in _REFRESH_MARKERS:
            return
        msg = getattr(getattr(event, "Message", None), "Text", None) or "(no message)"
        severity = getattr(event, "Severity", "?")
        active = getattr(event, "ActiveState/Id", None)
        if active is None:
            self._add(plant_alarms=1)
            self._cb.log("info", f"the plant raised an alarm (severity {severity}): {msg}")
            return
        cid = str(getattr(event, "NodeId", None) or getattr(event, "SourceNode", ""))
        was, self._conditions[cid] = self._conditions.get(cid, False), bool(active)
        if active and not was:
            self._add(plant_alarms=1)
            self._cb.log("info", f"the plant raised an alarm (severity {severity}): {msg}")
            return
        acked = getattr(event, "AckedState/Id", None)
        who = getattr(event, "ClientUserId", None)
        state = ("active" if active else "cleared") + (", acknowledged" if acked else ", unacknowledged") + (
            ", shelved" if getattr(event, "SuppressedOrShelved", False) else "")
        self._cb.log("info", f"the plant's alarm {cid}: {state}" + (f" by {who}" if who else ""))

    async def _close(self, conn: _Conn) -> None:
        try:
            await asyncio.wait_for(conn.client.disconnect(), self._timeout)
        except (*LOST, asyncio.CancelledError):
            pass


def _why(exc: BaseException) -> str:
    """An exception in one line (its type when it says nothing)."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return text or type(exc).__name__


class SessionThread:
    """Runs a `PlantSession` in an asyncio loop of its own thread (the node's ROS executor stays free)."""

    def __init__(self, session: PlantSession):
        self.session = session
        self._thread = threading.Thread(target=self._main, name="opcua-session", daemon=True)
        self.error: BaseException | None = None

    def _main(self) -> None:
        try:
            asyncio.run(self.session.run())
        except BaseException as exc:  # noqa: BLE001 - reported by the node, the thread must not die silently
            self.error = exc

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float) -> bool:
        """Ask the session to stop (zeros written first) and wait at most ``timeout_s``; True when it ended."""
        self.session.request_stop()
        self._thread.join(timeout_s)
        return not self._thread.is_alive()
