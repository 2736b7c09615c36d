"""Benchmark of the whole graph in lockstep: sim + ident + control (separate processes, real DDS).

    python tests/bench/bench_loop.py            (from the repo root, after `source ros2_ws/env.sh`)

One simulated hour at 10 Hz with the chapter-3 excitation on (the ident node refits its windows
meanwhile). Last stdout line, one JSON object:
  latency_p99_ms  sample published by the sim -> the outer-loop command for it back at the sim (goal < 10)
  lost            samples of /gt/signals a probe subscriber missed over the hour (goal 0)
  rtf             simulated seconds / wall seconds of the whole graph (goal >= 50)
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from graph_bench import run_graph  # noqa: E402


def main() -> dict:
    s = run_graph({"real_time_factor": 0.0, "lockstep": True, "duration_s": 3600.0, "min_subscribers": 2,
                   "min_excitation_subscribers": 1, "excitation_r_e_amp_pct": 4.0}, timeout=1200, probe=True)
    return {"latency_p99_ms": s["latency_p99_ms"], "latency_p50_ms": s["latency_p50_ms"], "lost": s["lost"],
            "rtf": s["rtf"], "samples": s["samples"], "sim_s": s["sim_s"], "wall_s": s["wall_s"],
            "lockstep_timeouts": s["lockstep_timeouts"]}


if __name__ == "__main__":
    print(json.dumps(main()))
