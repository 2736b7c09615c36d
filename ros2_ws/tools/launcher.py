#!/usr/bin/env python3
"""gt's own launcher: start the project's node graph as separate processes.

`ros2 launch` is not installable from PyPI, so this is the launcher for our own graph; the same graph
file is read by ``ros2 launch gt_bringup gt.launch.py`` on a regular ROS 2 install, through the same
reader (`gt_bringup.graph`: the file format is described there). Parameter files named in a graph are
each node package's own (``<package>/config/``).

The launcher starts every node in its own process group, waits until each has joined the ROS graph
(it watches the graph from a node of its own), prefixes and streams their output, and stops them all
(SIGINT, then SIGTERM, then SIGKILL) on Ctrl-C, after ``--duration``, or as soon as one exits. It
exits non-zero when a node died (exit status != 0, or an exit that was not ``exit_ok``) or did not
come up in time.

Graph arguments, as the launch file's: ``--namespace``, ``--use-sim-time``, ``--unit-profile``,
``--params-file``, ``--record DIR`` (starts the recorder into DIR), ``--dashboard``, ``--unit-clock``.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Sequence

WS = Path(__file__).resolve().parents[1]
INSTALL_DIR = WS / "install"
SRC_DIR = WS / "src"        # links to the packages: <package>/config holds its parameter files
if str(WS.parent / "gt_bringup") not in sys.path:
    sys.path.insert(0, str(WS.parent / "gt_bringup"))   # the graph reader, also without a built workspace

from gt_bringup.graph import Graph, GraphError, NodeSpec, load_graph, parse_bool, ros_value  # noqa: E402

__all__ = ["Graph", "GraphError", "Launcher", "NodeSpec", "command", "load_graph", "param_file"]


def param_file(spec: NodeSpec, name: str) -> Path:
    """A parameter file of a node: absolute as given, else in its package's config/."""
    pth = Path(name) if Path(name).is_absolute() else SRC_DIR / spec.package / "config" / name
    if not pth.exists():
        raise FileNotFoundError(f"parameter file {pth} not found")
    return pth


def command(spec: NodeSpec, graph: Graph, install: Path = INSTALL_DIR) -> list[str]:
    """The command line that runs one node, exactly as `ros2 run` would plus --ros-args."""
    exe = install / spec.package / "lib" / spec.package / spec.executable
    if not exe.exists():
        raise FileNotFoundError(f"{exe} not found: build the workspace (make bootstrap)")
    cmd = [str(exe), *spec.args, "--ros-args", "-r", f"__node:={spec.name}", "-r", f"__ns:={graph.namespace}"]
    for src, dst in (*graph.remaps, *spec.remaps):
        cmd += ["-r", f"{src}:={dst}"]
    for p in spec.params:
        cmd += ["--params-file", str(param_file(spec, p))]
    cmd += ["-p", f"use_sim_time:={ros_value(graph.use_sim_time)}"]
    for k, v in spec.parameters:
        cmd += ["-p", f"{k}:={ros_value(v)}"]
    return cmd


@dataclass
class Running:
    """A started node process."""

    spec: NodeSpec
    proc: subprocess.Popen
    threads: list[threading.Thread] = field(default_factory=list)


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when the launcher dies, even by SIGKILL (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _pump(prefix: str, stream: IO[bytes], out: IO[str], lock: threading.Lock) -> None:
    for raw in iter(stream.readline, b""):
        line = raw.decode(errors="replace").rstrip("\n")
        with lock:
            out.write(f"[{prefix}] {line}\n")
            out.flush()
    stream.close()


class Launcher:
    """Starts, watches and stops the processes of one graph."""

    def __init__(self, graph: Graph, out: IO[str] = sys.stdout, env: dict[str, str] | None = None):
        self.graph = graph
        self.out = out
        self.env = dict(os.environ if env is None else env)
        self.running: list[Running] = []
        self._lock = threading.Lock()

    def say(self, msg: str) -> None:
        with self._lock:
            self.out.write(f"[launcher] {msg}\n")
            self.out.flush()

    def start(self) -> None:
        for spec in self.graph.nodes:
            cmd = command(spec, self.graph)
            proc = subprocess.Popen(
                cmd,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                env=self.env,
                start_new_session=True,  # own process group: we stop the node and all it spawned
                preexec_fn=_die_with_parent,
            )
            r = Running(spec, proc)
            t = threading.Thread(target=_pump, args=(spec.name, proc.stdout, self.out, self._lock), daemon=True)
            t.start()
            r.threads.append(t)
            self.running.append(r)
            self.say(f"started {spec.name} ({spec.package}/{spec.executable}) pid {proc.pid}")

    def pids(self) -> list[int]:
        return [r.proc.pid for r in self.running]

    def wait_ready(self, timeout: float) -> bool:
        """Wait until every node is visible in the ROS graph (or one exits, or timeout)."""
        expected = {(self.graph.namespace.rstrip("/") or "/", r.spec.name) for r in self.running}
        import rclpy  # the launcher module is allowed to use ROS; imported late so --help works without it
        from rclpy.node import Node

        ctx = rclpy.Context()
        rclpy.init(context=ctx, args=["--ros-args", "--disable-rosout-logs"])
        try:
            watcher = Node(f"gt_launcher_{os.getpid()}", context=ctx, enable_rosout=False)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if any(r.proc.poll() is not None for r in self.running):
                    return False
                seen = {(ns, name) for name, ns in watcher.get_node_names_and_namespaces()}
                if expected <= seen:
                    self.say("all nodes up: " + ", ".join(sorted(n for _, n in expected)))
                    return True
                time.sleep(0.1)
            missing = sorted(n for _, n in expected - seen)
            self.say(f"nodes not up after {timeout:.0f} s: {', '.join(missing)}")
            return False
        finally:
            watcher.destroy_node()
            rclpy.shutdown(context=ctx)

    def first_exit(self) -> Running | None:
        for r in self.running:
            if r.proc.poll() is not None:
                return r
        return None

    def stop(self, grace: float = 5.0) -> None:
        """SIGINT every process group, then SIGTERM, then SIGKILL; wait for all of them."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            alive = [r for r in self.running if r.proc.poll() is None]
            if not alive:
                break
            for r in alive:
                try:
                    os.killpg(r.proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            for r in alive:
                try:
                    r.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            if sig != signal.SIGINT and alive:
                self.say(f"sent {sig.name} to {', '.join(r.spec.name for r in alive)}")
        for r in self.running:   # anything the node spawned into its process group goes too
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.killpg(r.proc.pid, sig)
                except (ProcessLookupError, PermissionError):
                    break
                time.sleep(0.2)
        for r in self.running:
            for t in r.threads:
                t.join(timeout=2.0)

    def run(self, duration: float | None, ready_timeout: float) -> int:
        """Start, wait until up, run until duration / Ctrl-C / a node exits; return the exit status."""
        stop_reason = "duration"
        status = 0
        interrupted = threading.Event()

        def on_signal(signum, _frame):  # noqa: ANN001 - signal handler signature
            interrupted.set()

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.start()
            if not self.wait_ready(ready_timeout):
                dead = self.first_exit()
                if dead is not None:
                    self.say(f"{dead.spec.name} exited with {dead.proc.returncode} while starting")
                self.stop()
                return 1
            deadline = None if duration is None else time.monotonic() + duration
            while True:
                if interrupted.is_set():
                    stop_reason = "interrupted"
                    break
                dead = self.first_exit()
                if dead is not None:
                    rc = dead.proc.returncode
                    ok = dead.spec.exit_ok and rc == 0
                    stop_reason = f"{dead.spec.name} exited with status {rc}"
                    status = 0 if ok else (rc if rc and rc > 0 else 1)
                    break
                if deadline is not None and time.monotonic() >= deadline:
                    break
                time.sleep(0.05)
            self.say(f"stopping ({stop_reason})")
        finally:
            self.stop()
            for s, h in old.items():
                signal.signal(s, h)
        others = [r for r in self.running if r.proc.returncode not in (0, -signal.SIGINT, None)]
        if status == 0 and stop_reason in ("duration", "interrupted") and others:
            self.say("unclean exits: " + ", ".join(f"{r.spec.name}={r.proc.returncode}" for r in others))
        self.say(f"done, status {status}")
        return status


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("graph", help="graph YAML (e.g. gt_bringup/launch/gt.graph.yaml)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    ap.add_argument("--ready-timeout", type=float, default=30.0, help="seconds for all nodes to come up")
    ap.add_argument("--set", action="append", default=[], metavar="NODE.PARAM:=VALUE", help="parameter override")
    ap.add_argument("--namespace", default=None, help="namespace of every node (default: the graph's)")
    ap.add_argument("--use-sim-time", default=None, type=parse_bool, help="true/false (default: the graph's)")
    ap.add_argument("--unit-profile", default="", help="unit profile file for the nodes that take one")
    ap.add_argument("--params-file", default="", help="extra parameter file for every node")
    ap.add_argument("--record", default="", metavar="DIR", help="also run the recorder into this bag folder")
    ap.add_argument("--dashboard", action="store_true", help="also run the dashboard node (its page's URL is logged)")
    ap.add_argument("--unit-clock", action="store_true",
                    help="the unit's own clock, <namespace>/clock, instead of /clock (several simulated units on "
                         "one domain)")
    ap.add_argument("--print", action="store_true", help="print the node command lines and exit")
    a = ap.parse_args(argv)
    try:
        graph = load_graph(a.graph, a.set, namespace=a.namespace, use_sim_time=a.use_sim_time,
                           unit_profile=a.unit_profile, params_file=a.params_file, record=a.record,
                           dashboard=a.dashboard, unit_clock=a.unit_clock)
        cmds = [command(spec, graph) for spec in graph.nodes]
    except (GraphError, FileNotFoundError) as exc:
        print(f"launcher: {exc}", file=sys.stderr)
        return 2
    if a.print:
        for c in cmds:
            print(" ".join(c))
        return 0
    return Launcher(graph).run(a.duration, a.ready_timeout)


if __name__ == "__main__":
    sys.exit(main())
