"""Headless ROS test harness: per-run DDS domain (set in conftest.py), bounded waits, graphs in
separate processes that are always stopped by pid.
"""
from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from gt_ros import service_call
from launcher import Graph, Launcher, load_graph

ROOT = Path(__file__).resolve().parents[1]
GRAPHS = ROOT / "gt_bringup" / "launch"   # the graph files (gt_bringup package)


def wait_until(pred: Callable[[], bool], timeout: float, step: float = 0.02) -> bool:
    """Poll pred until it is true or timeout seconds have passed; returns its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def spin_until(executor, pred: Callable[[], bool], timeout: float) -> bool:
    """Spin an rclpy executor in slices of at most 50 ms, never past the deadline, until pred is true or timeout
    passes (a short timeout is a short wait)."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        if pred():
            return True
        executor.spin_once(timeout_sec=min(0.05, left))
    return bool(pred())


class ProbeNode:
    """A node ``name`` in an rclpy context of its own with an EventsExecutor (``ctx``, ``node``, ``ex``);
    ``quiet``: without /rosout. `spin_in_thread` spins it in a daemon thread; `close` stops that thread and
    shuts executor, node and context down."""

    #: How long `call` waits for the service and then for its answer, unless told [s].
    call_timeout_s = 20.0

    def __init__(self, name: str, quiet: bool = False) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, args=["--ros-args", "--disable-rosout-logs"] if quiet else None)
        self.node = Node(name, context=self.ctx, enable_rosout=not quiet)
        self.ex = EventsExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def spin_in_thread(self, step_s: float, thread_name: str | None = None) -> None:
        """Spin the executor in slices of ``step_s`` seconds in a daemon thread until `close`."""
        def spin() -> None:
            while not self._stop.is_set():
                self.ex.spin_once(timeout_sec=step_s)
        self._thread = threading.Thread(target=spin, name=thread_name, daemon=True)
        self._thread.start()

    def call(self, srv_type: Any, name: str, timeout_s: float | None = None, **fields: Any) -> Any:
        """A service call from this node while its thread spins it, sent again while unanswered
        (`gt_ros.service_call`): the response; AssertionError when the service is not there or does not answer
        within ``timeout_s`` (default `call_timeout_s`)."""
        timeout_s = self.call_timeout_s if timeout_s is None else timeout_s
        cli = self.node.create_client(srv_type, name)
        try:
            if not wait_until(cli.service_is_ready, timeout_s, 0.05):
                raise AssertionError(f"{name} not available")
            res = service_call.call(cli, request(srv_type, **fields), timeout_s)   # its thread spins the node
            if res is None:
                raise AssertionError(f"{name} did not answer")
            return res
        finally:
            self.node.destroy_client(cli)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def process_group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stop_process_group(proc: subprocess.Popen, grace_s: float = 15.0) -> bool:
    """SIGINT to a process started with ``start_new_session``, SIGKILL if it has not ended within ``grace_s``,
    then SIGKILL to its process group (whatever it spawned). True once the group is gone (within 10 s)."""
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    return wait_until(lambda: not process_group_alive(proc.pid), 10.0, 0.1)


class GraphRun:
    """A started graph; `log` has every line the nodes printed."""

    def __init__(self, launcher: Launcher, log: io.StringIO):
        self.launcher = launcher
        self._log = log

    @property
    def log(self) -> str:
        return self._log.getvalue()

    def alive(self) -> dict[str, bool]:
        return {r.spec.name: r.proc.poll() is None for r in self.launcher.running}

    def returncodes(self) -> dict[str, int | None]:
        return {r.spec.name: r.proc.returncode for r in self.launcher.running}

    def proc(self, name: str):
        """The process of node ``name``."""
        return next(r.proc for r in self.launcher.running if r.spec.name == name)


@contextlib.contextmanager
def launch_graph(graph: str | Path | Graph, overrides: Sequence[str] = (), ready_timeout: float = 30.0,
                 env: Mapping[str, str] | None = None) -> Iterator[GraphRun]:
    """Start a graph headless (``env``: the nodes' environment, default this process's), wait until every node
    is up, yield, then stop every process by pid.

    On exit it asserts that no process (nor anything in its process group) survived.
    """
    if not isinstance(graph, Graph):
        path = Path(graph)
        graph = load_graph(path if path.is_absolute() else GRAPHS / path, overrides)
    log = io.StringIO()
    launcher = Launcher(graph, out=log, env=None if env is None else dict(env))
    run = GraphRun(launcher, log)
    try:
        launcher.start()
        if not launcher.wait_ready(ready_timeout):
            raise RuntimeError("graph did not come up:\n" + run.log[-4000:])
        yield run
    finally:
        launcher.stop()
        # what a node spawned (a fit worker) may take a moment to be reaped after the group was killed
        wait_until(lambda: not any(process_group_alive(r.proc.pid) for r in launcher.running), 10.0, 0.1)
        stray = [r.spec.name for r in launcher.running if process_group_alive(r.proc.pid)]
        assert not stray, f"processes survived teardown: {stray}"


@contextlib.contextmanager
def launch_graphs(graphs: Sequence[Graph], ready_timeout: float = 60.0) -> Iterator[list[GraphRun]]:
    """Several graphs at once (each its own namespace, so they never meet): every process is started
    before the first readiness wait, so their start-ups overlap; yields the runs in order, then stops
    every process by pid and asserts, as launch_graph, that nothing survived."""
    runs = [GraphRun(Launcher(g, out=log), log) for g, log in ((g, io.StringIO()) for g in graphs)]
    try:
        for run in runs:
            run.launcher.start()
        for run in runs:
            if not run.launcher.wait_ready(ready_timeout):
                raise RuntimeError(f"graph {run.launcher.graph.namespace} did not come up:\n" + run.log[-4000:])
        yield runs
    finally:
        for run in runs:
            run.launcher.stop()
        every = [r for run in runs for r in run.launcher.running]
        wait_until(lambda: not any(process_group_alive(r.proc.pid) for r in every), 10.0, 0.1)
        stray = [r.spec.name for r in every if process_group_alive(r.proc.pid)]
        assert not stray, f"processes survived teardown: {stray}"


def parameter_msgs(**values: Any) -> list:
    """rcl_interfaces Parameter messages of ``values`` (name=value; the type from the Python value, as rclpy
    declares it), for a SetParameters request."""
    from rclpy.parameter import Parameter

    return [Parameter(name, value=v).to_parameter_msg() for name, v in values.items()]


def request(srv_type: Any, **fields: Any) -> Any:
    """A request of service type ``srv_type`` with ``fields`` set."""
    req = srv_type.Request()
    for k, v in fields.items():
        setattr(req, k, v)
    return req


def call(node, ex, srv_type, name: str, timeout: float = 20.0, resend_s: float | None = service_call.RESEND_S,
         **fields):
    """Call a service from a probe node, spinning its executor, sent again while unanswered
    (`gt_ros.service_call`; ``resend_s`` None: once); returns the response."""
    cli = node.create_client(srv_type, name)
    try:
        assert spin_until(ex, cli.service_is_ready, timeout=timeout), f"{name} not available"
        res = service_call.call(cli, request(srv_type, **fields), timeout, resend_s,
                                wait=lambda done, s: spin_until(ex, done, s))
        assert res is not None, f"{name} did not answer"
        return res
    finally:
        node.destroy_client(cli)


def set_params(node, ex, target: str, **values: Any) -> list:
    """SetParameters on node ``target`` (e.g. /gt/sim) from a probe node -> one SetParametersResult per value."""
    from rcl_interfaces.srv import SetParameters

    return call(node, ex, SetParameters, f"{target}/set_parameters", parameters=parameter_msgs(**values)).results
