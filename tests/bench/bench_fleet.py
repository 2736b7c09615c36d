"""Benchmark: fleet valve health serially (a plain loop, no Dask), on 1 and on 2 Dask workers.

The synthetic fleet (gt_ident.fleet.synthetic: gt_sim units, monthly archive files of steady operation plus
one chapter-3 experiment, two units with growing contamination) is run by the same job
(gt_ident.fleet.jobs.valve_health) through three executors: `run_serial`, an embedded LocalCluster of 1
worker and one of 2 workers. Every method is timed the same way: warm (imports done, one untimed warm-up
job per method), median of k runs, each run into a fresh output folder (no cached task results), cluster
start excluded. A fourth run on 2 workers kills one worker process (SIGKILL) mid-run and counts windows
lost / duplicated against the serial table.

Cost model (100 units x 1 year of 10 Hz archives on 64 cores): from the measured per-core rates -- the
median seconds of a fitted window, of a window refused by the excitation screen (`excitation_precheck`),
and of reading + cutting one sample -- with the excited share of a year stated as an assumption
(GT_BENCH_EXPERIMENTS_PER_DAY chapter-3 experiments of one window length per unit and day; every window
that overlaps one is fitted), and the measured 2-worker parallel efficiency applied to 64 cores.

Sizes: GT_BENCH_UNITS (6), GT_BENCH_MONTHS (4), GT_BENCH_K (3), GT_BENCH_DIR (temp): 6 baseline and 24
archive tasks, so two workers can share them evenly (a few long tasks would bound scaling_2 by the last one). Prints one JSON
object (last line). On a shared, loaded machine every rate is pessimistic and scaling_2 is bounded by the
cores other jobs leave free: `loadavg_1min` is reported with the figures, and the ratios of the best
runs (`*_best`) next to the medians; rerun idle for the real ones. `cpu_overhead_1` / `cpu_overhead_2`
(CPU seconds of the client and its workers over the serial loop's) say what Dask costs in work; they
include the workers' and the scheduler's background (heartbeats, monitors: a few % of a core each), which
grows with the wall time, so a loaded machine inflates them too.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for pkg in ("gt_sim", "gt_ident", "gt_control"):
    if str(ROOT / pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / pkg))

from timing import timed  # noqa: E402

YEAR_S = 365.25 * 86400.0


def _env_int(name: str, default: int) -> int:
    return int(os.environ.get(name, default))


def _keys(table) -> list[tuple]:
    return [(r["unit"], r["source"], r["window_start"]) for r in table.to_pylist() if r["verdict"] != "failed"]


def _read_rate(spec, win) -> float:
    """Seconds per sample to hash, read and cut one archive file (median of 3): what a task pays per
    sample besides the windows' screen or fit."""
    from gt_ident.fleet.valve import content_hash, iter_windows
    from gt_ident.fleet.unit import load_unit

    e = spec.units[0]
    unit = load_unit(e.profile, e.unit)
    ts = []
    for _ in range(3):
        t0 = time.perf_counter()
        content_hash(e.archive[0])
        for _ in iter_windows(e.archive[0], unit, win.length, win.hop, lazy=True):   # as the tasks cut them
            pass
        ts.append(time.perf_counter() - t0)
    import pyarrow.parquet as pq

    return statistics.median(ts) / pq.ParquetFile(e.archive[0]).metadata.num_rows


def _cpu_seconds(client) -> float:
    """CPU seconds used so far by this process and, with a client, by its workers: what a method costs in
    work, whatever share of the cores a loaded machine leaves it."""
    return time.process_time() + (sum(client.run(time.process_time).values()) if client is not None else 0.0)


def _warm_worker() -> int:
    """Run on every worker before timing: the task modules imported (process start and imports are not
    what the benchmark measures)."""
    import gt_ident.fleet.valve  # noqa: F401
    import gt_ident.hammerstein.fit  # noqa: F401
    import gt_ident.online.pipeline  # noqa: F401

    return os.getpid()


def _kill_one_worker_mid_run(client, job, out: Path):
    """Run ``job`` and SIGKILL one worker process once the first archive task result exists."""
    pids = list(client.run(os.getpid).values())
    killed = []

    def killer():
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and not list((out / "tasks").glob("*.parquet")):
            time.sleep(0.02)
        os.kill(pids[0], signal.SIGKILL)
        killed.append(pids[0])

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    res = job()
    th.join(timeout=5)
    return res, bool(killed)


def _cost_model(win, fit_s: float, skip_s: float, read_s: float, scaling: float) -> dict:
    """Wall time of 100 units x 1 year of 10 Hz archives on 64 cores from the measured per-core costs.

    Assumptions (all in the output): windows of ``win.length`` every ``win.hop`` samples over every sample
    of the year (a unit that is shut down costs less); GT_BENCH_EXPERIMENTS_PER_DAY chapter-3 experiments
    (i.i.d. excitation, 3.6.1) of one window length per unit and day, and every window that overlaps one is
    fitted at the measured median cost of a fitted window; every other window is steady operation and is
    refused by the excitation screen at its measured median cost; every sample is hashed, read and cut at
    the measured cost; the 2-worker parallel efficiency measured here holds on 64 cores (on a loaded
    machine it is pessimistic, so ``hours_64_ideal`` gives efficiency 1 as well)."""
    units, days, rate, cores = 100, 365.25, 10.0, 64
    exp_per_day = float(os.environ.get("GT_BENCH_EXPERIMENTS_PER_DAY", 1.0))
    samples = units * days * 86400.0 * rate
    windows = samples / win.hop
    excited = min(windows, units * days * exp_per_day * (win.length / win.hop + 1.0))
    eff = min(1.0, scaling / 2.0)
    parts = {"fit_s": excited * fit_s, "screen_s": (windows - excited) * skip_s, "read_s": samples * read_s}
    core_s = sum(parts.values())
    return {"units": units, "years": 1, "rate_hz": rate, "cores": cores, "samples": samples, "windows": windows,
            "excited_windows": excited, "steady_fraction": 1.0 - excited / windows,
            "experiments_per_unit_day": exp_per_day, "window": win.length, "hop": win.hop,
            "per_window_fit_s": fit_s, "per_window_screen_s": skip_s, "per_sample_read_s": read_s,
            "core_hours": {k: v / 3600.0 for k, v in parts.items()}, "parallel_efficiency": eff,
            "hours_64": core_s / (cores * eff) / 3600.0, "hours_64_ideal": core_s / cores / 3600.0,
            "hours_64_without_screen": (windows * fit_s + parts["read_s"]) / (cores * eff) / 3600.0,
            "goal_hours": 1.0}


def main() -> dict:
    k = _env_int("GT_BENCH_K", 3)
    units, months = _env_int("GT_BENCH_UNITS", 6), _env_int("GT_BENCH_MONTHS", 4)
    keep = bool(os.environ.get("GT_BENCH_DIR"))
    base = Path(os.environ.get("GT_BENCH_DIR") or tempfile.mkdtemp(prefix="gt-bench-fleet-"))
    try:
        return _bench(base, k, units, months)
    finally:
        if not keep:
            shutil.rmtree(base, ignore_errors=True)


def _bench(base: Path, k: int, units: int, months: int) -> dict:
    from functools import partial

    from gt_ident.fleet.engine import open_client, run, run_serial
    from gt_ident.fleet.jobs import valve_health
    from gt_ident.fleet.spec import load_fleet
    from gt_ident.fleet.synthetic import write_synthetic_fleet
    from gt_ident.fleet.valve import WindowConfig

    load0 = os.getloadavg()[0]
    fleet = write_synthetic_fleet(base / "fleet", units=units, contaminated=min(2, units), months=months)
    warm_fleet = write_synthetic_fleet(base / "warm", units=1, contaminated=0, months=1)
    spec, warm = load_fleet(fleet.fleet_file), load_fleet(warm_fleet.fleet_file)
    win = WindowConfig(8192, 4096)
    runs = iter(range(10**6))

    def job(execute, s=spec):
        out = base / f"out{next(runs)}"
        res = valve_health(s, win, out, execute)
        shutil.rmtree(out, ignore_errors=True)
        return res

    with open_client(None, 1) as c1, open_client(None, 2) as c2:
        execs = {"serial": run_serial, 1: partial(run, c1, progress=False), 2: partial(run, c2, progress=False)}
        for c in (c1, c2):
            c.run(_warm_worker)                       # imports done in every worker process, not in a timed run
        for ex in execs.values():
            job(ex, warm)                             # one untimed warm-up job per method
        clients = {"serial": None, 1: c1, 2: c2}
        times: dict = {m: [] for m in execs}
        cpu: dict = {m: [] for m in execs}
        ref = None
        for _ in range(k):                            # interleaved: a change of the machine's load hits all alike
            for m, ex in execs.items():
                c0 = _cpu_seconds(clients[m])
                t, res = timed(partial(job, ex), 1)
                cpu[m].append(_cpu_seconds(clients[m]) - c0)
                times[m] += t
                ref = res if m == "serial" else ref
        out = base / "kill"
        kill_res, killed = _kill_one_worker_mid_run(c2, partial(valve_health, spec, win, out, execs[2]), out)
    t_serial = times["serial"]
    want, got = _keys(ref.table), _keys(kill_res.table)
    lost = len(set(want) - set(got))
    dup = len(got) - len(set(got))
    rows = ref.table.to_pylist()
    n_win = len(rows)
    fit_s = statistics.median(r["seconds"] for r in rows if not r["skipped"])
    skip_s = statistics.median(r["seconds"] for r in rows if r["skipped"])
    read_s = _read_rate(spec, win)
    ts, t1, t2 = statistics.median(t_serial), statistics.median(times[1]), statistics.median(times[2])
    scaling = t1 / t2
    cost = _cost_model(win, fit_s, skip_s, read_s, scaling)
    return {
        "windows_per_s_serial": n_win / ts, "windows_per_s_1": n_win / t1, "windows_per_s_2": n_win / t2,
        "scaling_2": scaling, "overhead_1": t1 / ts,
        "scaling_2_best": min(times[1]) / min(times[2]), "overhead_1_best": min(times[1]) / min(t_serial),
        "cpu_overhead_1": statistics.median(cpu[1]) / statistics.median(cpu["serial"]),
        "cpu_overhead_2": statistics.median(cpu[2]) / statistics.median(cpu["serial"]),
        "cpu_seconds": {str(m): v for m, v in cpu.items()},
        "lost": lost, "duplicates": dup, "worker_killed": killed,
        "kill_run_failed_rows": sum(r["verdict"] == "failed" for r in kill_res.table.to_pylist()),
        "seconds_serial": t_serial, "seconds_1": times[1], "seconds_2": times[2], "k": k,
        "fleet": {"units": units, "months": months, "windows": n_win, "fitted": sum(not r["skipped"] for r in rows),
                  "window": win.length, "hop": win.hop},
        "per_core": {"fit_window_s": fit_s, "screened_window_s": skip_s, "read_per_sample_s": read_s,
                     "screen_over_fit": skip_s / fit_s},
        "cost_model": cost, "cost_model_hours_64": cost["hours_64"],
        "loadavg_1min": load0, "loadavg_1min_end": os.getloadavg()[0], "cores": os.cpu_count(),
    }


if __name__ == "__main__":
    print(json.dumps(main()))
