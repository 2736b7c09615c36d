"""Serve the dashboard page from a `DashboardState` with a Bokeh server in its own thread (core, no rclpy).

The server thread owns its asyncio/tornado loop; the producer (ROS callbacks) only appends to the state
under a short lock, so neither side ever waits for the other. A browser that disconnects just ends its
session (Bokeh drops its periodic callback); the state does not know pages exist.

Off loopback the page is served only over TLS and behind a login (`gt_ident.dashboard.access` decides,
`gt_ident.dashboard.auth` logs in): `serve_app` refuses to bind otherwise, whoever calls it.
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

from gt_ident.dashboard.auth import server_options
from gt_ident.dashboard.access import CLI, Access, Spelling, check_access, is_loopback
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
          start_timeout: float = 20.0, keep_s: float = 0.0, access: Access = Access(),
          names: Spelling = CLI) -> DashboardServer:
    """Serve the page of ``state`` on ``address:port`` (port 0: a free one); returns once it listens.
    ``keep_s`` > 0: the strip charts keep only their newest ``keep_s`` seconds in the browser (live pages).
    ``access``: TLS and login (required off loopback; ``names`` spell the settings in a refusal)."""
    app = Application(FunctionHandler(partial(build, state=state, source=source, window_s=window_s,
                                              update_ms=update_ms, max_rows=max_rows, keep_s=keep_s)))
    return serve_app(app, port, address, start_timeout, access, names)


def serve_app(app: Application, port: int = 5006, address: str = "127.0.0.1",
              start_timeout: float = 20.0, access: Access = Access(), names: Spelling = CLI) -> DashboardServer:
    """Serve a Bokeh application at ``/`` in a thread of its own; returns once it listens.
    `DashboardAccessError` (before anything is bound) if ``access`` does not allow ``address``."""
    check_access(address, access, names)
    options = server_options(access)
    port = port or _free_port(address)
    ready = threading.Event()
    box: dict[str, object] = {}

    def run() -> None:
        asyncio.set_event_loop(asyncio.new_event_loop())
        loop = IOLoop.current()
        try:
            server = Server({"/": app}, io_loop=loop, port=port, address=address,
                            allow_websocket_origin=_origins(address, port),
                            check_unused_sessions_milliseconds=2000, unused_session_lifetime_milliseconds=5000,
                            **options)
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
    host = f"[{address}]" if ":" in address else address
    return DashboardServer(f"{'https' if access.tls else 'http'}://{host}:{port}/", box["loop"], box["server"],
                           thread)  # type: ignore[arg-type]


def _origins(address: str, port: int) -> list[str]:
    """Hosts a page's websocket may come from (as the browser addressed the server): the address itself and
    localhost; for every interface ("", 0.0.0.0, ::) also this machine's host names. (An IPv6 literal cannot
    be written in Bokeh's ``host:port`` allowlist: a page on one is reached by a host name.)"""
    hosts = {address, "localhost"}
    if not is_loopback(address) and address in ("", "0.0.0.0", "::"):
        hosts |= {socket.gethostname(), socket.getfqdn()}
    return sorted(f"{h}:{port}" for h in hosts if h and h != "0.0.0.0" and ":" not in h)


def _free_port(address: str) -> int:
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    with socket.socket(family) as s:
        s.bind((address, 0))
        return int(s.getsockname()[1])
