"""Recorder / player over real DDS: a live Hammerstein run and the replay of its bag give the same verdicts
and models; kill -9 of the recorder loses at most the open chunk and the bag still reads."""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gt_ident.bag.reader import read_bag
from gt_interfaces.msg import HammersteinModel, TurbineSignals, ValveHealth
from launcher import Graph, NodeSpec
from rosharness import launch_graph, spin_until, wait_until

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
WINDOW = 2048
SIM = {"real_time_factor": 50.0, "excitation_r_e_amp_pct": 4.0, "rate_hz": 10.0,
       "duration_s": 2 * WINDOW / 10.0 + 1.0, "min_subscribers": 2, "min_excitation_subscribers": 2}
IDENT = {"window_length": WINDOW, "window_hop": WINDOW, "auto_baseline": True}


pytestmark = pytest.mark.usefixtures("own_domain")


def _graph(*nodes: NodeSpec) -> Graph:
    return Graph(namespace="/gt", use_sim_time=True, nodes=tuple(nodes))


def _node(name, pkg, exe, params, **parameters) -> NodeSpec:
    return NodeSpec(name=name, package=pkg, executable=exe, params=tuple(params),
                    parameters=tuple(parameters.items()), exit_ok=True)


def _collect_ident(node):
    health: dict[int, ValveHealth] = {}
    models: dict[int, HammersteinModel] = {}
    node.create_subscription(ValveHealth, "/gt/ident/valve_health", lambda m: health.setdefault(m.window_end, m), LATCHED)
    node.create_subscription(HammersteinModel, "/gt/ident/hammerstein", lambda m: models.setdefault(m.window_end, m), LATCHED)
    return health, models


def test_live_and_replay_give_the_same_hammerstein_verdicts(probe, tmp_path):
    node, ex = probe
    bag = tmp_path / "live"
    health, models = _collect_ident(node)
    live = _graph(_node("sim", "gt_sim", "sim_node", ["sim.yaml"], **SIM),
                  _node("ident", "gt_ident", "ident_node", ["ident.yaml"], **IDENT),
                  _node("recorder", "gt_ident", "recorder", ["recorder.yaml"], output=str(bag), flush_period_s=0.2))
    with launch_graph(live) as run:
        ok = spin_until(ex, lambda: len(health) >= 2 and len(models) >= 2, timeout=120.0)
        assert ok, f"live: {len(health)} verdicts\n{run.log[-3000:]}"
    live_h, live_m = dict(health), dict(models)
    contents = read_bag(bag)
    sig = contents.stream("/gt/signals", "unit1")
    assert not contents.losses, contents.report()
    assert len(sig.segments()) == 1 and sig.index[0] == 0 and len(sig) >= 2 * WINDOW       # nothing lost live
    assert {"/gt/ident/valve_health", "/gt/ident/hammerstein", "/diagnostics"} <= set(contents.topics)
    qos = contents.topics["/gt/ident/valve_health"].offered_qos
    assert qos and qos[0].durability == "transient_local"                                    # latched kept

    # replay the measured streams into a fresh ident node (same parameters)
    health.clear()
    models.clear()
    replay = _graph(_node("ident", "gt_ident", "ident_node", ["ident.yaml"], **IDENT),
                    _node("player", "gt_ident", "player", ["player.yaml"], bag=str(bag), rate=30.0,
                          topics=["/gt/signals", "/gt/excitation"], min_subscribers=1, wait_timeout_s=90.0))
    with launch_graph(replay) as run:
        ok = spin_until(ex, lambda: len(health) >= 2 and len(models) >= 2, timeout=120.0)
        assert ok, f"replay: {len(health)} verdicts\n{run.log[-3000:]}"
    ends = sorted(live_h)[:2]
    assert ends == sorted(health)[:2] == [WINDOW - 1, 2 * WINDOW - 1]
    codes = [live_h[e].verdict for e in ends]
    assert codes == [ValveHealth.VERDICT_NO_BASELINE, ValveHealth.VERDICT_HEALTHY], [live_h[e].reason for e in ends]
    for e in ends:
        a, b = live_h[e], health[e]
        assert (a.verdict, a.window_start, a.reason) == (b.verdict, b.window_start, b.reason)
        np.testing.assert_array_equal(a.delta_psi, b.delta_psi)
        ma, mb = live_m[e], models[e]
        np.testing.assert_array_equal(np.r_[ma.a, ma.b, ma.mu], np.r_[mb.a, mb.b, mb.mu])
        assert ma.cost == mb.cost and ma.iterations == mb.iterations


def test_kill_9_loses_at_most_the_open_chunk(probe, tmp_path):
    node, ex = probe
    bag = tmp_path / "killed"
    seen: list[int] = []
    node.create_subscription(TurbineSignals, "/gt/signals", lambda m: seen.append(m.sample_index), STREAM)
    g = _graph(_node("sim", "gt_sim", "sim_node", ["sim.yaml"], real_time_factor=20.0, duration_s=600.0,
                     min_subscribers=2),
               _node("recorder", "gt_ident", "recorder", ["recorder.yaml"], output=str(bag), flush_period_s=0.25,
                     chunk_size=16384))
    with launch_graph(g) as run:
        assert spin_until(ex, lambda: len(seen) >= 400, timeout=40.0), run.log[-2000:]
        rec = next(r for r in run.launcher.running if r.spec.name == "recorder")
        os.kill(rec.proc.pid, signal.SIGKILL)
        at_kill = seen[-1]
        assert wait_until(lambda: rec.proc.poll() is not None, 5.0)
        time.sleep(0.5)
    assert rec.proc.returncode == -signal.SIGKILL
    contents = read_bag(bag)
    assert any("did not finish" in x.reason or "truncated" in x.reason for x in contents.losses), contents.report()
    sig = contents.stream("/gt/signals", "unit1")
    idx = sig.index
    assert idx[0] == 0 and np.all(np.diff(idx) == 1)                      # nothing missing before the tail
    # lost: at most what arrived after the last flush (0.25 s wall at 20x = 50 samples) + one chunk
    per_chunk = 16384 // 140 + 1
    assert at_kill - idx[-1] <= 50 + per_chunk + 20, (at_kill, idx[-1])
    meta = (Path(bag) / "metadata.yaml").read_text()
    assert "version: 9" in meta                                             # possibly stale, never half-written


def test_player_filters_time_and_topics_drives_clock_and_keeps_latched_qos(probe, tmp_path):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from gt_ident.bag.format import DEFAULT_QOS, LATCHED as LATCHED_REC, BagWriter, TopicSpec
    from gt_interfaces.msg import Excitation

    node, ex = probe
    bag = tmp_path / "made"
    t0 = 1_000_000_000_000  # recorded log times start at 1000 s
    with BagWriter(bag) as w:
        w.add_topic(TopicSpec("/gt/signals", "gt_interfaces/msg/TurbineSignals", (DEFAULT_QOS,)))
        w.add_topic(TopicSpec("/gt/excitation", "gt_interfaces/msg/Excitation", (DEFAULT_QOS,)))
        w.add_topic(TopicSpec("/gt/ident/valve_health", "gt_interfaces/msg/ValveHealth", (LATCHED_REC,)))
        for k in range(1000):
            m = TurbineSignals(sample_index=k, sample_period_s=0.1, t5_k=800.0 + k)
            w.write("/gt/signals", t0 + k * 100_000_000, serialize_message(m))
            w.write("/gt/excitation", t0 + k * 100_000_000, serialize_message(Excitation(sample_index=k)))
        w.write("/gt/ident/valve_health", t0 + 50_000_000_000, serialize_message(ValveHealth(window_end=499, tau=0.02)))
    sig, exc, clock, health = [], [], [], []
    node.create_subscription(TurbineSignals, "/gt/signals", sig.append, QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(Excitation, "/gt/excitation", exc.append, STREAM)
    node.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec + m.clock.nanosec * 1e-9), 10000)
    node.create_subscription(ValveHealth, "/gt/ident/valve_health", health.append, LATCHED)
    g = _graph(_node("player", "gt_ident", "player", ["player.yaml"], bag=str(bag), rate=0.0, start_s=20.0, end_s=60.0,
                     topics=["/gt/signals", "/gt/ident/valve_health"], min_subscribers=1, start_delay_s=2.0))
    with launch_graph(g) as run:
        assert spin_until(ex, lambda: node.count_publishers("/gt/ident/valve_health") >= 1, 10.0)
        (info,) = node.get_publishers_info_by_topic("/gt/ident/valve_health")
        assert info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        (sinfo,) = node.get_publishers_info_by_topic("/gt/signals")
        assert sinfo.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        # (a burst a reader dropped comes back after the writer's next heartbeat: the player waits for it)
        assert spin_until(ex, lambda: len(sig) >= 401 and len(clock) >= 401 and health, timeout=30.0), \
            (len(sig), len(clock), run.log[-2000:])
        spin_until(ex, lambda: False, 0.5)
    assert [m.sample_index for m in sig] == list(range(200, 601))            # start / end filter, nothing lost
    assert [m.t5_k for m in sig[:2]] == [1000.0, 1001.0]
    assert not exc                                                             # topic filter
    assert health[0].window_end == 499
    assert clock and clock == sorted(clock) and abs(clock[0] - 1020.0) < 1e-6 and abs(clock[-1] - 1060.0) < 1e-6
    assert len(set(clock)) == 401                                              # one /clock per recorded time


def test_qos_mapping_between_recorded_and_replayed_profiles():
    from gt_ident.bag.format import DEFAULT_QOS, LATCHED as LATCHED_REC, QosProfile
    from gt_ident.bag.player import publisher_qos
    from gt_ident.bag.recorder import offered_qos, subscription_qos

    # what DDS discovery reports of a publisher: no history / depth
    discovered = QosProfile(history="unknown", depth=0, reliability="reliable", durability="transient_local")
    q = publisher_qos((discovered,))
    assert (q.depth, q.durability, q.reliability) == (1, DurabilityPolicy.TRANSIENT_LOCAL, ReliabilityPolicy.RELIABLE)
    q = publisher_qos((DEFAULT_QOS, QosProfile(reliability="best_effort")))
    assert q.reliability == ReliabilityPolicy.RELIABLE and q.depth == 1000 and q.durability == DurabilityPolicy.VOLATILE
    assert publisher_qos((LATCHED_REC,)).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert publisher_qos(()).reliability == ReliabilityPolicy.RELIABLE
    # the recorder subscribes reliable / transient-local only when every publisher offers it
    rel_tl = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    be = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    s = subscription_qos([rel_tl], 10000)
    assert (s.reliability, s.durability, s.depth) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL, 10000)
    s = subscription_qos([rel_tl, be], 10000)
    assert (s.reliability, s.durability) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    o = offered_qos(rel_tl)
    assert (o.reliability, o.durability, o.depth, o.history) == ("reliable", "transient_local", 1, "keep_last")
    assert o.deadline == {"sec": 9223372036, "nsec": 854775807}
