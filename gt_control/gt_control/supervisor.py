"""Supervisor of the scaled H2 outer loop: modes BYPASS / ACTIVE / FALLBACK with a reason.

Driven by explicit time (the node passes the sim time), so every path is testable without ROS.

    BYPASS    the operator disabled the outer loop (enable service); command ramps to 0.
    ACTIVE    model, measurement and load are trustworthy; the scaled K_p runs.
    FALLBACK  enabled, but something is not trustworthy; the command ramps to 0 at the rate limit
              (bumpless) and the controller state is frozen.  Reasons: no model, model unstable,
              model sample time mismatch, no measurement, stale measurement (age > timeout),
              measurement from the future, non-finite measurement or load, load outside the
              identified range or at a load where no stabilising sigma exists.
Re-entry into ACTIVE needs ``recover_s`` of continuously healthy inputs; the controller state is then
reset and the first commands are rate limited from the current (≈ 0) output, so entry is bumpless too.

Schedule points. With ``schedule_step`` > 0 the scheduled (sigma, y_bar, W_y, W_u) is taken at the load
rounded to that grid and kept until the measured load is a whole step away, so the loop is LTI between
switches and the same load gives the same point;
``design_serial`` / ``point_serial`` count the designs installed and the points taken (a node publishes
the controller it runs whenever either changes, for the valve monitor's known loop).

VIGV authority (``vigv_guard``): a VIGV command at its limits for more than 8 % of the last 600 s lowers
the VIGV row's authority (``vigv_authority``, a factor on sigma_VIGV; ``applied_point`` is the point with
it); each lowering counts as a new point. Back to 1 with the next design or when enabled again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from .design import OuterLoopDesign
from .runtime import ControllerRuntime
from .scaling import ScheduledPoint
from .vigv_guard import VigvGuard, VigvGuardConfig


class Mode(str, Enum):
    BYPASS = "BYPASS"
    ACTIVE = "ACTIVE"
    FALLBACK = "FALLBACK"


@dataclass(frozen=True)
class SupervisorConfig:
    u_max: tuple[float, ...] = (5.0, 5.0)       # |fuel| (% span), |VIGV| (deg) additive command
    rate_max: tuple[float, ...] = (5.0, 4.0)    # per second, also used for the ramp to zero
    # (a 5 % load step on gt_sim needs up to ~2.5 % span / 2.9 deg at up to ~4.7 %/s, 3 deg/s)
    timeout_s: float = 1.0                      # max age of the measurement
    recover_s: float = 2.0                      # healthy time needed before (re)activation
    dt: float | None = None                     # expected sample time; a model with another dt is refused
    future_tol_s: float = 1e-6                  # stamps newer than now by more than this are refused
    schedule_step: float = 0.0                  # keep the schedule point until the load moved this much
                                                # (0: re-interpolated at every step; > 0: piecewise LTI)
    vigv_guard: VigvGuardConfig = VigvGuardConfig()   # keeps the VIGV row off its limits (vigv_guard.py)


@dataclass(frozen=True)
class Measurement:
    stamp: float                     # s (sim time) of the sample
    y: tuple[float, ...]             # the controller's measurements, e.g. (N_GP,)
    omega_bar: float                 # load fraction (5.1)


@dataclass(frozen=True)
class Command:
    stamp: float
    u: tuple[float, ...]             # additive [fuel, VIGV]
    mode: Mode
    reason: str                      # "" when ACTIVE
    sigma: tuple[float, ...] | None  # scaling in use (None unless ACTIVE)


class OuterLoop:
    """Supervisor + runtime.  Call :meth:`tick` once per received sample."""

    def __init__(self, config: SupervisorConfig = SupervisorConfig(), enabled: bool = False):
        self.config = config
        self.enabled = bool(enabled)
        self.mode = Mode.BYPASS if not enabled else Mode.FALLBACK
        self.reason = "disabled" if not enabled else "no model"
        self.design: OuterLoopDesign | None = None
        self._model_reason = "no model"
        self._runtime: ControllerRuntime | None = None
        self._u = tuple(0.0 for _ in config.u_max)
        self._ok_since: float | None = None
        self._last_stamp: float | None = None
        self._last: Command | None = None
        self.point = None                      # the ScheduledPoint in use (None before the first)
        self._point_omega = math.nan
        self.design_serial = 0
        self.point_serial = 0
        self._guard: VigvGuard | None = None

    # ---------------------------------------------------------------- inputs
    def set_enabled(self, flag: bool) -> None:
        if flag and not self.enabled and self._guard is not None and self._guard.authority < 1.0:
            self._guard.reset()
            self.point_serial += 1
        self.enabled = bool(flag)
        self._ok_since = None

    @property
    def vigv_authority(self) -> float:
        return 1.0 if self._guard is None else self._guard.authority

    @property
    def vigv_note(self) -> str:
        return "" if self._guard is None else self._guard.note

    @property
    def applied_point(self) -> ScheduledPoint | None:
        """The schedule point as the runtime applies it: sigma_VIGV times the VIGV authority."""
        if self.point is None or len(self.point.sigma) < 2 or self.vigv_authority == 1.0:
            return self.point
        s = list(self.point.sigma)
        s[1] *= self.vigv_authority
        return ScheduledPoint(tuple(s), self.point.y_bar, self.point.w_y, self.point.w_u)

    def set_model(self, design: OuterLoopDesign | None, model_stable: bool = True) -> str:
        """Install a design (None = withdraw).  Returns "" if accepted, else the reason it is not used."""
        self._ok_since = None
        self._last_stamp = None
        if design is None:
            self.design, self._model_reason = None, "no model"
            return self._model_reason
        reason = ""
        if not model_stable:
            reason = "model unstable (identification verdict)"
        elif not all(abs(p) < 1.0 for p in design.h2.closed_loop_poles):
            reason = "model unstable (nominal closed loop)"
        elif not any(design.schedule.enabled):
            reason = "model unstable (no load with a stabilising sigma)"
        elif self.config.dt is not None and abs(design.dt - self.config.dt) > 1e-3 * self.config.dt:
            reason = f"model sample time {design.dt} s != measurement sample time {self.config.dt} s"
        if reason:                             # keep the old runtime only to ramp its output down
            self.design, self._model_reason = None, reason
            return reason
        rt = ControllerRuntime(design.controller, self.config.u_max, self.config.rate_max)
        rt.u = list(self._u)                   # bumpless: continue from the current command
        self.design, self._runtime, self._model_reason = design, rt, ""
        self._guard = VigvGuard(self.config.vigv_guard, rt.dt) if rt.p >= 2 else None
        self.design_serial += 1
        self.point, self._point_omega = None, math.nan
        return ""

    def _scheduled(self, omega_bar: float):
        """The schedule point at this load (None where the schedule has none). With ``schedule_step`` > 0 it
        is taken at the load rounded to that grid, and held until the load is a whole step away from it: the
        same load gives the same point (and the same published controller) run after run."""
        if self.design.schedule.at(omega_bar) is None:
            return None
        step = self.config.schedule_step
        held = self.point
        if step > 0 and held is not None and abs(omega_bar - self._point_omega) < step:
            return held
        where = round(omega_bar / step) * step if step > 0 else omega_bar
        point = self.design.schedule.at(where) or self.design.schedule.at(omega_bar)
        if point != held:
            self.point_serial += 1
        self.point, self._point_omega = point, where
        return point

    # ---------------------------------------------------------------- decision
    def _check(self, now: float, meas: Measurement | None):
        if self.design is None:
            return self._model_reason, None
        if meas is None:
            return "no measurement", None
        age = now - meas.stamp
        if not math.isfinite(age):
            return "non-finite measurement stamp", None
        if age > self.config.timeout_s:
            return f"stale measurement (age {age:.3f} s > {self.config.timeout_s} s)", None
        if age < -self.config.future_tol_s:
            return f"measurement from the future ({-age:.3f} s ahead)", None
        if len(meas.y) != self._runtime.m:
            return f"expected {self._runtime.m} measurement(s), got {len(meas.y)}", None
        if not all(math.isfinite(v) for v in meas.y):
            return "non-finite measurement", None
        if not math.isfinite(meas.omega_bar):
            return "non-finite load fraction", None
        point = self._scheduled(meas.omega_bar)
        if point is None:
            return self.design.schedule.why_not(meas.omega_bar), None
        return "", point

    def _ramp(self) -> tuple[float, ...]:
        if self._runtime is not None:          # without a runtime the command has always been 0
            self._u = self._runtime.ramp_to_zero()
        return self._u

    def tick(self, now: float, meas: Measurement | None) -> Command:
        """Advance the supervisor (and the controller if ACTIVE) for the sample ``meas`` at time ``now``."""
        problem, point = self._check(now, meas)
        if (not problem and self.enabled and self.mode == Mode.ACTIVE and self._last is not None
                and self._last_stamp is not None and meas.stamp <= self._last_stamp):
            # the same (or an out-of-order, older) sample: hold the command, do not step twice
            return Command(now, self._last.u, self.mode, self.reason, self._last.sigma)
        sigma = None
        if not self.enabled:
            self.mode, self.reason, self._ok_since = Mode.BYPASS, "disabled", None
            u = self._ramp()
        elif problem:
            self.mode, self.reason, self._ok_since = Mode.FALLBACK, problem, None
            u = self._ramp()
        elif self.mode == Mode.ACTIVE:
            u, sigma = self._step(point, meas)
        else:
            if self._ok_since is None:
                self._ok_since = now
            if now - self._ok_since >= self.config.recover_s:
                self._runtime.reset()
                self.mode, self.reason = Mode.ACTIVE, ""
                u, sigma = self._step(point, meas)
            else:
                if self.mode == Mode.BYPASS:
                    self.mode = Mode.FALLBACK
                self.reason = (f"arming: {now - self._ok_since:.2f} of {self.config.recover_s} s "
                               "healthy inputs")
                u = self._ramp()
        if meas is not None:
            self._last_stamp = meas.stamp
        self._last = Command(now, tuple(u), self.mode, self.reason, sigma)
        return self._last

    def _step(self, point, meas: Measurement):
        rt, guard = self._runtime, self._guard
        if guard is not None and guard.update():
            self.point_serial += 1               # the applied point changed: published again
        applied = self.applied_point          # ``point`` is self.point (_scheduled), with the authority on
        rt.set_point(applied.sigma, applied.y_bar, applied.w_y, applied.w_u)
        prev = rt.u[1] if rt.p >= 2 else 0.0
        self._u = rt.step(meas.y)
        if guard is not None:
            v = self._u[1]
            guard.record(v >= rt.u_max[1] * (1 - 1e-9) or v <= rt.u_min[1] * (1 - 1e-9)
                         or abs(v - prev) >= rt.du_max[1] * (1 - 1e-9))
        return self._u, applied.sigma
