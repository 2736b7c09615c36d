"""gt_ident recorder node: records topics to a rosbag2-compatible MCAP bag (`gt_ident.bag.format`).

Thin shell: it discovers the topics to record (`gt_ident.bag.scope`: by default every topic of the node's
own namespace -- the unit's, ``/gt`` unless remapped with ``__ns`` -- plus ``/diagnostics`` and ``/clock``
as the node resolves them) and subscribes to each with a **raw** subscription (the CDR bytes are written
as received; nothing is deserialized) whose QoS matches all its publishers (`gt_ident.bag.qos_choice`;
a publisher that appears later and offers less makes it subscribe again, with a WARN).  The publishers'
offered QoS profiles go to the bag, so the player re-offers them.  Each callback also takes what else is
queued on its subscription (up to `DRAIN_MAX` messages) without a round trip through the executor.

A message is written with the node's clock time as its log time (simulated time under ``use_sim_time``;
what is taken before any /clock is held and written with the first simulated time: `gt_ident.bag.tally`).
``/diagnostics`` is shared by every unit on the domain: with ``diagnostics_scope: unit`` (the default)
only the statuses of nodes in the recorder's namespace are written (`unit_diagnostics`); ``all`` writes
every message as received.  Losses it cannot prevent (the middleware's message-lost events, per topic)
are published on ``/diagnostics`` (~1 Hz, WARN when any) with the messages recorded per topic, and
logged at close.  Parameters: `PARAMS` (all read-only but ``flush_period_s``).

On SIGINT / SIGTERM it takes what is still queued (until nothing came for 0.2 s, at most
``stop_drain_s``), closes the bag (footer, summary, metadata.yaml) and exits 0.
"""
from __future__ import annotations

import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock as ClockMsg
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message

from gt_ros.diagnostics import in_namespace, status_name
from gt_ros.qos import DIAGNOSTICS_QOS, TAP_QOS, qos_of
from gt_ros.run import run_node

from gt_ident.bag.format import BagWriter
from gt_ident.bag.msgtypes import message_class
from gt_ident.bag.node_params import bag_param, declare_params, on_set
from gt_ident.bag.qos_choice import choice_of, gives_up, offered_qos, subscription_choice, topic_spec
from gt_ident.bag.scope import SCOPES, StatusFilter, bag_folder, topic_filter
from gt_ident.bag.summary import closed_report, recorder_status
from gt_ident.bag.tally import Losses, Stamping

__all__ = ["RecorderNode", "main", "offered_qos", "subscription_qos", "unit_diagnostics"]

DRAIN_MAX = 1024         # messages taken per callback directly from the subscription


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


def subscription_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """The subscription of a topic whose publishers offer ``offered`` (`qos_choice.subscription_choice`)."""
    return qos_of(subscription_choice([offered_qos(q) for q in offered], depth))


PARAMS = (
    bag_param("output", "", "bag folder (must not exist or be empty); empty: bags/gt_<UTC time>"),
    bag_param("topics", [""], "record exactly these topics (empty: use topic_regex)"),
    bag_param("topic_regex", "", "record the topics this regular expression finds (when topics is empty); empty: "
              "the node's namespace's topics, /diagnostics and /clock"),
    bag_param("diagnostics_scope", "unit", "unit: of /diagnostics only the statuses of nodes in the recorder's "
              "namespace; all: every status", choices=SCOPES),
    bag_param("exclude_regex", "", "do not record the topics this regular expression finds"),
    bag_param("chunk_size", 64 * 1024, "bytes of uncompressed records per zstd chunk", lo=1024, hi=1 << 30),
    bag_param("max_bag_size", 0, "split into a new file at this many bytes (0: never)", lo=0, hi=1 << 50),
    bag_param("max_bag_duration_s", 0.0, "split into a new file after this much recorded time [s] (0: never)", lo=0.0, hi=1e9),
    bag_param("flush_period_s", 1.0, "wall seconds between forced chunk flushes: the most a kill -9 can lose", 0.01,
              3600.0, writable=True),
    bag_param("discovery_period_s", 0.5, "wall seconds between looks for new topics", lo=0.01, hi=3600.0),
    bag_param("stop_drain_s", 4.0, "on SIGINT / SIGTERM: take what is still queued for at most this long before "
              "closing (stops earlier once nothing came for 0.2 s)", lo=0.0, hi=60.0),
    bag_param("queue_depth", 0, "reader queue per topic: 0 = KEEP_ALL (nothing overwritten in the recorder), "
              "n > 0 = keep the last n", lo=0, hi=10_000_000),
)


class RecorderNode(Node):
    """The recorder (see module docstring)."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__("recorder", namespace="/gt", **node_kwargs)
        declare_params(self, PARAMS)
        gp = lambda n: self.get_parameter(n).value  # noqa: E731
        self._diag_topic, clock_topic = self.resolve_topic_name("/diagnostics"), self.resolve_topic_name("/clock")
        self._filter = topic_filter(gp("topics"), str(gp("topic_regex")), str(gp("exclude_regex")),
                                    self.get_namespace(), self._diag_topic, clock_topic)
        ns = self.get_namespace()
        unit = gp("diagnostics_scope") == "unit"
        self._unit_diag = StatusFilter(lambda d: unit_diagnostics(d, ns)) if unit else None
        self._depth = int(gp("queue_depth"))
        out = bag_folder(str(gp("output")), datetime.now(timezone.utc))
        self._writer = BagWriter(out, chunk_size=int(gp("chunk_size")), max_bytes=int(gp("max_bag_size")),
                                 max_duration_s=float(gp("max_bag_duration_s")))
        self._writer.write_metadata()
        self._subs: dict[str, object] = {}
        self._losses = Losses()
        self._npub: dict[str, int] = {}        # publishers per topic at the last look
        self._retired: list = []               # subscriptions replaced by _adapt, destroyed at the next look
        self.last_take = time.monotonic()       # monotonic time of the last message taken (see _drain)
        self.stop_drain_s = float(gp("stop_drain_s"))
        self._clock = self.get_clock()
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        sim = bool(self.get_parameter("use_sim_time").value)
        self._stamps = Stamping(self._writer.write, sim)   # log times; held before /clock (`gt_ident.bag.tally`)
        if sim:
            self.create_subscription(ClockMsg, "/clock", self._on_clock,
                                     TAP_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_timer(float(gp("discovery_period_s")), self._discover, clock=self._wall)
        self._flush_timer = self.create_timer(float(gp("flush_period_s")), self._writer.flush, clock=self._wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._wall)
        on_set(self, PARAMS, lambda n, v: None, self._commit)
        self.get_logger().info(f"recording to {out} ({self._filter.describe()}) as {self.get_fully_qualified_name()}")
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
        return self._losses.per_topic

    @property
    def counts(self) -> dict[str, int]:
        return dict(self._writer.counts)

    def _discover(self) -> None:
        while self._retired:      # replaced at the last look; destroyed now, not inside the look that
            self.destroy_subscription(self._retired.pop())   # replaced it (an event of it may be queued)
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs:
                self._adapt(topic)
                continue
            if not self._filter.wants(topic):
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
        need = subscription_choice([offered_qos(i.qos_profile) for i in infos], self._depth)
        have = choice_of(sub.qos_profile)
        if not gives_up(have, need):
            return
        self.get_logger().warn(f"{topic}: a publisher offers {need.reliability}/{need.durability}; recording it "
                               f"as that from now on (was {have.reliability}/{have.durability})")
        self._subs[topic] = self._create(topic, sub.msg_type, qos_of(need))
        self._retired.append(sub)
        self._losses.restart(topic)

    def _subscribe(self, topic: str, typ: str, infos: list) -> None:
        try:
            cls = message_class(typ)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f"{topic}: type {typ} not importable ({exc}); not recorded")
            self._subs[topic] = None
            return
        offered = [i.qos_profile for i in infos]
        self._writer.add_topic(topic_spec(topic, typ, offered, getattr(infos[0], "topic_type_hash", None)))
        self._losses.start(topic)
        self._npub[topic] = len(infos)
        self._subs[topic] = self._create(topic, cls, subscription_qos(offered, self._depth))
        self.get_logger().info(f"recording {topic} [{typ}]")

    def _create(self, topic: str, cls, qos: QoSProfile):
        """A raw subscription of ``topic`` that writes every message it takes (and what else is queued)."""
        events = SubscriptionEventCallbacks(message_lost=lambda st, t=topic: self.on_message_lost(t, st),
                                            use_default_callbacks=False)
        holder: list = []
        unit_only = self._unit_diag is not None and topic == self._diag_topic

        def cb(data: bytes, topic: str = topic, holder: list = holder) -> None:
            t = self._stamps.log_time(self._clock.now().nanoseconds)
            write = self._writer.write if t is not None else self._hold
            if unit_only:
                write = self._unit_diag.writer(write)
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
            self.last_take = time.monotonic()

        try:
            sub = self.create_subscription(cls, topic, cb, qos, raw=True, event_callbacks=events)
        except Exception:  # noqa: BLE001 - message_lost is not supported by every rmw
            self.get_logger().warn(f"{topic}: the middleware reports no message-lost events; losses not counted")
            sub = self.create_subscription(cls, topic, cb, qos, raw=True)
        holder.append(sub)
        return sub

    def _on_clock(self, msg) -> None:
        self._stamps.on_clock(msg.clock.sec, msg.clock.nanosec)

    def _hold(self, topic: str, t: None, data: bytes) -> None:  # noqa: ARG002 - BagWriter.write's signature
        held = self._stamps.held
        if self._stamps.hold(topic, data):
            self.get_logger().warn(f"no /clock for {len(held)} messages ({held.nbytes} bytes) under "
                                   "use_sim_time: writing them with log time 0")
            self._stamps.release(0)

    def on_message_lost(self, topic: str, status) -> None:
        """The middleware's message-lost event of one topic (its total count goes to /diagnostics)."""
        self._losses.event(topic, int(getattr(status, "total_count", 1)))

    def _publish_diagnostics(self) -> None:
        rep = recorder_status(self._writer.counts, self._losses.per_topic,
                              self._unit_diag.left_out if self._unit_diag is not None else None)
        st = DiagnosticStatus(name=status_name(self.get_fully_qualified_name(), "recorder"),
                              hardware_id=str(self._writer.folder), message=rep.message,
                              level=DiagnosticStatus.WARN if rep.warn else DiagnosticStatus.OK,
                              values=[KeyValue(key=k, value=v) for k, v in rep.values])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self._clock.now().to_msg()
        self.pub_diag.publish(arr)

    def shutdown(self) -> None:
        """Close the bag (gt_ros.run.run_node calls this once the loop and the drain are over)."""
        self.close()

    def close(self) -> None:
        if len(self._stamps.held):
            self.get_logger().warn(f"{len(self._stamps.held)} messages taken before any /clock under use_sim_time: "
                                   "written with log time 0")
            self._stamps.release(0)
        self._writer.close()
        rep = closed_report(self._writer.folder, self._writer.counts, self._losses.per_topic)
        (self.get_logger().warn if rep.warn else self.get_logger().info)(rep.message)


def _drain(node: RecorderNode, executor, stop) -> None:  # noqa: ARG001 - gt_ros.run.run_node's after()
    """Take what is still queued (bounded), then the bag is closed by the node's shutdown()."""
    deadline = time.monotonic() + node.stop_drain_s
    node.last_take = time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - node.last_take < 0.2:
        executor.spin_once(timeout_sec=0.02)


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, "recorder", args, config_errors=(ValueError, OSError), after=_drain,
                    events=False)


if __name__ == "__main__":
    sys.exit(main())
