"""gt-fleet valve-health on a real Dask cluster: `dask scheduler` and two `dask worker` processes on
127.0.0.1: contaminated units flagged, healthy ones not, the table equal to the
embedded default's; kill -9 of a worker mid-run: the job completes, no window missing or duplicated.
Small fleet (4 units, 2 months, one steady and one excited 4096-sample window per file) so the whole file stays well under two minutes idle."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from gt_ident.fleet.synthetic import write_synthetic_fleet

N = 4096
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def _dask(*args: str, log: Path) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("dask")
    return subprocess.Popen([str(exe), *args], stdout=log.open("wb"), stderr=subprocess.STDOUT, env=ENV,
                            start_new_session=True)


def _stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM the workers, then the scheduler (a worker whose scheduler went first waits to reconnect),
    each waited for with a bound, SIGKILL after it."""
    for group in (procs[1:], procs[:1]):
        for p in group:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in group:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def _fleet_cmd(fleet: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "gt_ident.fleet.cli", "valve-health", str(fleet), "--out", str(out),
            "--window", str(N), "--hop", str(N), "--no-progress", *extra]


def _last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return write_synthetic_fleet(tmp_path_factory.mktemp("fleet"), units=4, contaminated=2, months=2,
                                 steady_samples=N, experiment_samples=N)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and two single-threaded workers (no nanny: kill -9 really kills the worker)."""
    d = tmp_path_factory.mktemp("dask")
    sched_file = d / "scheduler.json"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                   str(sched_file), log=d / "scheduler.log")]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert sched_file.exists(), (d / "scheduler.log").read_text()
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            procs.append(_dask("worker", address, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
                               "--no-dashboard", "--name", f"w{i}", log=d / f"worker{i}.log"))
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=90)
            names = {a: w["name"] for a, w in c.scheduler_info()["workers"].items()}
            pids = {names[a]: pid for a, pid in c.run(os.getpid).items()}
        yield address, procs, pids
    finally:
        _stop(procs)


def _check_verdicts(fleet, table) -> None:
    """Clean months: no window flagged; contaminated months: flagged (or INVALID when the fit itself says
    it cannot be trusted, never healthy), at least one fault per contaminated unit."""
    faults = set()
    for r in table.to_pylist():
        if r["skipped"]:
            continue
        unit = next(u for u in fleet.units if u.name == r["unit"])
        if unit.scales[int(Path(r["source"]).stem) - 1] > 0.5:
            assert r["verdict"] in ("fault", "invalid"), r
            faults |= {r["unit"]} if r["verdict"] == "fault" else set()
        else:
            assert r["verdict"] == "healthy", r
    assert faults == {u.name for u in fleet.units if u.contaminated}


def _keys(table) -> list[tuple]:
    return [(r["unit"], r["source"], r["window_start"]) for r in table.to_pylist()]


def test_cluster_run_flags_contaminated_units_and_equals_the_embedded_default(fleet, cluster, tmp_path):
    address, _, _ = cluster
    emb = subprocess.run(_fleet_cmd(fleet.fleet_file, tmp_path / "emb", "--workers", "2"), capture_output=True,
                         text=True, timeout=170, env=ENV)
    assert emb.returncode == 0, emb.stderr[-3000:]
    dist = subprocess.run(_fleet_cmd(fleet.fleet_file, tmp_path / "dist", "--scheduler", address),
                          capture_output=True, text=True, timeout=170, env=ENV)
    assert dist.returncode == 0, dist.stderr[-3000:]
    fig = _last_json(dist.stdout)
    assert fig["units_flagged"] == [u.name for u in fleet.units if u.contaminated] == ["unit-c", "unit-d"]
    assert fig["failed"] == 0 and fig["faults"] >= 2 and fig["windows"] == 4 * 2 * 2
    t_emb = pq.read_table(tmp_path / "emb" / "windows.parquet")
    t_dist = pq.read_table(tmp_path / "dist" / "windows.parquet")
    assert t_dist.drop(["seconds"]).equals(t_emb.drop(["seconds"]))     # wall times differ, nothing else
    _check_verdicts(fleet, t_dist)

def test_kill_9_of_a_worker_mid_run_loses_and_duplicates_nothing(fleet, cluster, tmp_path):
    address, procs, pids = cluster
    out = tmp_path / "kill"
    job = subprocess.Popen(_fleet_cmd(fleet.fleet_file, out, "--scheduler", address), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=ENV, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and job.poll() is None and not list((out / "tasks").glob("*.parquet")):
            time.sleep(0.05)
        assert job.poll() is None, "the job ended before a worker could be killed"
        done_at_kill = len(list((out / "tasks").glob("*.parquet")))
        assert done_at_kill < 8
        os.kill(pids["w0"], signal.SIGKILL)
        stdout, stderr = job.communicate(timeout=170)
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
    assert job.returncode == 0, stderr[-3000:]
    fig = _last_json(stdout)
    table = pq.read_table(out / "windows.parquet")
    keys = _keys(table)
    expected = [(u.name, f"data/{u.name}/{m + 1:02d}.parquet", k) for u in fleet.units for m in range(2)
                for k in (0, N + 600)]
    assert sorted(keys) == sorted(expected) and len(set(keys)) == len(keys)   # none missing, none twice
    assert fig["failed"] == 0 and fig["units_flagged"] == ["unit-c", "unit-d"]
    _check_verdicts(fleet, table)
    assert len(list((out / "tasks").glob("*.parquet"))) == 8
    assert not list((out / "tasks").glob(".*.tmp"))                             # no partial result left
    assert procs[1].poll() is not None and procs[2].poll() is None           # w0 died, w1 did the rest


def test_cluster_engine_passes_dependencies_and_their_failures(cluster):
    """`engine.run` on the real cluster: the same results as `run_serial` (tests/gt_ident/fleet/test_fleet.py)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gt_ident"))
    from distributed import Client
    from engine_calls import DEPENDENT_CALLS, check_dependent_results

    from gt_ident.fleet.engine import run

    with Client(cluster[0], timeout="30s") as client:
        check_dependent_results(run(client, DEPENDENT_CALLS, progress=False))


def test_sigterm_exits_0_without_traceback(fleet, tmp_path):
    job = subprocess.Popen(_fleet_cmd(fleet.fleet_file, tmp_path / "term", "--serial"), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.monotonic() + 60
    while not (tmp_path / "term").exists() and time.monotonic() < deadline and job.poll() is None:
        time.sleep(0.05)                              # the output folder exists once main() runs
    time.sleep(1.0)
    job.send_signal(signal.SIGTERM)
    stdout, stderr = job.communicate(timeout=60)
    assert job.returncode == 0 and "Traceback" not in stderr, stderr[-2000:]
    assert _last_json(stdout) == {"interrupted": True}
