"""What the simulator's memory does when a reliable reader is killed (-9): Python or DDS, and what bounds it.

    source ros2_ws/env.sh && python tests/bench/bench_sim_memory.py [--kills 4] [--period 20] [--rtf 20]
                                                                     [--variants volatile,nokill,...]

For each variant a child process hosts gt_sim's node in-process with `tracemalloc` on (Python's own
allocations) next to its RSS (everything: Python + the DDS middleware's C++ heap); it runs free at
``--rtf`` x real time at 10 Hz, one reader process stays subscribed all along (as ident / control do),
and a second reader -- subscribed like the recorder to ``/gt/signals``, ``/gt/excitation``, ``/gt/truth``,
``/clock`` and ``/diagnostics`` (reliable, volatile) -- is started, killed with SIGKILL after ``--period``
wall seconds, and started again, ``--kills`` times.  Samples every 0.25 s: RSS, traced Python memory, the
number of matched ``/gt/signals`` readers (a killed one stays matched until its participant's lease
expires) .

Variants (the sim's per-sample writers / the readers' participants):
  ``volatile``  the shipped profile (`gt_sim.node.SIGNAL_QOS`) and default Fast-DDS participants;
  ``nokill``    the same, the second reader never killed (the baseline);
  ``depth1000`` the per-sample writers keep the last 1000 instead of 10000;
  ``lease``     the readers' participants announce a 3 s lease (``ros2_ws/fastdds_short_lease.xml``, 1 s
                announcements) instead of Fast-DDS's 20 s;
  ``trim``      as ``volatile``, and glibc's ``malloc_trim(0)`` after each cycle (what is freed but kept by
                the allocator goes back to the system: RSS that then drops was not leaked).

Last stdout line, one JSON object per variant: ``rss_mb_first_kill`` (RSS after the first kill cycle
minus before it), ``rss_mb_per_kill`` (least-squares slope of the RSS at the end of each later kill cycle
over the kills: 0 when the first kill's growth is a ceiling, not a leak), ``traced_mb_per_kill`` (the same
for tracemalloc), ``rss_mb_start`` / ``rss_mb_end``, ``dead_reader_matched_s`` (median wall seconds a killed
reader stayed matched), plus ``load_average_1min``.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from spinning import spin_in_thread

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PAGE = os.sysconf("SC_PAGE_SIZE")

READER = r"""
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from gt_interfaces.msg import Excitation, SimTruth, TurbineSignals
rclpy.init()
n = Node(sys.argv[1])
q = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
for cls, topic in ((TurbineSignals, "/gt/signals"), (Excitation, "/gt/excitation"), (SimTruth, "/gt/truth"),
                   (Clock, "/clock"), (DiagnosticArray, "/diagnostics")):
    n.create_subscription(cls, topic, lambda m: None, q, raw=True)
print("reader up", flush=True)
rclpy.spin(n)
"""

LEASE_XML = ROOT / "ros2_ws" / "fastdds_short_lease.xml"   # lease 3 s, announcements every 1 s


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * PAGE / 2**20


def _slope(y: list[float]) -> float:
    import numpy as np

    if len(y) < 3:
        return float("nan")
    x = np.arange(len(y), dtype=float)
    return round(float(np.polyfit(x[1:], np.asarray(y[1:], dtype=float), 1)[0]), 3)


def _die_with_parent() -> None:
    import ctypes

    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _reader(name: str, env: dict) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", READER, name], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True, preexec_fn=_die_with_parent)
    p.stdout.readline()   # "reader up" (or EOF if it died)
    return p


def _kill(p: subprocess.Popen) -> None:
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait(timeout=10)


def child(variant: str, kills: int, period: float, rtf: float) -> dict:
    """One variant: the sim node in this process, readers in others (see module docstring)."""
    import tracemalloc

    tracemalloc.start(1)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions

    import gt_sim.node as sim_node

    if variant == "depth1000":
        q = sim_node.SIGNAL_QOS
        sim_node.SIGNAL_QOS = QoSProfile(history=q.history, depth=1000, reliability=q.reliability,
                                         durability=q.durability)
    env = dict(os.environ)
    if variant == "lease":
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(LEASE_XML)
    rclpy.init(args=["--ros-args", "-r", "__ns:=/gt", "-p", f"real_time_factor:={rtf}", "-p", "rate_hz:=10.0"],
               signal_handler_options=SignalHandlerOptions.NO)
    node = sim_node.SimNode()
    ex = EventsExecutor()
    ex.add_node(node)
    stop_spinning = spin_in_thread(ex, 0.1)
    node.start()
    trace: list[tuple[float, float, float, int]] = []   # (wall, rss MB, traced MB, matched /gt/signals readers)
    sampler_stop = threading.Event()

    def sample() -> None:
        while not sampler_stop.wait(0.25):
            trace.append((time.monotonic(), rss_mb(), tracemalloc.get_traced_memory()[0] / 2**20,
                          node.pub_signals.get_subscription_count()))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    keep = _reader("mem_keep", env)
    ends, traced_ends, matched_s, kill_walls = [], [], [], []
    t_origin = time.monotonic()
    try:
        time.sleep(5.0)
        ends.append(rss_mb())
        traced_ends.append(tracemalloc.get_traced_memory()[0] / 2**20)
        for i in range(kills):
            r = _reader(f"mem_victim{i}", env)
            time.sleep(period)
            t_kill = time.monotonic()
            kill_walls.append(round(t_kill - t_origin, 2))
            if variant != "nokill":
                _kill(r)
            else:
                r.send_signal(signal.SIGINT)
                r.wait(timeout=10)
            n0 = len(trace)
            # the dead reader leaves the match when its lease expires (or at once after a clean exit)
            while time.monotonic() - t_kill < 60.0 and not (len(trace) > n0 and trace[-1][3] <= 1):
                time.sleep(0.1)
            matched_s.append(round(time.monotonic() - t_kill, 2))
            time.sleep(2.0)
            if variant == "trim":
                import ctypes

                ctypes.CDLL("libc.so.6").malloc_trim(0)
            ends.append(rss_mb())
            traced_ends.append(tracemalloc.get_traced_memory()[0] / 2**20)
    finally:
        _kill(keep)
        sampler_stop.set()
        stop_spinning()
        node.shutdown()
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    matched_s.sort()
    every = max(1, len(trace) // 600)
    curve = [(round(w - t_origin, 2), round(r, 2), round(tm, 3)) for w, r, tm, _ in trace[::every]]
    return {"curve": curve, "kills_at_s": kill_walls,"variant": variant, "kills": kills, "period_s": period, "rtf": rtf,
            "rss_mb_first_kill": round(ends[1] - ends[0], 2) if len(ends) > 1 else None,
            "rss_mb_per_kill": _slope(ends), "traced_mb_per_kill": _slope(traced_ends),
            "rss_mb_start": round(ends[0], 1), "rss_mb_end": round(ends[-1], 1),
            "traced_mb_start": round(traced_ends[0], 2), "traced_mb_end": round(traced_ends[-1], 2),
            "rss_mb_max": round(max(r for _, r, _, _ in trace), 1),
            "dead_reader_matched_s": matched_s[len(matched_s) // 2] if matched_s else None,
            "rss_cycle_ends": [round(x, 1) for x in ends], "sim_summary": node.summary()}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kills", type=int, default=4)
    ap.add_argument("--period", type=float, default=20.0)
    ap.add_argument("--rtf", type=float, default=20.0)
    ap.add_argument("--variants", default="volatile,nokill,depth1000,lease,trim")
    ap.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "gt_sim_memory"), help="folder of the plot")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.child, a.kills, a.period, a.rtf)), flush=True)
        return {}
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = env.get("GT_TEST_DOMAIN_ID", env.get("ROS_DOMAIN_ID", "0"))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    out: dict = {}
    for v in a.variants.split(","):
        print(f"variant {v} ...", file=sys.stderr, flush=True)
        p = subprocess.run([sys.executable, __file__, "--child", v, "--kills", str(a.kills), "--period",
                            str(a.period), "--rtf", str(a.rtf)], env=env, capture_output=True, text=True,
                           timeout=120 + a.kills * (a.period + 70))
        lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
        out[v] = json.loads(lines[-1]) if lines else {"failed": p.returncode, "stderr": p.stderr[-1500:]}
        print(json.dumps({k: x for k, x in out[v].items() if k != "curve"}), file=sys.stderr, flush=True)
    out["load_average_1min"] = round(os.getloadavg()[0], 1)
    out["plot"] = plot(out, Path(a.out))
    for v in out.values():
        if isinstance(v, dict):
            v.pop("curve", None)
    return out


def plot(out: dict, folder: Path) -> str:
    """sim_memory.png: growth of the sim's RSS (top) and of its traced Python memory (bottom) since the
    first kill, per variant, over wall seconds since that kill; the kills marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = {k: v for k, v in out.items() if isinstance(v, dict) and v.get("curve") and v.get("kills_at_s")}
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    colors = {"volatile": "tab:red", "nokill": "tab:grey", "depth1000": "tab:blue", "lease": "tab:green",
              "trim": "tab:purple"}
    for name, r in runs.items():
        t, rss, traced = (np.asarray(x, dtype=float) for x in zip(*r["curve"]))
        k0 = r["kills_at_s"][0]
        i0 = int(np.searchsorted(t, k0))
        c = colors.get(name, "black")
        top.plot(t - k0, rss - rss[i0], color=c, label=f"{name} (first kill {r['rss_mb_first_kill']:+.1f} MB, "
                 f"dead reader matched {r['dead_reader_matched_s']:.0f} s)")
        bottom.plot(t - k0, traced - traced[i0], color=c, label=name)
        for k in r["kills_at_s"] if name == "volatile" else []:
            for ax in (top, bottom):
                ax.axvline(k - k0, color="tab:red", lw=0.6, ls="--")
    top.set_ylabel("RSS growth [MB]")
    bottom.set_ylabel("Python (tracemalloc) [MB]")
    bottom.set_xlabel("wall seconds since the first kill -9 of a reliable reader (dashed: the kills of 'volatile')")
    top.set_title("gt_sim memory while a reliable reader is killed and restarted (10 Hz at 20x)")
    top.legend(fontsize=7)
    bottom.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "sim_memory.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


if __name__ == "__main__":
    r = main()
    if r:
        print(json.dumps(r))
