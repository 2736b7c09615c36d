"""tests/ports.py: ports under the ephemeral range, free, and the kernel's pick when there is no room."""
from __future__ import annotations

import socket

from ports import BELOW, ephemeral_range, free_port


def test_ports_are_drawn_under_the_ephemeral_range_and_are_free():
    lo, hi = ephemeral_range()
    assert 1024 <= lo <= hi
    got = {free_port() for _ in range(40)}
    assert all(max(1024, lo - BELOW) <= p < lo for p in got), sorted(got)
    assert len(got) > 30                                  # drawn, not the same port each time
    for p in list(got)[:5]:                               # a server can bind each of them
        with socket.socket() as s:
            s.bind(("127.0.0.1", p))
            s.listen()


def test_a_taken_port_is_not_given_and_a_range_from_1024_falls_back_to_the_kernel(tmp_path, monkeypatch):
    taken = free_port()
    narrow = tmp_path / "range"
    narrow.write_text(f"{taken + 1}\t60999\n")
    monkeypatch.setattr("ports.BELOW", 1)                 # only `taken` under that range
    with socket.socket() as s:
        s.bind(("127.0.0.1", taken))                      # taken: the kernel's pick comes instead
        p = free_port(path=narrow)
        assert free_port(path=narrow) != taken
    assert p != taken and p > taken, (p, taken)
    narrow.write_text("1024 60999\n")                    # nothing under the range at all
    assert free_port(path=narrow) >= 1024
    narrow.write_text("garbage\n")
    assert ephemeral_range(narrow) == (32768, 60999)
