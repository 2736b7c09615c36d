"""Shared fixtures of the gt_plant tests: certificates made once per session, users with password files,
free loopback ports, a bounded way to run a coroutine, and one secured asyncua server on 127.0.0.1 in a
thread of its own (its event loop is not the test's, so a test's client runs with `run_bounded`).

    def test_x(pki, plant_users, plant_server, bridge_section, run_bounded):
        section = bridge_section(plant_server.url, user="gt-writer")
        client = run_bounded(connect_client(section, plant_users.passwords["gt-writer"]))
"""
from __future__ import annotations

import asyncio
import secrets
import threading
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Awaitable, Callable, Coroutine, Mapping

import pytest

from gt_plant.certs import Pki, make_pki
from gt_plant.security import PlantUser, load_users, secure_server
from gt_unit.opcua import OpcUaSection, OpcUaUser
from ports import free_port as free_loopback_port

#: Node ids of `plant_server` (namespace "urn:gt:test:plant" is index 2).
NAMESPACE = "urn:gt:test:plant"
COMMAND_NODE = "ns=2;s=Test.Command"     # Double, writable
SPEED_NODE = "ns=2;s=Test.Speed"         # Double, read-only
SPEED_VALUE = 3000.0
PERMISSIVE_NODE = "ns=2;s=Test.Permissive"   # Boolean, writable, but not by gt-writer (write_nodes)


def run_bounded(coro: Coroutine[Any, Any, Any], timeout_s: float = 10.0) -> Any:
    """Run ``coro`` in a new event loop, cancelled after ``timeout_s`` (asyncio.TimeoutError)."""
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


@pytest.fixture(name="free_port")
def _free_port() -> Callable[[], int]:
    return free_loopback_port


@pytest.fixture(name="run_bounded")
def _run_bounded() -> Callable[..., Any]:
    return run_bounded


@pytest.fixture(scope="session")
def pki(tmp_path_factory) -> Pki:
    """Server and bridge certificates that trust each other (`gt_plant.certs.make_pki`)."""
    return make_pki(tmp_path_factory.mktemp("pki") / "certs")


@pytest.fixture(scope="session")
def stranger_pki(tmp_path_factory) -> Pki:
    """A second pair nobody in `pki` trusts (an unknown client, an impostor server)."""
    return make_pki(tmp_path_factory.mktemp("stranger") / "certs")


@dataclass(frozen=True)
class PlantUsers:
    """A users file with gt's writer and reader and the plant's own admin (a writer of everything writable),
    their owner-only password files and the passwords."""

    users_file: Path
    users: tuple[PlantUser, ...]
    passwords: Mapping[str, str]

    def __repr__(self) -> str:
        return f"PlantUsers({self.users_file})"


@pytest.fixture(scope="session")
def plant_users(tmp_path_factory) -> PlantUsers:
    d = tmp_path_factory.mktemp("users")
    (d / "secrets").mkdir(mode=0o700)
    passwords = {name: secrets.token_urlsafe(18) for name in ("gt-writer", "gt-reader", "plant-admin")}
    for name, pw in passwords.items():
        f = d / "secrets" / name
        f.write_text(pw + "\n")
        f.chmod(0o600)
    users_file = d / "users.yaml"
    users_file.write_text("users:\n"
                          "  - {name: gt-writer, password_file: secrets/gt-writer, role: write}\n"
                          "  - {name: gt-reader, password_file: secrets/gt-reader, role: read}\n"
                          "  - {name: plant-admin, password_file: secrets/plant-admin, role: write}\n")
    return PlantUsers(users_file, load_users(users_file), MappingProxyType(passwords))


class ServerThread:
    """An asyncua server on 127.0.0.1 whose event loop runs in a thread; `call` runs a coroutine there."""

    command_node = COMMAND_NODE
    permissive_node = PERMISSIVE_NODE
    speed_node = SPEED_NODE
    speed_value = SPEED_VALUE

    def __init__(self, url: str) -> None:
        self.url = url
        self.server: Any = None
        self.nodes: dict[str, Any] = {}
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="opcua-test-server", daemon=True)

    def call(self, coro: Awaitable[Any], timeout_s: float = 10.0) -> Any:
        """The result of ``coro`` run on the server's loop, waited for at most ``timeout_s``."""
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout_s)

    def start(self, configure: Callable[[Any], Awaitable[None]], timeout_s: float = 30.0) -> None:
        self._thread.start()
        self.call(self._start(configure), timeout_s)

    async def _start(self, configure: Callable[[Any], Awaitable[None]]) -> None:
        from asyncua import Server

        server = Server()
        await server.init()
        server.set_endpoint(self.url)
        server.disable_clock()
        await configure(server)
        idx = await server.register_namespace(NAMESPACE)
        folder = await server.nodes.objects.add_object(idx, "Test")
        cmd = await folder.add_variable(COMMAND_NODE, "Command", 0.0)
        await cmd.set_writable()
        speed = await folder.add_variable(SPEED_NODE, "Speed", SPEED_VALUE)
        permissive = await folder.add_variable(PERMISSIVE_NODE, "Permissive", False)
        await permissive.set_writable()
        self.nodes = {"command": cmd, "speed": speed, "permissive": permissive}
        await server.start()
        self.server = server

    def value(self, key: str) -> Any:
        """The server-side value of node ``key`` of `nodes`."""
        return self.call(self.nodes[key].read_value())

    def write(self, key: str, value: Any) -> None:
        """Write a value server-side (the plant's own write, not a client's)."""
        self.call(self.nodes[key].write_value(value))

    def stop(self) -> None:
        try:
            if self.server is not None and self._loop.is_running():
                self.call(self.server.stop())
        finally:
            if self._thread.is_alive():
                self._loop.call_soon_threadsafe(self._loop.stop)
                self._thread.join(10.0)
            if not self._thread.is_alive():
                self._loop.close()


@pytest.fixture(scope="session")
def plant_server(pki, plant_users):
    """One secured server for the session: Basic256Sha256 SignAndEncrypt, trusting `pki`'s bridge, with
    `plant_users`; ``command_node`` (Double) writable, ``speed_node`` (Double, ``speed_value``) read-only,
    ``permissive_node`` (Boolean) writable by plant-admin only."""

    async def configure(server):
        await secure_server(server, policy="Basic256Sha256", certificate=pki.server_cert,
                            private_key=pki.server_key, trusted=pki.server_trusted, users=plant_users.users,
                            write_nodes={"gt-writer": [COMMAND_NODE]})

    st = ServerThread(f"opc.tcp://127.0.0.1:{free_loopback_port()}/gt/test")
    try:
        st.start(configure)
        yield st
    finally:
        st.stop()


@pytest.fixture
def bridge_section(pki, plant_users) -> Callable[..., OpcUaSection]:
    """``bridge_section(url, user="gt-writer", certificate=..., private_key=..., trusted=...)``: an
    ``opcua:`` section as the bridge gets it from a profile (password from the user's file)."""

    def make(url: str, user: str = "gt-writer", certificate: Path | None = None, private_key: Path | None = None,
             trusted: Path | None = None, policy: str = "Basic256Sha256") -> OpcUaSection:
        pw_file = plant_users.users_file.parent / "secrets" / user
        return OpcUaSection(url, policy, "SignAndEncrypt", certificate or pki.bridge_cert,
                            private_key or pki.bridge_key, trusted or pki.trusted,
                            OpcUaUser(user, password_file=pw_file), MappingProxyType({"speed": SPEED_NODE}),
                            None, None, 1.0, MappingProxyType({}))

    return make
