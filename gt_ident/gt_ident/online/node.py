"""gt_ident ROS 2 node: online closed-loop Hammerstein identification and fuel-valve health.

A page wiring ROS to the core, configured by the unit profile (read-only ``unit_profile``: a YAML path or
``gt_sim``; without one it says so and exits 2). It joins ``signals``, ``excitation`` and ``outer_loop`` by
sample index into windows (`online.streams`), keeps the outer-loop controllers of ``control/controller``, fits
each window in the fit worker process (`online.jobs`) and judges it with the unit's `online.monitor.ValveMonitor`
(baseline, reference carried across a redesign, last judged window and trend next to ``baseline_file``).
Publishes ``ident/hammerstein`` (every valid window), ``ident/valve_health`` (every window, with the trend),
``ident/plant`` (COBRA plants of whole 5.4 experiments) and ``/diagnostics`` (`online.messages`); services
``~/set_baseline`` and ``~/refit``. Parameters (`online.params`) are declared with descriptors; a change is
applied or refused with the reason. /diagnostics goes out at a wall-clock rate; SIGINT/SIGTERM exit 0.
"""
from __future__ import annotations

import os
import queue
import sys
import threading
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from gt_ros.diagnostics import status_name
from gt_ros.params import descriptor
from gt_ros.qos import DIAGNOSTICS_QOS, LATCHED_QOS, SIGNAL_QOS, latched
from gt_ros.run import run_node
from gt_ros.status_msgs import stamped_array
from gt_interfaces.msg import (Excitation, GeneralizedPlant, HammersteinModel, OuterController, OuterLoopCommand,
                               TurbineSignals, ValveHealth)

from gt_ident.hammerstein import hammerstein_config
from gt_ident.online.jobs import plant_job, window_job
from gt_ident.online.messages import (CONE_POINTS, TREND_KEYS, diagnostic_values, health_fields, model_fields,
                                      trend_fields, trend_values, with_trend_warning)
from gt_ident.online.monitor import Judgement, MonitorUnit, Note, ValveMonitor, valve_status
from gt_ident.online.params import IDENT_PARAMETERS, UNIT_PROFILE, fit_config, monitor_settings
from gt_ident.online.pipeline import WindowVerdict
from gt_ident.online.prognosis import DAY_S, PrognosisConfig
from gt_ident.online.streams import (ChapterThreeStream, CobraStream, Controllers, WindowTimes, finite, put_newest,
                                     readers)
from gt_ident.online.worker import FitWorker
from gt_ident.windows import Window
from gt_unit.profile import UnitProfile
from gt_unit.topics import EXCITATION_TOPIC, resolve_profile

PLANT_QOS = latched(20)   # the plants: one per load bin
__all__ = ["CONE_POINTS", "IdentNode", "TREND_KEYS", "main", "trend_fields", "trend_values", "with_trend_warning"]


class IdentNode(Node):
    """The online identification node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("ident")
        self.declare_parameter(UNIT_PROFILE.name, UNIT_PROFILE.default, descriptor(UNIT_PROFILE))
        self.profile: UnitProfile = resolve_profile(str(self._value(UNIT_PROFILE.name)))
        prof, ident, cfg0 = self.profile, self.profile.identification, hammerstein_config(self.profile)
        from_profile = {"window_length": ident.window, "window_hop": ident.hop, "tau": ident.tau, "n_a": cfg0.n_a,
                        "validate_fraction": ident.validate_fraction, "n_b": cfg0.n_b, "n_e": cfg0.n_e,
                        "n_rbf": cfg0.M, "input_delay": cfg0.td, "max_iter": cfg0.max_iter}  # defaults of the unit
        for name, s in IDENT_PARAMETERS.items():
            self.declare_parameter(name, from_profile.get(name, s.default), descriptor(s))
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._cfg = fit_config(cfg0, self._value)
        rd = readers(prof, lambda t: Excitation() if t == EXCITATION_TOPIC else TurbineSignals(),
                     self.resolve_topic_name)
        self._rd, self._chapter3_off = rd, rd.chapter3_off
        self._stream = ChapterThreeStream(rd, int(self._value("window_length")), int(self._value("window_hop")),
                                          frozenset(prof.opcua.read) if prof.opcua else frozenset())
        self._cobra = CobraStream(rd, int(self._value("cobra_window")),
                                  float(self._value("cobra_sample_period_s")) or prof.cobra_period_s)
        self._cobra_on = bool(self._value("cobra_enabled")) and rd.cobra is not None
        self._controllers, self._plants = Controllers(64), {}   # (load bin -> what was published there)
        self._lock = threading.Lock()
        self._queue: queue.Queue[tuple[Window, float] | None] = queue.Queue(maxsize=1)
        self._window_times = WindowTimes(64)
        self._cobra_queue: queue.Queue[tuple[Window, float]] = queue.Queue(maxsize=4)
        self._dt, self._last_window, self._skipped = None, None, 0   # signal period, newest window
        path = str(self._value("baseline_file"))
        self.monitor = ValveMonitor(MonitorUnit.of(prof, cfg=self._cfg), monitor_settings(self._value),
                                    Path(os.path.expanduser(path)) if path else None)
        self._log(self.monitor.load())
        self.pub_model = self.create_publisher(HammersteinModel, "ident/hammerstein", LATCHED_QOS)
        self.pub_health = self.create_publisher(ValveHealth, "ident/valve_health", LATCHED_QOS)
        self.pub_plant = self.create_publisher(GeneralizedPlant, "ident/plant", PLANT_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_subscription(TurbineSignals, "signals", self._on_signals, SIGNAL_QOS)
        self.create_subscription(Excitation, "excitation", self._on_excitation, SIGNAL_QOS)
        self.create_subscription(OuterLoopCommand, "outer_loop", self._on_outer, SIGNAL_QOS)
        self.create_subscription(OuterController, "control/controller", self._on_controller, LATCHED_QOS)
        self.create_service(Trigger, "~/set_baseline", self._srv_set_baseline)
        self.create_service(Trigger, "~/refit", self._srv_refit)
        self.create_timer(float(self._value("diagnostics_period_s")), self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))   # wall rate, whatever the sim speed
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name="gt_ident_refit", daemon=True)
        self._pool = FitWorker()   # a process: a refit holding the GIL would starve this executor
        self.get_logger().info(
            f"gt_ident ready for unit {prof.unit!r} ({prof.source}): window {self._stream.buf.length}, hop "
            f"{self._stream.buf.hop} at {prof.sample_period_s:g} s, K(q) {prof.controller.origin}, f0 "
            f"{prof.valve_map.description}; excitation {rd.excitation_note}; COBRA {self._cobra.note}; "
            f"baseline {self.monitor.note}")

    def _value(self, name: str):
        return self.get_parameter(name).value

    def _log(self, notes: tuple[Note, ...] | list[Note]) -> None:
        log = self.get_logger()   # (rclpy: one severity and filter per call site)
        for n in notes:
            if n.level == "error":
                log.error(n.text)
            elif n.level == "info":
                log.info(n.text)
            elif n.throttled:
                log.warn(n.text, throttle_duration_sec=60.0)
            else:
                log.warn(n.text)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted change (rclpy checked it against the descriptors); fit settings act on the next window."""
        names = {p.name for p in params}
        self.monitor.configure(monitor_settings(self._value))
        if names & {"trend_max_windows", "prognosis_level"}:
            self.monitor.trend_stale = True    # the worker computes the prognosis again when it is idle
        if "cobra_enabled" in names:
            self._cobra_on = bool(self._value("cobra_enabled")) and self._rd.cobra is not None
            self._cobra.split()               # a COBRA window never spans a switch
        self.get_logger().info("parameters applied: " + ", ".join(sorted(names)))

    def _srv_set_baseline(self, req, res):
        res.success, res.message = self.monitor.set_baseline()
        if res.success:
            self.get_logger().info(f"healthy baseline: {self.monitor.note}")
        return res

    def _srv_refit(self, req, res):
        with self._lock:
            win, dt = self._last_window, self._dt
        if win is not None and dt is not None:
            self._enqueue(self._queue, (win, dt), drop_oldest=True)
        res.success = win is not None and dt is not None
        res.message = f"refit queued for window {win.start}..{win.end}" if res.success else "no full window yet"
        return res

    # -- streams -----------------------------------------------------------------------------------
    def _on_signals(self, m: TurbineSignals) -> None:
        if self._dt is None and finite(m.sample_period_s) and m.sample_period_s > 0:
            self._dt = float(m.sample_period_s)
            if self._cobra_on:
                text = self._cobra.setup(self._dt)
                self._log([Note("info", text) if text else Note("error", self._cobra.note)])
        k, t = int(m.sample_index), m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        self._windows(self._stream.signals(k, [r.read(m) for r in self._rd.signals], t, float(m.sample_period_s)))
        if self._cobra_on and self._cobra.buf is not None:
            self._cobra_windows(*self._cobra.signals(k, [r.read(m) for r in self._rd.cobra[0]]))

    def _on_excitation(self, m: Excitation) -> None:
        k = int(m.sample_index)
        self._windows(self._stream.excitation(k, [r.read(m) for _, r in self._rd.excitation]))
        if self._cobra_on and self._cobra.buf is not None:
            self._cobra_windows(*self._cobra.excitation(k, [r.read(m) for r in self._rd.cobra[1]]))

    def _on_outer(self, m: OuterLoopCommand) -> None:
        """The command answering sample k is the one applied at sample k + 1 (`online.outer`)."""
        fuel, vigv = float(m.fuel_pct), float(m.vigv_deg)
        if finite(fuel, vigv):
            active = m.mode == OuterLoopCommand.MODE_ACTIVE
            if active:
                self._cobra.active_spans.add(int(m.sample_index))
            self._windows(self._stream.command(int(m.sample_index), fuel, active, vigv))

    def _on_controller(self, m: OuterController) -> None:
        """The outer-loop controller gt_control runs from ``m.sample_index`` on; a malformed one is refused."""
        if why := self._controllers.add(m):
            self.get_logger().warn(why)

    def _cobra_windows(self, wins: list[Window], warn: str) -> None:
        if warn:
            self.get_logger().warn(warn, throttle_duration_sec=30.0)
        for w in wins:
            self._enqueue(self._cobra_queue, (w, self._cobra.model_dt))

    def _windows(self, wins: list[Window]) -> None:
        spoilt = self._stream.interruptions()   # a window a gap or a bad value spoils: INVALID, published now
        for r in spoilt if self._dt is not None and not self._chapter3_off else ():
            self._publish_result(r, self.monitor.generation)
        for w in wins:
            with self._lock:
                self._last_window = w
            if self._dt is not None and not self._chapter3_off:
                self._window_times.note(w, self.get_clock().now().nanoseconds * 1e-9, self._dt)
                self._enqueue(self._queue, (w, self._dt), drop_oldest=True)

    def _enqueue(self, q: queue.Queue, item, drop_oldest: bool = False) -> None:
        """Never blocks: a busy worker keeps the newest window (``drop_oldest``) or skips it; counted."""
        self._skipped += put_newest(q, item, drop_oldest)

    # -- worker ------------------------------------------------------------------------------------
    def _work(self) -> None:
        while not self._stop.is_set():
            try:
                self._fit_plant(*self._cobra_queue.get_nowait())
            except queue.Empty:
                pass
            except Exception as exc:  # never let one window end the worker
                self.get_logger().error(f"COBRA fit failed: {exc!r}")
            try:
                item = self._queue.get(timeout=0.2)
            except queue.Empty:
                if self.monitor.trend_stale:
                    self._update_prognosis(save=False)
                continue
            if item is None:
                break
            w, dt = item
            ref = self.monitor.reference()   # the series the verdict belongs to
            r = window_job(self._pool.call, w, dt, self.profile, self._cfg, ref.baselines,
                           float(self._value("validate_fraction")), self._controllers.snapshot())
            self._publish_result(r, ref.generation)

    def _fit_plant(self, w: Window, dt: float) -> None:
        out = plant_job(self._pool.call, w, dt, self.profile, int(self._value("cobra_order")),
                        float(self._value("cobra_min_fit_pct")))
        self._cobra.note = out.note
        if out.fields is None:
            self.get_logger().warn(out.note)
            return
        self._publish(self.pub_plant, GeneralizedPlant(), out.fields, self.get_clock().now())
        self._plants = {**self._plants, out.load_bin: out.note}   # replaced whole: the timer reads it
        self.get_logger().info(f"COBRA window from sample {w.start}: {out.note}")

    def _publish_result(self, r: WindowVerdict, gen: int) -> Judgement:
        """Judge a window fitted against series ``gen`` (`ValveMonitor.judge`), publish its model and health."""
        stamp = self.get_clock().now()
        j = self.monitor.judge(r, self._window_times.pop(r.start, stamp.nanoseconds * 1e-9), gen)
        if j.sample is not None:
            self._update_prognosis(save=True)
        if j.result.fit is not None:
            self._publish(self.pub_model, HammersteinModel(), model_fields(j.result, self._cfg.n_e), stamp)
        fields = health_fields(j.result, float(self._value("tau")))
        fields.update(trend_fields(self.monitor.prognosis, self._horizon_s(), self.monitor.trend))
        self._publish(self.pub_health, ValveHealth(), fields, stamp)
        self._log(j.notes)
        return j

    def _publish(self, pub, msg, fields: dict, stamp) -> None:
        msg.header.stamp = stamp.to_msg()
        for k, v in fields.items():
            setattr(msg, k, v)
        pub.publish(msg)

    def _horizon_s(self) -> float:
        return float(self._value("prognosis_horizon_days")) * DAY_S

    def _update_prognosis(self, save: bool) -> None:
        """The trend's prognosis, in the fit worker process (`ValveMonitor.refresh_prognosis`)."""
        cfg = PrognosisConfig(level=float(self._value("prognosis_level")), horizon_s=self._horizon_s())
        self._log(self.monitor.refresh_prognosis(self._pool.call, cfg, save))

    # -- diagnostics -------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        mon, s = self.monitor, self._stream.buf.stats
        prognosis = mon.prognosis
        level, message = valve_status(mon.last_result, self._chapter3_off, f"collecting: {s.segment_rows}/"
                                      f"{self._stream.buf.length} samples in the current window")
        now = self.get_clock().now().nanoseconds * 1e-9
        if prognosis is not None and not self._chapter3_off:
            level, message = with_trend_warning(level, message, prognosis.warning(now, self._horizon_s()))
        vals = diagnostic_values(mon, now, s, {"windows_skipped_busy": self._skipped}, {
            "plants": ", ".join(f"{b:.2f}" for b in sorted(self._plants)), "cobra": self._cobra.note,
            "outer_loop_commands_missing": self._stream.outer.missing, "outer_controllers": len(self._controllers),
            "refused_outer_controllers": self._controllers.refused, "unit": self.profile.unit,
            "chapter3": self._chapter3_off or f"on at {self.profile.sample_period_s:g} s"})
        st = DiagnosticStatus(level=level, message=message,
                              name=status_name(self.get_fully_qualified_name(), "valve health"))
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        self.pub_diag.publish(stamped_array([st], self.get_clock().now().to_msg()))

    def start(self) -> None:
        self._worker.start()

    def shutdown(self) -> None:
        self._stop.set()
        self._worker.join(timeout=3.0)
        self._pool.close()


def main(args: list[str] | None = None) -> int:
    # incl. ProfileError: no or a bad unit profile
    return run_node(IdentNode, "gt_ident ident_node", args, config_errors=(ValueError, TypeError))


if __name__ == "__main__":
    sys.exit(main())
