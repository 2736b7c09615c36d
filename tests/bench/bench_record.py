"""Benchmark of the recorder node: highest lossless rate over real DDS.

    source ros2_ws/env.sh && python tests/bench/bench_record.py     (from the repo root)

Publishers in this process stand in for the whole /gt graph running k x faster than real time, each
with the type, QoS and rate of the live node: the five per-sample topics (signals, excitation, truth at
depth 10000; outer_loop at 10000 and control/status at 1000, both transient-local, `gt_ros.qos`)
and ``/clock`` (depth 1000) at k x 10 Hz; ``/diagnostics`` from three nodes (depth 100, transient-local)
at k x 1 Hz (the live nodes publish it at ~1 Hz of wall time: this is k times more); the latched verdicts
``/gt/ident/valve_health`` and ``/gt/ident/hammerstein`` (depth 20, transient-local) and
``/gt/ident/plant`` (depth 20, transient-local) at k / 20 s -- ten times the live rate of one per window,
so a 5 s run has some.  The publishers are new for each k (a transient-local one would hand the next
recorder the last run's history).  They run for ``SECONDS`` wall seconds; the recorder runs as its own process (project
launcher, in /gt, as in the graph) and is stopped with SIGINT; the bag is read back with
`gt_ident.bag.reader`: every (topic, sample_index) of the per-sample topics is checked, every other
topic is counted.  k goes up until a message of any topic is lost or the publisher cannot hold the rate.

Last stdout line, one JSON object: ``max_lossless_rate_x_all_topics`` (largest k with zero loss on
every topic; goal >= 50), ``max_lossless_rate_x`` (the same over the five per-sample topics only),
``bytes_per_msg`` (bag bytes / messages at that k, zstd chunks), ``recorder_cpu_us_per_msg_at_goal`` (the
recorder process's CPU per message sent at 50x, from /proc), per-k details.

``GT_BENCH_DEPTHS=deep`` gives every non-latched publisher a depth of at least 1000 (what the live nodes
would need so that a recorder stalled for a moment -- a loaded machine -- loses nothing: depth 10 is
20 ms at 50 x 10 Hz); the default ``live`` uses the live nodes' depths.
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

from gt_ident.bag.reader import index_bag, read_bag  # noqa: E402
from gt_interfaces.msg import (ControllerStatus, Excitation, GeneralizedPlant, HammersteinModel,  # noqa: E402
                               OuterLoopCommand, SimTruth, TurbineSignals, ValveHealth)
from rosgraph_msgs.msg import Clock  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from launcher import Graph, NodeSpec  # noqa: E402
from rosharness import launch_graph  # noqa: E402
from timing import cpu_s  # noqa: E402

SECONDS = 5.0
GOAL_X = 50          # the rate the recorder must record without loss (x the /gt load)
RATES = tuple(int(x) for x in os.environ.get("GT_BENCH_RATES", "10,25,50,100,200,400,800").split(","))

DEPTHS = os.environ.get("GT_BENCH_DEPTHS", "live")


def _qos(depth: int, latched: bool = False) -> QoSProfile:
    if DEPTHS == "deep" and not latched:
        depth = max(depth, 1000)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# per-sample topics: (type, publisher depth of the live node, transient-local)
TOPICS = {"/gt/signals": (TurbineSignals, 10000, False), "/gt/excitation": (Excitation, 10000, False),
          "/gt/truth": (SimTruth, 10000, False), "/gt/outer_loop": (OuterLoopCommand, 10000, True),
          "/gt/control/status": (ControllerStatus, 1000, True)}
# the others: (type, depth, transient-local, messages per simulated second per publisher, publishers)
SPARSE = {"/clock": (Clock, 1000, False, 10.0, 1), "/diagnostics": (DiagnosticArray, 100, True, 1.0, 3),
          "/gt/ident/valve_health": (ValveHealth, 20, True, 1 / 20, 1),
          "/gt/ident/hammerstein": (HammersteinModel, 20, True, 1 / 20, 1),
          "/gt/ident/plant": (GeneralizedPlant, 20, True, 1 / 20, 1)}


_DOUBLES = {cls: [n for n, t in cls.get_fields_and_field_types().items() if t == "double"] for cls, _, _ in TOPICS.values()}


POOL = 64


def _stamp(msg, k: int, t: float) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t % 1.0) * 1e9)) % 1_000_000_000
    if hasattr(msg, "sample_index"):
        msg.sample_index = k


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


def drain(node: Node, expect: dict[str, int], quiet_s: float = 2.5, limit_s: float = 30.0) -> None:
    """Wait until the recorder's /diagnostics count of every topic reaches its expected count, or stops
    growing for quiet_s."""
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
        total = sum(counts.get(t, 0) for t in expect)
        if all(counts.get(t, 0) >= n for t, n in expect.items()):
            break
        if total != last:
            last, last_change = total, time.monotonic()
        elif time.monotonic() - last_change > quiet_s:
            break
    ex.remove_node(node)
    ex.shutdown()
    node.destroy_subscription(sub)


def _sparse_message(topic: str, cls, i: int, pub: int, t: float):
    m = cls()
    if hasattr(m, "header"):
        m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t % 1.0) * 1e9)) % 1_000_000_000
    if topic == "/clock":
        m.clock.sec, m.clock.nanosec = int(t), int(round((t % 1.0) * 1e9)) % 1_000_000_000
    elif topic == "/diagnostics":
        m.status = [DiagnosticStatus(name=f"/gt/node{pub}: bench", message=f"sample {i}")]   # in the recorder's unit
    elif hasattr(m, "window_end"):
        m.window_end = i                   # unique per run (see run_rate): a latched one of the last run is not counted
    return m


def _schedule(k: int, n: int) -> dict[int, list[tuple[str, int, int]]]:
    """Step i -> the sparse messages (topic, index, publisher) due at it (k x faster than real time)."""
    due: dict[int, list[tuple[str, int, int]]] = {}
    for topic, (_, _, _, per_s, npub) in SPARSE.items():
        every = 10.0 / per_s                      # samples of 10 Hz between messages
        for j in range(int(n / every)):
            for p in range(npub):
                due.setdefault(int(j * every), []).append((topic, j, p))
    return due


def _publishers(node: Node) -> tuple[dict, dict]:
    pubs = {t: node.create_publisher(cls, t, _qos(depth, tl)) for t, (cls, depth, tl) in TOPICS.items()}
    # one node per diagnostics publisher is not needed: three writers on one topic behave as three nodes'
    sparse = {t: [node.create_publisher(cls, t, _qos(depth, tl)) for _ in range(npub)]
              for t, (cls, depth, tl, _, npub) in SPARSE.items()}
    return pubs, sparse


def run_rate(k: int, node: Node, folder: Path) -> dict:
    pubs, sparse = _publishers(node)
    try:
        return _run_rate(k, node, pubs, sparse, folder)
    finally:
        for p in list(pubs.values()) + [p for ps in sparse.values() for p in ps]:
            node.destroy_publisher(p)


def _run_rate(k: int, node: Node, pubs: dict, sparse: dict, folder: Path) -> dict:
    rng = np.random.default_rng(k)
    # a pool of messages with noisy values per topic (filling every field of every message would make
    # this publisher, not the recorder, the bottleneck); each publish sets its stamp and sample index
    pool = {t: [cls() for _ in range(POOL)] for t, (cls, _, _) in TOPICS.items()}
    for t, ms in pool.items():
        for j, m in enumerate(ms):
            _fill(m, j, 0.0, rng)
    bag = folder / f"rate_{k}"
    g = Graph(namespace="/gt", use_sim_time=False, nodes=(
        NodeSpec("recorder", "gt_ident", "recorder", ("recorder.yaml",), (("output", str(bag)),)),))
    n = int(SECONDS * 10 * k)
    due = _schedule(k, n)
    sent = {t: 0 for t in SPARSE}
    with launch_graph(g) as run:
        pid = run.launcher.running[0].proc.pid
        deadline = time.monotonic() + 20.0
        everyone = list(pubs.values()) + [p for ps in sparse.values() for p in ps]
        while time.monotonic() < deadline and not all(p.get_subscription_count() >= 1 for p in everyone):
            time.sleep(0.05)
        time.sleep(0.5)
        period = 1.0 / (10 * k)
        cpu0 = cpu_s(pid)
        t0 = time.monotonic()
        for i in range(n):
            target = t0 + i * period
            now = time.monotonic()
            if target > now:
                time.sleep(target - now)
            for t, ms in pool.items():
                m = ms[i % POOL]
                _stamp(m, i, i * 0.1)
                pubs[t].publish(m)
            for topic, j, p in due.get(i, ()):
                sparse[topic][p].publish(_sparse_message(topic, SPARSE[topic][0], k * 1_000_000 + j, p, i * 0.1))
                sent[topic] += 1
        wall = time.monotonic() - t0
        drain(node, {**{t: n for t in TOPICS}, **sent})
        cpu = cpu_s(pid) - cpu0
    c = read_bag(bag, topics=list(TOPICS))
    counts = {t: i.message_count for t, i in index_bag(bag).topics.items()}
    lost = {}
    for t in TOPICS:
        s = c.stream(t, "unit1")
        if s.index is None:          # ControllerStatus has no sample index: its stamps (i * 0.1 s)
            lost[t] = n - len(set(np.round(s.t * 10.0).astype(np.int64).tolist()) & set(range(n)))
        else:
            lost[t] = n - len(set(s.index.tolist()) & set(range(n)))
    # /clock and /diagnostics: the recorder's own /diagnostics are in the bag too
    own_diag = sum(1 for st in _diag_names(bag) if st.endswith("recorder"))
    lost_sparse = {t: sent[t] - (counts.get(t, 0) - (own_diag if t == "/diagnostics" else 0)) for t in SPARSE}
    for t in SPARSE:                       # verdicts: the window_end values of this run that are missing
        if hasattr(SPARSE[t][0](), "window_end") and counts.get(t):
            got = set(read_bag(bag, topics=[t]).stream(t).signal("window_end").astype(np.int64).tolist())
            lost_sparse[t] = len({k * 1_000_000 + j for j in range(sent[t])} - got)
    size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    total = sum(counts.values())
    return {"rate_x": k, "target_msgs_per_s": round((n * len(TOPICS) + sum(sent.values())) / SECONDS),
            "achieved_msgs_per_s": (n * len(TOPICS) + sum(sent.values())) / wall,
            "publisher_kept_rate": wall <= SECONDS * 1.1, "lost": sum(lost.values()), "lost_per_topic": lost,
            "lost_all_topics": sum(lost.values()) + sum(abs(v) for v in lost_sparse.values()),
            "lost_sparse": lost_sparse, "sent_sparse": sent,
            "bag_bytes": size, "messages": total, "bytes_per_msg": size / max(total, 1),
            "recorder_cpu_us_per_msg": 1e6 * cpu / max(n * len(TOPICS) + sum(sent.values()), 1),
            "bag_losses": [x.describe() for x in c.losses]}


def _diag_names(bag: Path) -> list[str]:
    """Status names of the /diagnostics arrays in the bag (first status of each)."""
    from rclpy.serialization import deserialize_message

    from gt_ident.bag.reader import index_bag as _ix, stream_messages

    arrays = (deserialize_message(m.data, DiagnosticArray) for m in stream_messages(_ix(bag), ["/diagnostics"]))
    return [a.status[0].name if a.status else "" for a in arrays]


def main() -> int:
    rclpy.init()
    node = Node("bench_record_pub")
    results = []
    best = best_all = None
    alive, alive_all = True, True            # every lower rate so far lossless (per-sample topics / all topics)
    with tempfile.TemporaryDirectory() as tmp:
        for k in RATES:
            r = run_rate(k, node, Path(tmp))
            results.append(r)
            print(json.dumps(r), flush=True)
            alive = alive and r["publisher_kept_rate"] and r["lost"] == 0
            alive_all = alive_all and r["publisher_kept_rate"] and r["lost_all_topics"] == 0
            best = r if alive else best
            best_all = r if alive_all else best_all
            if not alive and not alive_all:
                break
    node.destroy_node()
    rclpy.shutdown()
    fail = next((r for r in results if r["lost_all_topics"] or not r["publisher_kept_rate"]), None)
    out = {"max_lossless_rate_x_all_topics": best_all["rate_x"] if best_all else 0,
           "max_lossless_rate_x": best["rate_x"] if best else 0,
           "max_lossless_msgs_per_s": round(best_all["achieved_msgs_per_s"], 1) if best_all else 0,
           "bytes_per_msg": round(best_all["bytes_per_msg"], 2) if best_all else None,
           "first_failing_run": None if fail is None else {
               k: fail[k] for k in ("rate_x", "lost_per_topic", "lost_sparse", "publisher_kept_rate", "achieved_msgs_per_s")},
           "seconds_per_rate": SECONDS, "topics": list(TOPICS) + list(SPARSE), "goal_rate_x": GOAL_X,
           "publisher_depths": DEPTHS, "load_average_1min": round(os.getloadavg()[0], 1),
           "recorder_cpu_us_per_msg_at_goal": next((round(r["recorder_cpu_us_per_msg"], 1) for r in results
                                                    if r["rate_x"] == GOAL_X), None),
           "runs": [{k: r[k] for k in ("rate_x", "lost", "lost_all_topics", "achieved_msgs_per_s", "bytes_per_msg",
                                       "recorder_cpu_us_per_msg")} for r in results]}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
