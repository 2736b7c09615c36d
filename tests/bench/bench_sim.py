"""Benchmark of the gt_sim core model: real-time factor at 10 Hz.

    python tests/bench/bench_sim.py            (from the repo root)

Last stdout line: one JSON object.  rtf_core = simulated seconds / wall seconds of the core
model (valve, turbine, controllers, sensors, bearings; 5 substeps per sample), chapter-5
excitation and a contaminated valve on so every code path runs.  Goal >= 1000.
rtf_node_lockstep = the same for the node graph (gt_sim + gt_control, separate processes, real DDS)
in lockstep at 10 Hz, as fast as possible, 2 simulated hours; goal >= 200.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "bench"))
for pkg in ("gt_sim", "gt_ident", "gt_control"):
    p = str(ROOT / pkg)
    if p not in sys.path:
        sys.path.insert(0, p)

from gt_sim.archive import ArchiveConfig, generate_archive  # noqa: E402
from gt_sim.excitation import CHAPTER3, CHAPTER5, ExcitationConfig  # noqa: E402
from gt_sim.simulator import SimConfig, Simulator, simulate  # noqa: E402
from gt_sim.valve import DEFAULT_CONTAMINATION  # noqa: E402


def _best_of(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> dict:
    n = 36_000                                   # one simulated hour at 10 Hz
    exc = ExcitationConfig(speed_ref=CHAPTER3.speed_ref, fuel=CHAPTER5.fuel, vigv=CHAPTER5.vigv,
                           load=CHAPTER5.load)
    cfg = SimConfig(sample_rate_hz=10.0, substeps=5, load_fraction=0.7, excitation=exc,
                    contamination=DEFAULT_CONTAMINATION, seed=1)
    wall = _best_of(lambda: simulate(cfg, n))
    sim_s = n * cfg.dt

    sim = Simulator(cfg)
    n_step = 10_000
    t0 = time.perf_counter()
    for _ in range(n_step):
        sim.step(0.0, 0.0)
    wall_step = time.perf_counter() - t0

    cfg10 = SimConfig(sample_rate_hz=10.0, substeps=10, load_fraction=0.7, excitation=exc, seed=1)
    wall10 = _best_of(lambda: simulate(cfg10, n), repeats=1)

    t0 = time.perf_counter()
    generate_archive(ArchiveConfig(unit=0, days=120, seed=0))
    wall_arc = time.perf_counter() - t0

    from graph_bench import run_graph

    node = run_graph({"real_time_factor": 0.0, "lockstep": True, "duration_s": 7200.0}, timeout=600,
                     with_ident=False)

    return {
        "rtf_core": round(sim_s / wall, 1),
        "rtf_node_lockstep": node["rtf"],
        "node_lockstep_latency_p99_ms": node["latency_p99_ms"],
        "us_per_sample": round(1e6 * wall / n, 2),
        "rtf_core_step_api": round(n_step * cfg.dt / wall_step, 1),
        "rtf_core_10_substeps": round(sim_s / wall10, 1),
        "sample_rate_hz": cfg.sample_rate_hz,
        "substeps": cfg.substeps,
        "archive_120_days_s": round(wall_arc, 3),
    }


if __name__ == "__main__":
    print(json.dumps(main()))
