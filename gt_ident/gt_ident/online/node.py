"""gt_ident ROS 2 node: online closed-loop Hammerstein identification and fuel-valve health.

Thin shell: it joins ``/gt/signals`` and ``/gt/excitation`` by ``sample_index`` into a
`windows.WindowBuffer` (a gap starts a new window, non-finite rows are rejected), hands every full
window to a worker thread (callbacks never block) that runs `online.refit`, and publishes

- ``/gt/ident/hammerstein`` (HammersteinModel, transient-local) for every valid window,
- ``/gt/ident/valve_health`` (ValveHealth, transient-local) for every window, valid or not: ΔΨ(v),
  u = f0^-1(v), the confidence band, the location of max |ΔΨ| and the verdict,
- ``/diagnostics``: OK (healthy / no baseline yet), WARN (invalid window, with the reason: also a fit
  that did not converge or validates poorly), ERROR (valve fault: |ΔΨ| >= tau outside the band);
  key-values give the location (argmax_v, argmax_u_pct), band_at_argmax, min_detectable, the fit
  status and the trend of max |ΔΨ| over the last 20 windows.

The healthy baseline is set by ``~/set_baseline`` (std_srvs/Trigger, from the newest valid model)
or loaded from ``baseline_file`` at start, and is written to that file, so it survives restarts.
``~/refit`` re-runs the newest window.
"""
from __future__ import annotations

import collections
import math
import os
import queue
import sys
import threading
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from gt_interfaces.msg import Excitation, GeneralizedPlant, HammersteinModel, TurbineSignals, ValveHealth

from gt_ident.online.worker import FitWorker
from gt_ident.hammerstein.model import IdentificationError, known_loop_from_tf
from gt_ident.hammerstein.fit import HammersteinConfig
from gt_ident.online.pipeline import (
    COBRA_EXCITATION_COLUMNS,
    COBRA_SIGNAL_COLUMNS,
    EXCITATION_COLUMNS,
    SIGNAL_COLUMNS,
    Verdict,
    WindowVerdict,
    baseline_from,
    health_trend,
    identify_plant_fields,
    load_bin,
    refit,
)
from gt_ident.hammerstein.valve_health import ValveBaseline
from gt_ident.online.windows import Window, WindowBuffer

SIGNAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
VERDICT_CODE = {Verdict.HEALTHY: ValveHealth.VERDICT_HEALTHY, Verdict.FAULT: ValveHealth.VERDICT_FAULT,
                Verdict.NO_BASELINE: ValveHealth.VERDICT_NO_BASELINE, Verdict.INVALID: ValveHealth.VERDICT_INVALID}


def _known_loop(dt: float):
    """K(q) = C11 and the nominal valve map f0 of this unit (the sim's, as configured for the unit)."""
    from gt_sim.controllers import c11
    from gt_sim.valve import df0, f0

    return known_loop_from_tf(c11(dt), f0, df0)


class IdentNode(Node):
    """The online identification node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("ident")
        self.declare_parameter("window_length", 8192)
        self.declare_parameter("window_hop", 4096)
        self.declare_parameter("validate_fraction", 0.25)
        self.declare_parameter("tau", 0.02)
        self.declare_parameter("baseline_file", "")
        self.declare_parameter("auto_baseline", False)   # first valid window becomes the baseline
        self.declare_parameter("n_a", 3)
        self.declare_parameter("n_b", 2)
        self.declare_parameter("n_e", 5)
        self.declare_parameter("n_rbf", 9)
        self.declare_parameter("input_delay", 1)
        self.declare_parameter("max_iter", HammersteinConfig().max_iter)  # LM cap; (3.37) usually stops it at ~11-15
        self.declare_parameter("cobra_enabled", True)
        self.declare_parameter("cobra_window", 3000)      # samples of one 5.4 experiment (1500 ident + 1500 val)
        self.declare_parameter("cobra_order", 6)
        self.declare_parameter("cobra_bin_width", 0.1)    # operating-load bins
        gp = self.get_parameter
        self._cfg = HammersteinConfig(n_a=int(gp("n_a").value), n_b=int(gp("n_b").value), n_e=int(gp("n_e").value),
                                      M=int(gp("n_rbf").value), td=int(gp("input_delay").value),
                                      max_iter=int(gp("max_iter").value))
        self._buf = WindowBuffer(SIGNAL_COLUMNS, EXCITATION_COLUMNS, int(gp("window_length").value),
                                 int(gp("window_hop").value), max_pending=20000)
        n_cobra = int(gp("cobra_window").value)
        self._cobra_buf = WindowBuffer(COBRA_SIGNAL_COLUMNS, COBRA_EXCITATION_COLUMNS, n_cobra, n_cobra,
                                       max_pending=20000)
        self._plants: dict[float, str] = {}    # load bin -> what was published there
        self._cobra_note = "no experiment seen"
        self._lock = threading.Lock()
        self._queue: queue.Queue[tuple[Window, float] | None] = queue.Queue(maxsize=1)
        self._cobra_queue: queue.Queue[tuple[Window, float]] = queue.Queue(maxsize=4)
        self._cobra_on = bool(gp("cobra_enabled").value)
        self._exp_active = False
        self._dt: float | None = None
        self._last_window: Window | None = None
        self._last_loop = None
        self._health_history: collections.deque = collections.deque(maxlen=20)  # for the ΔΨ trend (3.6.4)
        self._last_result: WindowVerdict | None = None
        self._last_valid: WindowVerdict | None = None
        self._skipped = 0
        self._windows_done = 0
        self._baseline: ValveBaseline | None = None
        self._baseline_note = "none"
        self._load_baseline()

        self.pub_model = self.create_publisher(HammersteinModel, "ident/hammerstein", LATCHED_QOS)
        self.pub_health = self.create_publisher(ValveHealth, "ident/valve_health", LATCHED_QOS)
        plant_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)   # one per load bin, latched
        self.pub_plant = self.create_publisher(GeneralizedPlant, "ident/plant", plant_qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(TurbineSignals, "signals", self._on_signals, SIGNAL_QOS)
        self.create_subscription(Excitation, "excitation", self._on_excitation, SIGNAL_QOS)
        self.create_service(Trigger, "~/set_baseline", self._srv_set_baseline)
        self.create_service(Trigger, "~/refit", self._srv_refit)
        self.create_timer(1.0, self._publish_diagnostics)
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name="gt_ident_refit", daemon=True)
        # The fits run in a worker *process*: a refit holds the GIL for a second, which would starve this
        # process's executor and let reliable readers fall behind at accelerated sim rates.
        self._pool = FitWorker()
        self.get_logger().info(
            f"gt_ident ready: window {self._buf.length}, hop {self._buf.hop}, baseline {self._baseline_note}")

    # -- baseline ---------------------------------------------------------------------------------
    def _baseline_path(self) -> Path | None:
        p = str(self.get_parameter("baseline_file").value)
        return Path(os.path.expanduser(p)) if p else None

    def _load_baseline(self) -> None:
        path = self._baseline_path()
        if path is None or not path.exists():
            return
        try:
            self._baseline = ValveBaseline.load(path)
            self._baseline_note = f"loaded from {path}"
        except (IdentificationError, KeyError, ValueError) as exc:
            self._baseline_note = f"file {path} refused: {exc}"
            self.get_logger().error(self._baseline_note)

    def _srv_set_baseline(self, req, res):
        with self._lock:
            result = self._last_valid
        try:
            if result is None:
                raise IdentificationError("no valid Hammerstein model yet")
            base = baseline_from(result, float(self.get_parameter("tau").value), self._last_loop)
        except IdentificationError as exc:
            res.success, res.message = False, f"baseline not set: {exc}"
            return res
        self._install_baseline(base, f"window {result.start}..{result.end}")
        res.success, res.message = True, f"baseline set from {self._baseline_note}"
        return res

    def _install_baseline(self, base: ValveBaseline, origin: str) -> None:
        path = self._baseline_path()
        note = origin
        if path is not None:
            base.save(path)
            note += f", saved to {path}"
        with self._lock:
            self._baseline, self._baseline_note = base, note
        self.get_logger().info(f"healthy baseline: {note}")

    def _srv_refit(self, req, res):
        with self._lock:
            win, dt = self._last_window, self._dt
        if win is None or dt is None:
            res.success, res.message = False, "no full window yet"
            return res
        self._enqueue(win, dt)
        res.success, res.message = True, f"refit queued for window {win.start}..{win.end}"
        return res

    # -- streams -----------------------------------------------------------------------------------
    def _on_signals(self, m: TurbineSignals) -> None:
        if self._dt is None and math.isfinite(m.sample_period_s) and m.sample_period_s > 0:
            self._dt = float(m.sample_period_s)
        row = (m.n_gp_pct, m.speed_ref_pct, m.fuel_demand_pct, m.load_fraction)
        self._windows(self._buf.add_primary(int(m.sample_index), row))
        if self._cobra_on:
            crow = (m.n_gp_pct, m.speed_ref_pct, m.t5_k, m.t5_ref_k, m.p2_kpa, m.fuel_demand_pct, m.vigv_cmd_deg,
                    m.load_power_mw, m.load_fraction)
            self._cobra_windows(self._cobra_buf.add_primary(int(m.sample_index), crow))

    def _on_excitation(self, m: Excitation) -> None:
        self._windows(self._buf.add_secondary(int(m.sample_index), (m.r_e_pct, m.u_e1_pct)))
        if self._cobra_on:
            if bool(m.active) != self._exp_active:   # an experiment starts or stops: a COBRA window never spans it
                self._exp_active = bool(m.active)
                self._cobra_buf.split()
            erow = (m.omega_d_mw, m.u_e1_pct, m.u_e2_deg, 1.0 if m.active else 0.0)
            self._cobra_windows(self._cobra_buf.add_secondary(int(m.sample_index), erow))

    def _cobra_windows(self, wins: list[Window]) -> None:
        for w in wins:
            if self._dt is None or not np.all(w["active"] > 0.5):
                continue                      # only whole experiments go to the worker
            if min(np.ptp(w["omega_d"]), np.ptp(w["u_e1"]), np.ptp(w["u_e2"])) == 0.0:
                self._cobra_note = f"window {w.start}..{w.end}: not a 5.4 experiment (no load/control excitation)"
                continue
            self._enqueue_cobra(w, self._dt)

    def _windows(self, wins: list[Window]) -> None:
        for w in wins:
            with self._lock:
                self._last_window = w
            if self._dt is not None:
                self._enqueue(w, self._dt)

    def _enqueue(self, w: Window, dt: float) -> None:
        try:
            self._queue.put_nowait((w, dt))
        except queue.Full:  # the worker is still busy: keep the newest window, count the skipped one
            try:
                self._queue.get_nowait()
                self._skipped += 1
            except queue.Empty:
                pass
            self._queue.put_nowait((w, dt))

    def _enqueue_cobra(self, w: Window, dt: float) -> None:
        try:
            self._cobra_queue.put_nowait((w, dt))
        except queue.Full:
            self._skipped += 1

    # -- worker ------------------------------------------------------------------------------------
    def _work(self) -> None:
        loops: dict[float, object] = {}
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
                continue
            if item is None:
                break
            w, dt = item
            try:
                loop = loops.setdefault(dt, _known_loop(dt))
                self._last_loop = loop  # its f0 gives baselines their valve-position axis
                with self._lock:
                    base = self._baseline
                result = self._pool.call(refit, w, dt, loop, self._cfg, base,
                                         float(self.get_parameter("validate_fraction").value))
            except Exception as exc:  # never let one window kill the node; say why
                result = WindowVerdict(w.start, w.end, Verdict.INVALID, f"refit failed: {exc!r}", None, None,
                                       math.nan, 0.0)
            self._publish_result(result)

    def _fit_plant(self, w: Window, dt: float) -> None:
        from gt_ident.cobra.family import IdentSettings

        log = self.get_logger()
        bin_ = load_bin(float(np.mean(w["load_fraction"])), float(self.get_parameter("cobra_bin_width").value))
        try:
            settings = IdentSettings(order=int(self.get_parameter("cobra_order").value))
            fields = self._pool.call(identify_plant_fields, w, dt, settings)
        except Exception as exc:  # CobraError/GeneralizedPlantError (ValueError) or a dead worker: say why
            self._cobra_note = f"window {w.start}..{w.end} (load bin {bin_:.2f}): no model: {exc}"
            log.warn(self._cobra_note)
            return
        if not fields["stable"]:
            self._cobra_note = (f"load bin {bin_:.2f}: identified model unstable "
                                f"(max |eig| {fields['max_abs_eig']:.3f}); not published")
            log.warn(self._cobra_note)
            return
        msg = GeneralizedPlant()
        msg.header.stamp = self.get_clock().now().to_msg()
        for k, v in fields.items():
            setattr(msg, k, v)
        self.pub_plant.publish(msg)
        fit = ", ".join(f"{f:.1f}" for f in fields["fit_pct"])
        with self._lock:
            self._plants[bin_] = f"fit {fit} %"
        self._cobra_note = f"load bin {bin_:.2f}: G_l published (n={fields['n_x']}, fit {fit} %)"
        log.info(f"COBRA window {w.start}..{w.end}: {self._cobra_note}")

    def _publish_result(self, r: WindowVerdict) -> None:
        with self._lock:
            self._last_result = r
            self._windows_done += 1
            if r.fit is not None:
                self._last_valid = r
            if r.health is not None:
                self._health_history.append(r.health)
            auto = bool(self.get_parameter("auto_baseline").value) and self._baseline is None
        log = self.get_logger()
        if r.fit is not None:
            self.pub_model.publish(self._model_msg(r))
            if auto:
                try:
                    self._install_baseline(baseline_from(r, float(self.get_parameter("tau").value), self._last_loop),
                                           f"auto, window {r.start}..{r.end}")
                except IdentificationError as exc:
                    log.warn(f"auto baseline failed: {exc}")
        self.pub_health.publish(self._health_msg(r))
        for w in r.warnings:
            log.warn(f"window {r.start}..{r.end}: {w}")
        text = (f"window {r.start}..{r.end}: {r.verdict.value} ({r.reason}); fit {r.fit_pct:.1f} %, "
                f"{r.seconds:.2f} s")
        if r.verdict == Verdict.FAULT:
            log.error(text)
        elif r.verdict == Verdict.INVALID:
            log.warn(text)
        else:
            log.info(text)

    def _header(self, msg, r: WindowVerdict) -> None:
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.window_start, msg.window_end = int(r.start), int(r.end)

    def _model_msg(self, r: WindowVerdict) -> HammersteinModel:
        f = r.fit
        m = f.model
        msg = HammersteinModel()
        self._header(msg, r)
        msg.n_a, msg.n_b, msg.t_d = int(m.n_a), int(m.n_b), int(m.td)
        msg.a = [float(v) for v in m.A]
        msg.b = [float(v) for v in m.b]
        msg.rbf_centers = [float(v) for v in np.asarray(m.basis.centers)]
        msg.rbf_sigma = float(m.basis.sigma)
        msg.mu = [float(v) for v in m.mu]
        msg.w_bar = float(m.basis.w_bar)
        msg.n_e = int(self._cfg.n_e)
        msg.cost = float(f.V)
        msg.iterations = int(f.iterations)
        msg.converged = bool(f.converged)
        msg.fit_pct = float(r.fit_pct)
        return msg

    def _health_msg(self, r: WindowVerdict) -> ValveHealth:
        msg = ValveHealth()
        self._header(msg, r)
        msg.tau = float(self.get_parameter("tau").value)
        nan = math.nan
        msg.max_abs_delta_psi = msg.argmax_v = msg.argmax_u = msg.min_detectable = msg.confidence = nan
        h = r.health
        if h is not None:
            msg.v, msg.u = [float(x) for x in h.v], [float(x) for x in h.u]
            msg.delta_psi, msg.band = [float(x) for x in h.delta_psi], [float(x) for x in h.band]
            msg.confidence, msg.tau = float(h.confidence), float(h.tau)
            msg.max_abs_delta_psi, msg.argmax_v, msg.argmax_u = float(h.max_abs), float(h.argmax_v), float(h.argmax_u)
            msg.min_detectable = float(h.min_detectable)
            msg.exceeds_tau, msg.significant = bool(h.exceeds_tau), bool(h.significant)
        msg.converged, msg.iterations, msg.fit_pct = bool(r.converged), int(r.iterations), float(r.fit_pct)
        msg.verdict = VERDICT_CODE[r.verdict]
        msg.reason = r.reason
        return msg

    @staticmethod
    def _health_values(r: WindowVerdict | None) -> dict:
        """/diagnostics key-values of the last window's valve health: location and band."""
        h = None if r is None else r.health
        if h is None:
            return {"max_abs_delta_psi": "", "argmax_v": "", "argmax_u_pct": "", "band_at_argmax": "",
                    "min_detectable": "", "fit_status": "" if r is None else f"{r.status} ({r.iterations} it)"}
        i = int(np.argmax(np.abs(h.delta_psi)))
        return {"max_abs_delta_psi": f"{h.max_abs:.4f}", "argmax_v": f"{h.argmax_v:.4f}",
                "argmax_u_pct": f"{h.argmax_u:.2f}", "band_at_argmax": f"{h.band[i]:.4f} ({100 * h.confidence:g} %)",
                "min_detectable": f"{h.min_detectable:.4f}", "fit_status": f"{r.status} ({r.iterations} it)"}

    # -- diagnostics -------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._lock:
            r, note = self._last_result, self._baseline_note
        s = self._buf.stats
        st = DiagnosticStatus()
        st.name = f"{self.get_name()}: valve health"
        if r is None:
            st.level = DiagnosticStatus.OK
            st.message = f"collecting: {s.segment_rows}/{self._buf.length} samples in the current window"
        elif r.verdict == Verdict.FAULT:
            st.level, st.message = DiagnosticStatus.ERROR, f"fuel valve fault: {r.reason}"
        elif r.verdict == Verdict.INVALID:
            st.level, st.message = DiagnosticStatus.WARN, f"no model from window {r.start}..{r.end}: {r.reason}"
        elif r.verdict == Verdict.NO_BASELINE:
            st.level, st.message = DiagnosticStatus.OK, "model identified; no healthy baseline set"
        else:
            st.level, st.message = DiagnosticStatus.OK, f"valve healthy: {r.reason}"
        with self._lock:
            trend = health_trend(list(self._health_history))
        vals = {
            "dpsi_trend_per_window": "" if not math.isfinite(trend) else f"{trend:+.5f}",
            "windows_done": self._windows_done, "windows_skipped_busy": self._skipped,
            "samples": s.rows, "gaps": s.gaps, "rejected_nonfinite_rows": s.rejected_nonfinite,
            "restarts": s.restarts, "unmatched_dropped": s.unmatched_dropped, "baseline": note,
            "last_window": "" if r is None else f"{r.start}..{r.end}",
            **self._health_values(r),
            "fit_pct": "" if r is None else f"{r.fit_pct:.1f}",
            "plants": ", ".join(f"{b:.2f}" for b in sorted(self._plants)), "cobra": self._cobra_note,
        }
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    def start(self) -> None:
        self._worker.start()

    def shutdown(self) -> None:
        self._stop.set()
        self._worker.join(timeout=3.0)
        self._pool.close()


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = IdentNode()
    # The events executor cuts the lockstep round trip 2-4x; GT_ROS_EXECUTOR=single falls back.
    executor = SingleThreadedExecutor() if os.environ.get("GT_ROS_EXECUTOR") == "single" else EventsExecutor()
    executor.add_node(node)
    node.start()
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)  # (EventsExecutor.spin() does not return on shutdown)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
