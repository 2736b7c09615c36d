"""The main loop every gt node shares: init, construct, spin, shut down in order.

Own SIGINT/SIGTERM handlers (rclpy's would invalidate the context under the node's threads' feet): a signal
sets an event, the loop ends, the node's ``shutdown()`` joins its threads, then the executor, the node and
the context go, and ``main`` returns 0 without a traceback. A node that cannot be built from its
parameters (``config_errors``) prints one line naming the problem and returns 2.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def stop_on_signals() -> threading.Event:
    """SIGINT and SIGTERM set the returned event (the node then shuts down in order: exit 0, no traceback)."""
    stop = threading.Event()

    def handler(signum, frame):  # noqa: ARG001 - signal handler signature
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    return stop


def init(args: list[str] | None, name: str) -> bool:
    """rclpy.init without rclpy's signal handlers; False (with one line on stderr) when rcl refuses the
    arguments (a missing or broken parameter file)."""
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's own error type for bad --ros-args
        print(f"{name}: cannot start: {exc}", file=sys.stderr, flush=True)
        return False
    return True


def make_executor(events: bool = True):
    """The events executor cuts the lockstep round trip 2-4x; GT_ROS_EXECUTOR=single falls back."""
    if events and os.environ.get("GT_ROS_EXECUTOR") != "single":
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None = None,
             config_errors: tuple[type[BaseException], ...] = (ValueError, TypeError),
             finished: Callable[[Node], bool] | None = None,
             after: Callable[[Node, object, threading.Event], None] | None = None,
             events: bool = True) -> int:
    """Run the node ``factory()`` builds until SIGINT/SIGTERM (or ``finished(node)``); 0, or 2 when it
    cannot start. ``after(node, executor, stop)`` runs once the loop ends and before the node shuts
    down (e.g. drain what is queued). The node's ``start()`` and ``shutdown()`` are called if it has them."""
    if not init(args, name):
        return 2
    stop = stop_on_signals()
    try:
        node = factory()
    except (*config_errors, ParameterException) as exc:
        print(f"{name}: bad configuration: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = make_executor(events)
    executor.add_node(node)
    try:
        if hasattr(node, "start"):
            node.start()
        while rclpy.ok() and not stop.is_set() and not (finished is not None and finished(node)):
            executor.spin_once(timeout_sec=0.1)  # (EventsExecutor.spin() does not return on shutdown)
        if after is not None:
            after(node, executor, stop)
    except ExternalShutdownException:
        pass
    finally:
        if hasattr(node, "shutdown"):
            node.shutdown()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
