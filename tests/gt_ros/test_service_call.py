"""gt_ros.service_call: a request whose response the server dropped is sent again, and only while unanswered."""
from __future__ import annotations

import time

from gt_ros import service_call


class Future:
    def __init__(self) -> None:
        self.value = None

    def done(self) -> bool:
        return self.value is not None

    def result(self):
        return self.value


class DroppingClient:
    """Answers the sends numbered in ``answered`` (1-based) with their number, at once or after ``late_s``;
    the others never get an answer (a response the server dropped)."""

    def __init__(self, answered: set[int], late_s: float = 0.0) -> None:
        self.answered, self.late_s = answered, late_s
        self.sent: list[tuple[float, Future]] = []
        self.removed: list[Future] = []

    def call_async(self, request):
        f = Future()
        self.sent.append((time.monotonic(), f))
        return f

    def remove_pending_request(self, future) -> None:
        self.removed.append(future)

    def wait(self, done, seconds: float) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not done():
            for k, (t, f) in enumerate(self.sent, 1):
                if k in self.answered and f.value is None and time.monotonic() - t >= self.late_s:
                    f.value = f"answer {k}"
            time.sleep(0.002)
        return done()


def test_a_dropped_response_is_asked_again_and_the_second_answer_returned():
    c = DroppingClient({2})
    assert service_call.call(c, "req", timeout_s=5.0, resend_s=0.2, wait=c.wait) == "answer 2"
    assert len(c.sent) == 2 and c.sent[1][0] - c.sent[0][0] >= 0.2
    assert c.removed == [c.sent[0][1]]                        # the unanswered send is no longer pending


def test_an_answer_once_the_request_was_sent_again_is_taken_and_nothing_more_is_sent():
    c = DroppingClient({1}, late_s=0.3)                       # a slow server: the first send answers after 0.3 s
    assert service_call.call(c, "req", timeout_s=5.0, resend_s=0.2, wait=c.wait) == "answer 1"
    assert len(c.sent) == 2 and c.removed == [c.sent[1][1]]


def test_no_answer_at_all_is_none_after_the_timeout_with_every_send_withdrawn():
    c = DroppingClient(set())
    t0 = time.monotonic()
    assert service_call.call(c, "req", timeout_s=1.0, resend_s=0.25, wait=c.wait) is None
    took = time.monotonic() - t0
    assert 1.0 <= took < 5.0, took          # ends at the timeout (the upper bound leaves room for a loaded machine)
    assert 2 <= len(c.sent) <= 5 and c.removed == [f for _, f in c.sent]   # one send per 0.25 s at most


def test_without_resend_a_request_is_sent_once():
    c = DroppingClient({2})
    assert service_call.call(c, "req", timeout_s=0.5, resend_s=None, wait=c.wait) is None
    assert len(c.sent) == 1 and c.removed == [c.sent[0][1]]
    once = DroppingClient({1})
    assert service_call.call(once, "req", timeout_s=0.5, resend_s=None, wait=once.wait) == "answer 1" and len(once.sent) == 1
