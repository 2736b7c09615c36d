"""Smoke test of the graph: one node of each ament_python package in its own process, started by the
project launcher, exchanging gt_interfaces messages over real DDS; nothing survives teardown."""
from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from gt_interfaces.msg import ControllerStatus, OuterLoopCommand, TurbineSignals
from rosharness import GRAPHS, ROOT, launch_graph, process_group_alive, spin_until

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
FAST = ["sim.real_time_factor:=0.0", "sim.lockstep:=true", "sim.min_subscribers:=3",
        "ident.window_length:=400", "ident.window_hop:=400"]


def test_graph_exchanges_messages_and_stops_cleanly(probe):
    node, ex = probe
    signals, commands, status = {}, {}, []
    node.create_subscription(TurbineSignals, "/gt/signals", lambda m: signals.setdefault(m.sample_index, m), QOS)
    node.create_subscription(OuterLoopCommand, "/gt/outer_loop", lambda m: commands.setdefault(m.sample_index, m), QOS)
    node.create_subscription(ControllerStatus, "/gt/control/status", status.append, 100)
    with launch_graph("gt.graph.yaml", FAST) as run:
        # the probe may lag the simulator on one stream: wait until both cover a common stretch
        ok = spin_until(ex, lambda: len(set(signals) & set(commands)) >= 200 and status, timeout=60.0)
        assert ok, f"got {len(signals)} signals, {len(commands)} commands, {len(status)} status\n{run.log[-3000:]}"
        assert all(run.alive().values()), run.returncodes()
        pids = run.launcher.pids()
    # the lockstep handshake: every command answers a published sample, in BYPASS (no model yet)
    common = sorted(set(signals) & set(commands))
    assert len(common) >= 150
    assert all(commands[k].mode == OuterLoopCommand.MODE_BYPASS for k in common)
    assert all(commands[k].fuel_pct == 0.0 and commands[k].vigv_deg == 0.0 for k in common)
    # the simulated turbine holds 70 % load near rated speed
    s = signals[common[-1]]
    assert abs(s.load_fraction - 0.7) < 0.02 and abs(s.n_gp_pct - 100.0) < 0.5
    assert status[-1].mode == ControllerStatus.MODE_BYPASS and status[-1].reason == "disabled"
    assert not any(process_group_alive(p) for p in pids)


def test_launcher_exits_nonzero_when_a_node_dies(tmp_path):
    text = (
        "namespace: /gt\nnodes:\n"
        "  - name: sim\n    package: gt_sim\n    executable: sim_node\n    params: [sim.yaml]\n"
        "    parameters: {real_time_factor: 1.0, duration_s: 6.0}\n"
        "  - {name: control, package: gt_control, executable: control_node, params: [control.yaml]}\n"
    )
    undeclared, declared = tmp_path / "undeclared.yaml", tmp_path / "declared.yaml"
    undeclared.write_text(text)
    declared.write_text(text.replace("duration_s: 6.0}\n", "duration_s: 6.0}\n    exit_ok: true\n"))
    # both launcher runs at once, each graph under a namespace and clock of its own
    runs = {g: subprocess.Popen([sys.executable, str(ROOT / "ros2_ws/tools/launcher.py"), str(g), "--duration", "60",
                                 "--namespace", f"/gt_{g.stem}", "--unit-clock"],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
            for g in (undeclared, declared)}
    out = {}
    try:
        for g, proc in runs.items():
            out[g] = proc.communicate(timeout=90)[0]
    finally:
        for proc in runs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
    # the simulator ends after 6 s of sim time; that exit was not declared exit_ok, so the run fails
    assert runs[undeclared].returncode != 0, out[undeclared][-2000:]
    assert "sim exited with status 0" in out[undeclared]
    assert runs[declared].returncode == 0, out[declared][-2000:]


def test_launcher_refuses_bad_graphs(tmp_path):
    from launcher import load_graph

    bad = tmp_path / "bad.yaml"
    bad.write_text("nodes: []\n")
    with pytest.raises(ValueError, match="non-empty"):
        load_graph(bad)
    with pytest.raises(ValueError, match="unknown nodes"):
        load_graph(GRAPHS / "gt.graph.yaml", ["nosuch.x:=1"])
    with pytest.raises(ValueError, match="node.param:=value"):
        load_graph(GRAPHS / "gt.graph.yaml", ["sim_rate=3"])
    g = load_graph(GRAPHS / "gt.graph.yaml", ["sim.lockstep:=true"])
    assert dict(g.nodes[0].parameters)["lockstep"] is True
