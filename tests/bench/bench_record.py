"""Benchmark of the recorder node: highest lossless rate over real DDS.

    source ros2_ws/env.sh && python tests/bench/bench_record.py     (from the repo root)

A publisher in this process sends the five per-sample /gt topics (signals, excitation, truth, outer_loop,
control/status, the same types and QoS as the live graph, noisy values) at k x 10 Hz, plus /diagnostics
at 1 Hz, for ``SECONDS`` wall seconds; the recorder runs as its own process (project launcher, as in the
graph) and is stopped with SIGINT; the bag is read back with `gt_ident.bag.reader` and every
(topic, sample_index) is checked.  k goes up until a message is lost or the publisher cannot hold the
rate.  Last stdout line, one JSON object: ``max_lossless_rate_x`` (largest k with zero loss; goal >= 50),
``bytes_per_msg`` (bag bytes / messages at that k, zstd chunks), per-k details.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "gt_ident", ROOT / "gt_sim", ROOT / "tests", ROOT / "ros2_ws" / "tools"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))
os.environ["ROS_DOMAIN_ID"] = os.environ.get("GT_TEST_DOMAIN_ID", str(100 + (os.getpid() * 7 + int(time.time() * 1000)) % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from gt_ident.bag.reader import read_bag  # noqa: E402
from gt_interfaces.msg import ControllerStatus, Excitation, OuterLoopCommand, SimTruth, TurbineSignals  # noqa: E402
from launcher import Graph, NodeSpec  # noqa: E402
from rosharness import launch_graph  # noqa: E402

SECONDS = 5.0
RATES = tuple(int(x) for x in os.environ.get("GT_BENCH_RATES", "10,25,50,100,200,400,800").split(","))
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
TOPICS = {"/gt/signals": TurbineSignals, "/gt/excitation": Excitation, "/gt/truth": SimTruth,
          "/gt/outer_loop": OuterLoopCommand, "/gt/control/status": ControllerStatus}


_DOUBLES = {cls: [n for n, t in cls.get_fields_and_field_types().items() if t == "double"] for cls in TOPICS.values()}


def _fill(msg, k: int, t: float, rng) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t % 1.0) * 1e9)) % 1_000_000_000
    msg.header.frame_id = "unit1"
    if hasattr(msg, "sample_index"):
        msg.sample_index = k
    for name, v in zip(_DOUBLES[type(msg)], rng.normal(size=len(_DOUBLES[type(msg)]))):
        setattr(msg, name, float(v))
    if isinstance(msg, ControllerStatus):
        msg.sigma = [1.0, 1.0]
        msg.command = [float(k % 7), 0.0]
        msg.reason = "active"


def drain(node: Node, n: int, quiet_s: float = 2.5, limit_s: float = 30.0) -> None:
    """Wait until the recorder's /diagnostics count of every topic reaches n, or stops growing for quiet_s."""
    from rclpy.executors import SingleThreadedExecutor

    counts: dict[str, int] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.endswith("recorder"):
                for kv in st.values:
                    if kv.key.startswith("count "):
                        counts[kv.key[6:]] = int(kv.value)

    sub = node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    last, last_change, end = -1, time.monotonic(), time.monotonic() + limit_s
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
        total = sum(counts.get(t, 0) for t in TOPICS)
        if all(counts.get(t, 0) >= n for t in TOPICS):
            break
        if total != last:
            last, last_change = total, time.monotonic()
        elif time.monotonic() - last_change > quiet_s:
            break
    ex.remove_node(node)
    ex.shutdown()
    node.destroy_subscription(sub)


def run_rate(k: int, node: Node, pubs: dict, diag, folder: Path) -> dict:
    rng = np.random.default_rng(k)
    msgs = {t: cls() for t, cls in TOPICS.items()}
    bag = folder / f"rate_{k}"
    g = Graph(namespace="/gt", use_sim_time=False, nodes=(
        NodeSpec("recorder", "gt_ident", "recorder", ("recorder.yaml",), (("output", str(bag)),)),))
    with launch_graph(g):
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not all(p.get_subscription_count() >= 1 for p in pubs.values()):
            time.sleep(0.05)
        time.sleep(0.5)
        n = int(SECONDS * 10 * k)
        period = 1.0 / (10 * k)
        t0 = time.monotonic()
        next_diag = t0
        for i in range(n):
            target = t0 + i * period
            now = time.monotonic()
            if target > now:
                time.sleep(target - now)
            for t, m in msgs.items():
                _fill(m, i, i * 0.1, rng)
                pubs[t].publish(m)
            if now >= next_diag:
                d = DiagnosticArray()
                diag.publish(d)
                next_diag += 1.0
        wall = time.monotonic() - t0
        drain(node, n)
    c = read_bag(bag)
    lost = {}
    for t in TOPICS:
        s = c.stream(t, "unit1")
        if s.index is None:          # ControllerStatus has no sample index: count its rows
            lost[t] = n - len(s)
        else:
            lost[t] = n - len(set(s.index.tolist()) & set(range(n)))
    size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    total = sum(len(s) for s in c.streams)
    return {"rate_x": k, "target_msgs_per_s": 10 * k * len(TOPICS), "achieved_msgs_per_s": n * len(TOPICS) / wall,
            "publisher_kept_rate": wall <= SECONDS * 1.1, "lost": sum(lost.values()), "lost_per_topic": lost,
            "bag_bytes": size, "messages": total, "bytes_per_msg": size / max(total, 1),
            "bag_losses": [x.describe() for x in c.losses]}


def main() -> int:
    rclpy.init()
    node = Node("bench_record_pub")
    pubs = {t: node.create_publisher(cls, t, QOS) for t, cls in TOPICS.items()}
    diag = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    results = []
    best = None
    with tempfile.TemporaryDirectory() as tmp:
        for k in RATES:
            r = run_rate(k, node, pubs, diag, Path(tmp))
            results.append(r)
            print(json.dumps(r), flush=True)
            if r["lost"] == 0 and r["publisher_kept_rate"]:
                best = r
            else:
                break
    node.destroy_node()
    rclpy.shutdown()
    out = {"max_lossless_rate_x": best["rate_x"] if best else 0,
           "max_lossless_msgs_per_s": round(best["achieved_msgs_per_s"], 1) if best else 0,
           "bytes_per_msg": round(best["bytes_per_msg"], 2) if best else None,
           "first_failing_run": (None if best is results[-1] else
                                 {k: results[-1][k] for k in ("rate_x", "lost", "publisher_kept_rate", "achieved_msgs_per_s")}),
           "seconds_per_rate": SECONDS, "topics": list(TOPICS), "goal_rate_x": 50,
           "runs": [{k: r[k] for k in ("rate_x", "lost", "achieved_msgs_per_s", "bytes_per_msg")} for r in results]}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
