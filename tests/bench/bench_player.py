"""Benchmark of the player node: memory independent of the bag's length, and delivery to a slow reader.

    source ros2_ws/env.sh && python tests/bench/bench_player.py     (from the repo root)

1. Peak RSS: the player (its own process, as in the graph) replays a bag of ``N_SHORT`` TurbineSignals
   messages and one 10x longer as fast as it can (``rate 0``, recorded QoS, nobody listening); peak RSS
   is the process's ``ru_maxrss`` at exit (process start included, identical for both).
2. Delivery: a slow reliable KEEP_ALL subscriber (its callback takes ``SLOW_S`` per message) in this
   process; the player replays ``N_DELIVER`` messages at ``rate 0`` in ``reliable_ack`` mode; every
   ``sample_index`` received is counted.  For contrast the same with the recorded QoS (keep last 1000).

Last stdout line, one JSON object: ``rss_mb_short``, ``rss_mb_long``, ``rss_ratio`` (goal <= 1.3),
``delivered_fraction`` (reliable_ack, goal 1.0), ``delivered_fraction_recorded_qos``, timings.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "gt_ident", ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))
os.environ["ROS_DOMAIN_ID"] = os.environ.get("GT_TEST_DOMAIN_ID", str(100 + (os.getpid() * 7 + int(time.time() * 1000)) % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from spinning import spin_in_thread  # noqa: E402
from gt_ident.bag.format import DEFAULT_QOS, BagWriter, TopicSpec, message_definition  # noqa: E402

N_SHORT = int(os.environ.get("GT_BENCH_PLAYER_N", "30000"))
N_DELIVER = 3000
SLOW_S = 0.001
SIG = "gt_interfaces/msg/TurbineSignals"
PREFIXES = [ROOT / "ros2_ws" / "install" / "gt_interfaces", ROOT / ".venv"]
RUN = ("import resource, sys\n"
       "from gt_ident.bag.player import main\n"
       "rc = main(sys.argv[1:])\n"
       "print('MAXRSS_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
       "sys.exit(rc)\n")


def make_bag(folder: Path, n: int) -> Path:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg((ROOT / "gt_interfaces/msg/TurbineSignals.msg").read_text(), SIG))
    T, H, S = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"], ts.types[SIG]
    with BagWriter(folder, chunk_size=64 * 1024, max_bytes=8 << 20, metadata_period_s=0) as w:
        w.add_topic(TopicSpec("/gt/signals", SIG, (DEFAULT_QOS,), definition=message_definition(SIG, PREFIXES)))
        for k in range(n):
            sec, nsec = divmod(k * 100_000_000, 1_000_000_000)
            m = S(header=H(stamp=T(sec=sec, nanosec=nsec), frame_id="unit1"), sample_index=k, sample_period_s=0.1,
                  load_fraction=0.5, n_gp_pct=100.0 + k * 1e-6, speed_ref_pct=100.0, t5_k=800.0, t5_ref_k=800.0,
                  p2_kpa=1000.0, fuel_demand_pct=50.0, vigv_cmd_deg=30.0, load_power_mw=7.0,
                  lube_oil_pressure_kpa=250.0, t_brg23_k=330.0 + (k % 17), t_gpthrust_k=340.0)
            w.write("/gt/signals", k * 100_000_000, bytes(ts.serialize_cdr(m, SIG)))
    return folder


def run_player(bag: Path, **params) -> tuple[float, float, str]:
    """(peak RSS MB, wall s, stderr tail) of one player process."""
    args = ["--ros-args", "-r", "__ns:=/gt", "-p", f"bag:={bag}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", RUN, *args], capture_output=True, text=True, timeout=900,
                         env={**os.environ, "PYTHONPATH": f"{ROOT / 'gt_ident'}:{os.environ.get('PYTHONPATH', '')}"})
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"player exited {out.returncode}: {out.stderr[-2000:]}")
    kb = next(int(line.split()[1]) for line in out.stderr.splitlines() if line.startswith("MAXRSS_KB"))
    return kb / 1024, wall, out.stderr[-500:]


def delivered(bag: Path, mode: str) -> tuple[float, float]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from gt_interfaces.msg import TurbineSignals

    got: set[int] = set()

    def slow(m: TurbineSignals) -> None:
        got.add(int(m.sample_index))
        time.sleep(SLOW_S)

    rclpy.init()
    node = rclpy.create_node("bench_player_reader")
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(TurbineSignals, "/gt/signals", slow, qos)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop_spinning = spin_in_thread(ex, 0.05)
    try:
        _, wall, _ = run_player(bag, rate=0.0, qos_mode=mode, min_subscribers=1, wait_timeout_s=30.0, start_delay_s=1.0,
                                publish_clock=False)
        last, t_end = -1, time.monotonic() + 30.0
        while time.monotonic() < t_end and len(got) < N_DELIVER:       # the reader may still be working
            time.sleep(0.5)
            if len(got) == last:
                break
            last = len(got)
    finally:
        stop_spinning()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown()
    return len(got & set(range(N_DELIVER))) / N_DELIVER, wall


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        short = make_bag(Path(tmp) / "short", N_SHORT)
        long = make_bag(Path(tmp) / "long", 10 * N_SHORT)
        small = make_bag(Path(tmp) / "deliver", N_DELIVER)
        size = {b.name: sum(f.stat().st_size for f in b.glob("*.mcap")) for b in (short, long)}
        rss_s, wall_s, _ = run_player(short, rate=0.0, start_delay_s=0.0)
        rss_l, wall_l, _ = run_player(long, rate=0.0, start_delay_s=0.0)
        frac_ack, wall_ack = delivered(small, "reliable_ack")
        frac_rec, wall_rec = delivered(small, "recorded")
    out = {"rss_mb_short": round(rss_s, 1), "rss_mb_long": round(rss_l, 1), "rss_ratio": round(rss_l / rss_s, 3),
           "delivered_fraction": round(frac_ack, 4), "delivered_fraction_recorded_qos": round(frac_rec, 4),
           "messages_short": N_SHORT, "messages_long": 10 * N_SHORT, "bag_mb_short": round(size["short"] / 2**20, 1),
           "bag_mb_long": round(size["long"] / 2**20, 1), "play_s_short": round(wall_s, 2), "play_s_long": round(wall_l, 2),
           "deliver_messages": N_DELIVER, "slow_reader_s_per_msg": SLOW_S, "deliver_s_ack": round(wall_ack, 2),
           "deliver_s_recorded": round(wall_rec, 2), "goal_rss_ratio": 1.3, "goal_delivered_fraction": 1.0}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
