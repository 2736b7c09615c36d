"""Console entry point of ``ident_node``: it imports nothing heavy before it can stop quietly.

Importing the node module (numpy, scipy, python-control, rclpy) takes seconds, far longer on a loaded
machine; a SIGINT or SIGTERM in that time ends the process with exit 0 and no traceback. From its
``main()`` on, the node's own handlers shut it down in order; once it has released everything (threads
joined, ROS shut down) the process ends at once: the interpreter's teardown of python-control and
matplotlib takes seconds on a loaded machine, long enough for a launcher to escalate to SIGTERM/SIGKILL.
"""
from __future__ import annotations

import os
import signal
import sys


def _quiet_until_main() -> None:
    def stop(signum, frame):  # noqa: ARG001 - signal handler signature
        raise SystemExit(0)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop)


def ident_node() -> int:
    _quiet_until_main()
    from gt_ident.online.node import main

    rc = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)
