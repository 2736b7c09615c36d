"""Console entry points of the gt nodes: nothing heavy is imported before the process can stop quietly.

Importing a node module (numpy, scipy, python-control, rclpy) takes seconds, far longer on a loaded
machine; a SIGINT or SIGTERM in that time ends the process with exit 0 and no traceback. From the node's
``main()`` on, its own handlers shut it down in order; once it has released everything (threads joined,
ROS shut down) the process ends at once: the interpreter's teardown of python-control and matplotlib takes
seconds on a loaded machine, long enough for a launcher to escalate to SIGTERM/SIGKILL.

Each package keeps a two-line ``entry.py`` naming its node module (console scripts need a callable).
"""
from __future__ import annotations

import importlib
import os
import signal
import sys


def _quiet_until_main() -> None:
    def stop(signum, frame):  # noqa: ARG001 - signal handler signature
        raise SystemExit(0)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop)


def run_quietly(module: str, func: str = "main") -> int:
    """Import ``module`` with quiet SIGINT/SIGTERM handlers in place, run its ``func()`` and end the process
    with its exit status at once (no interpreter teardown)."""
    _quiet_until_main()
    main = getattr(importlib.import_module(module), func)
    rc = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(int(rc or 0))
