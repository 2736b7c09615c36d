"""gt_sim node over real DDS: bit-identical lockstep runs for a seed, services that refuse bad requests."""
from __future__ import annotations

import math
import struct

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from gt_interfaces.msg import OuterLoopCommand, SimTruth, TurbineSignals
from gt_interfaces.srv import SetExcitation, SetFault, SetLoad, SetScenario
from launcher import Graph, NodeSpec
from rosharness import call, launch_graph, spin_until

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def sim_graph(**params) -> Graph:
    sim = NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), tuple(params.items()))
    ctl = NodeSpec("control", "gt_control", "control_node", ("control.yaml",))
    return Graph("/gt", True, (sim, ctl))


def _bits(m: TurbineSignals) -> bytes:
    """The sample's values, bit for bit (CDR padding bytes are not part of the data)."""
    vals = [getattr(m, f) for f in m.get_fields_and_field_types() if f != "header"]
    return struct.pack(f"<iI{len(vals)}d", m.header.stamp.sec, m.header.stamp.nanosec, *map(float, vals))


def record_run(seed: int, n: int) -> list[bytes]:
    """Run the sim in lockstep with a fresh probe as its controller (so no sample can pass unseen)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("det_probe", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    try:
        return _record(node, ex, seed, n)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def _record(node, ex, seed: int, n: int) -> list[bytes]:
    got: dict[int, bytes] = {}
    pub = node.create_publisher(OuterLoopCommand, "/gt/outer_loop", QOS)

    def on_signal(m: TurbineSignals) -> None:
        got.setdefault(m.sample_index, _bits(m))
        pub.publish(OuterLoopCommand(sample_index=m.sample_index))

    node.create_subscription(TurbineSignals, "/gt/signals", on_signal, QOS)
    sim = NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), tuple(dict(
        real_time_factor=0.0, lockstep=True, min_subscribers=1, seed=seed, excitation_r_e_amp_pct=4.0,
        excitation_load_amp=0.05).items()))
    with launch_graph(Graph("/gt", True, (sim,))) as run:
        assert spin_until(ex, lambda: len(got) >= n, timeout=60.0), f"{len(got)} of {n}\n{run.log[-2000:]}"
    assert min(got) == 0, f"probe missed the first samples (first seen {min(got)})\n{run.log[-1500:]}"
    return [got[k] for k in range(n)]


def test_same_seed_gives_bit_identical_signals_in_lockstep():
    a = record_run(seed=7, n=600)
    b = record_run(seed=7, n=600)
    c = record_run(seed=8, n=600)
    assert a == b
    assert sum(x != y for x, y in zip(a, c)) > 500


def test_services_refuse_bad_requests_and_apply_good_ones(probe):
    node, ex = probe
    truth: list[SimTruth] = []
    sig: list[TurbineSignals] = []
    node.create_subscription(SimTruth, "/gt/truth", truth.append, QOS)
    node.create_subscription(TurbineSignals, "/gt/signals", sig.append, QOS)
    with launch_graph(sim_graph(real_time_factor=20.0)):
        assert not call(node, ex, SetLoad, "/gt/sim/set_load", load_fraction=math.nan).success
        r = call(node, ex, SetLoad, "/gt/sim/set_load", load_fraction=0.95)
        assert not r.success and "outside" in r.message
        assert not call(node, ex, SetLoad, "/gt/sim/set_load", load_fraction=0.6, ramp_per_s=-1.0).success
        assert not call(node, ex, SetFault, "/gt/sim/set_fault", enabled=True, scale=1.0, kappa=[0.02],
                        c_pct=[55.0], sigma=[-3.0]).success
        assert not call(node, ex, SetFault, "/gt/sim/set_fault", enabled=True, scale=math.inf).success
        assert not call(node, ex, SetExcitation, "/gt/sim/set_excitation", enabled=True, r_e_amp_pct=-1.0).success
        assert not call(node, ex, SetScenario, "/gt/sim/set_scenario", scenario_yaml="load_fraction: [").success
        assert not call(node, ex, SetScenario, "/gt/sim/set_scenario", scenario_yaml="no_such_key: 1").success
        # nothing was applied: healthy valve, load held at 0.7
        truth.clear()
        sig.clear()
        assert spin_until(ex, lambda: len(truth) > 20 and len(sig) > 20, timeout=20.0)
        assert not any(t.fault_active for t in truth)
        assert abs(sig[-1].load_fraction - 0.7) < 0.02
        # good requests apply
        assert call(node, ex, SetFault, "/gt/sim/set_fault", enabled=True, scale=1.0).success
        assert call(node, ex, SetLoad, "/gt/sim/set_load", load_fraction=0.75).success
        truth.clear()
        sig.clear()
        assert spin_until(ex, lambda: len(truth) > 20 and truth[-1].fault_active and truth[-1].delta_f > 0.0,
                          timeout=20.0)
        assert spin_until(ex, lambda: sig and abs(sig[-1].load_fraction - 0.75) < 0.01, timeout=30.0)
        # a scenario restart is a segment break: the sample index jumps
        before = sig[-1].sample_index
        assert call(node, ex, SetScenario, "/gt/sim/set_scenario", resend_s=None,
                    scenario_yaml="load_fraction: 0.5\nseed: 3").success
        assert spin_until(ex, lambda: any(s.sample_index > before + 2 and abs(s.load_fraction - 0.5) < 0.02
                                          for s in sig), timeout=20.0)
        idx = [s.sample_index for s in sig]
        assert any(b - a > 1 for a, b in zip(idx, idx[1:]))
