"""gt_ros, the shell every node shares: descriptors, a bad configuration (exit 2, one line), SIGTERM (exit 0,
no traceback), the quiet entry point. Real processes: the behaviour is about signals and exit codes."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from gt_ros.params import describe

ROOT = Path(__file__).resolve().parents[2]

NODE = r"""
import sys
sys.path.insert(0, sys.argv[1])
from rclpy.node import Node
from gt_ros.run import run_node

class Dummy(Node):
    def __init__(self):
        super().__init__("gt_ros_dummy")
        if sys.argv[2] == "bad":
            raise ValueError("rate_hz 55 is outside 4..10")
        self.started = self.stopped = False
    def start(self):
        print("started", flush=True)
    def shutdown(self):
        print("shut down in order", flush=True)

sys.exit(run_node(Dummy, "dummy_node", config_errors=(ValueError,)))
"""


def _spawn(mode: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", NODE, str(ROOT / "gt_ros"), mode], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_describe_ranges_and_read_only():
    d = describe("samples per window", 256, 1_000_000, True, True)
    assert d.read_only and d.integer_range[0].from_value == 256 and d.integer_range[0].to_value == 1_000_000
    assert not d.floating_point_range
    f = describe("load", 0.4, 0.9)
    assert not f.read_only and abs(f.floating_point_range[0].to_value - 0.9) < 1e-12 and not f.integer_range
    assert not describe("free text").floating_point_range


def test_bad_configuration_exits_2_with_the_reason():
    p = _spawn("bad")
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2, (out, err)
    assert "dummy_node: bad configuration: rate_hz 55 is outside 4..10" in err and "Traceback" not in err


def test_sigterm_and_sigint_shut_down_in_order_exit_0():
    for sig in (signal.SIGTERM, signal.SIGINT):
        p = _spawn("ok")
        try:
            deadline = time.monotonic() + 60
            line = ""
            while "started" not in line and time.monotonic() < deadline:
                line = p.stdout.readline()
            assert "started" in line
            p.send_signal(sig)
            out, err = p.communicate(timeout=30)
        finally:
            if p.poll() is None:
                p.kill()
        assert p.returncode == 0, (sig, out, err)
        assert "shut down in order" in out and "Traceback" not in err


def test_quiet_entry_point_stops_during_a_slow_import(tmp_path):
    slow = tmp_path / "slow_mod.py"
    slow.write_text("import time\ntime.sleep(30)\ndef main():\n    return 0\n")
    code = (f"import sys; sys.path[:0] = [{str(ROOT / 'gt_ros')!r}, {str(tmp_path)!r}]\n"
            "from gt_ros.entry import run_quietly\nprint('importing', flush=True)\nrun_quietly('slow_mod')\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "importing" in p.stdout.readline()
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0 and "Traceback" not in err
