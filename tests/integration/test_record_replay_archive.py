"""Recording over real DDS for archives: an hour of simulated time at 10 Hz recorded without a single lost
message; gt_sim's archival scenario of three units published on /gt/signals, recorded by the recorder
node, and identified by the installed ``gt-ssi`` executable from two segments where single segments fail."""
from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gt_ident.bag.reader import read_bag
from gt_interfaces.msg import TurbineSignals
from gt_sim.archive import generate_fleet
from launcher import Graph, NodeSpec
from rosharness import ROOT, launch_graph, wait_until

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
GT_SSI = ROOT / "ros2_ws" / "install" / "gt_ident" / "lib" / "gt_ident" / "gt-ssi"


def _spec(name, pkg, exe, params, exit_ok=True, **parameters) -> NodeSpec:
    return NodeSpec(name=name, package=pkg, executable=exe, params=tuple(params),
                    parameters=tuple(parameters.items()), exit_ok=exit_ok)


def test_an_hour_at_10_hz_is_recorded_without_loss(tmp_path):
    bag = tmp_path / "hour"
    g = Graph("/gt", True, (
        _spec("sim", "gt_sim", "sim_node", ["sim.yaml"], real_time_factor=90.0, duration_s=3600.0,
              min_subscribers=1, min_excitation_subscribers=1, min_truth_subscribers=1,
              excitation_r_e_amp_pct=4.0),
        _spec("recorder", "gt_ident", "recorder", ["recorder.yaml"], output=str(bag))))
    with launch_graph(g) as run:
        sim = next(r for r in run.launcher.running if r.spec.name == "sim")
        # 40 s at 90x; the bound only stops a hung run (how fast the recorder keeps up is bench_record's figure)
        assert wait_until(lambda: sim.proc.poll() is not None, 180.0), "sim did not finish an hour in 180 s"
        time.sleep(1.0)
    c = read_bag(bag)
    assert not c.losses, c.report()
    for topic in ("/gt/signals", "/gt/excitation", "/gt/truth"):
        s = c.stream(topic, "unit1")
        assert s.index[0] == 0 and s.index[-1] >= 36_000 and np.all(np.diff(s.index) == 1), topic
        assert len(s.segments()) == 1
    assert abs(c.stream("/gt/signals").t[-1] - 3600.0) < 0.2
    assert not any("stale" in n for n in c.notes)                           # closed cleanly: metadata is current


pytestmark = pytest.mark.usefixtures("own_domain")


@pytest.fixture
def ctx_node(own_domain):
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("archive_publisher", context=ctx)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def test_three_unit_archive_recorded_then_identified_by_gt_ssi(ctx_node, tmp_path):
    fleet = generate_fleet(days=240, seed=1)
    bag = tmp_path / "fleet"
    pub = ctx_node.create_publisher(TurbineSignals, "/gt/signals", QOS)
    g = Graph("/gt", False, (_spec("recorder", "gt_ident", "recorder", ["recorder.yaml"], exit_ok=False,
                                   output=str(bag), topics=["/gt/signals"]),))
    sent = 0
    period = 1.0 / 2500.0          # half the recorder's lossless rate (bench_record)
    with launch_graph(g) as run:
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 20.0), run.log[-2000:]
        m = TurbineSignals()
        m.sample_period_s = 3600.0
        t0 = time.monotonic()
        for arc in fleet:
            m.header.frame_id = f"U{arc.unit + 1}"
            for i in range(len(arc)):
                t = 1_700_000_000 + float(arc.t[i])
                m.header.stamp.sec, m.header.stamp.nanosec = int(t), 0
                m.sample_index = int(arc.k[i])
                m.load_fraction, m.n_gp_pct, m.vigv_cmd_deg = arc.load_fraction[i], arc.n_gp[i], arc.vigv_cmd[i]
                m.lube_oil_pressure_kpa, m.t_brg23_k, m.t_gpthrust_k = (arc.lube_oil_pressure[i], arc.t_brg23[i],
                                                                       arc.t_gpthrust[i])
                delay = t0 + sent * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                pub.publish(m)
                sent += 1
        assert pub.wait_for_all_acked(Duration(seconds=10.0))
        time.sleep(0.5)
    c = read_bag(bag)
    assert sorted(s.unit for s in c.streams) == ["U1", "U2", "U3"] and not c.losses
    for arc in fleet:
        s = c.stream("/gt/signals", f"U{arc.unit + 1}")
        np.testing.assert_array_equal(s.index, arc.k)
        np.testing.assert_array_equal(s.signal("t_brg23_k"), arc.t_brg23)
    report = tmp_path / "report"
    out = subprocess.run([str(GT_SSI), str(bag), "--inputs", "n_gp_pct,vigv_cmd_deg,lube_oil_pressure_kpa",
                          "--outputs", "t_brg23_k,t_gpthrust_k", "--order", "3", "--rows", "4", "--rtol", "0.025",
                          "--report", str(report)], capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    for unit in ("U1", "U3"):
        d = json.loads((report / unit / "model.json").read_text())
        assert d["identified"] and len(d["segments"]) == 2
        assert not any(s["identified"] for s in d["single_segments"])
        assert d["concatenated_test"]["passes"] and min(d["fit_pct"]) > 75.0
    assert "2 segment(s) used: identifiable" in out.stdout
