"""An emulated unit looped through gt over OPC UA, for tests/integration/test_plant_loop.py and
tests/bench/bench_plant.py: the pieces the two start and watch.

- `Emulator`: the plant emulator's process (``python -m gt_sim.opcua_plant``) on an emulated unit's folder
  (`gt_sim.plant_setup.make_emulated_unit`), its operator console on stdin (`Emulator.console` waits for the
  answer), every line it printed kept (`Emulator.text`); started and stopped by its pid.
- `PlantWatch`: a reader's session at the plant (`gt_plant.security.connect_client` with the monitoring
  profile's user, in a thread of its own) with a monitored item per tag that reports every write, a value
  unchanged included (trigger StatusValueTimestamp, a deep queue): what the plant served in each sample
  (`PlantWatch.samples`: the read tags and the echo tags by their source timestamp, the wall time the
  sample was written from SimTime's server timestamp) and what gt wrote (`PlantWatch.changes`).
- `LoopProbe`: a probe node (its own rclpy context, spun in a thread of its own) with what the bridge and the
  controller publish, each with the wall time it arrived, and publishers for a controller of its own.
- `loop_graph`: the nodes of gt_bringup's OPC UA graph (bridge, control, recorder) on the unit's profile.

Every wait is bounded; every process is stopped by its pid.
"""
from __future__ import annotations

import asyncio
import ctypes
import math
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from asyncua import ua

from gt_plant.security import connect_client
from gt_sim import plant_tags as tags
from gt_sim.plant_setup import EmulatedUnit, make_emulated_unit
from gt_unit.profile import load_profile
from launcher import Graph, load_graph
from rosharness import ProbeNode, launch_graph, wait_until
from ports import free_port

ROOT = Path(__file__).resolve().parents[1]
GRAPH = ROOT / "gt_bringup" / "launch" / "gt_opcua.graph.yaml"
#: A plant family that makes gt_control ACTIVE without identification (its model_file).
FAMILY = ROOT / "tests" / "gt_control" / "data" / "live_family_demo6.json"
PERIOD_S = 0.1

#: Tag name -> node id of everything a watch can follow: the read roles, SimTime, the echo, gt's command tags,
#: the permissive and the exports (``export_<key>``).
TAG_IDS: dict[str, str] = {
    **{role: t.node_id for role, t in tags.READ.items()},
    "sim_time": tags.SIM_TIME.node_id,
    "echo_fuel": tags.ECHO["fuel_offset"].node_id,
    "echo_vigv": tags.ECHO["vigv_offset"].node_id,
    **{name: t.node_id for name, t in tags.WRITE.items()},
    "permissive": tags.PERMISSIVE.node_id,
    **{f"export_{key}": t.node_id for key, t in tags.EXPORT.items()},
}
READ_ROLES: tuple[str, ...] = tuple(tags.READ)


def emulated_unit(directory: Path, port: int | None = None) -> EmulatedUnit:
    """An emulated unit's folder (PKI, users, passwords, profiles) serving on 127.0.0.1:``port``."""
    return make_emulated_unit(directory, free_port() if port is None else port)


def die_with_parent() -> None:
    """In the child before exec: SIGTERM when the process that started it dies, even by SIGKILL (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


#: Poll a predicate until it is true or the timeout [s] has passed (rosharness.wait_until, under the name the
#: plant loop's tests and bench call).
wait_for = wait_until


def seconds(t: Any) -> float:
    """An OPC UA timestamp (datetime, naive = UTC) as POSIX seconds; NaN when there is none."""
    if not isinstance(t, datetime):
        return math.nan
    return (t if t.tzinfo else t.replace(tzinfo=timezone.utc)).timestamp()


def stamp_of(msg: Any) -> float:
    """A message's header stamp [s]."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


# -- the emulator's process --------------------------------------------------------------------------

#: The emulator's entry, its imports done before it waits for one line on stdin (`Emulator.release`).
_HELD = ("import sys\nimport gt_sim.opcua_plant as plant\nprint('held', flush=True)\nsys.stdin.readline()\n"
         "sys.exit(plant.main(sys.argv[1:]))")


class Emulator:
    """``gt-opcua-plant`` on ``unit`` with ``flags`` (e.g. ``--lockstep --real-time-factor 0``) and its console.
    ``held``: the process imports everything, then waits for `release` before it serves (a restart whose
    down time is the server's, not the interpreter's start)."""

    def __init__(self, unit: EmulatedUnit, *flags: str, env: Mapping[str, str] | None = None,
                 held: bool = False) -> None:
        self.unit = unit
        args = ["--profile", str(unit.profile), "--pki", str(unit.pki.directory), "--users", str(unit.users),
                "--console", *flags]
        self.cmd = [sys.executable, "-c", _HELD, *args] if held else [sys.executable, "-m", "gt_sim.opcua_plant", *args]
        self.env = dict(os.environ if env is None else env)
        self.proc: subprocess.Popen | None = None
        self.lines: list[str] = []
        self._answers: queue.Queue[str] = queue.Queue()
        self._threads: list[threading.Thread] = []
        host, port = unit.endpoint.split("//", 1)[1].split("/", 1)[0].rsplit(":", 1)
        self.address = (host, int(port))

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    @property
    def text(self) -> str:
        """Every line it printed (stdout and stderr) so far."""
        return "\n".join(self.lines)

    def start(self) -> Emulator:
        self.proc = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=self.env, cwd=ROOT,
                                     start_new_session=True, preexec_fn=die_with_parent)
        for stream, answers in ((self.proc.stdout, True), (self.proc.stderr, False)):
            t = threading.Thread(target=self._pump, args=(stream, answers), daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def _pump(self, stream: Any, answers: bool) -> None:
        for line in stream:
            line = line.rstrip("\n")
            self.lines.append(line)
            if answers and line.startswith(("ok:", "refused:")):
                self._answers.put(line)

    def release(self, timeout_s: float = 120.0) -> None:
        """Let a ``held`` emulator serve, once its imports are done."""
        assert self.proc is not None and self.proc.stdin is not None
        assert wait_for(lambda: "held" in self.lines or self.proc.poll() is not None, timeout_s, 0.05), \
            f"the emulator did not get ready in {timeout_s} s"
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def listening(self) -> bool:
        try:
            with socket.create_connection(self.address, timeout=0.2):
                return True
        except OSError:
            return False

    def wait_listening(self, timeout_s: float = 90.0) -> None:
        """Until its endpoint accepts a TCP connection; AssertionError when it ended or took too long."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            assert self.proc is not None and self.proc.poll() is None, f"the emulator ended:\n{self.text[-2000:]}"
            if self.listening():
                return
            time.sleep(0.05)
        raise AssertionError(f"nothing listens on {self.unit.endpoint} after {timeout_s} s:\n{self.text[-2000:]}")

    def console(self, line: str, timeout_s: float = 10.0) -> str:
        """One operator line; its answer (``ok: ...`` or ``refused: ...``)."""
        assert self.proc is not None and self.proc.stdin is not None
        self.proc.stdin.write(line.rstrip("\n") + "\n")
        self.proc.stdin.flush()
        return self._answers.get(timeout=timeout_s)

    def stop(self, timeout_s: float = 20.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout_s``; its exit status (None when it never started)."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10.0)
        self._close()
        return self.proc.returncode

    def kill(self) -> int | None:
        """SIGKILL (the plant's process dies as a crashed server would)."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10.0)
        self._close()
        return self.proc.returncode

    def _close(self) -> None:
        for t in self._threads:
            t.join(5.0)
        if self.proc is not None and self.proc.stdin is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass


# -- a reader's session at the plant -----------------------------------------------------------------

@dataclass(frozen=True)
class Change:
    """One write of one tag as the plant's server reported it."""

    name: str
    value: Any
    source_s: float     # SourceTimestamp [POSIX s] (the sample's epoch + t for what the plant served)
    server_s: float     # ServerTimestamp [POSIX s]: the wall time the value was written
    rx_s: float         # the wall time this client had the notification


@dataclass(frozen=True)
class PlantSample:
    """One sample as the plant served it: SimTime ``t``, its source stamp, the wall time SimTime was written,
    the read roles' values and the echo tags (applied fuel, VIGV offsets) stamped with it."""

    t: float
    stamp_s: float
    wall_s: float
    values: Mapping[str, Any]
    echo: tuple[float, float] | None


class PlantWatch:
    """Every write of the tags ``names`` (keys of `TAG_IDS`) at the plant of ``unit``, through a session of the
    monitoring profile's user (a reader). ``publish_ms`` is the subscription's publishing interval."""

    def __init__(self, unit: EmulatedUnit, names: Iterable[str] = tuple(TAG_IDS), publish_ms: float = 5.0,
                 queue_size: int = 20000) -> None:
        prof = load_profile(unit.monitor_profile)
        assert prof.opcua is not None
        self._section = replace(prof.opcua, endpoint=unit.endpoint)
        self._password = unit.password(reader=True)
        self.names = tuple(names)
        self._ids = {ua.NodeId.from_string(TAG_IDS[n]): n for n in self.names}
        self._publish_ms = float(publish_ms)
        self._queue_size = int(queue_size)
        self._changes: dict[str, list[Change]] = {n: [] for n in self.names}
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._main, name="plant-watch", daemon=True)

    def __repr__(self) -> str:
        return f"PlantWatch({self._section.endpoint!r}, {len(self.names)} tag(s))"

    def start(self, timeout_s: float = 30.0) -> PlantWatch:
        self._thread.start()
        if not self._ready.wait(timeout_s) or self._error is not None:
            self.close()
            raise AssertionError(f"the plant watch did not start: {self._error!r}")
        return self

    def _main(self) -> None:
        try:
            asyncio.run(self._run())
        except BaseException as exc:  # noqa: BLE001 - handed to the test through start()
            self._error = exc
            self._ready.set()

    async def _run(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        client = await connect_client(self._section, self._password, timeout_s=10.0)
        try:
            sub = await client.create_subscription(self._publish_ms, self)
            trigger = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
            items = []
            for handle, nid in enumerate(self._ids, start=1):
                rv = ua.ReadValueId(NodeId=nid, AttributeId=ua.AttributeIds.Value)
                p = ua.MonitoringParameters(ClientHandle=handle, SamplingInterval=0.0, Filter=trigger,
                                            QueueSize=self._queue_size, DiscardOldest=True)
                items.append(ua.MonitoredItemCreateRequest(ItemToMonitor=rv, MonitoringMode=ua.MonitoringMode.Reporting,
                                                           RequestedParameters=p))
            res = await sub.create_monitored_items(items)
            bad = [n for n, r in zip(self._ids.values(), res) if isinstance(r, ua.StatusCode)]
            if bad:
                raise AssertionError(f"the plant refused monitored items for {bad}")
            self._ready.set()
            await self._stop.wait()
        finally:
            try:
                await asyncio.wait_for(client.disconnect(), 5.0)
            except (OSError, asyncio.TimeoutError, ua.UaError, ConnectionError):
                pass

    # asyncua subscription handler
    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:  # noqa: ARG002
        dv = data.monitored_item.Value
        name = self._ids.get(node.nodeid)
        if name is None:
            return
        change = Change(name, None if dv.Value is None else dv.Value.Value, seconds(dv.SourceTimestamp),
                        seconds(dv.ServerTimestamp), time.time())
        with self._lock:
            self._changes[name].append(change)

    def status_change_notification(self, status: Any) -> None:  # noqa: ARG002 - the test sees the silence
        pass

    def changes(self, name: str) -> list[Change]:
        """Every write of tag ``name`` so far, in the order the plant reported them."""
        with self._lock:
            return list(self._changes[name])

    def samples(self) -> list[PlantSample]:
        """Every sample the plant wrote so far (SimTime not NaN), in time order, with the read roles and the
        echo that carry its source stamp."""
        with self._lock:
            by_name = {n: list(c) for n, c in self._changes.items()}
        stamped = {n: {c.source_s: c.value for c in by_name[n]} for n in by_name if n != "sim_time"}
        out = []
        for c in by_name.get("sim_time", []):
            if not isinstance(c.value, float) or math.isnan(c.value):
                continue
            values = {r: stamped[r][c.source_s] for r in READ_ROLES if r in stamped and c.source_s in stamped[r]}
            echo = None
            if "echo_fuel" in stamped and c.source_s in stamped["echo_fuel"]:
                echo = (stamped["echo_fuel"][c.source_s], stamped["echo_vigv"].get(c.source_s, math.nan))
            out.append(PlantSample(c.value, c.source_s, c.server_s, values, echo))
        return out

    def close(self) -> None:
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(stop.set)
            except RuntimeError:
                pass
        if self._thread.is_alive():
            self._thread.join(15.0)


# -- the ROS side ------------------------------------------------------------------------------------

def loop_graph(unit: EmulatedUnit, nodes: Sequence[str] = ("bridge", "control"), *, profile: Path | None = None,
               record: str = "", overrides: Sequence[str] = ()) -> Graph:
    """The nodes ``nodes`` of gt_bringup's OPC UA graph on ``profile`` (default: the unit's writer profile);
    gt_control starts from `FAMILY`."""
    extra = [f"control.model_file:={FAMILY}"] if "control" in nodes else []
    g = load_graph(GRAPH, [*extra, *overrides], unit_profile=str(profile or unit.profile), record=record)
    wanted = [s for s in g.nodes if s.name in nodes]
    assert {s.name for s in wanted} == set(nodes), [s.name for s in g.nodes]
    return replace(g, nodes=tuple(wanted))


def started(graph: Graph, env: Mapping[str, str] | None = None, ready_timeout_s: float = 60.0):
    """Start ``graph`` with the nodes' environment ``env`` (`rosharness.launch_graph`: every process stopped by
    its pid, none may survive)."""
    return launch_graph(graph, ready_timeout=ready_timeout_s, env=env)

class LoopProbe(ProbeNode):

    """What the bridge and the controller publish, each with its arrival (wall) time, from a node in a context
    of its own spun in a thread; ``answer`` (TurbineSignals -> (fuel, vigv) or None) makes it a controller that
    answers every sample on /gt/outer_loop (ACTIVE), noting when it published."""

    def __init__(self, name: str = "plant_loop_probe") -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from gt_interfaces.msg import ControllerStatus, Excitation, OuterLoopCommand, TurbineSignals, ValveHealth
        from gt_ros.qos import STATUS_QOS

        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._OuterLoopCommand, self._ControllerStatus = OuterLoopCommand, ControllerStatus
        super().__init__(name, quiet=True)
        self.signals: list[tuple[float, Any]] = []
        self.excitation: list[Any] = []
        self.applied: list[tuple[float, Any]] = []
        self.outer_loop: list[tuple[float, Any]] = []
        self.status: list[Any] = []
        self.diagnostics: list[Any] = []           # every DiagnosticArray
        self.health: list[Any] = []                # every ValveHealth of the ident node
        self.published: dict[int, float] = {}      # sample index -> wall time this probe answered it
        self.answer: Callable[[Any], tuple[float, float] | None] | None = None
        n = self.node
        n.create_subscription(TurbineSignals, "/gt/signals", self._on_signals, reliable)
        n.create_subscription(Excitation, "/gt/excitation", self.excitation.append, reliable)
        n.create_subscription(OuterLoopCommand, "/gt/plant/applied",
                              lambda m: self.applied.append((time.time(), m)), reliable)
        n.create_subscription(OuterLoopCommand, "/gt/outer_loop", lambda m: self.outer_loop.append((time.time(), m)),
                              reliable)
        n.create_subscription(ControllerStatus, "/gt/control/status", self.status.append, latched)
        n.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, latched)
        n.create_subscription(ValveHealth, "/gt/ident/valve_health", self.health.append, latched)
        self.pub_command = n.create_publisher(OuterLoopCommand, "/gt/outer_loop", reliable)
        self.pub_status = n.create_publisher(ControllerStatus, "/gt/control/status", STATUS_QOS)
        self._status_timer: Any = None
        self.spin_in_thread(0.05, "loop-probe")

    def _on_signals(self, m: Any) -> None:
        self.signals.append((time.time(), m))
        answer = self.answer
        if answer is not None:
            got = answer(m)
            if got is not None:
                cmd = self._OuterLoopCommand(header=m.header, sample_index=m.sample_index, fuel_pct=float(got[0]),
                                             vigv_deg=float(got[1]), mode=self._OuterLoopCommand.MODE_ACTIVE)
                t = time.time()
                self.pub_command.publish(cmd)
                self.published[int(m.sample_index)] = t

    def publish_status(self, active: bool, every_s: float = 0.0) -> None:
        """A controller status ACTIVE (or BYPASS) on /gt/control/status; with ``every_s`` > 0 again every
        ``every_s`` wall seconds, as gt_control does (its status_period_s), until the next call."""
        cs = self._ControllerStatus
        msg = cs(mode=cs.MODE_ACTIVE if active else cs.MODE_BYPASS)
        self.pub_status.publish(msg)
        if self._status_timer is not None:
            self.node.destroy_timer(self._status_timer)
            self._status_timer = None
        if every_s > 0.0:
            self._status_timer = self.node.create_timer(every_s, lambda: self.pub_status.publish(msg))

    def bridge_statuses(self) -> list[Any]:
        """The bridge's /diagnostics statuses ("<node>: plant connection"), in arrival order."""
        return [s for arr in list(self.diagnostics) for s in arr.status if s.name.endswith(": plant connection")]

    def bridge_values(self) -> dict[str, str]:
        """The key-values of the bridge's newest /diagnostics status ({} before the first)."""
        st = self.bridge_statuses()
        return {kv.key: kv.value for kv in st[-1].values} if st else {}

    def ident_joining(self) -> bool:
        """The ident node's newest /diagnostics status says it is joining rows into a window (it has the
        stream: "collecting: N/L samples" with N > 0)."""
        st = [s for arr in list(self.diagnostics) for s in arr.status if s.name.endswith(": valve health")]
        return bool(st) and re.match(r"collecting: [1-9]", st[-1].message) is not None

    def control_active(self) -> bool:
        st = list(self.status)
        return bool(st) and st[-1].mode == self._ControllerStatus.MODE_ACTIVE

    def parameters(self, node_fqn: str) -> dict[str, Any]:
        """Every parameter of node ``node_fqn`` (list_parameters, then get_parameters): name -> value message."""
        from rcl_interfaces.srv import GetParameters, ListParameters

        names = list(self.call(ListParameters, f"{node_fqn}/list_parameters").result.names)
        values = self.call(GetParameters, f"{node_fqn}/get_parameters", names=names).values
        return dict(zip(names, values))


def enable_control(probe: LoopProbe, timeout_s: float = 60.0) -> None:
    """Switch gt_control's outer loop on (its ~/enable service) and wait until it says ACTIVE (designed on the
    family, fresh measurements, its recover time passed)."""
    from std_srvs.srv import SetBool

    res = probe.call(SetBool, "/gt/control/enable", timeout_s=timeout_s, data=True)
    assert res.success, res.message
    assert wait_for(probe.control_active, timeout_s, 0.05), [s.mode for s in probe.status[-5:]]
