"""Shared helper of the node-graph benchmarks: run a graph headless with the project launcher and read
the simulator's run summary (the `gt_sim finished: {...}` line) and what a probe subscriber received."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = ROOT / "ros2_ws" / "tools" / "launcher.py"


def graph_yaml(sim_params: dict, with_ident: bool = True, with_control: bool = True,
               extra_nodes: tuple[dict, ...] = ()) -> str:
    nodes = [{"name": "sim", "package": "gt_sim", "executable": "sim_node", "params": ["sim.yaml"],
              "parameters": sim_params, "exit_ok": True}]
    if with_ident:
        nodes.append({"name": "ident", "package": "gt_ident", "executable": "ident_node", "params": ["ident.yaml"]})
    if with_control:
        nodes.append({"name": "control", "package": "gt_control", "executable": "control_node",
                      "params": ["control.yaml"]})
    nodes += list(extra_nodes)
    return json.dumps({"namespace": "/gt", "use_sim_time": True, "nodes": nodes})  # JSON is YAML


def run_graph(sim_params: dict, timeout: float, probe: bool = False, **kw) -> dict:
    """Run the graph until the simulator finishes; returns its summary (+ probe counts if asked)."""
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    got: set[int] = set()
    stop = threading.Event()
    thread = None
    if probe:
        os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
        sim_params = {**sim_params, "min_subscribers": int(sim_params.get("min_subscribers", 0)) + 1}
        thread = threading.Thread(target=_probe, args=(got, stop), daemon=True)
        thread.start()
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as fh:
        fh.write(graph_yaml(sim_params, **kw))
    try:
        out = subprocess.run([sys.executable, str(LAUNCHER), fh.name, "--ready-timeout", "60"], env=env,
                             capture_output=True, text=True, timeout=timeout)
    finally:
        os.unlink(fh.name)
        time.sleep(0.5)
        stop.set()
        if thread is not None:
            thread.join(timeout=5)
    line = next((ln for ln in out.stdout.splitlines() if "gt_sim finished: " in ln), None)
    if out.returncode != 0 or line is None:
        raise RuntimeError(f"graph run failed (status {out.returncode}):\n{out.stdout[-3000:]}")
    summary = json.loads(line.split("gt_sim finished: ", 1)[1])
    if probe:
        summary["probe_received"] = len(got)
        summary["lost"] = summary["samples"] - len(got)
    return summary


def _probe(got: set[int], stop: threading.Event) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from gt_interfaces.msg import TurbineSignals

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("bench_probe", context=ctx)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(TurbineSignals, "/gt/signals", lambda m: got.add(m.sample_index), qos)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    try:
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
