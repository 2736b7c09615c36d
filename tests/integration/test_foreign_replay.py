"""A foreign unit (not gt_sim: its own PI with filter, a valve known only as a table,
5 Hz, rpm, CSV export, no separate excitation signal) converted by gt-import, replayed by the player into
the live ident node configured only by its profile, gives the same verdicts (and max |dPsi|) as the
offline gt-valve-health on the same CSV files."""
from __future__ import annotations

import contextlib
import io
import json
import subprocess

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

import foreign_unit as fu
from gt_interfaces.msg import ValveHealth
from launcher import Graph, NodeSpec, command
from rosharness import launch_graph, spin_until, stop_process_group

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
N = 5000                       # 2 windows of the profile's 2500 samples per file
CODES = {ValveHealth.VERDICT_HEALTHY: "HEALTHY", ValveHealth.VERDICT_FAULT: "FAULT",
         ValveHealth.VERDICT_INVALID: "INVALID", ValveHealth.VERDICT_NO_BASELINE: "NO_BASELINE"}

pytestmark = pytest.mark.usefixtures("own_domain")


def _player(bag) -> NodeSpec:
    return NodeSpec("player", "gt_ident", "player", ("player.yaml",),
                    (("bag", str(bag)), ("rate", 100.0), ("topics", ["/gt/signals"]), ("min_subscribers", 1)),
                    exit_ok=True)


def _offline(healthy_csv, dirty_csv, profile) -> list[dict]:
    """gt-valve-health on the CSV files (in this process), its JSON results."""
    from gt_ident.tools.valve_health import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["--profile", str(profile), "--baseline", str(healthy_csv), str(dirty_csv), "--json",
                   "--no-progress"])
    assert rc == 0, buf.getvalue()
    return json.loads(buf.getvalue().strip().splitlines()[-1])["results"]


def test_foreign_unit_replayed_into_the_live_ident_node_gives_the_offline_verdicts(probe, tmp_path):
    node, ex = probe
    healthy_bag, live_profile = fu.imported_bag(tmp_path / "h", n=N, seed=21)
    dirty_bag, _ = fu.imported_bag(tmp_path / "d", n=N, seed=23, kappa=0.04)
    offline = _offline(tmp_path / "h" / "foreign_21.csv", tmp_path / "d" / "foreign_23.csv",
                       tmp_path / "h" / "foreign.yaml")
    assert [r["verdict"] for r in offline] == ["FAULT", "FAULT"], offline

    health: list[ValveHealth] = []
    node.create_subscription(ValveHealth, "/gt/ident/valve_health", health.append, LATCHED)
    ident = NodeSpec("ident", "gt_ident", "ident_node", (),
                     (("unit_profile", str(live_profile)), ("auto_baseline", True)))
    graph = Graph(namespace="/gt", use_sim_time=True, nodes=(ident, _player(healthy_bag)))
    with launch_graph(graph) as run:
        # healthy file: its first valid window becomes the baseline (as gt-valve-health --baseline does)
        assert spin_until(ex, lambda: len(health) >= 2, timeout=180.0), \
            f"{[(h.window_start, h.reason) for h in health]}\n{run.log[-3000:]}"
        live_healthy = [CODES[h.verdict] for h in health[:2]]
        assert live_healthy == ["NO_BASELINE", "HEALTHY"], [h.reason for h in health]
        n0 = len(health)
        proc = subprocess.Popen(command(_player(dirty_bag), graph), stdout=subprocess.DEVNULL,
                                stderr=subprocess.STDOUT, start_new_session=True)
        try:
            assert spin_until(ex, lambda: len(health) >= n0 + 2, timeout=180.0), run.log[-3000:]
        finally:
            stopped = stop_process_group(proc)
        assert stopped
        assert "unit 'foreign-1'" in run.log and "COBRA off" in run.log
    live = health[n0:n0 + 2]
    assert [CODES[h.verdict] for h in live] == [r["verdict"] for r in offline], [h.reason for h in live]
    for h, r in zip(live, offline):
        assert h.max_abs_delta_psi == pytest.approx(r["max_abs_dpsi"], rel=1e-6, abs=1e-9)
