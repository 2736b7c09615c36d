"""gt_control ROS 2 node: the scaled H2 outer loop (chapter 5.3) around the existing controllers.

Thin shell around `gt_control.supervisor.OuterLoop`: it answers every ``/gt/signals`` sample with an
``/gt/outer_loop`` command carrying the same ``sample_index`` (the simulator's lockstep handshake), in
every mode (BYPASS / FALLBACK answer with the ramp to zero). The supervisor and controller step at the
design rate of the plant family (`rate.hold_factor`: e.g. every 2nd sample of a 10 Hz stream for a
0.2 s design) and the command is held in between; a design period that is not an integer multiple of
the signal period is refused with the reason.

Plants come from ``/gt/ident/plant`` (GeneralizedPlant, transient-local) or a model file
(``model_file``, JSON of `plant_io.save_family`); the controller is (re)designed in a worker thread
whenever the family changes, never in a callback. ``~/enable`` (std_srvs/SetBool) switches the loop;
``/gt/control/status`` and ``/diagnostics`` say what it does and why. Whenever the design or the schedule
point changes (``schedule_step``: the point is kept until the filtered load moved that much, so the loop
is LTI in between) the fuel path it runs goes out on ``/gt/control/controller`` (OuterController,
transient-local, `fuel_path`), for the valve monitor's known loop.

The unit profile (read-only ``unit_profile``: a YAML path, or ``gt_sim`` for the simulator's shipped
profile; without one the node says so and exits 2) says which TurbineSignals fields hold the speed
and the load fraction (with their units), the load bins plants are kept in, and the outer loop's
design period (``models.outer_loop_period_s``; a family identified at another period is refused).

A wall-clock watchdog feeds the supervisor when samples stop arriving, so a dead simulator or a
broken link ends in FALLBACK (stale measurement) even though sim time stands still.

Parameters are declared with descriptors (description, range, read-only where a change needs a
restart); a runtime change is applied or refused with the reason, and ``~/enable`` keeps ``enabled``
in step. ``use_sim_time`` only changes the clock of the /diagnostics stamps (the supervisor runs on the
samples' own stamps). /diagnostics goes out at a wall-clock rate; SIGINT/SIGTERM end the node with exit 0.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from gt_ros.diagnostics import status_name
from gt_ros.params import RESTART, describe
from gt_ros.run import run_node
from gt_interfaces.msg import ControllerStatus, GeneralizedPlant, OuterController, OuterLoopCommand, TurbineSignals

from gt_ident.live import SIGNALS_TOPIC, reader, resolve_profile
from gt_ident.profile import ProfileError, UnitProfile
from gt_ros.qos import COMMAND_QOS, DIAGNOSTICS_QOS, STATUS_QOS

from .design import design_outer_loop
from .nominal import best_nominal_design
from .fuel_path import FuelPath, fuel_path
from .plant_io import PlantRecord, PlantRecordError, load_family
from .rate import RateError, StepClock, hold_factor
from .supervisor import Measurement, Mode, OuterLoop, SupervisorConfig

SIGNAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
MODE_CODE = {Mode.BYPASS: OuterLoopCommand.MODE_BYPASS, Mode.ACTIVE: OuterLoopCommand.MODE_ACTIVE,
             Mode.FALLBACK: OuterLoopCommand.MODE_FALLBACK}


CONTROL_PARAMETERS: dict[str, tuple[Any, ParameterDescriptor]] = {
    "enabled": (False, describe("outer loop switched on (like ~/enable)")),
    "nominal_load_fraction": (0.6, describe("load whose plant the controller is designed on (with "
                                            "nominal_from_family: kept unless another plant is better; a change "
                                            "redesigns)", 0.4, 0.9)),
    "nominal_from_family": (True, describe("choose the design plant among the identified plants by the family "
                                           "cost J = mean over the loads of the predicted ||T_zw||inf / ||G11||inf "
                                           "(gt_control.nominal); false: the plant nearest nominal_load_fraction, "
                                           "as in the dissertation (a change redesigns)")),
    "model_file": ("", describe("JSON plant family to start from" + RESTART, read_only=True)),
    "u_max": ([5.0, 5.0], describe("saturation |fuel| [% span], |VIGV| [deg]" + RESTART, read_only=True)),
    "rate_max": ([20.0, 20.0], describe("rate limits per second, fuel and VIGV (a chapter-3 experiment with the "
                                        "loop ACTIVE needs up to ~15 %/s of fuel at 0.1 s; a rate-limited "
                                        "window is not judged)" + RESTART, read_only=True)),
    "timeout_s": (1.0, describe("max measurement age [s] before FALLBACK" + RESTART, 0.01, 60.0, True)),
    "recover_s": (2.0, describe("healthy time before (re)activation [s]" + RESTART, 0.0, 600.0, True)),
    "watchdog_wall_s": (1.0, describe("wall seconds without samples = stale measurement", 0.05, 60.0)),
    "status_period_s": (0.5, describe("sim seconds between status messages", 0.0, 3600.0)),
    "load_filter_s": (10.0, describe("low-pass time constant on the measured load for scheduling [s]", 0.0, 3600.0)),
    "schedule_step": (0.02, describe("load change [fraction] after which a new schedule point (sigma, scalings) "
                                     "is taken; in between the loop is LTI, which the valve monitor needs to put "
                                     "it in its known loop" + RESTART, 0.001, 0.2, True)),
    "diagnostics_period_s": (1.0, describe("wall seconds between /diagnostics messages" + RESTART, 0.1, 60.0,
                                           True)),
}


def _bound_note(design) -> str:
    """Which loads' sigma sits on the search box's upper bound (the optimum of (5.29) may lie beyond it)."""
    hits = [f"{s.omega_bar:.2f} ({', '.join(n for n, b in zip(('fuel', 'VIGV'), s.on_upper_bound) if b)})"
            for s in design.sigmas if any(s.on_upper_bound)]
    if not hits:
        return ""
    return f"; sigma on its search bound {design.sigmas[0].upper:g} at {', '.join(hits)}"


def _choice(design) -> str:
    """How the design plant was chosen, for the design note: the family costs J of the candidates."""
    if not design.nominal_scores:
        return ""
    costs = ", ".join(f"{s.omega_bar:.2f}: {s.cost:.3f}" for s in design.nominal_scores)
    return f" (family cost J {costs})"


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def record_from_msg(m: GeneralizedPlant) -> PlantRecord:
    return PlantRecord(
        load_fraction=m.load_fraction, dt=m.dt, n_x=m.n_x, n_w=m.n_w, n_u=m.n_u, n_z=m.n_z, n_y=m.n_y,
        a=tuple(m.a), b=tuple(m.b), c=tuple(m.c), d=tuple(m.d), input_mean=tuple(m.input_mean),
        output_mean=tuple(m.output_mean), input_scaling=tuple(m.input_scaling),
        output_scaling=tuple(m.output_scaling), fit_pct=tuple(m.fit_pct), stable=m.stable,
        max_abs_eig=m.max_abs_eig, method=m.method, lag_min=m.lag_min, lag_max=m.lag_max,
    )


class ControlNode(Node):
    """The outer-loop controller node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("control")
        self.declare_parameter("unit_profile", "", ParameterDescriptor(
            description="unit profile YAML (README 'Unit profiles'), or 'gt_sim' for the simulator's shipped "
                        "profile: signal fields, load bins, the outer loop's design period", read_only=True))
        self.profile: UnitProfile = resolve_profile(str(self.get_parameter("unit_profile").value))
        self._y_reader, self._load_reader = (reader(self.profile, r) for r in ("speed", "load_fraction"))
        for r in (self._y_reader, self._load_reader):
            if r.topic != SIGNALS_TOPIC or not hasattr(TurbineSignals(), r.field):
                raise ProfileError(f"signals.{r.role}: the controller reads TurbineSignals on {SIGNALS_TOPIC}, "
                                   f"which has no {r.topic}:{r.field}")
        self.declare_parameter("outer_loop_period_s", 0.0, ParameterDescriptor(
            description="design period [s] of the outer loop (0 = the profile's models.outer_loop_period_s); "
                        "plant families at another period are refused, and it must be an integer multiple of "
                        "the signal period (the command is held between controller steps)", read_only=True))
        self._design_dt = float(self.get_parameter("outer_loop_period_s").value) or self.profile.outer_loop_period_s
        for name, (default, desc) in CONTROL_PARAMETERS.items():
            self.declare_parameter(name, default, desc)
        self._syncing = False
        self.add_post_set_parameters_callback(self._after_set_parameters)
        gp = self.get_parameter
        for name in ("u_max", "rate_max"):
            v = gp(name).value
            if len(v) != 2 or not all(math.isfinite(x) and x > 0 for x in v):
                raise ValueError(f"{name} must be two finite values > 0, got {list(v)}")
        self._cfg = SupervisorConfig(
            u_max=tuple(float(v) for v in gp("u_max").value),
            rate_max=tuple(float(v) for v in gp("rate_max").value),
            timeout_s=float(gp("timeout_s").value),
            recover_s=float(gp("recover_s").value),
            schedule_step=float(gp("schedule_step").value),
        )
        self._loop = OuterLoop(self._cfg, enabled=bool(gp("enabled").value))
        self._lock = threading.Lock()
        self._plants: dict[float, PlantRecord] = {}
        self._design_note = "no model"
        self._design_event = threading.Event()
        self._stop = threading.Event()
        self._last_stamp: float | None = None
        self._last_meas: Measurement | None = None
        self._last_index = 0
        self._last_wall = time.monotonic()
        self._last_status_t = -math.inf
        self._last_mode: Mode | None = None
        self._last_cmd = None
        self._dt: float | None = None
        self._step_clock: StepClock | None = None      # which samples step the controller (None: every one)
        self._held = None                         # the command held between controller steps
        self._omega_f: float | None = None
        self._bad_msgs = 0
        self._pending_update = False
        self._samples = 0
        self._published_key: tuple[int, int] | None = None   # (design, point) last sent on control/controller
        self._vigv_note = ""                                   # the VIGV guard's last note, logged once

        # transient-local, deep: a reader matching this (restarted) node late still gets it all (gt_ros.qos)
        self.pub_cmd = self.create_publisher(OuterLoopCommand, "outer_loop", COMMAND_QOS)
        self.pub_status = self.create_publisher(ControllerStatus, "control/status", STATUS_QOS)
        self.pub_controller = self.create_publisher(OuterController, "control/controller", LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_subscription(TurbineSignals, "signals", self._on_signals, SIGNAL_QOS)
        self.create_subscription(GeneralizedPlant, "ident/plant", self._on_plant, LATCHED_QOS)
        self.create_service(SetBool, "~/enable", self._srv_enable)
        self.create_timer(float(gp("diagnostics_period_s").value), self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))   # wall rate, whatever the sim speed
        self._watchdog = threading.Thread(target=self._watch, daemon=True)
        self._designer = threading.Thread(target=self._design_loop, daemon=True)
        model_file = str(gp("model_file").value)
        if model_file:
            try:
                for r in load_family(model_file):
                    self._keep_plant(r)
                self._design_event.set()
            except PlantRecordError as exc:
                self._design_note = f"model file refused: {exc}"
                self.get_logger().error(self._design_note)
        self.get_logger().info(f"gt_control ready for unit {self.profile.unit!r}: enabled={self._loop.enabled}, "
                               f"{len(self._plants)} plant(s), design period {self._design_dt:g} s")

    def _bin(self, load_fraction: float) -> float:
        """Plants are kept one per load bin of the profile; PlantRecordError outside its operating range."""
        b = self.profile.load_bin(float(load_fraction))
        if b is None:
            lo, hi = self.profile.operating_range
            raise PlantRecordError(f"load {load_fraction:.3f} outside the unit's operating range [{lo:g}, {hi:g}]")
        return b

    def _keep_plant(self, r: PlantRecord) -> None:
        if abs(r.dt - self._design_dt) > 1e-6 * self._design_dt:
            raise PlantRecordError(f"plant at load {r.load_fraction:.3f} has dt {r.dt:g} s, the outer loop is "
                                   f"designed at {self._design_dt:g} s (outer_loop_period_s)")
        self._plants[self._bin(r.load_fraction)] = r

    # -- parameters ---------------------------------------------------------------------------
    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted change (types, ranges and read-only were checked by rclpy against the
        descriptors; every writable parameter takes any value in its range)."""
        if self._syncing:
            return
        names = {p.name for p in params}
        if "enabled" in names:
            with self._lock:
                self._loop.set_enabled(bool(self.get_parameter("enabled").value))
        if names & {"nominal_load_fraction", "nominal_from_family"}:
            self._design_event.set()
        self.get_logger().info("parameters applied: " + ", ".join(sorted(names)))

    def _sync_parameter(self, name: str, value: Any) -> None:
        """Write state a service changed back to its parameter (already applied)."""
        self._syncing = True
        try:
            self.set_parameters([Parameter(name, value=value)])
        finally:
            self._syncing = False

    # -- measurements -------------------------------------------------------------------------
    def _on_signals(self, msg: TurbineSignals) -> None:
        stamp = _stamp_s(msg)
        if self._dt is None and math.isfinite(msg.sample_period_s) and msg.sample_period_s > 0:
            self._dt = float(msg.sample_period_s)
            if self._plants:
                self._design_event.set()   # re-check the installed design against the measured sample period
        omega = self._load_reader.read(msg)
        if math.isfinite(omega):   # schedule on the filtered load: load excitation must not flap the schedule
            tf = float(self.get_parameter("load_filter_s").value)
            if self._omega_f is None or not math.isfinite(self._omega_f) or tf <= 0 or self._dt is None:
                self._omega_f = omega
            else:
                self._omega_f += (1.0 - math.exp(-self._dt / tf)) * (omega - self._omega_f)
            omega = self._omega_f
        meas = Measurement(stamp=stamp, y=(self._y_reader.read(msg),), omega_bar=omega)
        index = int(msg.sample_index)
        with self._lock:
            self._last_stamp, self._last_index, self._last_wall = stamp, index, time.monotonic()
            self._last_meas = meas
            self._samples += 1
            if self._held is None or self._step_clock is None or self._step_clock.due(index):
                # Sim time is carried by the sample itself: the supervisor judges age against the newest stamp.
                cmd = self._held = self._loop.tick(stamp, meas)
            else:
                cmd = self._held                  # between controller steps: hold (zero-order hold)
            controller = self._new_controller()
        if controller is not None:
            self._publish_controller(controller, index, stamp)
        self._send(cmd, index, stamp)

    def _new_controller(self) -> FuelPath | None:
        """The fuel path now in use if the design or the schedule point changed since the last one sent
        (call under the lock, right after a tick)."""
        lp = self._loop
        key = (lp.design_serial, lp.point_serial)
        if lp.design is None or lp.point is None or key == self._published_key:
            return None
        self._published_key = key
        factor = 1 if self._step_clock is None else self._step_clock.factor
        path = fuel_path(lp.design, lp.applied_point, self._omega_f if self._omega_f is not None else math.nan,
                         self._cfg, factor)
        if lp.vigv_note and lp.vigv_note != self._vigv_note:
            self._vigv_note = lp.vigv_note
            self.get_logger().warn(f"controller: {lp.vigv_note}")
        if path is None:
            self.get_logger().warn("the controller sees more than the speed: its fuel path is not published "
                                   "(the valve monitor cannot judge the valve while it is ACTIVE)")
        return path

    def _publish_controller(self, p: FuelPath, index: int, stamp: float) -> None:
        """gt_interfaces/OuterController: the fuel path that answers samples from ``index`` on."""
        m = OuterController()
        sec, nsec = divmod(int(round(stamp * 1e9)), 1_000_000_000)
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.design_id, m.point_id = self._published_key
        m.sample_index = int(index)
        m.dt, m.hold_factor, m.n_x = p.dt, p.hold_factor, p.n_x
        m.a, m.b, m.c, m.d = list(p.a), list(p.b), list(p.c), p.d
        m.y_bar, m.w_y, m.fuel_gain, m.load_fraction = p.y_bar, p.w_y, p.gain, p.load_fraction
        m.u_min, m.u_max, m.rate_max = p.u_min, p.u_max, p.rate_max
        m.vigv_min, m.vigv_max, m.vigv_rate_max = p.vigv_min, p.vigv_max, p.vigv_rate_max
        m.vigv_gain = p.vigv_gain if math.isfinite(p.vigv_gain) else 0.0
        self.pub_controller.publish(m)

    def _watch(self) -> None:
        """Feed the supervisor a 'no new sample' tick when the stream stops (wall-clock watchdog)."""
        while not self._stop.wait(0.2):
            limit = float(self.get_parameter("watchdog_wall_s").value)
            with self._lock:
                if self._last_stamp is None or time.monotonic() - self._last_wall < limit:
                    continue
                now = self._last_stamp + (time.monotonic() - self._last_wall)
                cmd = self._held = self._loop.tick(now, self._last_meas)
                stamp, index = now, self._last_index
            self._send(cmd, index, stamp)

    def _send(self, cmd, index: int, stamp: float) -> None:
        out = OuterLoopCommand()
        sec, nsec = divmod(int(round(stamp * 1e9)), 1_000_000_000)
        out.header.stamp.sec, out.header.stamp.nanosec = sec, nsec
        out.sample_index = index
        out.fuel_pct, out.vigv_deg = float(cmd.u[0]), float(cmd.u[1])
        out.mode = MODE_CODE[cmd.mode]
        self.pub_cmd.publish(out)
        self._last_cmd = cmd
        if self._pending_update and cmd.mode != Mode.ACTIVE:
            self._pending_update = False
            self._design_event.set()
        period = float(self.get_parameter("status_period_s").value)
        if cmd.mode != self._last_mode or stamp - self._last_status_t >= period:
            if cmd.mode != self._last_mode:
                self.get_logger().info(f"mode {cmd.mode.value}" + (f": {cmd.reason}" if cmd.reason else ""))
            self._last_mode, self._last_status_t = cmd.mode, stamp
            self._publish_status(cmd, out.header.stamp)

    def _publish_status(self, cmd, stamp) -> None:
        st = ControllerStatus()
        st.header.stamp = stamp
        st.mode = MODE_CODE[cmd.mode]
        st.reason = cmd.reason
        st.enabled = self._loop.enabled
        d = self._loop.design
        st.design_load_fraction = float(d.nominal_omega) if d is not None else math.nan
        meas = self._last_meas
        st.load_fraction = float(meas.omega_bar) if meas is not None else math.nan
        st.sigma = [float(s) for s in cmd.sigma] if cmd.sigma is not None else []
        st.h2_norm = float(d.h2.h2_norm) if d is not None else math.nan
        st.hinf_norm = math.nan
        if d is not None and meas is not None and d.sigmas:
            near = min(d.sigmas, key=lambda r: abs(r.omega_bar - meas.omega_bar))
            st.hinf_norm = float(near.hinf_scaled)
        st.command = [float(v) for v in cmd.u]
        self.pub_status.publish(st)

    # -- plants and design ----------------------------------------------------------------------
    def _on_plant(self, msg: GeneralizedPlant) -> None:
        try:
            rec = record_from_msg(msg)
            rec.to_operating_point()  # validates shapes and partition now, in the callback
            with self._lock:
                new_bin = self._bin(rec.load_fraction) not in self._plants
                self._keep_plant(rec)
                active = self._loop.mode == Mode.ACTIVE
        except (PlantRecordError, ValueError) as exc:
            self._bad_msgs += 1
            self.get_logger().warn(f"GeneralizedPlant at load {msg.load_fraction:.3f} refused: {exc}")
            return
        # A new load bin redesigns now. A re-identification of a known bin replaces its plant but waits
        # while the loop is ACTIVE (a new design re-arms the supervisor); it is used at the next redesign.
        if new_bin or not active:
            self._design_event.set()
        else:
            self._pending_update = True

    def _design_loop(self) -> None:
        while not self._stop.is_set():
            if not self._design_event.wait(0.5):
                continue
            self._design_event.clear()
            with self._lock:
                recs = list(self._plants.values())
            if self._stop.is_set() or not recs:
                continue
            try:
                points = [r.to_operating_point() for r in recs]
                nominal = float(self.get_parameter("nominal_load_fraction").value)
                design = (best_nominal_design(points, nominal) if self.get_parameter("nominal_from_family").value
                          else design_outer_loop(points, nominal))
            except (ValueError, RuntimeError, ArithmeticError) as exc:
                with self._lock:
                    self._loop.set_model(None)
                    self._design_note = f"design failed: {exc}"
                self.get_logger().error(self._design_note)
                continue
            clock = None
            if self._dt is not None:
                try:
                    clock = StepClock(hold_factor(self._dt, design.dt))
                except RateError as exc:
                    with self._lock:
                        self._loop.set_model(None)
                        self._design_note = f"model not used: {exc}"
                    self.get_logger().error(self._design_note)
                    continue
            with self._lock:
                reason = self._loop.set_model(design)
                if clock is not None:
                    self._step_clock = clock
                loads = ", ".join(f"{s.omega_bar:.2f}{'' if s.enabled else '(off)'}" for s in design.sigmas)
                self._design_note = reason or (f"designed on {design.nominal_omega:.2f}{_choice(design)} at "
                                               f"{design.dt:g} s"
                                               + (f" (every {clock.factor} samples, held)" if clock else "")
                                               + f"; loads {loads}" + _bound_note(design))
            self.get_logger().info(f"controller: {self._design_note}")

    def _srv_enable(self, req, res):
        with self._lock:
            self._loop.set_enabled(bool(req.data))
        self._sync_parameter("enabled", bool(req.data))
        res.success = True
        res.message = f"outer loop {'enabled' if req.data else 'disabled'}; model: {self._design_note}"
        self.get_logger().info(res.message)
        return res

    # -- diagnostics ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = status_name(self.get_fully_qualified_name(), "outer loop")
        with self._lock:
            mode, reason = self._loop.mode, self._loop.reason
            n_plants = len(self._plants)
        if mode == Mode.FALLBACK and self._loop.enabled:
            st.level = DiagnosticStatus.WARN
        else:
            st.level = DiagnosticStatus.OK
        st.message = f"{mode.value}" + (f": {reason}" if reason else "")
        cmd = self._last_cmd
        vals = {"mode": mode.value, "reason": reason, "enabled": self._loop.enabled, "plants": n_plants,
                "model": self._design_note, "samples": self._samples, "refused_plant_msgs": self._bad_msgs,
                "command": "" if cmd is None else f"{cmd.u[0]:.3f} %, {cmd.u[1]:.3f} deg",
                "vigv_authority": f"{self._loop.vigv_authority:.2f}", "vigv_guard": self._loop.vigv_note}
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    def start(self) -> None:
        self._watchdog.start()
        self._designer.start()

    def shutdown(self) -> None:
        self._stop.set()
        self._design_event.set()
        self._watchdog.join(timeout=2.0)
        self._designer.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    # incl. ProfileError: no or a bad unit profile
    return run_node(ControlNode, "gt_control control_node", args, config_errors=(ValueError, TypeError))


if __name__ == "__main__":
    sys.exit(main())
