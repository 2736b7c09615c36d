"""Benchmark: does an open dashboard page cost the graph anything? (issue 18)

    python tests/bench/bench_dashboard.py        (after `source ros2_ws/env.sh`; GT_BENCH_SIM_S=1800 by default)

The graph of `bench_loop` (sim + ident + control in lockstep, as fast as possible, chapter-3 excitation on)
is run for the same simulated time twice per round, without and with the dashboard node and a headless
Chromium page open on it that refreshes every second (the default `update_ms`), alternating the order over ``k`` rounds (median of k
reported). The browser stands in for an operator's machine: it runs at SCHED_IDLE on the same two cores
(GT_BENCH_NICE_BROWSER=0: at normal priority); the dashboard node runs at its default ``cpu_priority``. Last stdout line, one JSON object:
  latency_p99_ms_without / latency_p99_ms_with   sim -> outer-loop command round trip (goal: within 10 %)
  rtf_without / rtf_with                         simulated / wall seconds
  lost                                           /gt/signals samples a reliable probe missed with the page open
  page_rows                                      rows the page's signal source held at the end (> 0: it was live)
"""
from __future__ import annotations

import json
import os
import socket
import statistics
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from graph_bench import run_graph  # noqa: E402

NICE_BROWSER = os.environ.get("GT_BENCH_NICE_BROWSER", "1") != "0"
SIM = {"real_time_factor": 0.0, "lockstep": True, "min_subscribers": 2, "min_excitation_subscribers": 1,
       "excitation_r_e_amp_pct": 4.0}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _page(url: str, stop: threading.Event, out: dict) -> None:
    from browser import browser_page, chromium_path, rows

    if NICE_BROWSER:     # the browser stands in for an operator's machine: it gets only idle CPU here
        os.sched_setscheduler(threading.get_native_id(), os.SCHED_IDLE, os.sched_param(0))  # Chromium inherits it
    path = chromium_path()
    if path is None:
        out["error"] = "no chromium"
        return
    with browser_page(path) as page:
        deadline = time.monotonic() + 120
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                page.goto(url, timeout=10000)
                break
            except Exception:        # noqa: BLE001 - the node may not serve yet
                time.sleep(0.5)
        while not stop.is_set():
            try:
                out["rows"] = rows(page, "src_signals")
            except Exception:        # noqa: BLE001 - the page is still loading
                pass
            time.sleep(1.0)


def run(with_dashboard: bool, sim_s: float) -> dict:
    params = dict(SIM, duration_s=sim_s)
    extra: tuple[dict, ...] = ()
    page: dict = {}
    stop = threading.Event()
    th = None
    if with_dashboard:
        port = _free_port()
        extra = ({"name": "dashboard", "package": "gt_ident", "executable": "dashboard", "params": ["dashboard.yaml"],
                  "parameters": {"port": port}},)
        th = threading.Thread(target=_page, args=(f"http://127.0.0.1:{port}/", stop, page), daemon=True)
        th.start()
    try:
        s = run_graph(params, timeout=1800, probe=True, extra_nodes=extra)
    finally:
        stop.set()
        if th is not None:
            th.join(30)
    return {"p99": s["latency_p99_ms"], "p50": s["latency_p50_ms"], "lost": s["lost"], "rtf": s["rtf"],
            "rows": page.get("rows", 0), "page_error": page.get("error")}


def main() -> dict:
    sim_s = float(os.environ.get("GT_BENCH_SIM_S", "1800"))
    k = int(os.environ.get("GT_BENCH_ROUNDS", "2"))
    without, with_ = [], []
    for i in range(k):
        order = (False, True) if i % 2 == 0 else (True, False)
        for flag in order:
            (with_ if flag else without).append(run(flag, sim_s))
    med = lambda xs, key: statistics.median(x[key] for x in xs)  # noqa: E731
    p_without, p_with = med(without, "p99"), med(with_, "p99")
    return {"latency_p99_ms_without": round(p_without, 3), "latency_p99_ms_with": round(p_with, 3),
            "latency_p99_ratio": round(p_with / p_without, 3) if p_without > 0 else None,
            "latency_p50_ms_without": round(med(without, "p50"), 3), "latency_p50_ms_with": round(med(with_, "p50"), 3),
            "rtf_without": round(med(without, "rtf"), 1), "rtf_with": round(med(with_, "rtf"), 1),
            "lost": int(max(x["lost"] for x in with_ + without)), "page_rows": int(min(x["rows"] for x in with_)),
            "page_errors": sorted({str(x["page_error"]) for x in with_ if x["page_error"]}),
            "sim_s": sim_s, "rounds": k, "timing": "median over rounds, order alternated; p99 of the sim's own "
                                                    "round-trip latencies over the whole run"}


if __name__ == "__main__":
    print(json.dumps(main()))
