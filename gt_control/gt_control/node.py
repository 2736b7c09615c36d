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

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool

from gt_ros.diagnostics import status_name
from gt_ros.params import descriptor
from gt_ros.spec import ParamSpec
from gt_ros.qos import COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, SIGNAL_QOS, STATUS_QOS
from gt_ros.run import run_node
from gt_ros.status_msgs import stamped_array
from gt_interfaces.msg import ControllerStatus, GeneralizedPlant, OuterController, OuterLoopCommand, TurbineSignals

from gt_unit.profile import UnitProfile
from gt_unit.topics import resolve_profile

from .family import PlantFamily
from .controller_feed import ControllerChange, ControllerFeed
from .errors import PlantRecordError
from .load_filter import low_pass
from .messages import command_msg, controller_msg, diagnostic_status, record_from_msg, signal_readers
from .messages import stamp_s, status_msg
from .params import CONTROL_PARAMETERS, OUTER_LOOP_PERIOD, UNIT_PROFILE, design_period, effect
from .params import supervisor_config
from .rate import StepClock
from .redesign import design_note, redesign
from .supervisor import Command, Measurement, Mode, OuterLoop

__all__ = ["ControlNode", "main", "record_from_msg"]


class ControlNode(Node):
    """The outer-loop controller node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("control")
        self.profile: UnitProfile = resolve_profile(str(self._declare(UNIT_PROFILE)))
        self._y_reader, self._load_reader = signal_readers(self.profile)
        self._design_dt = design_period(self._declare(OUTER_LOOP_PERIOD), self.profile.outer_loop_period_s)
        values = {spec.name: self._declare(spec) for spec in CONTROL_PARAMETERS}
        self._syncing = False
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._cfg = supervisor_config(values)
        self._loop = OuterLoop(self._cfg, enabled=bool(values["enabled"]))
        self._lock = threading.Lock()
        self._family = PlantFamily(self.profile, self._design_dt)
        self._design_note = "no model"
        self._design_event = threading.Event()
        self._stop = threading.Event()
        self._last_stamp: float | None = None
        self._last_meas: Measurement | None = None
        self._last_index = 0
        self._last_wall = time.monotonic()
        self._last_status_t = -math.inf
        self._last_mode: Mode | None = None
        self._last_cmd: Command | None = None
        self._dt: float | None = None
        self._step_clock: StepClock | None = None      # which samples step the controller (None: every one)
        self._held: Command | None = None              # the command held between controller steps
        self._omega_f: float | None = None
        self._bad_msgs = 0
        self._pending_update = False
        self._samples = 0
        self._feed = ControllerFeed(self._cfg)         # the (design, point) last sent on control/controller

        # transient-local, deep: a reader matching this (restarted) node late still gets it all (gt_ros.qos)
        self.pub_cmd = self.create_publisher(OuterLoopCommand, "outer_loop", COMMAND_QOS)
        self.pub_status = self.create_publisher(ControllerStatus, "control/status", STATUS_QOS)
        self.pub_controller = self.create_publisher(OuterController, "control/controller", LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_subscription(TurbineSignals, "signals", self._on_signals, SIGNAL_QOS)
        self.create_subscription(GeneralizedPlant, "ident/plant", self._on_plant, LATCHED_QOS)
        self.create_service(SetBool, "~/enable", self._srv_enable)
        self.create_timer(float(values["diagnostics_period_s"]), self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))   # wall rate, whatever the sim speed
        self._watchdog = threading.Thread(target=self._watch, daemon=True)
        self._designer = threading.Thread(target=self._design_loop, daemon=True)
        if values["model_file"]:
            self._load_model_file(str(values["model_file"]))
        self.get_logger().info(f"gt_control ready for unit {self.profile.unit!r}: enabled={self._loop.enabled}, "
                               f"{len(self._family)} plant(s), design period {self._design_dt:g} s")

    def _declare(self, spec: ParamSpec) -> Any:
        """Declare ``spec`` with its descriptor; its value (the default unless overridden at start)."""
        self.declare_parameter(spec.name, spec.default, descriptor(spec))
        return self.get_parameter(spec.name).value

    def _load_model_file(self, path: str) -> None:
        """Start from the plant family of a model file; a refused file is logged and said in the model note."""
        try:
            self._family.load(path)
            self._design_event.set()
        except PlantRecordError as exc:
            self._design_note = f"model file refused: {exc}"
            self.get_logger().error(self._design_note)

    # -- parameters ---------------------------------------------------------------------------
    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted change (types, ranges and read-only were checked by rclpy against the
        descriptors; every writable parameter takes any value in its range)."""
        if self._syncing:
            return
        change = effect({p.name: p.value for p in params})
        if change.enabled is not None:
            with self._lock:
                self._loop.set_enabled(change.enabled)
        if change.redesign:
            self._design_event.set()
        self.get_logger().info("parameters applied: " + ", ".join(change.applied))

    def _sync_parameter(self, name: str, value: object) -> None:
        """Write state a service changed back to its parameter (already applied)."""
        self._syncing = True
        try:
            self.set_parameters([Parameter(name, value=value)])
        finally:
            self._syncing = False

    # -- measurements -------------------------------------------------------------------------
    def _on_signals(self, msg: TurbineSignals) -> None:
        stamp = stamp_s(msg)
        if self._dt is None and math.isfinite(msg.sample_period_s) and msg.sample_period_s > 0:
            self._dt = float(msg.sample_period_s)
            if len(self._family):
                self._design_event.set()   # re-check the installed design against the measured sample period
        omega = self._load_reader.read(msg)
        if math.isfinite(omega):   # schedule on the filtered load: load excitation must not flap the schedule
            omega = self._omega_f = low_pass(self._omega_f, omega, self._dt,
                                             float(self.get_parameter("load_filter_s").value))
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
        if controller is not None and controller.path is not None:
            self.pub_controller.publish(controller_msg(controller.path, controller.key, index, stamp))
        self._send(cmd, index, stamp)

    def _new_controller(self) -> ControllerChange | None:
        """What changed in the controller since the last one sent, logged (under the lock, after a tick)."""
        change = self._feed.change(self._loop, 1 if self._step_clock is None else self._step_clock.factor,
                                   self._omega_f)
        if change is not None and change.vigv_note:
            self.get_logger().warn(f"controller: {change.vigv_note}")
        if change is not None and change.path is None:
            self.get_logger().warn("the controller sees more than the speed: its fuel path is not published "
                                   "(the valve monitor cannot judge the valve while it is ACTIVE)")
        return change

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

    def _send(self, cmd: Command, index: int, stamp: float) -> None:
        self.pub_cmd.publish(command_msg(cmd, index, stamp))
        self._last_cmd = cmd
        if self._pending_update and cmd.mode != Mode.ACTIVE:
            self._pending_update = False
            self._design_event.set()
        period = float(self.get_parameter("status_period_s").value)
        if cmd.mode != self._last_mode or stamp - self._last_status_t >= period:
            if cmd.mode != self._last_mode:
                self.get_logger().info(f"mode {cmd.mode.value}" + (f": {cmd.reason}" if cmd.reason else ""))
            self._last_mode, self._last_status_t = cmd.mode, stamp
            self.pub_status.publish(status_msg(cmd, self._loop.enabled, self._loop.design, self._last_meas, stamp))

    # -- plants and design ----------------------------------------------------------------------
    def _on_plant(self, msg: GeneralizedPlant) -> None:
        try:
            rec = record_from_msg(msg)
            rec.to_operating_point()  # validates shapes and partition now, in the callback
            with self._lock:
                new_bin = self._family.is_new(rec.load_fraction)
                self._family.keep(rec)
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
                recs = self._family.records()
            if self._stop.is_set() or not recs:
                continue
            out = redesign(recs, float(self.get_parameter("nominal_load_fraction").value),
                           bool(self.get_parameter("nominal_from_family").value), self._dt)
            with self._lock:
                reason = self._loop.set_model(out.design)    # None withdraws the design in use
                if out.design is not None and out.hold is not None:
                    self._step_clock = StepClock(out.hold)
                self._design_note = out.failure or reason or design_note(out.design, out.hold)
            if out.failure:
                self.get_logger().error(self._design_note)
            else:
                self.get_logger().info(f"controller: {self._design_note}")

    def _srv_enable(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        with self._lock:
            self._loop.set_enabled(bool(req.data))
        self._sync_parameter("enabled", bool(req.data))
        res.success = True
        res.message = f"outer loop {'enabled' if req.data else 'disabled'}; model: {self._design_note}"
        self.get_logger().info(res.message)
        return res

    # -- diagnostics ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._lock:
            values = {"plants": len(self._family), "model": self._design_note, "samples": self._samples,
                      "refused_plant_msgs": self._bad_msgs}
            st = diagnostic_status(status_name(self.get_fully_qualified_name(), "outer loop"), self._loop,
                                   values, self._last_cmd)
        self.pub_diag.publish(stamped_array([st], self.get_clock().now().to_msg()))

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
