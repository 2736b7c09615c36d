"""gt_ident player node: replays a bag (`gt_ident.bag.reader`) onto its topics.

Thin shell: every recorded message is published as its serialized CDR bytes (never deserialized) on
its topic, with a publisher offering the recorded QoS (the offered profiles of the bag; when several
publishers offered different ones, the strongest: reliable if any was, transient-local if any was, the
largest depth), so latched topics stay latched.  ``/clock`` (rosgraph_msgs/Clock) is driven from the
recorded log time, before the messages of that time, so nodes under ``use_sim_time`` see the recorded
time.  A recorded ``/clock`` topic is not replayed while ``publish_clock`` is on.

Parameters: ``bag`` (folder or .mcap), ``rate`` (x recorded speed; 0 = as fast as possible: like ``ros2 bag play``, a
reader whose callbacks are slower than the player loses what overflows its keep-last queue; choose a
rate the readers keep up with when every message matters),
``start_s`` / ``end_s`` (offsets from the bag's first log time; end < 0 = to the end), ``topics``
(only these; empty = all), ``exclude_topics``, ``publish_clock``, ``clock_period_s`` (minimum
recorded-time spacing of /clock messages, 0 = at every new message time), ``min_subscribers`` /
``wait_timeout_s`` (wait until each replayed topic has that many readers before starting),
``start_delay_s``, ``ack_timeout_s`` (at the end, wait at most this long until every reliable reader
acknowledged every message).  The node exits when the bag is played.
"""
from __future__ import annotations

import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from gt_ident.bag.reader import BagError, iter_messages, scan_bag
from gt_ident.bag.format import QosProfile
from gt_ident.bag.recorder import message_class


def publisher_qos(offered: tuple[QosProfile, ...]) -> QoSProfile:
    """The strongest of the recorded offered profiles (matches every reader any of them matched)."""
    if not offered:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    rel = any(q.reliability == "reliable" for q in offered)
    tl = any(q.durability == "transient_local" for q in offered)
    keep_all = any(q.history == "keep_all" for q in offered)
    depth = max(int(q.depth) for q in offered)
    if depth <= 0 or any(q.history not in ("keep_last", "keep_all") for q in offered):
        # DDS discovery does not carry history / depth (rosbag2 records "unknown", 0): latched topics keep
        # their last message
        depth = 1 if tl else 1000
    if not tl:
        # a volatile stream's depth is only the writer's resend queue: deep, so a fast replay does not
        # overwrite samples before reliable readers acknowledged them
        depth = max(depth, 1000)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if rel else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if tl else DurabilityPolicy.VOLATILE)


class PlayerNode(Node):
    """The player (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("player")
        self.declare_parameter("bag", "")
        self.declare_parameter("rate", 1.0)
        self.declare_parameter("start_s", 0.0)
        self.declare_parameter("end_s", -1.0)
        self.declare_parameter("topics", [""])
        self.declare_parameter("exclude_topics", [""])
        self.declare_parameter("publish_clock", True)
        self.declare_parameter("clock_period_s", 0.0)
        self.declare_parameter("min_subscribers", 0)
        self.declare_parameter("wait_timeout_s", 10.0)
        self.declare_parameter("start_delay_s", 0.5)
        self.declare_parameter("ack_timeout_s", 30.0)
        gp = self.get_parameter
        bag = str(gp("bag").value)
        if not bag:
            raise ValueError("parameter 'bag' is required")
        self.rate = float(gp("rate").value)
        if not (self.rate >= 0.0):
            raise ValueError(f"rate must be >= 0, got {self.rate}")
        topics, losses, _ = scan_bag(bag)
        only = [t for t in gp("topics").value if t]
        excl = {t for t in gp("exclude_topics").value if t}
        self.clock_on = bool(gp("publish_clock").value)
        if self.clock_on:
            excl.add("/clock")
        unknown = [t for t in only if t not in topics]
        if unknown:
            raise ValueError(f"topics {unknown} not in the bag {bag} (it has {sorted(topics)})")
        names = [t for t in (only or topics) if t not in excl and topics[t].message_count > 0]
        first = None
        _, msgs0, _ = iter_messages(bag, names)
        if msgs0:
            first = msgs0[0].log_time_ns
        start = float(gp("start_s").value)
        end = float(gp("end_s").value)
        self.messages = msgs0
        if first is not None and (start > 0 or end >= 0):
            lo = first + int(start * 1e9)
            hi = first + int(end * 1e9) if end >= 0 else None
            self.messages = [m for m in msgs0 if m.log_time_ns >= lo and (hi is None or m.log_time_ns <= hi)]
        for loss in losses:
            self.get_logger().warn(f"bag damage: {loss.describe()}")
        self.pubs = {}
        for t in names:
            info = topics[t]
            try:
                cls = message_class(info.type)
            except (ImportError, AttributeError, ValueError) as exc:
                raise ValueError(f"{t}: type {info.type} not importable here ({exc})") from exc
            self.pubs[t] = (self.create_publisher(cls, t, publisher_qos(info.offered_qos)),
                            publisher_qos(info.offered_qos).reliability == ReliabilityPolicy.RELIABLE)
        self.pub_clock = self.create_publisher(Clock, "/clock", 1000) if self.clock_on else None
        self.clock_period_ns = int(float(gp("clock_period_s").value) * 1e9)
        self.min_subs = int(gp("min_subscribers").value)
        self.wait_timeout = float(gp("wait_timeout_s").value)
        self.start_delay = float(gp("start_delay_s").value)
        self.ack_timeout = float(gp("ack_timeout_s").value)
        self.get_logger().info(f"playing {bag}: {len(self.messages)} messages on {sorted(self.pubs)}, rate "
                               f"{'max' if self.rate == 0 else self.rate}")

    def _wait_readers(self) -> None:
        deadline = time.monotonic() + self.wait_timeout
        while self.min_subs > 0 and time.monotonic() < deadline:
            if all(p.get_subscription_count() >= self.min_subs for p, _ in self.pubs.values()):
                return
            time.sleep(0.02)
        if self.min_subs > 0:
            self.get_logger().warn("not every topic has its readers; playing anyway")

    def play(self) -> int:
        """Publish everything; returns the number of messages published."""
        self._wait_readers()
        time.sleep(self.start_delay)
        if not self.messages:
            return 0
        t0 = self.messages[0].log_time_ns
        wall0 = time.monotonic()
        last_clock = None
        n = 0
        clk = Clock()
        for m in self.messages:
            if not rclpy.ok():
                break
            if self.rate > 0:
                delay = wall0 + (m.log_time_ns - t0) * 1e-9 / self.rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if self.pub_clock is not None and (last_clock is None or m.log_time_ns - last_clock > self.clock_period_ns
                                               or (self.clock_period_ns == 0 and m.log_time_ns != last_clock)):
                clk.clock.sec, clk.clock.nanosec = divmod(m.log_time_ns, 1_000_000_000)
                self.pub_clock.publish(clk)
                last_clock = m.log_time_ns
            self.pubs[m.topic][0].publish(m.data)
            n += 1
        played = time.monotonic() - wall0
        # do not leave before reliable readers have every sample: a burst a reader dropped is only
        # repaired after the writer's next heartbeat (seconds)
        pending = [t for t, (p, rel) in self.pubs.items() if rel and not p.wait_for_all_acked(Duration(seconds=self.ack_timeout))]
        if self.pub_clock is not None:
            self.pub_clock.wait_for_all_acked(Duration(seconds=self.ack_timeout))
        if pending:
            self.get_logger().warn(f"readers of {pending} did not acknowledge every message in {self.ack_timeout:g} s")
        self.get_logger().info(f"played {n} messages in {played:.2f} s")
        return n


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    try:
        node = PlayerNode()
    except (ValueError, BagError, OSError) as exc:
        print(f"player: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        node.play()
        time.sleep(0.3)  # let transient-local / reliable readers take the last messages
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
