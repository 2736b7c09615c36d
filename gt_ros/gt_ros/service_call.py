"""A service call that survives a dropped response: send, and send again while no answer comes.

rmw_fastrtps answers a request only once the service's response writer has matched the client's response
reader; it waits about 100 ms for that match and otherwise drops the response ("client will not receive
response"; rclpy warns "failed to send response (timeout)" in the server). ``wait_for_service`` only says the
client has matched the server, not the reverse, so on a busy machine (discovery slower than 100 ms) the first
call of a new client can go unanswered for good. `call` sends the request again after ``resend_s`` seconds
without an answer, until ``timeout_s``; the first answer to any of the sends is the result. Use it for requests
that set a state (a load, a fault, a parameter): sending one twice leaves the server where one send does.
``resend_s`` None sends once (a request whose repetition would act twice).

No rclpy import here: the client and the wait are handed in (a probe spins its executor, a client with its
own spinning thread sleeps), so the logic is tested without a ROS graph.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Protocol

__all__ = ["Client", "RESEND_S", "call", "sleep_until"]

#: seconds without an answer after which a request is sent again (discovery under load takes a second or two)
RESEND_S = 3.0


class Client(Protocol):
    """What `call` uses of an ``rclpy.client.Client``."""

    def call_async(self, request: Any) -> Any: ...

    def remove_pending_request(self, future: Any) -> None: ...


def sleep_until(done: Callable[[], bool], seconds: float) -> bool:
    """Poll ``done()`` every 10 ms for at most ``seconds`` (for a client whose node another thread spins)."""
    end = time.monotonic() + seconds
    while not done() and time.monotonic() < end:
        time.sleep(0.01)
    return done()


def call(client: Client, request: Any, timeout_s: float, resend_s: float | None = RESEND_S,
         wait: Callable[[Callable[[], bool], float], object] = sleep_until) -> Any | None:
    """The response to ``request`` on ``client``, or None when none came within ``timeout_s``.

    ``wait(done, seconds)`` returns once ``done()`` is true or ``seconds`` have passed: `sleep_until` when another
    thread spins the client's node, a spin of its executor otherwise. A send unanswered after ``resend_s`` is
    given up (its pending entry removed) and the request sent again."""
    deadline = time.monotonic() + timeout_s
    futures: list[Any] = []
    while True:
        futures.append(client.call_async(request))
        left = deadline - time.monotonic()
        wait(lambda: any(f.done() for f in futures), left if resend_s is None else max(0.0, min(resend_s, left)))
        done = next((f for f in futures if f.done()), None)
        if done is not None or resend_s is None or time.monotonic() >= deadline:
            for f in futures:
                if f is not done:
                    client.remove_pending_request(f)
            return None if done is None else done.result()
