"""Player and recorder as ROS nodes: pause / resume services, dynamic rate / loop, refused parameter
changes with their reason, /clock from header stamps, the recorder in the graph's namespace recording
/clock, and a clean exit 0 (no traceback, no "context is invalid", no rosout failures) on SIGINT and
SIGTERM."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from gt_ident.bag.format import DEFAULT_QOS, BagWriter, TopicSpec
from gt_ident.bag.reader import index_bag, read_bag
from gt_interfaces.msg import TurbineSignals
from rosharness import call, parameter_msgs, spin_until, wait_until

ROOT = Path(__file__).resolve().parents[2]
EXE = ROOT / "ros2_ws" / "install" / "gt_ident" / "lib" / "gt_ident"
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
BAD_EXIT_TEXT = ("Traceback", "context is invalid", "Failed to publish log message")

pytestmark = pytest.mark.usefixtures("own_domain")


def _bag(folder: Path, n: int, stamp_offset_s: float = 0.0) -> Path:
    with BagWriter(folder) as w:
        w.add_topic(TopicSpec("/gt/signals", "gt_interfaces/msg/TurbineSignals", (DEFAULT_QOS,)))
        for k in range(n):
            m = TurbineSignals(sample_index=k, sample_period_s=0.1)
            sec, nsec = divmod(int((100 + k * 0.1 + stamp_offset_s) * 1e9), 1_000_000_000)
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            w.write("/gt/signals", int((100 + k * 0.1) * 1e9), serialize_message(m))
    return folder


class Proc:
    """One node executable in its own process group, stopped by its pid."""

    def __init__(self, exe: str, **params):
        args = [str(EXE / exe), "--ros-args"]
        for k, v in params.items():
            v = ("true" if v else "false") if isinstance(v, bool) else v
            args += ["-p", f"{k}:={v}"]
        self.p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> tuple[int, str]:
        if self.p.poll() is None:
            os.kill(self.p.pid, sig)
        try:
            out, _ = self.p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.p.pid, signal.SIGKILL)
            out, _ = self.p.communicate(timeout=5)
        return self.p.returncode, out

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.p.poll() is None:
            self.stop(signal.SIGKILL, 5.0)


def _set(node, ex, name: str, value, target: str = "/gt/player") -> tuple[bool, str]:
    res = call(node, ex, SetParameters, f"{target}/set_parameters", parameters=parameter_msgs(**{name: value}))
    return res.results[0].successful, res.results[0].reason


def test_player_pause_resume_rate_and_refused_changes(probe, tmp_path):
    node, ex = probe
    bag = _bag(tmp_path / "b", 300)
    got: list[tuple[float, int]] = []
    node.create_subscription(TurbineSignals, "/gt/signals", lambda m: got.append((time.monotonic(), m.sample_index)), RELIABLE)
    with Proc("player", bag=str(bag), rate=2.0, min_subscribers=1, start_delay_s=0.5, publish_clock=False) as pl:
        assert spin_until(ex, lambda: len(got) >= 10, 30.0)
        assert call(node, ex, Trigger, "/gt/player/pause").message == "paused"
        spin_until(ex, lambda: False, 0.5)
        n_paused = len(got)
        spin_until(ex, lambda: False, 1.5)
        assert len(got) == n_paused                                         # nothing while paused
        ok, why = _set(node, ex, "qos_mode", "reliable_ack")
        assert not ok and "read-only" in why                                # refused, with the reason
        ok, why = _set(node, ex, "rate", -1.0)
        assert not ok and why                                               # out of range, with a reason
        ok, _ = _set(node, ex, "rate", 0.0)
        assert ok                                                           # applied: as fast as possible
        assert call(node, ex, Trigger, "/gt/player/resume").message == "resumed"
        t_resume = time.monotonic()
        assert spin_until(ex, lambda: len(got) >= 300, 30.0), len(got)
        # at 2x the remaining ~28 s of recording would take ~14 s; at rate 0 they come at once
        assert got[-1][0] - t_resume < 5.0
        assert [k for _, k in got] == list(range(300))
        assert wait_until(lambda: pl.p.poll() is not None, 40.0)           # exits when played
        rc, out = pl.stop()
    assert rc == 0 and not any(t in out for t in BAD_EXIT_TEXT), out
    assert "parameter rate := 0.0 applied" in out


def test_player_clock_from_header_stamps_and_loop(probe, tmp_path):
    node, ex = probe
    bag = _bag(tmp_path / "h", 20, stamp_offset_s=5.0)
    clock: list[float] = []
    got: list[int] = []
    node.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec + m.clock.nanosec * 1e-9), RELIABLE)
    node.create_subscription(TurbineSignals, "/gt/signals", lambda m: got.append(m.sample_index), RELIABLE)
    with Proc("player", bag=str(bag), rate=0.0, min_subscribers=1, start_delay_s=1.0, clock_source="header_stamp",
              loop=True) as pl:
        assert spin_until(ex, lambda: len(got) >= 60, 30.0), len(got)           # looped at least 3 times
        rc, out = pl.stop(signal.SIGINT)
    assert rc == 0 and not any(t in out for t in BAD_EXIT_TEXT), out
    # two whole replays back to back somewhere (the very first messages may be published while the
    # reader's side of the match is still being discovered on a loaded machine)
    text = ",".join(map(str, got))
    assert ",".join(map(str, list(range(20)) * 2)) in text, got
    first = sorted(set(round(c, 6) for c in clock))[:20]
    assert first == [round(105 + k * 0.1, 6) for k in range(20)]                # stamps, not log times (100 + k/10)
    with Proc("player", bag=str(bag), clock_source="wall") as bad:
        assert wait_until(lambda: bad.p.poll() is not None, 20.0)
        rc, out = bad.stop()
    assert rc == 2 and "clock_source must be one of" in out and "Traceback" not in out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_player_and_recorder_exit_0_on_signals(probe, tmp_path, sig):
    node, ex = probe
    bag = _bag(tmp_path / "p", 2000)
    played: list[TurbineSignals] = []
    sub = node.create_subscription(TurbineSignals, "/gt/signals", played.append, RELIABLE)
    with Proc("player", bag=str(bag), rate=1.0, publish_clock=True, start_delay_s=0.0) as pl:
        # well inside the replay (200 s of it): a second of it has arrived here
        assert spin_until(ex, lambda: len(played) >= 10, 30.0), len(played)
        rc, out = pl.stop(sig)
    node.destroy_subscription(sub)
    assert rc == 0 and not any(t in out for t in BAD_EXIT_TEXT), out
    out_bag = tmp_path / "rec"
    pub = node.create_publisher(TurbineSignals, "/gt/signals", RELIABLE)
    pclk = node.create_publisher(Clock, "/clock", 10)
    with Proc("recorder", output=str(out_bag), discovery_period_s=0.2) as rec:
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1 and pclk.get_subscription_count() >= 1, 30.0)
        names = node.get_node_names_and_namespaces()
        assert ("recorder", "/gt") in names, names                          # in the graph's namespace
        for k in range(100):
            pub.publish(TurbineSignals(sample_index=k))
            c = Clock()
            c.clock.sec = k
            pclk.publish(c)
            spin_until(ex, lambda: False, 0.005)
        spin_until(ex, lambda: False, 1.0)
        rc, out = rec.stop(sig)
    assert rc == 0 and not any(t in out for t in BAD_EXIT_TEXT), out
    ix = index_bag(out_bag)
    assert all(f.complete for f in ix.files) and not ix.losses                  # footer, summary, metadata
    assert ix.topics["/gt/signals"].message_count == 100 and ix.topics["/clock"].message_count == 100
    assert read_bag(out_bag, topics=["/gt/signals"]).stream("/gt/signals").index.tolist() == list(range(100))
    assert "none lost" in out


def test_recorder_counts_losses_on_diagnostics(probe, tmp_path):
    from types import SimpleNamespace

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.parameter import Parameter as P

    from gt_ident.bag.recorder import RecorderNode

    node, ex = probe
    pub = node.create_publisher(TurbineSignals, "/gt/signals", RELIABLE)
    rec = RecorderNode(context=node.context, parameter_overrides=[P("output", value=str(tmp_path / "r"))])
    ex.add_node(rec)
    seen: list[DiagnosticStatus] = []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda a: seen.extend(s for s in a.status if s.name.endswith("recorder")), 10)
    try:
        assert spin_until(ex, lambda: "/gt/signals" in rec.lost and pub.get_subscription_count() >= 1, 20.0)
        for k in range(5):
            pub.publish(TurbineSignals(sample_index=k))
        # the middleware's message-lost event (what a publisher overwriting unsent samples raises)
        rec.on_message_lost("/gt/signals", SimpleNamespace(total_count=7, total_count_change=7))
        assert spin_until(ex, lambda: any(s.level == DiagnosticStatus.WARN for s in seen), 10.0)
        st = next(s for s in seen if s.level == DiagnosticStatus.WARN)
        vals = {kv.key: kv.value for kv in st.values}
        assert vals["lost /gt/signals"] == "7" and "7 messages lost" in st.message
        assert spin_until(ex, lambda: rec.counts.get("/gt/signals") == 5, 10.0)
    finally:
        ex.remove_node(rec)
        rec.close()
        rec.destroy_node()
    assert index_bag(tmp_path / "r").topics["/gt/signals"].message_count == 5


def test_reliable_ack_mode_delivers_everything_to_a_slow_reader(probe, tmp_path):
    node, ex = probe
    bag = _bag(tmp_path / "a", 600)
    got: list[int] = []

    def slow(m: TurbineSignals) -> None:
        got.append(m.sample_index)
        time.sleep(0.003)                                                    # ~330 messages/s at most

    node.create_subscription(TurbineSignals, "/gt/signals", slow, RELIABLE)
    with Proc("player", bag=str(bag), rate=0.0, qos_mode="reliable_ack", ack_window=200, min_subscribers=1,
              start_delay_s=1.0, publish_clock=False) as pl:
        assert spin_until(ex, lambda: len(got) >= 600, 60.0), len(got)
        assert spin_until(ex, lambda: pl.p.poll() is not None, 30.0)
        rc, out = pl.stop()
    assert rc == 0 and "acknowledgement timeouts" not in out, out
    assert got == list(range(600))


def test_recorder_takes_transient_local_history_and_adapts_to_a_volatile_publisher(probe, tmp_path):
    """A restarted node's first messages, published before the recorder matched it, are recorded (its
    writers are transient-local, gt_ros.qos); a volatile publisher that joins the topic later is
    recorded too (subscribed again, with a WARN), and nothing is in the bag twice."""
    from rclpy.parameter import Parameter as P

    from gt_ident.bag.recorder import RecorderNode
    from gt_ros.qos import STATUS_QOS
    from gt_interfaces.msg import ControllerStatus

    node, ex = probe
    tl = node.create_publisher(ControllerStatus, "/gt/control/status", STATUS_QOS)
    sent: list[int] = []

    def pub(p, k: int) -> None:
        m = ControllerStatus()
        m.header.stamp.sec = k
        p.publish(m)
        sent.append(k)

    for k in range(40):                  # before any recorder exists
        pub(tl, k)
    rec = RecorderNode(context=node.context, parameter_overrides=[
        P("output", value=str(tmp_path / "r")), P("topics", value=["/gt/control/status"]),
        P("discovery_period_s", value=0.1)])
    ex.add_node(rec)
    try:
        assert spin_until(ex, lambda: tl.get_subscription_count() >= 1, 20.0)
        for k in range(40, 60):
            pub(tl, k)
        vol = node.create_publisher(ControllerStatus, "/gt/control/status", 10)   # volatile: not matched ...
        assert spin_until(ex, lambda: vol.get_subscription_count() >= 1, 20.0)    # ... until it subscribes again
        for k in range(60, 80):
            pub(vol if k % 2 else tl, k)
        assert spin_until(ex, lambda: rec.counts.get("/gt/control/status", 0) >= 80, 10.0), rec.counts
        spin_until(ex, lambda: False, 0.5)
    finally:
        ex.remove_node(rec)
        rec.close()
        rec.destroy_node()
    got = read_bag(tmp_path / "r").stream("/gt/control/status")
    stamps = sorted(int(round(x)) for x in got.t)
    assert stamps == sorted(sent) == list(range(80)), stamps     # all of them, each once


def test_recorder_parameters_applied_or_refused_over_dds(probe, tmp_path):
    """The recorder process: a writable parameter is applied (and reads back), a read-only or out-of-range
    one is refused with successful=False and the reason, and the node goes on recording."""
    from rcl_interfaces.srv import GetParameters

    node, ex = probe
    pub = node.create_publisher(TurbineSignals, "/gt/signals", RELIABLE)
    with Proc("recorder", output=str(tmp_path / "rec"), discovery_period_s=0.2) as rec:
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1, 30.0)
        ok, why = _set(node, ex, "flush_period_s", 0.25, "/gt/recorder")
        assert ok and not why
        got = call(node, ex, GetParameters, "/gt/recorder/get_parameters", names=["flush_period_s"])
        assert got.values[0].double_value == 0.25
        ok, why = _set(node, ex, "flush_period_s", 0.0, "/gt/recorder")       # range 0.01 .. 3600 s
        assert not ok and why
        ok, why = _set(node, ex, "output", str(tmp_path / "elsewhere"), "/gt/recorder")
        assert not ok and "read-only" in why
        ok, why = _set(node, ex, "queue_depth", 5, "/gt/recorder")
        assert not ok and "read-only" in why
        for k in range(20):
            pub.publish(TurbineSignals(sample_index=k))
        spin_until(ex, lambda: False, 1.0)
        rc, out = rec.stop(signal.SIGINT)
    assert rc == 0 and not any(t in out for t in BAD_EXIT_TEXT), out
    assert "parameter flush_period_s := 0.25 applied" in out
    assert read_bag(tmp_path / "rec", topics=["/gt/signals"]).stream("/gt/signals").index.tolist() == list(range(20))
    assert not (tmp_path / "elsewhere").exists()


def _sim_time_recorder(node, tmp_path):
    """A recorder of /gt/control/status under use_sim_time, in the probe's context."""
    from rclpy.parameter import Parameter as P

    from gt_ident.bag.recorder import RecorderNode

    return RecorderNode(context=node.context, parameter_overrides=[
        P("output", value=str(tmp_path / "r")), P("topics", value=["/gt/control/status"]),
        P("discovery_period_s", value=0.1), P("use_sim_time", value=True)])


def test_recorder_under_sim_time_holds_history_until_the_first_clock(probe, tmp_path):
    """A recorder restarted under use_sim_time takes the transient-local history before its clock has any
    /clock: those messages are written with the first simulated time, not log time 0 in the middle of the run
    (a soak once saw a restarted recorder's bag start at log time 0 and its downtime computed from that)."""
    from gt_ros.qos import STATUS_QOS
    from gt_interfaces.msg import ControllerStatus

    node, ex = probe
    tl = node.create_publisher(ControllerStatus, "/gt/control/status", STATUS_QOS)
    clock = node.create_publisher(Clock, "/clock", 10)
    for k in range(30):
        m = ControllerStatus()
        m.header.stamp.sec = k
        tl.publish(m)
    rec = _sim_time_recorder(node, tmp_path)
    ex.add_node(rec)
    try:
        assert spin_until(ex, lambda: tl.get_subscription_count() >= 1, 20.0)
        spin_until(ex, lambda: False, 1.0)            # the history arrives; no /clock exists yet
        assert rec.counts.get("/gt/control/status", 0) == 0, rec.counts
        assert spin_until(ex, lambda: clock.get_subscription_count() >= 1, 20.0)
        c = Clock()
        c.clock.sec, c.clock.nanosec = 1234, 500_000_000
        clock.publish(c)
        spin_until(ex, lambda: False, 0.5)
        m = ControllerStatus()
        m.header.stamp.sec = 30
        tl.publish(m)
        assert spin_until(ex, lambda: rec.counts.get("/gt/control/status", 0) >= 31, 10.0), rec.counts
    finally:
        ex.remove_node(rec)
        rec.close()
        rec.destroy_node()
    got = read_bag(tmp_path / "r").stream("/gt/control/status")
    assert sorted(int(round(x)) for x in got.t) == list(range(31))
    log_s = got.log_time_ns * 1e-9
    assert log_s.min() >= 1234.5 - 1e-9 and log_s.max() < 1240.0, log_s[:5]


def test_recorder_without_any_clock_writes_held_messages_at_close(probe, tmp_path):
    """use_sim_time and no /clock at all: nothing is lost, the held messages go to the bag (log time 0) at the
    close, with a WARN."""
    from gt_ros.qos import STATUS_QOS
    from gt_interfaces.msg import ControllerStatus

    node, ex = probe
    tl = node.create_publisher(ControllerStatus, "/gt/control/status", STATUS_QOS)
    rec = _sim_time_recorder(node, tmp_path)
    ex.add_node(rec)
    try:
        assert spin_until(ex, lambda: tl.get_subscription_count() >= 1, 20.0)
        for k in range(12):
            m = ControllerStatus()
            m.header.stamp.sec = k       # distinct (the reader drops byte-identical duplicates)
            tl.publish(m)
        spin_until(ex, lambda: False, 1.0)
        assert rec.counts.get("/gt/control/status", 0) == 0, rec.counts
    finally:
        ex.remove_node(rec)
        rec.close()
        rec.destroy_node()
    got = read_bag(tmp_path / "r").stream("/gt/control/status")
    assert len(got) == 12 and float(got.log_time_ns.max()) == 0.0
