"""The ``opcua_bridge`` node over real DDS against a secured asyncua plant on loopback (test_session.MiniPlant):
signals on /gt/signals with source stamps, NaN and a /diagnostics WARN for a Bad value, the clock skew, the
command path answering a controller, /clock, and SIGTERM: zeros and active false written, exit 0.

The node runs in its own process (the built ``lib/gt_plant/opcua_bridge``) on this run's ROS domain
(tests/conftest.py), started and stopped by its pid; every wait is bounded.
"""
from __future__ import annotations

import io
import math
import os
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from gt_interfaces.msg import ControllerStatus, OuterLoopCommand, TurbineSignals
from gt_ros.qos import STATUS_QOS
from launcher import Graph, Launcher, NodeSpec
from rosharness import ProbeNode, spin_until
from test_session import EPOCH_LAG_S, PERIOD_S, SHIPPED, MiniPlant, free_port, profile_for, value_of

pytestmark = pytest.mark.integration

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Probe(ProbeNode):
    """A probe node in its own context: what the bridge publishes, and a controller answering every sample."""

    def __init__(self) -> None:
        super().__init__("bridge_probe")
        self.signals: list[tuple[float, TurbineSignals]] = []
        self.applied: list[OuterLoopCommand] = []
        self.diags: list = []
        self.clock: list[Clock] = []
        self.answer: tuple[float, float] | None = None
        n = self.node
        n.create_subscription(TurbineSignals, "/gt/signals", self._on_signals, RELIABLE)
        n.create_subscription(OuterLoopCommand, "/gt/plant/applied", self.applied.append, RELIABLE)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, LATCHED)
        n.create_subscription(Clock, "/clock", self.clock.append, RELIABLE)
        self.pub_cmd = n.create_publisher(OuterLoopCommand, "/gt/outer_loop", RELIABLE)
        self.pub_status = n.create_publisher(ControllerStatus, "/gt/control/status", STATUS_QOS)

    def _on_signals(self, m: TurbineSignals) -> None:
        self.signals.append((time.time(), m))
        if self.answer is not None:
            self.pub_cmd.publish(OuterLoopCommand(header=m.header, sample_index=m.sample_index,
                                                  fuel_pct=self.answer[0], vigv_deg=self.answer[1],
                                                  mode=OuterLoopCommand.MODE_ACTIVE))

    def _on_diag(self, arr: DiagnosticArray) -> None:
        self.diags += [s for s in arr.status if "opcua_bridge" in s.name]

    def until(self, pred, timeout_s: float) -> bool:
        return spin_until(self.ex, pred, timeout_s)


@pytest.fixture
def plant(pki, plant_users):
    with MiniPlant(pki, plant_users, free_port()) as p:
        yield p


def values_of(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_bridge_node_publishes_the_plant_and_writes_zeros_on_sigterm(plant, pki, plant_users, tmp_path):
    prof = profile_for(plant.url, pki, plant_users, tmp_path)
    spec = NodeSpec("opcua_bridge", "gt_plant", "opcua_bridge", (), (("unit_profile", prof.source),))
    log = io.StringIO()
    launcher = Launcher(Graph("/gt", False, (spec,)), out=log)
    probe = Probe()
    try:
        launcher.start()
        proc = launcher.running[0].proc
        assert probe.until(lambda: len(probe.signals) >= 20, 90.0), log.getvalue()[-3000:]
        # signals: consecutive indices, the unit, the plant's source time and values
        got = [m for _, m in probe.signals[:20]]
        idx = [m.sample_index for m in got]
        assert idx == list(range(idx[0], idx[0] + 20))
        for m in got:
            t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            k = round((t - plant.epoch) / PERIOD_S)
            assert t == pytest.approx(plant.epoch + k * PERIOD_S, abs=1e-3)
            assert m.header.frame_id == prof.unit and m.sample_period_s == PERIOD_S
            assert m.n_gp_pct == value_of("speed", k) and m.fuel_demand_pct == value_of("fuel_command", k)
            assert math.isnan(m.p2_kpa)                       # not read from this plant
        latency_ms = sorted(1e3 * (rx - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 + EPOCH_LAG_S))
                            for rx, m in probe.signals)
        print(f"plant sample -> /gt/signals: median {latency_ms[len(latency_ms) // 2]:.1f} ms, "
              f"p99 {latency_ms[int(0.99 * (len(latency_ms) - 1))]:.1f} ms over {len(latency_ms)}")
        assert probe.clock and probe.clock[-1].clock.sec > 0  # /clock from the sample-time tag

        # a Bad value: NaN on /gt/signals and a WARN on /diagnostics saying when and what
        k_bad = plant.k + 10
        plant.bad = {k_bad: ("speed",)}
        assert probe.until(lambda: any(math.isnan(m.n_gp_pct) for _, m in probe.signals), 20.0)
        assert probe.until(lambda: any(s.level == s.WARN and "bad quality from the plant at" in s.message
                                       for s in probe.diags), 10.0), [s.message for s in probe.diags]
        warn = next(s for s in probe.diags if "bad quality from the plant at" in s.message)
        assert "speed" in warn.message and values_of(warn)["bad_samples"] == "1"
        skew = float(values_of(probe.diags[-1])["clock_skew_s"])
        assert skew == pytest.approx(EPOCH_LAG_S, abs=0.3)

        # a controller ACTIVE: the bridge writes its (clamped, ramped) offsets; the plant's echo comes back
        probe.pub_status.publish(ControllerStatus(mode=ControllerStatus.MODE_ACTIVE))
        probe.answer = (1.0, 0.5)
        assert probe.until(lambda: any(a.mode == a.MODE_ACTIVE and a.fuel_pct == 1.0 for a in probe.applied),
                           20.0), log.getvalue()[-2000:]
        assert plant.value("active") is True and plant.value("fuel_offset") == 1.0
        assert plant.value("vigv_offset") == 0.5
        last = probe.applied[-1]
        assert last.header.frame_id == prof.unit

        # SIGTERM: zeros and active false at the plant, exit 0
        probe.answer = None
        os.kill(proc.pid, signal.SIGTERM)
        rc = proc.wait(timeout=30.0)
        assert rc == 0, log.getvalue()[-3000:]
        assert plant.value("active") is False
        assert plant.value("fuel_offset") == 0.0 and plant.value("vigv_offset") == 0.0
        out = log.getvalue()
        assert "wrote zero offsets and active false" in out
        pw = plant_users.passwords["gt-writer"]
        assert pw not in out and not any(pw in kv.value for s in probe.diags for kv in s.values)
    finally:
        launcher.stop()
        probe.close()


def test_bridge_node_without_an_opcua_section_exits_2(tmp_path):
    import yaml

    doc = yaml.safe_load(SHIPPED.read_text())
    doc.pop("opcua")
    path = tmp_path / "no_opcua.yaml"
    path.write_text(yaml.safe_dump(doc))
    spec = NodeSpec("opcua_bridge", "gt_plant", "opcua_bridge", (), (("unit_profile", str(path)),))
    log = io.StringIO()
    launcher = Launcher(Graph("/gt", False, (spec,)), out=log)
    try:
        launcher.start()
        rc = launcher.running[0].proc.wait(timeout=60.0)
    finally:
        launcher.stop()
    for t in launcher.running[0].threads:
        t.join(5.0)
    assert rc == 2 and "no opcua: section" in log.getvalue(), log.getvalue()
