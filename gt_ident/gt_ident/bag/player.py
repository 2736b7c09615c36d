"""gt_ident player node: replays a bag onto its topics, streaming.

Thin shell over `gt_ident.bag.reader`: the bag is indexed once (one pass, no data kept), then streamed
chunk by chunk in log-time order across its split files (`stream_messages`), so memory does not grow
with the bag's length.  Every message is published as its serialized CDR bytes (never deserialized).
What is replayed, with which QoS and when are decided by `gt_ident.bag.scope`, `gt_ident.bag.qos_choice`
and `gt_ident.bag.pacing`.

QoS (``qos_mode``):

* ``recorded`` (default): each topic is offered with the recorded publishers' QoS (the strongest when
  they differed: reliable if any was, transient-local if any was, the largest depth; volatile streams
  at least 1000 deep), so latched topics stay latched.  Like ``ros2 bag play``, a reader slower than
  the player loses what overflows its queue.
* ``reliable_ack``: every topic reliable, KEEP_ALL; after every ``ack_window`` messages the player waits
  (at most ``ack_timeout_s``) until every reader acknowledged them, so a slow reliable reader with a
  KEEP_ALL (or deep enough) queue gets everything: the replay goes at the slowest reader's pace.

``/clock`` (rosgraph_msgs/Clock, when ``publish_clock``): from the recorded log time
(``clock_source: log_time``) or from the messages' ``header.stamp`` (``header_stamp``: the largest stamp
so far, from topics whose type starts with a ``std_msgs/Header header``), published before the messages
of that time.  A recorded ``/clock`` topic (or the node's remapped clock topic, e.g. a unit clock
``<ns>/clock``) is not replayed while ``publish_clock`` is on.

Parameters (read-only unless marked): ``bag``, ``topics`` / ``exclude_topics``, ``start_s`` / ``end_s``
(offsets from the bag's first log time; end < 0 = to the end), ``rate`` (dynamic; x recorded speed,
0 = as fast as possible), ``loop`` (dynamic), ``paused`` (dynamic), ``qos_mode``, ``ack_window``,
``ack_timeout_s``, ``publish_clock``, ``clock_source``, ``clock_period_s`` (minimum recorded-time spacing
of /clock messages, 0 = at every new time), ``min_subscribers`` / ``wait_timeout_s`` (wait until each
replayed topic has that many readers), ``start_delay_s``.  Services: ``~/pause``, ``~/resume``,
``~/toggle_paused`` (std_srvs/Trigger).  The node exits when the bag is played (not with ``loop``);
SIGINT / SIGTERM stop it cleanly (exit 0).
"""
from __future__ import annotations

import sys
import threading
import time

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from gt_ros.qos import qos_of
from gt_ros.run import init, stop_on_signals
from gt_ident.bag.errors import BagError
from gt_ident.bag.format import QosProfile
from gt_ident.bag.msgtypes import message_class
from gt_ident.bag.node_params import bag_param, declare_params, on_set
from gt_ident.bag.pacing import AckWindow, ReplayClock, ReplayPacer, has_header
from gt_ident.bag.qos_choice import ack_choice, clock_choice, publisher_choice
from gt_ident.bag.reader import BagIndex, index_bag, stream_messages
from gt_ident.bag.scope import replay_scope
from gt_ident.bag.summary import played_line, playing_line

__all__ = ["PlayerNode", "main", "publisher_qos"]

PARAMS = (
    bag_param("bag", "", "bag folder or .mcap file to play (required)"),
    bag_param("topics", [""], "only these topics (empty: all)"),
    bag_param("exclude_topics", [""], "topics not to replay"),
    bag_param("start_s", 0.0, "start at this offset from the first recorded log time [s]", lo=0.0, hi=1e12),
    bag_param("end_s", -1.0, "stop at this offset from the first recorded log time [s]; < 0: to the end", lo=-1.0, hi=1e12),
    bag_param("rate", 1.0, "x recorded speed; 0 = as fast as possible (or as the readers acknowledge)", 0.0, 1e6,
              writable=True),
    bag_param("loop", False, "start again at the end", writable=True),
    bag_param("paused", False, "hold the replay (also ~/pause, ~/resume, ~/toggle_paused)", writable=True),
    bag_param("qos_mode", "recorded", "recorded: the publishers' QoS; reliable_ack: reliable KEEP_ALL, wait for "
              "acknowledgements every ack_window messages", choices=("recorded", "reliable_ack")),
    bag_param("ack_window", 1000, "reliable_ack: messages between waits for acknowledgements (a wait lasts until the "
              "readers answer the next heartbeat: small windows are slow)", lo=1, hi=1_000_000),
    bag_param("ack_timeout_s", 30.0, "longest wait for acknowledgements (per window, and at the end) [s]", lo=0.0, hi=3600.0),
    bag_param("publish_clock", True, "publish /clock from the recorded time"),
    bag_param("clock_source", "log_time", "log_time: the recorded log time; header_stamp: the largest header.stamp so far",
          choices=("log_time", "header_stamp")),
    bag_param("clock_period_s", 0.0, "minimum recorded-time spacing of /clock messages; 0: at every new time", lo=0.0, hi=3600.0),
    bag_param("min_subscribers", 0, "wait until each replayed topic has this many readers", lo=0, hi=1000),
    bag_param("wait_timeout_s", 10.0, "longest wait for the readers [s]", lo=0.0, hi=3600.0),
    bag_param("start_delay_s", 0.5, "wall seconds between the readers being there and the first message", lo=0.0, hi=3600.0),
)


def publisher_qos(offered: tuple[QosProfile, ...]) -> QoSProfile:
    """The publisher of a topic recorded with ``offered`` (`gt_ident.bag.qos_choice.publisher_choice`)."""
    return qos_of(publisher_choice(offered))


class PlayerNode(Node):
    """The player (see module docstring)."""

    def __init__(self, stop: threading.Event) -> None:
        super().__init__("player", namespace="/gt")
        declare_params(self, PARAMS)
        gp = lambda n: self.get_parameter(n).value  # noqa: E731
        bag = str(gp("bag"))
        if not bag:
            raise ValueError("parameter 'bag' is required")
        self.stop = stop
        self.rate, self.loop = float(gp("rate")), bool(gp("loop"))
        self.resumed = threading.Event()
        self.resumed.set()
        self._pacer = ReplayPacer()
        if bool(gp("paused")):
            self.resumed.clear()
        self.index: BagIndex = index_bag(bag)
        topics = self.index.topics
        self.clock_on = bool(gp("publish_clock"))
        excl = list(gp("exclude_topics"))
        if self.clock_on:
            excl += ["/clock", self.resolve_topic_name("/clock")]   # (a unit clock: <ns>/clock, remapped)
        scope = replay_scope(topics, self.index.start_ns, gp("topics"), excl, float(gp("start_s")),
                             float(gp("end_s")), bag)
        self.names, self.lo, self.hi = scope.names, scope.lo, scope.hi
        for loss in self.index.losses:
            self.get_logger().warn(f"bag damage: {loss.describe()}")
        self.ack = str(gp("qos_mode")) == "reliable_ack"
        self.ack_window = int(gp("ack_window"))
        self.ack_timeout = float(gp("ack_timeout_s"))
        self.header_clock = str(gp("clock_source")) == "header_stamp"
        self.pubs = {}
        stamped: set[str] = set()
        for t in self.names:
            info = topics[t]
            try:
                cls = message_class(info.type)
            except (ImportError, AttributeError, ValueError) as exc:
                raise ValueError(f"{t}: type {info.type} not importable here ({exc})") from exc
            choice = ack_choice(info.offered_qos) if self.ack else publisher_choice(info.offered_qos)
            qos = qos_of(choice)
            self.pubs[t] = (self.create_publisher(cls, t, qos), choice.reliable)
            if self.header_clock and has_header(info):
                stamped.add(t)
        self.stamped = frozenset(stamped)
        clock_qos = qos_of(clock_choice(self.ack))
        self.pub_clock = self.create_publisher(Clock, "/clock", clock_qos) if self.clock_on else None
        self.clock_period_ns = int(float(gp("clock_period_s")) * 1e9)
        self.min_subs = int(gp("min_subscribers"))
        self.wait_timeout = float(gp("wait_timeout_s"))
        self.start_delay = float(gp("start_delay_s"))
        self.published = 0
        self.ack_timeouts = 0
        for name, fn in (("~/pause", self._pause), ("~/resume", self._resume), ("~/toggle_paused", self._toggle)):
            self.create_service(Trigger, name, fn)
        on_set(self, PARAMS, self._check, self._commit)
        n = sum(topics[t].message_count for t in self.names)
        self.get_logger().info(playing_line(bag, n, self.pubs, self.rate, self.ack))

    # parameters and services
    def _check(self, name: str, value: object) -> str | None:
        return None  # rate / loop / paused: any value in range (descriptor) is applied; the rest are read-only

    def _commit(self, name: str, value: object) -> None:
        if name == "rate":
            self.rate = float(value)
            self._pacer.retime()
        elif name == "loop":
            self.loop = bool(value)
        elif name == "paused":
            self._set_paused(bool(value))

    def _set_paused(self, paused: bool) -> None:
        if paused:
            self.resumed.clear()
        else:
            self._pacer.retime()
            self.resumed.set()

    def _pause(self, _req, resp):
        was = not self.resumed.is_set()
        self._set_paused(True)
        resp.success, resp.message = True, "already paused" if was else "paused"
        return resp

    def _resume(self, _req, resp):
        was = self.resumed.is_set()
        self._set_paused(False)
        resp.success, resp.message = True, "already playing" if was else "resumed"
        return resp

    def _toggle(self, _req, resp):
        self._set_paused(self.resumed.is_set())
        resp.success, resp.message = True, "playing" if self.resumed.is_set() else "paused"
        return resp

    # playing
    def _wait_readers(self) -> None:
        deadline = time.monotonic() + self.wait_timeout
        while self.min_subs > 0 and time.monotonic() < deadline and not self.stop.is_set():
            if all(p.get_subscription_count() >= self.min_subs for p, _ in self.pubs.values()):
                return
            time.sleep(0.02)
        if self.min_subs > 0 and not self.stop.is_set():
            self.get_logger().warn("not every topic has its readers; playing anyway")

    def _wait_acked(self, pubs) -> None:
        for p in pubs:
            if not p.wait_for_all_acked(Duration(seconds=self.ack_timeout)):
                self.ack_timeouts += 1
                self.get_logger().warn(f"readers of {p.topic_name} did not acknowledge in {self.ack_timeout:g} s",
                                       throttle_duration_sec=5.0)

    def play(self) -> int:
        """Publish the bag (again while ``loop``); returns the number of messages published."""
        self._wait_readers()
        if self.stop.wait(self.start_delay):
            return 0
        while not self.stop.is_set():
            self._play_once()
            if not self.loop:
                break
        reliable = [p for p, rel in self.pubs.values() if rel] + ([self.pub_clock] if self.pub_clock else [])
        if not self.stop.is_set():
            # do not leave before reliable readers have every sample (a dropped burst is repaired only
            # after the writer's next heartbeat)
            self._wait_acked(reliable)
        self.get_logger().info(played_line(self.published, self.ack_timeouts))
        return self.published

    def _held_back(self) -> bool:
        """Wait while paused; whether the replay is to stop."""
        if not self.resumed.is_set():
            while not self.resumed.wait(0.1):
                if self.stop.is_set():
                    return True
        return self.stop.is_set()

    def _play_once(self) -> None:
        clock = ReplayClock(self.clock_period_ns, self.header_clock, self.stamped)
        clk = Clock()
        acks = AckWindow(self.ack_window)
        self._pacer.retime()
        for m in stream_messages(self.index, self.names, self.lo, self.hi):
            if self._held_back():
                return
            delay = self._pacer.delay(m.log_time_ns, self.rate, time.monotonic())
            if delay > 0 and self.stop.wait(delay):
                return
            now_ns = clock.tick(m.topic, m.log_time_ns, m.data) if self.pub_clock is not None else None
            if now_ns is not None:
                clk.clock.sec, clk.clock.nanosec = divmod(now_ns, 1_000_000_000)
                self.pub_clock.publish(clk)
                acks.clock_sent(self.pub_clock)
            pub = self.pubs[m.topic][0]
            pub.publish(m.data)
            self.published += 1
            if self.ack and acks.sent(pub):
                self._wait_acked(acks.take())


def _spin(executor: SingleThreadedExecutor, stop: threading.Event) -> None:
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)


def main(args: list[str] | None = None) -> int:
    if not init(args, "player"):           # the shared shell (gt_ros.run): own SIGINT/SIGTERM handlers
        return 2
    stop = stop_on_signals()
    try:
        node = PlayerNode(stop)
    except (ValueError, ParameterException, BagError, OSError) as exc:
        print(f"player: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=_spin, args=(executor, stop), daemon=True)
    spinner.start()
    try:
        node.play()
        if not stop.is_set():
            stop.wait(0.3)  # let transient-local / reliable readers take the last messages
    except BagError as exc:
        node.get_logger().error(f"bag unreadable while playing: {exc}")
    finally:
        stop.set()
        spinner.join(timeout=2.0)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
