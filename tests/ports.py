"""Free TCP ports on 127.0.0.1 for the servers that tests and benchmarks start (OPC UA plants, dashboards).

A port is drawn at random from the `BELOW` ports under the kernel's ephemeral range
(``/proc/sys/net/ipv4/ip_local_port_range``) and checked free by binding it once. A port bound to 0 and
released comes from the ephemeral range, from which every outgoing connection (an OPC UA or HTTP client, DDS)
also takes its local port: between the pick and the server's bind, a client elsewhere in the run can be given
it, and the server fails with EADDRINUSE. Below the range only an explicit bind takes a port.
"""
from __future__ import annotations

import random
import socket
from pathlib import Path

__all__ = ["BELOW", "ephemeral_range", "free_port"]

BELOW = 16384                     # ports drawn from [lo - BELOW, lo), never under 1024
RANGE_FILE = Path("/proc/sys/net/ipv4/ip_local_port_range")
_RNG = random.SystemRandom()      # not the tests' seeded `random`: two processes must not draw alike


def ephemeral_range(path: Path = RANGE_FILE) -> tuple[int, int]:
    """The kernel's ephemeral port range (Linux's default 32768-60999 when the file is missing or unreadable)."""
    try:
        lo, hi = (int(x) for x in path.read_text().split())
    except (OSError, ValueError):
        return 32768, 60999
    return lo, hi


def _bindable(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port(host: str = "127.0.0.1", path: Path = RANGE_FILE) -> int:
    """A TCP port free on ``host`` now, under the ephemeral range; the kernel's pick (bound to 0) when no port
    under the range is left or there is none (a range starting at 1024)."""
    lo, _ = ephemeral_range(path)
    first = max(1024, lo - BELOW)
    for _ in range(100 if first < lo else 0):
        port = _RNG.randrange(first, lo)
        if _bindable(host, port):
            return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
