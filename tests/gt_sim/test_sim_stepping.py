"""gt_sim.stepping: the simulator node's stepping thread, lockstep handshake and free-run, driven through fake
hooks (no ROS): a fake simulator counts time, the published samples are recorded."""
from __future__ import annotations

import threading
import time
from types import SimpleNamespace
from typing import Any

import pytest

from gt_sim.stepping import Hooks, Stepper

DT = 0.1
PARAMS = {"duration_s": 0.0, "real_time_factor": 0.0, "lockstep": False, "lockstep_timeout_s": 60.0,
          "lockstep_max_timeouts": 5, "lost_partner_ramp": [5.0, 4.0], "lockstep_start_timeout_s": 0.0}


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, message: str, **_: Any) -> None:
        self.lines.append(("info", message))

    def warn(self, message: str, **_: Any) -> None:
        self.lines.append(("warn", message))

    def error(self, message: str, **_: Any) -> None:
        self.lines.append(("error", message))


class Harness:
    """A stepper on a fake simulator whose time advances DT per step; every published (k, t, command) kept."""

    def __init__(self, fail_at: int | None = None, **params: Any) -> None:
        self.params = {**PARAMS, **params}
        self.published: list[tuple[int, float, tuple[float, ...]]] = []
        self.log = Log()
        self._n = 0
        self._fail_at = fail_at
        self._cmds: list[tuple[float, ...]] = []
        self.stepper = Stepper(Hooks(step=self._step, publish=self._publish, param=self.params.__getitem__,
                                     log=self.log, peers_missing=lambda: [], context_ok=lambda: True), DT)

    def _step(self, cmd: tuple[float, ...]) -> SimpleNamespace:
        if self._fail_at is not None and self._n == self._fail_at:
            raise RuntimeError("boom")
        self._n += 1
        self._cmds.append(cmd)
        return SimpleNamespace(t=round(self._n * DT, 9))

    def _publish(self, s: SimpleNamespace, k: int, t: float) -> None:
        self.published.append((k, t, self._cmds[-1]))

    def wait_for(self, cond, timeout: float = 10.0) -> None:
        end = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < end, "timed out"
            time.sleep(0.005)


@pytest.fixture
def harness():
    made: list[Harness] = []

    def make(**kw: Any) -> Harness:
        h = Harness(**kw)
        made.append(h)
        return h

    yield make
    for h in made:
        h.stepper.shutdown()


def test_free_run_stops_at_the_duration(harness):
    h = harness(duration_s=1.0)
    h.stepper.start()
    h.wait_for(h.stepper.finished.is_set)
    assert [k for k, _, _ in h.published] == list(range(10))
    assert h.published[-1][1] == pytest.approx(1.0)
    s = h.stepper.summary()
    assert s["samples"] == 10 and s["sim_s"] == 1.0 and s["lockstep_timeouts"] == 0


def test_free_run_keeps_the_real_time_factor(harness):
    h = harness(duration_s=0.5, real_time_factor=5.0)   # 0.5 simulated s at 5x: 0.1 wall s at least
    t0 = time.monotonic()
    h.stepper.start()
    h.wait_for(h.stepper.finished.is_set)
    assert time.monotonic() - t0 >= 0.08


def test_lockstep_steps_on_the_answer_to_the_newest_sample_only(harness):
    h = harness(lockstep=True)
    h.stepper.start()
    h.wait_for(lambda: len(h.published) == 1)
    h.stepper.on_command(0, 1.0, 2.0)                  # answers sample 0: sample 1 is stepped right away
    assert [k for k, _, _ in h.published] == [0, 1] and h.published[1][2] == (1.0, 2.0)
    h.stepper.on_command(0, 3.0, 4.0)                  # an older sample: kept as command, no step
    assert len(h.published) == 2 and h.stepper.cmd == (3.0, 4.0)
    h.stepper.on_command(1, float("nan"), 4.0)         # non-finite: the last command goes on
    assert h.published[-1] == (2, pytest.approx(0.3), (3.0, 4.0))
    assert h.stepper.last_reason == "non-finite outer-loop command for sample 1 ignored"
    assert len(h.stepper.book.latencies) == 2 and len(h.stepper.book.step_wall) == 2


def test_lockstep_times_out_loses_the_partner_free_runs_and_takes_it_back(harness):
    h = harness(lockstep=True, lockstep_timeout_s=0.05, lockstep_max_timeouts=2, real_time_factor=10.0)
    st = h.stepper
    st.start()
    h.wait_for(lambda: len(h.published) == 1)
    st.on_command(0, 10.0, -2.0)                       # answered, but at 10x sample 1 is not due yet
    assert len(h.published) == 1
    time.sleep(0.06)
    st.watchdog()                                      # now it is: the released step
    assert len(h.published) == 2 and h.published[-1][2] == (10.0, -2.0)
    time.sleep(0.06)
    st.watchdog()                                      # timeout 1: steps on with the last command
    assert len(h.published) == 3 and not st.free_run.is_set() and st.book.timeouts == 1
    time.sleep(0.06)
    st.watchdog()                                      # timeout 2 in a row: the partner is lost
    assert st.free_run.is_set() and st.book.partner_lost == 1 and st.book.timeouts == 2
    assert st.last_reason == "lockstep partner lost after 2 step timeouts at sample 2: free-running until it answers"
    health, values = st.diagnostics(SimpleNamespace(deposit_scale=None, load_setpoint=0.7,
                                                    contamination_growth_per_day=0.0, deposit_day=None,
                                                    excitation=SimpleNamespace(active=False)))
    assert health.level == "WARN" and values["lockstep_partner"] == "lost" and values["partner_lost_total"] == "1"
    h.wait_for(lambda: len(h.published) >= 6)          # the thread free-runs, the command ramping to zero
    fuel = [c[0] for _, _, c in h.published[3:]]
    assert fuel[0] == pytest.approx(10.0 - 5.0 * DT) and all(a > b for a, b in zip(fuel, fuel[1:]))
    st.on_command(h.published[-1][0], 1.0, 1.0)        # the partner is back
    assert not st.free_run.is_set() and st.book.partner_back == 1
    assert st.last_reason.startswith("lockstep partner back at sample ")
    assert ("info", st.last_reason.replace("lockstep partner back at sample",
                                           "lockstep: partner back, lockstep again from sample")) in h.log.lines


def test_a_crash_of_the_stepping_ends_the_run_with_an_error(harness):
    h = harness(fail_at=3)
    h.stepper.start()
    h.wait_for(h.stepper.finished.is_set)
    assert h.stepper.last_reason == "simulation error: boom"
    assert ("error", "simulation stopped: RuntimeError('boom')") in h.log.lines
    health, _ = h.stepper.diagnostics(SimpleNamespace(deposit_scale=None, load_setpoint=0.7,
                                                      contamination_growth_per_day=0.0, deposit_day=None,
                                                      excitation=SimpleNamespace(active=False)))
    assert health.level == "ERROR"


def test_a_restart_skips_one_index():
    h = Harness()                                      # stepped by hand: no thread
    h.stepper.advance()
    h.stepper.timeline.restart(DT)
    h.stepper.advance()
    assert [k for k, _, _ in h.published] == [0, 2]


def test_shutdown_stops_a_free_run_forever(harness):
    h = harness(real_time_factor=1.0)
    h.stepper.start()
    h.wait_for(lambda: len(h.published) >= 1)
    done = threading.Event()
    threading.Thread(target=lambda: (h.stepper.shutdown(), done.set()), daemon=True).start()
    assert done.wait(5.0) and not h.stepper.finished.is_set()
