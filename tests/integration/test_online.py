"""Valve health and the outer loop over real DDS, separate processes: the valve fault is flagged and /diagnostics goes ERROR
(healthy windows stay OK), the ident node survives bad input, gaps, a simulator restart and its own
restart with its baseline, and the outer loop lowers the load-step peak of the running graph."""
from __future__ import annotations

import math
import subprocess
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from graph_client import GraphClient
from gt_interfaces.msg import ControllerStatus, Excitation, TurbineSignals, ValveHealth
from launcher import command, load_graph
from rosharness import GRAPHS, launch_graph, stop_process_group

FAST10 = ["sim.lockstep:=true", "sim.real_time_factor:=0.0", "sim.load_fraction:=0.7",
          "sim.excitation_r_e_amp_pct:=4.0", "sim.seed:=11", "ident.window_length:=4096",
          "ident.window_hop:=4096"]
K_WINDOWS = 2   # a fault must be flagged within this many windows that lie entirely after its onset


@pytest.fixture
def client():
    with GraphClient("test_client") as c:
        yield c


def verdicts(c: GraphClient) -> list[ValveHealth]:
    return list(c.rx.health)


def test_fault_is_flagged_within_k_windows_and_healthy_stays_ok(client, tmp_path):
    c = client
    base = tmp_path / "baseline.json"
    with launch_graph("gt.graph.yaml", FAST10 + ["ident.auto_baseline:=true", f"ident.baseline_file:={base}"]):
        # healthy: the first valid window becomes the baseline, the next ones are HEALTHY and OK
        c.wait(lambda: sum(h.verdict == ValveHealth.VERDICT_HEALTHY for h in c.rx.health) >= 2, 120,
               "two healthy windows after the baseline")
        assert base.exists()
        assert not any(h.verdict == ValveHealth.VERDICT_FAULT for h in c.rx.health)
        st = c.diagnostic("valve health")
        c.wait(lambda: (s := c.diagnostic("valve health")) is not None and "healthy" in s.message, 10, "OK diag")
        st = c.diagnostic("valve health")
        assert st.level == DiagnosticStatus.OK
        # contamination (3.38 defaults) from now on
        onset = c.sample_index() + 1
        assert c.set_fault(True, 1.0).success
        after, first = c.first_fault_after(onset, K_WINDOWS, 120)
        assert first < K_WINDOWS, [(h.window_start, h.verdict, h.reason) for h in after]
        flagged = after[first]
        assert flagged.max_abs_delta_psi >= flagged.tau
        # location and band: the deposit of (3.38) sits at 55..60 % of the valve span
        assert len(flagged.band) == len(flagged.delta_psi) == len(flagged.u) > 0 and flagged.significant
        assert 50.0 < flagged.argmax_u < 65.0 and flagged.converged
        c.wait(lambda: (s := c.diagnostic("valve health")) is not None and s.level == DiagnosticStatus.ERROR, 10,
               "ERROR on /diagnostics")
        vals = {kv.key: kv.value for kv in c.diagnostic("valve health").values}
        assert 50.0 < float(vals["argmax_u_pct"]) < 65.0 and "%" in vals["band_at_argmax"]  # the newest window's


def _feed_bad_input(c: GraphClient) -> None:
    """Malformed CDR, a NaN sample and a sample-index gap, published next to the simulator."""
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub = c.node.create_publisher(TurbineSignals, "/gt/signals", qos)
    epub = c.node.create_publisher(Excitation, "/gt/excitation", qos)
    time.sleep(1.0)
    k = c.sample_index() + 3
    raw = serialize_message(TurbineSignals(sample_index=k))
    for bad in (raw[:20], b"\x00\x01\x00\x00" + b"\xff" * 3, b""):
        pub.publish(bad)
    pub.publish(TurbineSignals(sample_index=k, n_gp_pct=math.nan, load_fraction=0.7, sample_period_s=0.1))
    epub.publish(Excitation(sample_index=k))


def test_ident_survives_bad_input_gaps_sim_restart_and_its_own_restart(client, tmp_path):
    c = client
    base = tmp_path / "baseline.json"
    over = FAST10 + ["ident.auto_baseline:=true", f"ident.baseline_file:={base}"]
    with launch_graph("gt.graph.yaml", over) as run:
        c.wait(lambda: base.exists(), 120, "the auto baseline")
        _feed_bad_input(c)
        before = c.sample_index()
        assert c.set_scenario("seed: 12").success          # simulator restart: the index jumps
        c.wait_samples(4096 + 200, 120)
        assert all(run.alive().values()), run.returncodes()
        st = c.diagnostic("valve health")
        vals = {kv.key: kv.value for kv in st.values}
        assert int(vals["rejected_nonfinite_rows"]) + int(vals["gaps"]) + int(vals["restarts"]) >= 1, vals
        assert c.sample_index() > before
        n_health = len(c.rx.health)
        # restart the ident node alone: the baseline comes back from its file
        ident = next(r for r in run.launcher.running if r.spec.name == "ident")
        ident.proc.send_signal(2)
        ident.proc.wait(timeout=15)
        graph = load_graph(GRAPHS / "gt.graph.yaml", over)
        spec = next(s for s in graph.nodes if s.name == "ident")
        proc = subprocess.Popen(command(spec, graph), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            c.wait(lambda: (s := c.diagnostic("valve health")) is not None
                   and any(kv.key == "baseline" and "loaded from" in kv.value for kv in s.values), 60,
                   "the restarted ident node with its baseline")
            c.wait(lambda: len(c.rx.health) > n_health and c.rx.health[-1].verdict == ValveHealth.VERDICT_HEALTHY,
                   120, "a verdict against the kept baseline")
        finally:
            stopped = stop_process_group(proc)
        assert stopped


def _step_peak(c: GraphClient, step: float) -> float:
    k0 = c.sample_index() + 1
    base = c.last_signal.load_fraction
    assert c.set_load(0.6 + step).success
    return max(abs(s.speed_ref_pct - s.n_gp_pct) for s in c.step_response(k0, base, step, 240))


def test_outer_loop_lowers_the_load_step_peak(client):
    c = client
    over = ["sim.rate_hz:=4.0", "sim.load_fraction:=0.6", "sim.lockstep:=true", "sim.real_time_factor:=0.0",
            "sim.seed:=5", "ident.window_length:=4096", "ident.window_hop:=4096",
            "ident.cobra_sample_period_s:=0.25", "control.outer_loop_period_s:=0.25"]   # the 4 Hz stream's own rate
    with launch_graph("gt.graph.yaml", over):
        for load in (0.6, 0.7):                      # two 5.4 experiments -> G_0.6, G_0.7
            c.identify_plant(load, settle_samples=200, timeout=120)
        assert c.set_load(0.6).success
        c.wait_samples(400, 60)
        peak_off = _step_peak(c, 0.05)
        assert c.set_load(0.6).success
        c.wait_samples(400, 60)
        assert c.enable_control(True).success
        c.wait(lambda: c.rx.status and c.rx.status[-1].mode == ControllerStatus.MODE_ACTIVE, 60, "ACTIVE")
        c.wait_samples(40, 30)
        peak_on = _step_peak(c, 0.05)
        modes = {s.mode for s in c.rx.status[-20:]}
        assert ControllerStatus.MODE_ACTIVE in modes
        assert peak_on < 0.95 * peak_off, (peak_on, peak_off)
