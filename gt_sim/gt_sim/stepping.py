"""The simulator node's stepping without ROS: free-running at a real-time factor, or in lockstep.

`Stepper` owns the stepping thread, the command applied, the pacing and the lockstep state machine
(`gt_sim.lockstep`); the node hands it what is ROS through `Hooks` (step the simulator, publish a sample,
read a parameter, log, the peers still missing, whether the middleware is up) and calls `on_command` from
its subscription and `watchdog` from a wall-clock timer.

Free-run: step at ``real_time_factor`` (0: as fast as possible). Lockstep: the command answering the
newest sample releases the next step in the caller's thread (no hand-off on the hot path), no faster than
``real_time_factor``; the watchdog steps on with the last command after ``lockstep_timeout_s`` and, after
``lockstep_max_timeouts`` timeouts in a row, lets the thread free-run (the lost partner's command ramping to
zero at ``lost_partner_ramp``) until the partner's first command takes it back into lockstep.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol

from .lockstep import LockstepBook, due_in, ramp_toward_zero
from .simulator import Sample, Simulator
from .status import Health, diagnostic_values, health, partner_state, run_summary
from .timeline import Timeline

__all__ = ["Hooks", "Log", "Stepper"]


class Log(Protocol):
    """A logger as the node's (rclpy's accepts ``throttle_duration_sec``)."""

    def info(self, message: str, **kwargs: Any) -> Any: ...

    def warn(self, message: str, **kwargs: Any) -> Any: ...

    def error(self, message: str, **kwargs: Any) -> Any: ...


@dataclass(frozen=True)
class Hooks:
    """What the stepper needs from the node."""

    step: Callable[[tuple[float, ...]], Sample]        # step the simulator with a command (under `Stepper.lock`)
    publish: Callable[[Sample, int, float], None]      # publish a sample as index k at time t
    param: Callable[[str], Any]                        # a parameter's value now
    log: Log
    peers_missing: Callable[[], list[str]]             # what the start still waits for
    context_ok: Callable[[], bool]                     # the middleware is up (False: shutting down)


class Stepper:
    """Steps the simulator and publishes each sample: the free-run loop, the lockstep handshake, the pace."""

    def __init__(self, hooks: Hooks, dt: float) -> None:
        self.lock = threading.Lock()          # the simulator: a step, or a change to it, at a time
        self._mode_lock = threading.Lock()    # lockstep <-> free-run hand-over
        self._hooks = hooks
        self._dt = dt
        self.cmd: tuple[float, ...] = (0.0, 0.0)
        self.book = LockstepBook()
        self.timeline = Timeline()
        self.duration = float(hooks.param("duration_s"))
        self.last_reason = ""
        self.lockstep_live = False
        self.free_run = threading.Event()     # lockstep partner dead: the stepping thread drives
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._released = False                # lockstep: command in, step waits for real_time_factor
        self._published_wall = time.monotonic()
        self._command_wall = 0.0              # last command of any sample (monotonic s)
        self._wall0 = time.monotonic()
        self._pace = (time.monotonic(), 0.0)  # (wall, sim time) the real-time pacing counts from
        self._thread = threading.Thread(target=self._run, name="gt_sim_step", daemon=True)

    # -- what the node calls ----------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def shutdown(self) -> None:
        self._stop.set()
        self.lockstep_live = False
        self._thread.join(timeout=5.0)

    def repace(self) -> None:
        """``real_time_factor`` changed: pace from now and the newest sample."""
        self._pace = (time.monotonic(), self.timeline.last)

    def wall_s(self) -> float:
        """Wall seconds since the first step (at least 1 ns)."""
        return max(time.monotonic() - self._wall0, 1e-9)

    def diagnostics(self, sim: Simulator) -> tuple[Health, dict[str, str]]:
        """The /diagnostics level, message and values now (each call reports its own new timeouts)."""
        new_timeouts = self.book.new_timeouts()
        wall, free = self.wall_s(), self.free_run.is_set()
        values = diagnostic_values(sim, self.timeline.next_index, self.timeline.last, wall, self.book,
                                   partner_state(self.lockstep_live, free))
        return health(self.finished.is_set(), free, self.last_reason, new_timeouts), values

    def summary(self) -> dict[str, Any]:
        """Run figures: samples, sim and wall time, real-time factor, lockstep latency and timeouts."""
        return run_summary(self.timeline.next_index, self.timeline.last, self.wall_s(), self.book)

    def on_command(self, sample_index: int, fuel: float, vigv: float) -> None:
        """An outer-loop command (a non-finite one keeps the last); in lockstep the answer to the newest
        sample releases the next step."""
        if not (math.isfinite(fuel) and math.isfinite(vigv)):
            self.last_reason = f"non-finite outer-loop command for sample {sample_index} ignored"
            self._hooks.log.warn(self.last_reason, throttle_duration_sec=5.0)
            fuel, vigv = self.cmd
        self.cmd = (fuel, vigv)
        if self.free_run.is_set():
            self._rejoin()
        self._command_wall = time.monotonic()   # a partner catching up on older samples is alive
        if self.lockstep_live and int(sample_index) == self.timeline.next_index - 1:
            now = time.monotonic()
            self.book.answered(now - self._published_wall)
            if self._not_before(now) > 0.0:
                self._released = True    # real_time_factor > 0: the watchdog steps when it is time
                return
            self.advance()
            self.book.stepped(time.monotonic() - now + self.book.latencies[-1])

    def watchdog(self) -> None:
        """Wall timer: a command that does not come within lockstep_timeout_s -> step with the last one;
        lockstep_max_timeouts of them in a row -> the partner is dead: free-run without it."""
        if not self.lockstep_live or self.free_run.is_set() or self.finished.is_set():
            return
        if self._released:
            if self._not_before(time.monotonic()) == 0.0:
                self._released = False
                self.advance()
            return
        waited = time.monotonic() - max(self._published_wall, self._command_wall)
        if waited < float(self._hooks.param("lockstep_timeout_s")):
            return
        sample = self.timeline.next_index - 1
        if self.book.timed_out(int(self._hooks.param("lockstep_max_timeouts"))):
            self.last_reason = self.book.lost_reason(sample)
            self._hooks.log.warn(self.last_reason)
            self._pace = (time.monotonic(), self.timeline.last)
            self.free_run.set()
            return
        self._hooks.log.warn(f"lockstep: no outer-loop command for sample {sample}; going on with the last command",
                             throttle_duration_sec=5.0)
        self.advance()

    def advance(self) -> float:
        """Step the simulator once with the current command and publish the sample; returns its time."""
        with self.lock:
            s = self._hooks.step(self.cmd)
            k, t = self.timeline.sample(s.t)
        self._hooks.publish(s, k, t)
        self._published_wall = time.monotonic()
        if self.duration > 0.0 and t >= self.duration:
            self.lockstep_live = False
            self.finished.set()
        return t

    # -- inside -----------------------------------------------------------------------------------
    def _rtf(self) -> float:
        return float(self._hooks.param("real_time_factor"))

    def _not_before(self, now: float) -> float:
        """Wall seconds until the next step is due at real_time_factor (0 when it is 0 or already due).
        Waits of a few ms are slept here (the executor is idle meanwhile in lockstep anyway)."""
        delay = due_in(self._pace, self.timeline.last + self._dt, self._rtf(), now)
        if 0.0 < delay <= 0.005:
            time.sleep(delay)
            return 0.0
        return max(delay, 0.0)

    def _rejoin(self) -> None:
        """A command while free-running: the partner is back; wait for its answer to the newest sample."""
        with self._mode_lock:
            if not self.free_run.is_set():
                return
            self.free_run.clear()
            self.book.rejoined()
            self._published_wall = time.monotonic()
        sample = self.timeline.next_index - 1
        self.last_reason = f"lockstep partner back at sample {sample}"
        self._hooks.log.info(f"lockstep: partner back, lockstep again from sample {sample}")

    def _wait_peers(self) -> None:
        """Before the first step: wait for the readers (and in lockstep the controller) to be matched."""
        deadline = time.monotonic() + float(self._hooks.param("lockstep_start_timeout_s"))
        while not self._stop.is_set() and time.monotonic() < deadline:
            if not self._hooks.peers_missing():
                return
            time.sleep(0.02)
        if not self._stop.is_set():
            self._hooks.log.warn("peers not matched in time (" + "; ".join(self._hooks.peers_missing())
                                 + "); starting anyway")

    def _run(self) -> None:
        try:
            self._wait_peers()
            self._wall0 = time.monotonic()
            self._pace = (self._wall0, 0.0)
            if bool(self._hooks.param("lockstep")):
                self._run_lockstep()
            else:
                self._run_free(self._rtf)
        except Exception as exc:  # a crash of the stepping thread must end the node visibly
            if self._stop.is_set() or not self._hooks.context_ok():
                return   # shutting down: publishers may already be gone
            self._hooks.log.error(f"simulation stopped: {exc!r}")
            self.last_reason = f"simulation error: {exc}"
            self.finished.set()

    def _run_lockstep(self) -> None:
        """The command callback and the watchdog drive the steps; this thread steps while the partner is dead."""
        self.lockstep_live = True
        self.advance()
        while not self._stop.is_set() and not self.finished.is_set():
            if self.free_run.wait(0.1):
                self._run_free(lambda: self.book.free_rtf(self._rtf(), self._dt), while_free=True)

    def _run_free(self, rtf_now: Callable[[], float], while_free: bool = False) -> None:
        """Step at real_time_factor (0: as fast as possible); while_free: only while the partner is dead,
        its last command ramping to zero at lost_partner_ramp (no step)."""
        while not self._stop.is_set() and not self.finished.is_set():
            with self._mode_lock:
                if while_free and not self.free_run.is_set():
                    return
                if while_free:
                    self.cmd = ramp_toward_zero(self.cmd, self._hooks.param("lost_partner_ramp"), self._dt)
                t = self.advance()
            delay = due_in(self._pace, t, rtf_now(), time.monotonic())
            if delay > 0:
                self._stop.wait(delay)
