"""Benchmark: does an open dashboard page cost the graph anything?

    python tests/bench/bench_dashboard.py        (after `source ros2_ws/env.sh`; GT_BENCH_SIM_S=1800 by default)

The graph of `bench_loop` (sim + ident + control in lockstep, as fast as possible, chapter-3 excitation on)
is run for the same simulated time twice per round, without and with the dashboard node and a headless
Chromium page open on it that refreshes every second (the default `update_ms`), alternating the order over ``k`` rounds (median of k
reported). The browser stands in for an operator's machine: it runs at SCHED_IDLE on the same two cores
(GT_BENCH_NICE_BROWSER=0: at normal priority); the dashboard node runs at its default ``cpu_priority``. Last stdout line, one JSON object:
  latency_p99_ms_without / latency_p99_ms_with   sim -> outer-loop command round trip (goal: within 10 %)
  latency_p99_ms_node_only                       the dashboard node serving no page (browser on another machine)
  latency_p99_ms_idle_spinner                    no dashboard, a bare SCHED_IDLE busy loop: the machine's floor
  rtf_without / rtf_with                         simulated / wall seconds
  lost                                           /gt/signals samples a reliable probe missed with the page open
                                                 (max over rounds; lost_<configuration> for each configuration)
  page_rows                                      rows the page's signal source held at the end (> 0: it was live)
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from graph_bench import run_graph  # noqa: E402
from ports import free_port as _free_port  # noqa: E402

NICE_BROWSER = os.environ.get("GT_BENCH_NICE_BROWSER", "1") != "0"
PAGE = os.environ.get("GT_BENCH_PAGE", "1") != "0"                    # 0: the dashboard node alone, no browser
PRIORITY = os.environ.get("GT_BENCH_DASHBOARD_PRIORITY", "")          # the node's cpu_priority ("": its default)
SIM = {"real_time_factor": 0.0, "lockstep": True, "min_subscribers": 2, "min_excitation_subscribers": 1,
       "excitation_r_e_amp_pct": 4.0}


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


#: Configurations of each round: the graph alone; with the dashboard node and its page open in Chromium (the
#: goal's "with"); with the node serving no page (the browser on the operator's own machine); and, as the
#: machine's floor, with no dashboard but a bare busy loop at SCHED_IDLE (no memory, no rendering): what any
#: use of the otherwise idle core costs the lockstep loop on this machine, whoever uses it.
CONFIGS = ("without", "with", "node_only", "idle_spinner")


def run(config: str, sim_s: float) -> dict:
    params = dict(SIM, duration_s=sim_s)
    extra: tuple[dict, ...] = ()
    page: dict = {}
    stop = threading.Event()
    th = spinner = None
    if config in ("with", "node_only"):
        port = _free_port()
        extra = ({"name": "dashboard", "package": "gt_ident", "executable": "dashboard", "params": ["dashboard.yaml"],
                  "parameters": {"port": port, **({"cpu_priority": PRIORITY} if PRIORITY else {})}},)
        if config == "with" and PAGE:
            th = threading.Thread(target=_page, args=(f"http://127.0.0.1:{port}/", stop, page), daemon=True)
            th.start()
    if config == "idle_spinner":
        spinner = subprocess.Popen([sys.executable, "-S", "-c", "import os; os.sched_setscheduler(0, os.SCHED_IDLE, "
                                    "os.sched_param(0))\nwhile True: pass"])
    try:
        s = run_graph(params, timeout=1800, probe=True, extra_nodes=extra)
    finally:
        stop.set()
        if th is not None:
            th.join(30)
        if spinner is not None:
            spinner.kill()
            spinner.wait(10)
    return {"p99": s["latency_p99_ms"], "p50": s["latency_p50_ms"], "lost": s["lost"], "rtf": s["rtf"],
            "rows": page.get("rows", 0), "page_error": page.get("error")}


def main() -> dict:
    sim_s = float(os.environ.get("GT_BENCH_SIM_S", "1800"))
    k = int(os.environ.get("GT_BENCH_ROUNDS", "2"))
    got: dict[str, list[dict]] = {c: [] for c in CONFIGS}
    for i in range(k):
        for config in (CONFIGS if i % 2 == 0 else tuple(reversed(CONFIGS))):
            got[config].append(run(config, sim_s))
    med = lambda c, key: statistics.median(x[key] for x in got[c])  # noqa: E731
    p_without = med("without", "p99")
    ratio = lambda c: round(med(c, "p99") / p_without, 3) if p_without > 0 else None  # noqa: E731
    out = {"latency_p99_ms_without": round(p_without, 3), "latency_p99_ms_with": round(med("with", "p99"), 3),
           "latency_p99_ratio": ratio("with"), "lost": int(max(x["lost"] for x in got["with"]))}
    for c in CONFIGS:
        out[f"latency_p99_ms_{c}"] = round(med(c, "p99"), 3)
        out[f"latency_p50_ms_{c}"] = round(med(c, "p50"), 3)
        out[f"rtf_{c}"] = round(med(c, "rtf"), 1)
        out[f"lost_{c}"] = int(max(x["lost"] for x in got[c]))
    out.update({"latency_p99_ratio_node_only": ratio("node_only"), "latency_p99_ratio_idle_spinner": ratio("idle_spinner"),
                "page_rows": int(min(x["rows"] for x in got["with"])),
                "page_errors": sorted({str(x["page_error"]) for x in got["with"] if x["page_error"]}),
                "page_open": PAGE, "dashboard_priority": PRIORITY or "default", "browser_sched_idle": NICE_BROWSER,
                "sim_s": sim_s, "rounds": k, "timing": "median over rounds, order of the configurations alternated; "
                                                        "p99 of the sim's own round-trip latencies over the whole run"})
    return out


if __name__ == "__main__":
    print(json.dumps(main()))
