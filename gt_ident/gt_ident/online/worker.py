"""A worker process for the online fits (no ROS).

A Hammerstein refit or a COBRA fit holds the GIL for up to a second; run in a thread of the node it
would starve the node's executor and let reliable readers fall behind at accelerated sim rates. The
node therefore runs them here: one spawned process, fed over a pipe, that dies with its parent
(PR_SET_PDEATHSIG) so no fit outlives a stopped node.
"""
from __future__ import annotations

import multiprocessing
import signal
import threading
from typing import Any, Callable

from gt_ident.online.errors import WorkerDied


def _die_with_parent() -> None:
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _serve(conn) -> None:
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the node decides when the worker stops
    while True:
        try:
            item = conn.recv()
        except EOFError:
            return
        if item is None:
            return
        fn, args = item
        try:
            conn.send((True, fn(*args)))
        except Exception as exc:  # returned to the caller, who decides
            conn.send((False, exc))


class FitWorker:
    """Run picklable top-level functions in one child process, one call at a time."""

    def __init__(self) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._start()

    def _start(self) -> None:
        self._conn, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_serve, args=(child,), daemon=True, name="gt_ident_fit")
        # Started with SIGINT ignored (a spawned Python keeps an inherited SIG_IGN), so a Ctrl-C to the process
        # group during the child's imports cannot raise KeyboardInterrupt there; the node decides when it
        # stops. (Only the main thread may change handlers; a restart from the fit thread goes without.)
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            self._proc.start()
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        child.close()

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """fn(*args) in the worker; its exception is re-raised here."""
        try:
            self._conn.send((fn, args))
            ok, value = self._conn.recv()
        except (EOFError, BrokenPipeError, OSError) as exc:
            self.close()
            self._start()
            raise WorkerDied(f"fit worker died: {exc!r}") from exc
        if not ok:
            raise value
        return value

    def close(self) -> None:
        try:
            self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=1.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=1.0)
        self._conn.close()
