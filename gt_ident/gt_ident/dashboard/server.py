"""Serve the dashboard page from a `DashboardState` with a Bokeh server in its own thread (core, no rclpy).

The server thread owns its asyncio/tornado loop; the producer (ROS callbacks) only appends to the state
under a short lock, so neither side ever waits for the other. A browser that disconnects just ends its
session (Bokeh drops its periodic callback); the state does not know pages exist.
"""
from __future__ import annotations

import asyncio
import socket
import threading
from dataclasses import dataclass
from functools import partial

from bokeh.application import Application
from bokeh.application.handlers.function import FunctionHandler
from bokeh.server.server import Server
from tornado.ioloop import IOLoop

from gt_ident.dashboard.errors import DashboardServerError
from gt_ident.dashboard.page import build
from gt_ident.dashboard.state import DashboardState


@dataclass
class DashboardServer:
    """A running server: ``url``, ``stop()``."""

    url: str
    _loop: IOLoop
    _server: Server
    _thread: threading.Thread

    def stop(self, timeout: float = 5.0) -> None:
        if not self._thread.is_alive():
            return

        def _halt() -> None:
            self._server.stop()
            self._loop.stop()

        self._loop.add_callback(_halt)
        self._thread.join(timeout)

    @property
    def sessions(self) -> int:
        """Open page sessions (browsers connected)."""
        return len(self._server.get_sessions("/"))


def serve(state: DashboardState, port: int = 5006, address: str = "127.0.0.1", source: str = "live",
          window_s: float = 300.0, update_ms: int = 1000, max_rows: int = 6000,
          start_timeout: float = 20.0, keep_s: float = 0.0) -> DashboardServer:
    """Serve the page of ``state`` on ``address:port`` (port 0: a free one); returns once it listens.
    ``keep_s`` > 0: the strip charts keep only their newest ``keep_s`` seconds in the browser (live pages)."""
    app = Application(FunctionHandler(partial(build, state=state, source=source, window_s=window_s,
                                              update_ms=update_ms, max_rows=max_rows, keep_s=keep_s)))
    return serve_app(app, port, address, start_timeout)


def serve_app(app: Application, port: int = 5006, address: str = "127.0.0.1",
              start_timeout: float = 20.0) -> DashboardServer:
    """Serve a Bokeh application at ``/`` in a thread of its own; returns once it listens."""
    port = port or _free_port(address)
    ready = threading.Event()
    box: dict[str, object] = {}

    def run() -> None:
        asyncio.set_event_loop(asyncio.new_event_loop())
        loop = IOLoop.current()
        try:
            server = Server({"/": app}, io_loop=loop, port=port, address=address,
                            allow_websocket_origin=[f"{address}:{port}", f"localhost:{port}"],
                            check_unused_sessions_milliseconds=2000, unused_session_lifetime_milliseconds=5000)
            server.start()
        except Exception as exc:          # noqa: BLE001 - reported to the caller below
            box["error"] = exc
            ready.set()
            return
        box["loop"], box["server"] = loop, server
        ready.set()
        loop.start()
        loop.close(all_fds=True)

    thread = threading.Thread(target=run, name="gt-dashboard-http", daemon=True)
    thread.start()
    if not ready.wait(start_timeout):
        raise DashboardServerError(f"dashboard server did not start within {start_timeout:g} s")
    if "error" in box:
        raise DashboardServerError(f"dashboard server on {address}:{port} did not start: {box['error']}")
    return DashboardServer(f"http://{address}:{port}/", box["loop"], box["server"], thread)  # type: ignore[arg-type]


def _free_port(address: str) -> int:
    with socket.socket() as s:
        s.bind((address, 0))
        return int(s.getsockname()[1])
