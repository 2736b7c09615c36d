"""gt_ident recorder node: records topics to a rosbag2-compatible MCAP bag (`gt_ident.bag.format`).

Thin shell: it discovers topics (``topic_regex``, by default every topic of the node's own namespace --
the unit's, ``/gt`` unless remapped with ``__ns`` -- plus ``/diagnostics`` and ``/clock`` as the node resolves
them, or the explicit ``topics`` list), subscribes to each with a **raw** subscription (the
serialized CDR bytes are written as received; nothing is deserialized), with a QoS compatible with all
its publishers (reliable when every publisher is reliable, transient-local when every publisher is, so
latched messages of ``<ns>/ident/...`` are received, and what a restarted node published before the
recorder matched it -- every gt node offers its status, commands and /diagnostics transient-local,
`gt_ros.qos`) and a KEEP_ALL history (``queue_depth`` > 0: keep last that many instead).  A
publisher that appears later and offers less (volatile, best effort) makes it subscribe again with the
QoS that matches it, with a WARN (a restarted recorder gets the transient-local history again: the same
messages are then in two bags).  It writes each message with the node's clock time (simulated time under
``use_sim_time``) as the log time; under ``use_sim_time``, what it takes before any /clock arrived (a
restarted recorder gets the transient-local history at once) is held, in order, and written with the first
simulated time, never with log time 0 in the middle of a run (only if no /clock comes before the close or
64 MiB are held, with a WARN).  Each callback also takes what else is queued on its subscription
(up to 256 messages) without a round trip through the executor.  The publishers' offered QoS profiles
go to the bag (channel metadata and metadata.yaml), so the player re-offers them.  The node lives in
the graph's namespace (``/gt`` unless remapped with ``__ns``).

``/diagnostics`` is shared by every unit on the domain: with ``diagnostics_scope: unit`` (the default) only
the statuses of nodes in the recorder's namespace are written (gt names a status by its node's fully
qualified name, `gt_ros.diagnostics`); a message that holds none is not written, one that holds some is
written with those only (the others are counted on the recorder's own /diagnostics), one that holds only
the unit's is written byte for byte. ``all`` writes every message as received.

Losses it cannot prevent (a publisher overwrote samples before the recorder took them: the
middleware's message-lost events, per topic) are counted and published on ``/diagnostics`` (~1 Hz, WARN
when any), with the messages recorded per topic; the final counts are logged at close.

Parameters (all read-only but ``flush_period_s``): ``output`` (bag folder, must not exist or be empty;
default ``bags/gt_<UTC time>``), ``topics`` (string list; empty = use ``topic_regex``), ``topic_regex``,
``exclude_regex``, ``diagnostics_scope`` (``unit`` | ``all``), ``chunk_size`` [bytes], ``max_bag_size`` [bytes, 0 = no split],
``max_bag_duration_s`` [0 = no split], ``flush_period_s`` (wall seconds between forced chunk flushes:
the most a kill -9 can lose), ``discovery_period_s``, ``stop_drain_s``, ``queue_depth``.

On SIGINT / SIGTERM it takes what is still queued (until nothing came for 0.2 s, at most
``stop_drain_s``), closes the bag (footer, summary, metadata.yaml) and exits 0.
"""
from __future__ import annotations

import importlib
import re
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock as ClockMsg
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from gt_ros.diagnostics import in_namespace, status_name
from gt_ros.run import run_node

from gt_ident.bag.format import BagWriter, QosProfile, TopicSpec
from gt_ident.bag.node_params import Param, declare_params, on_set
from gt_ros.qos import DIAGNOSTICS_QOS

SCOPES = ("unit", "all")


def default_regex(namespace: str, diagnostics: str = "/diagnostics", clock: str = "/clock") -> str:
    """What the recorder records unless told otherwise: the topics of its namespace (every topic in the root
    namespace), ``/diagnostics`` and ``/clock`` (as the node resolves them: a unit clock is in the namespace)."""
    ns = namespace.rstrip("/")
    own = f"^{re.escape(ns)}/.*" if ns else "^/.*"
    return "|".join([own, f"^{re.escape(diagnostics)}$", f"^{re.escape(clock)}$"])


def unit_diagnostics(data: bytes, namespace: str) -> tuple[bytes | None, int]:
    """A serialized DiagnosticArray reduced to the statuses of ``namespace`` (`gt_ros.diagnostics.in_namespace`):
    (the bytes to write or None, the number of statuses left out). Bytes that do not deserialize are written as
    received (the bag keeps what the middleware delivered)."""
    try:
        arr = deserialize_message(data, DiagnosticArray)
    except Exception:  # noqa: BLE001 - not for the recorder to judge; recorded as is
        return data, 0
    keep = [st for st in arr.status if in_namespace(st.name, namespace)]
    left = len(arr.status) - len(keep)
    if not left:
        return data, 0
    if not keep:
        return None, left
    arr.status = keep
    return serialize_message(arr), left


DRAIN_MAX = 1024         # messages taken per callback directly from the subscription
HOLD_MAX_BYTES = 64 << 20   # messages held while simulated time is not known yet (see RecorderNode._held)


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the generated Python class (the ROS 2 type support must be installed)."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _policy_name(p) -> str:
    return p.name.lower() if hasattr(p, "name") else str(p).lower()


def _dur(d) -> dict:
    ns = int(d.nanoseconds) if hasattr(d, "nanoseconds") else 0
    if ns <= 0 or ns >= 9223372036854775807:
        return {"sec": 9223372036, "nsec": 854775807}
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def offered_qos(q: QoSProfile) -> QosProfile:
    """rclpy QoSProfile of a publisher -> the rosbag2 YAML profile."""
    return QosProfile(history=_policy_name(q.history), depth=int(q.depth), reliability=_policy_name(q.reliability),
                      durability=_policy_name(q.durability), liveliness=_policy_name(q.liveliness),
                      deadline=_dur(q.deadline), lifespan=_dur(q.lifespan),
                      liveliness_lease_duration=_dur(q.liveliness_lease_duration),
                      avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))


def subscription_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """A QoS that matches every offered one (rosbag2's adaptation): reliable / transient-local only if all
    are; KEEP_ALL for ``depth`` <= 0, else keep last ``depth``."""
    rel = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    tl = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if depth <= 0 else HistoryPolicy.KEEP_LAST, depth=max(depth, 1),
                      reliability=ReliabilityPolicy.RELIABLE if rel else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if tl else DurabilityPolicy.VOLATILE)


PARAMS = (
    Param("output", "", "bag folder (must not exist or be empty); empty: bags/gt_<UTC time>"),
    Param("topics", [""], "record exactly these topics (empty: use topic_regex)"),
    Param("topic_regex", "", "record the topics this regular expression finds (when topics is empty); empty: "
          "the node's namespace's topics, /diagnostics and /clock"),
    Param("diagnostics_scope", "unit", "unit: of /diagnostics only the statuses of nodes in the recorder's "
          "namespace; all: every status", choices=SCOPES),
    Param("exclude_regex", "", "do not record the topics this regular expression finds"),
    Param("chunk_size", 64 * 1024, "bytes of uncompressed records per zstd chunk", lo=1024, hi=1 << 30),
    Param("max_bag_size", 0, "split into a new file at this many bytes (0: never)", lo=0, hi=1 << 50),
    Param("max_bag_duration_s", 0.0, "split into a new file after this much recorded time [s] (0: never)", lo=0.0, hi=1e9),
    Param("flush_period_s", 1.0, "wall seconds between forced chunk flushes: the most a kill -9 can lose", False, 0.01, 3600.0),
    Param("discovery_period_s", 0.5, "wall seconds between looks for new topics", lo=0.01, hi=3600.0),
    Param("stop_drain_s", 4.0, "on SIGINT / SIGTERM: take what is still queued for at most this long before "
          "closing (stops earlier once nothing came for 0.2 s)", lo=0.0, hi=60.0),
    Param("queue_depth", 0, "reader queue per topic: 0 = KEEP_ALL (nothing overwritten in the recorder), "
          "n > 0 = keep the last n", lo=0, hi=10_000_000),
)


def _compile(pattern: str, name: str) -> re.Pattern:
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise ValueError(f"{name} {pattern!r} is not a regular expression: {exc}") from None


class RecorderNode(Node):
    """The recorder (see module docstring)."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("recorder", namespace="/gt", **node_kwargs)
        declare_params(self, PARAMS)
        gp = lambda n: self.get_parameter(n).value  # noqa: E731
        self._explicit = [t for t in gp("topics") if t]
        self._diag_topic, clock_topic = self.resolve_topic_name("/diagnostics"), self.resolve_topic_name("/clock")
        self._regex = _compile(str(gp("topic_regex")) or default_regex(self.get_namespace(), self._diag_topic,
                                                                       clock_topic), "topic_regex")
        self._unit_diag = gp("diagnostics_scope") == "unit"
        self._diag_left_out = 0
        ex = str(gp("exclude_regex"))
        self._exclude = _compile(ex, "exclude_regex") if ex else None
        self._depth = int(gp("queue_depth"))
        stamp = datetime.now(timezone.utc).strftime("%Y_%m_%d-%H_%M_%S")
        out = Path(str(gp("output")) or f"bags/gt_{stamp}").expanduser()
        self._writer = BagWriter(out, chunk_size=int(gp("chunk_size")), max_bytes=int(gp("max_bag_size")),
                                 max_duration_s=float(gp("max_bag_duration_s")))
        self._writer.write_metadata()
        self._subs: dict[str, object] = {}
        self._lost: dict[str, int] = {}
        self._lost_base: dict[str, int] = {}   # losses of a topic's earlier subscriptions (see _adapt)
        self._npub: dict[str, int] = {}        # publishers per topic at the last look
        self._retired: list = []               # subscriptions replaced by _adapt, destroyed at the next look
        self._last_take = time.monotonic()
        self.stop_drain_s = float(gp("stop_drain_s"))
        self._clock = self.get_clock()
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        # Under use_sim_time the node's clock reads 0 until its time source has a /clock message, and what a
        # transient-local publisher hands a newly matched recorder arrives right then: such messages are held
        # (in order, at most HOLD_MAX_BYTES) and written with the first known simulated time, not log time 0
        # in the middle of a run. /clock's own time 0 (a run that starts at 0) is a known time.
        self._sim = bool(self.get_parameter("use_sim_time").value)
        self._clock_ns: int | None = None
        self._held: list[tuple[str, bytes]] = []
        self._held_bytes = 0
        if self._sim:
            self.create_subscription(ClockMsg, "/clock", self._on_clock,
                                     QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_timer(float(gp("discovery_period_s")), self._discover, clock=self._wall)
        self._flush_timer = self.create_timer(float(gp("flush_period_s")), self._writer.flush, clock=self._wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._wall)
        on_set(self, PARAMS, lambda n, v: None, self._commit)
        what = "topics " + str(self._explicit) if self._explicit else "regex " + self._regex.pattern
        self.get_logger().info(f"recording to {out} ({what}) as {self.get_fully_qualified_name()}")
        self._discover()

    def _commit(self, name: str, value: object) -> None:
        if name == "flush_period_s":
            self.destroy_timer(self._flush_timer)
            self._flush_timer = self.create_timer(float(value), self._writer.flush, clock=self._wall)

    @property
    def bag(self) -> Path:
        return self._writer.folder

    @property
    def lost(self) -> dict[str, int]:
        return dict(self._lost)

    @property
    def last_take(self) -> float:
        """Monotonic time of the last message taken."""
        return self._last_take

    def mark_take(self) -> None:
        self._last_take = time.monotonic()

    @property
    def counts(self) -> dict[str, int]:
        return dict(self._writer.counts)

    def _wanted(self, topic: str) -> bool:
        if self._explicit:
            return topic in self._explicit
        return bool(self._regex.search(topic)) and not (self._exclude and self._exclude.search(topic))

    def _discover(self) -> None:
        while self._retired:      # replaced at the last look; destroyed now, not inside the look that
            self.destroy_subscription(self._retired.pop())   # replaced it (an event of it may be queued)
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs:
                self._adapt(topic)
                continue
            if not self._wanted(topic):
                continue
            if len(types) != 1:
                self.get_logger().warn(f"{topic}: {len(types)} types {types}, not recorded", throttle_duration_sec=10.0)
                continue
            infos = self._publishers_of(topic)
            if not infos:
                continue  # QoS unknown until a publisher exists
            self._subscribe(topic, types[0], infos)

    def _publishers_of(self, topic: str) -> list:
        return [i for i in self.get_publishers_info_by_topic(topic) if i.node_name != self.get_name()
                or i.node_namespace != self.get_namespace()]

    def _adapt(self, topic: str) -> None:
        """A publisher that appeared later and offers less than the subscription asks (volatile against a
        transient-local reader, best effort against a reliable one) would never be matched: subscribe again
        with the QoS every publisher now matches (the new subscription first and the old one destroyed at
        the next look, so nothing is missed in between; a message both take is recorded twice, byte for
        byte, which the reader drops)."""
        sub = self._subs.get(topic)
        n = self.count_publishers(topic)
        if sub is None or n == self._npub.get(topic):
            return
        self._npub[topic] = n
        infos = self._publishers_of(topic)
        if not infos:
            return
        need = subscription_qos([i.qos_profile for i in infos], self._depth)
        have = sub.qos_profile
        weaker = ((have.durability == DurabilityPolicy.TRANSIENT_LOCAL and need.durability != have.durability)
                  or (have.reliability == ReliabilityPolicy.RELIABLE and need.reliability != have.reliability))
        if not weaker:
            return   # (a stronger need is left alone: transient-local again would record the history twice)
        self.get_logger().warn(f"{topic}: a publisher offers {_policy_name(need.reliability)}/"
                               f"{_policy_name(need.durability)}; recording it as that from now on (was "
                               f"{_policy_name(have.reliability)}/{_policy_name(have.durability)})")
        self._subs[topic] = self._create(topic, sub.msg_type, need)
        self._retired.append(sub)
        self._lost_base[topic] = self._lost.get(topic, 0)

    def _subscribe(self, topic: str, typ: str, infos: list) -> None:
        try:
            cls = message_class(typ)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f"{topic}: type {typ} not importable ({exc}); not recorded")
            self._subs[topic] = None
            return
        offered = [i.qos_profile for i in infos]
        type_hash = str(infos[0].topic_type_hash) if getattr(infos[0], "topic_type_hash", None) else ""
        self._writer.add_topic(TopicSpec(topic, typ, tuple(offered_qos(q) for q in offered), type_hash))
        self._lost[topic] = 0
        self._npub[topic] = len(infos)
        self._subs[topic] = self._create(topic, cls, subscription_qos(offered, self._depth))
        self.get_logger().info(f"recording {topic} [{typ}]")

    def _create(self, topic: str, cls, qos: QoSProfile):
        """A raw subscription of ``topic`` that writes every message it takes (and what else is queued)."""
        events = SubscriptionEventCallbacks(message_lost=lambda st, t=topic: self.on_message_lost(t, st),
                                            use_default_callbacks=False)
        holder: list = []
        unit_only = self._unit_diag and topic == self._diag_topic

        def cb(data: bytes, topic: str = topic, holder: list = holder) -> None:
            t = self._log_time()
            write = self._writer.write if t is not None else self._hold
            if unit_only:
                write = self._unit_writer(write)
            write(topic, t, data)
            # drain what else is queued on this subscription without a round trip through the
            # executor (its per-callback overhead is what limits a Python recorder); what is taken
            # together is logged with the time of this callback, as rosbag2 logs the callback time
            sub = holder[0]
            handle, cls = sub.handle, sub.msg_type
            for _ in range(DRAIN_MAX):
                with handle:
                    got = handle.take_message(cls, True)
                if got is None:
                    break
                write(topic, t, got[0])
            self._last_take = time.monotonic()

        try:
            sub = self.create_subscription(cls, topic, cb, qos, raw=True, event_callbacks=events)
        except Exception:  # noqa: BLE001 - message_lost is not supported by every rmw
            self.get_logger().warn(f"{topic}: the middleware reports no message-lost events; losses not counted")
            sub = self.create_subscription(cls, topic, cb, qos, raw=True)
        holder.append(sub)
        return sub

    def _unit_writer(self, write):
        """``write`` for /diagnostics under ``diagnostics_scope: unit``: only this namespace's statuses."""
        def unit_write(topic: str, t: int | None, data: bytes) -> None:
            kept, left = unit_diagnostics(bytes(data), self.get_namespace())
            self._diag_left_out += left
            if kept is not None:
                write(topic, t, kept)
        return unit_write

    def _on_clock(self, msg) -> None:
        self._clock_ns = int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)

    def _log_time(self) -> int | None:
        """The log time of a message taken now: the node's clock, or None while simulated time is unknown
        (use_sim_time and no /clock seen yet); held messages are written first once it is known."""
        t = self._clock.now().nanoseconds
        if t == 0 and self._sim:
            if self._clock_ns is None:
                return None
            t = self._clock_ns       # /clock seen here before the time source applied it
        if self._held:
            self._release(t)
        return t

    def _hold(self, topic: str, t: None, data: bytes) -> None:  # noqa: ARG002 - BagWriter.write's signature
        self._held.append((topic, bytes(data)))
        self._held_bytes += len(data)
        if self._held_bytes > HOLD_MAX_BYTES:
            self.get_logger().warn(f"no /clock for {len(self._held)} messages ({self._held_bytes} bytes) under "
                                   "use_sim_time: writing them with log time 0")
            self._release(0)

    def _release(self, t: int) -> None:
        held, self._held, self._held_bytes = self._held, [], 0
        for topic, data in held:
            self._writer.write(topic, t, data)

    def on_message_lost(self, topic: str, status) -> None:
        """The middleware's message-lost event of one topic (its total count goes to /diagnostics)."""
        self._lost[topic] = self._lost_base.get(topic, 0) + int(getattr(status, "total_count", 1))

    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = status_name(self.get_fully_qualified_name(), "recorder")
        st.hardware_id = str(self._writer.folder)
        lost = sum(self._lost.values())
        st.level = DiagnosticStatus.WARN if lost else DiagnosticStatus.OK
        st.message = f"{lost} messages lost before the recorder took them" if lost else "recording"
        vals = {f"count {t}": n for t, n in self._writer.counts.items()}
        vals.update({f"lost {t}": n for t, n in self._lost.items() if n})
        if self._unit_diag:
            vals["diagnostics of other namespaces left out"] = self._diag_left_out
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self._clock.now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    def shutdown(self) -> None:
        """Close the bag (gt_ros.run.run_node calls this once the loop and the drain are over)."""
        self.close()

    def close(self) -> None:
        if self._held:
            self.get_logger().warn(f"{len(self._held)} messages taken before any /clock under use_sim_time: "
                                   "written with log time 0")
            self._release(0)
        self._writer.close()
        lost = {t: n for t, n in self._lost.items() if n}
        msg = f"bag closed: {self._writer.folder} ({sum(self._writer.counts.values())} messages"
        msg += f"; lost before the recorder took them: {lost})" if lost else "; none lost)"
        (self.get_logger().warn if lost else self.get_logger().info)(msg)


def _drain(node: RecorderNode, executor, stop) -> None:  # noqa: ARG001 - gt_ros.run.run_node's after()
    """Take what is still queued (bounded), then the bag is closed by the node's shutdown()."""
    deadline = time.monotonic() + node.stop_drain_s
    node.mark_take()
    while time.monotonic() < deadline and time.monotonic() - node.last_take < 0.2:
        executor.spin_once(timeout_sec=0.02)


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, "recorder", args, config_errors=(ValueError, OSError), after=_drain,
                    events=False)


if __name__ == "__main__":
    sys.exit(main())
