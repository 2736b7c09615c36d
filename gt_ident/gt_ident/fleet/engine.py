"""The distributed engine: Dask distributed, embedded or an existing cluster (no ROS).

`open_client()` starts an embedded `LocalCluster` sized to the machine (one single-threaded worker
process per core, BLAS single-threaded, listening on 127.0.0.1 only, no dashboard) unless a scheduler
address ``tcp://HOST:PORT`` is given, in which case the same job runs on that cluster (dask scheduler /
dask worker, dask-jobqueue, Kubernetes: anything with a shared filesystem). `run` submits plain function
calls and gathers them with a progress bar; a worker that dies mid-task is handled by Dask (its tasks
are rescheduled on the others), a task that still fails is returned as its exception, so one bad task
never ends the job. A call's argument may be `Ref` to an earlier call of the same run: a task dependency
(Dask starts the call when that result exists, ships it from worker to worker once per worker and keeps
it there -- a unit's baseline reaches each worker once, not with every task -- and there is no barrier
between rounds).
"""
from __future__ import annotations

import logging
import os
import re
import sys
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence
from gt_ident.fleet.errors import EngineError

#: Dask settings of the embedded cluster's worker processes. Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536
#: in every worker by default; any such setting switches off glibc's dynamic mmap threshold, so every numpy
#: temporary above 128 KiB is a fresh mmap with its page faults: a chapter-3 refit then costs about 1.6x
#: the CPU seconds of the same refit outside Dask (measured, bench_fleet). Unset, the workers allocate like
#: the serial loop. (For a cluster of your own, set the same in its Dask configuration, or run the workers
#: with ``--no-nanny``.) The memory and system monitors poll every 1 s / 2 s instead of 100 / 500 ms: an idle
#: worker and its scheduler then cost about 2.5 % of a core each instead of 3.3 % (measured); tasks here run
#: for seconds, a memory limit is still enforced within a second.
WORKER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                 "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.admin.system-monitor.interval": "2s"}

ADDRESS = re.compile(r"^(tcp|tls)://[A-Za-z0-9.\-\[\]:]+:\d{1,5}$")


@dataclass(frozen=True)
class Call:
    """One task: ``fn(*args, **kwargs)``; ``name`` shows in the scheduler and the progress bar."""

    name: str
    fn: Callable[..., Any]
    args: tuple = ()
    kwargs: dict | None = None


@dataclass(frozen=True)
class Ref:
    """An argument that is the result of the earlier call ``name`` of the same run (its exception, if it
    failed, is the dependent call's result too)."""

    name: str


def _resolve(c: Call, done: dict[str, Any]) -> tuple[tuple, dict, Exception | None]:
    """The call's arguments with every `Ref` replaced from ``done``; the first failed dependency."""
    def get(a):
        return done[a.name] if isinstance(a, Ref) else a

    args, kwargs = tuple(get(a) for a in c.args), {k: get(v) for k, v in (c.kwargs or {}).items()}
    bad = next((a for a in (*args, *kwargs.values()) if isinstance(a, Exception)), None)
    return args, kwargs, bad


def machine_workers() -> int:
    """Cores this process may use (the affinity mask, not the host's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None,
                timeout_s: float = 30.0) -> Iterator[Any]:
    """A `distributed.Client` on the given scheduler or on an embedded LocalCluster."""
    import dask
    from distributed import Client, LocalCluster

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")      # inherited by the worker processes
    if scheduler:
        if not ADDRESS.match(scheduler):
            raise EngineError(f"scheduler address must look like tcp://HOST:PORT, got {scheduler!r}")
        try:
            client = Client(scheduler, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise EngineError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or machine_workers()
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def run(client: Any, calls: Sequence[Call], progress: bool = True) -> dict[str, Any]:
    """Submit every call, gather with a progress bar (stderr); ``name -> result or the exception``."""
    from distributed import as_completed
    from tqdm import tqdm

    tag = uuid.uuid4().hex[:8]
    futs, by_name = {}, {}
    for c in calls:
        args, kwargs, _ = _resolve(c, by_name)
        by_name[c.name] = client.submit(c.fn, *args, key=f"{c.name}-{tag}", pure=False, **kwargs)
        futs[by_name[c.name]] = c.name
    by_name.clear()
    out: dict[str, Any] = {}
    bar = tqdm(total=len(futs), desc="gt-fleet", unit="task", file=sys.stderr, disable=not progress)
    for fut in as_completed(list(futs)):
        name = futs[fut]
        try:
            out[name] = fut.result()
        except Exception as exc:  # a task that raised or was lost too often: the caller reports it
            out[name] = exc
        bar.update(1)
        fut.release()
    bar.close()
    return out


def run_serial(calls: Sequence[Call]) -> dict[str, Any]:
    """The same calls in a plain loop in this process (the no-Dask reference of the benchmark)."""
    out: dict[str, Any] = {}
    for c in calls:
        args, kwargs, bad = _resolve(c, out)
        if bad is not None:
            out[c.name] = bad
            continue
        try:
            out[c.name] = c.fn(*args, **kwargs)
        except Exception as exc:  # same contract as `run`
            out[c.name] = exc
    return out
