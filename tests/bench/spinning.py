"""An rclpy executor spun in a thread of its own, shared by the benchmark scripts (each imports it from its own
folder, the first entry of sys.path when it runs as a script)."""
from __future__ import annotations

import threading
from typing import Any, Callable


def spin_in_thread(executor: Any, step_s: float) -> Callable[[], None]:
    """Spin ``executor`` in slices of ``step_s`` seconds in a daemon thread; returns the function that stops
    the thread and waits (at most 5 s) for it to end."""
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=step_s)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()

    def stop_spinning() -> None:
        stop.set()
        thread.join(5.0)

    return stop_spinning
