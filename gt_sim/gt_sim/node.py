"""gt_sim ROS 2 node: steps the turbine simulator and publishes its signals.

Thin shell around `gt_sim.simulator`: it owns the clock, the stepping thread, the lockstep
handshake with gt_control and the services; all physics is in the core.

Publishes (namespace /gt): ``signals`` (TurbineSignals), ``excitation`` (Excitation), ``truth``
(SimTruth), ``/clock`` and ``/diagnostics``. Subscribes ``outer_loop`` (OuterLoopCommand, added to
the controller outputs). Services: ``~/set_load``, ``~/set_fault``, ``~/set_excitation``,
``~/set_scenario``.

Lockstep: after publishing sample k the node waits (at most ``lockstep_timeout_s`` wall seconds) for
the OuterLoopCommand answering sample k before stepping to k+1; on timeout it goes on with the last
command and reports it on /diagnostics.
"""
from __future__ import annotations

import json
import math
import os
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from gt_interfaces.msg import Excitation, OuterLoopCommand, SimTruth, TurbineSignals
from gt_interfaces.srv import SetExcitation, SetFault, SetLoad, SetScenario

from . import scenario as sc
from .simulator import Sample, Simulator

SIGNAL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)


def _stamp(msg, t: float) -> None:
    sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nsec


class SimNode(Node):
    """The simulator node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("sim", parameter_overrides=[Parameter("use_sim_time", value=False)])
        # The simulator is the clock source: it never runs on sim time itself.
        self.set_parameters([Parameter("use_sim_time", value=False)])
        for name, default in sc.PARAMETER_DEFAULTS.items():
            self.declare_parameter(name, default)
        self.declare_parameter("real_time_factor", 1.0)     # 0 = as fast as possible
        self.declare_parameter("lockstep", False)
        self.declare_parameter("lockstep_timeout_s", 1.0)
        self.declare_parameter("lockstep_start_timeout_s", 30.0)
        self.declare_parameter("min_subscribers", 0)         # wait for this many /gt/signals readers
        self.declare_parameter("min_excitation_subscribers", 0)  # ... and /gt/excitation readers
        self.declare_parameter("min_truth_subscribers", 0)       # ... and /gt/truth readers (a recorder)
        self.declare_parameter("duration_s", 0.0)            # simulated seconds, then exit; 0 = forever
        self.declare_parameter("unit_id", "unit1")
        self.declare_parameter("scenario_file", "")

        self._lock = threading.Lock()
        self._cmd = (0.0, 0.0)
        self._cmd_seen = False
        self._lockstep_live = False
        self._published_wall = time.monotonic()
        self._latencies: list[float] = []   # lockstep: sample published -> its command back [s]
        self._duration = float(self.get_parameter("duration_s").value)
        self._timeouts = 0
        self._timeouts_reported = 0
        self._last_reason = ""
        self._gap = 0
        self._k = 0
        self._stop = threading.Event()
        self._finished = threading.Event()
        self._wall0 = time.monotonic()
        self._t_offset = 0.0   # published time = offset + simulator time (continuous across restarts)
        self._t_last = 0.0

        self._params = self._param_dict()
        scenario_file = str(self.get_parameter("scenario_file").value)
        if scenario_file:
            with open(scenario_file) as fh:
                self._params.update(sc.parse_scenario(fh.read()))
        config = sc.config_from_parameters(self._params)
        self._sim = Simulator(config)
        self._dt = 1.0 / config.sample_rate_hz

        self.pub_signals = self.create_publisher(TurbineSignals, "signals", SIGNAL_QOS)
        self.pub_exc = self.create_publisher(Excitation, "excitation", SIGNAL_QOS)
        self.pub_truth = self.create_publisher(SimTruth, "truth", SIGNAL_QOS)
        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(OuterLoopCommand, "outer_loop", self._on_command, SIGNAL_QOS)
        self.create_service(SetLoad, "~/set_load", self._srv_load)
        self.create_service(SetFault, "~/set_fault", self._srv_fault)
        self.create_service(SetExcitation, "~/set_excitation", self._srv_excitation)
        self.create_service(SetScenario, "~/set_scenario", self._srv_scenario)
        self.create_timer(1.0, self._publish_diagnostics)
        timeout = float(self.get_parameter("lockstep_timeout_s").value)
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"lockstep_timeout_s must be > 0, got {timeout}")
        self.create_timer(min(0.05, timeout / 4), self._lockstep_watchdog)
        self._thread = threading.Thread(target=self._run, name="gt_sim_step", daemon=True)
        self.get_logger().info(
            f"gt_sim ready: {config.sample_rate_hz:g} Hz, load {config.load_fraction:.2f}, seed {config.seed}, "
            f"lockstep {self.get_parameter('lockstep').value}, rtf {self.get_parameter('real_time_factor').value}"
        )

    # -- parameters ---------------------------------------------------------------------------
    def _param_dict(self) -> dict:
        return {name: self.get_parameter(name).value for name in sc.PARAMETER_DEFAULTS}

    # -- outer loop ---------------------------------------------------------------------------
    def _on_command(self, msg: OuterLoopCommand) -> None:
        fuel, vigv = float(msg.fuel_pct), float(msg.vigv_deg)
        if not (math.isfinite(fuel) and math.isfinite(vigv)):
            self._last_reason = f"non-finite outer-loop command for sample {msg.sample_index} ignored"
            self.get_logger().warn(self._last_reason, throttle_duration_sec=5.0)
            fuel, vigv = self._cmd
        self._cmd = (fuel, vigv)
        self._cmd_seen = True
        # Lockstep: the command answering the newest sample releases the next step, right here in the
        # executor thread (no thread hand-off on the hot path).
        if self._lockstep_live and int(msg.sample_index) == self._k - 1:
            self._latencies.append(time.monotonic() - self._published_wall)
            self._advance()

    def _lockstep_watchdog(self) -> None:
        """Wall timer: a command that does not come within lockstep_timeout_s -> step with the last one."""
        if not self._lockstep_live:
            return
        if time.monotonic() - self._published_wall >= float(self.get_parameter("lockstep_timeout_s").value):
            self._timeouts += 1
            self.get_logger().warn(
                f"lockstep: no outer-loop command for sample {self._k - 1}; going on with the last command",
                throttle_duration_sec=5.0)
            self._advance()

    def _peers_ready(self) -> bool:
        need_subs = int(self.get_parameter("min_subscribers").value)
        need_exc = int(self.get_parameter("min_excitation_subscribers").value)
        need_truth = int(self.get_parameter("min_truth_subscribers").value)
        lockstep = bool(self.get_parameter("lockstep").value)
        subs_ok = (self.pub_signals.get_subscription_count() >= max(need_subs, 1 if lockstep else 0)
                   and self.pub_exc.get_subscription_count() >= need_exc
                   and self.pub_truth.get_subscription_count() >= need_truth)
        ctrl_ok = (not lockstep) or self.count_publishers(self.resolve_topic_name("outer_loop")) >= 1
        return subs_ok and ctrl_ok

    def _wait_peers(self) -> None:
        """Before the first step: wait for the readers (and in lockstep the controller) to be matched."""
        deadline = time.monotonic() + float(self.get_parameter("lockstep_start_timeout_s").value)
        while not self._stop.is_set() and time.monotonic() < deadline:
            if self._peers_ready():
                return
            time.sleep(0.02)
        if not self._stop.is_set():
            self.get_logger().warn("peers not matched in time; starting anyway")

    # -- stepping -----------------------------------------------------------------------------
    def _advance(self) -> float:
        """Step the simulator once with the current command and publish the sample; returns its time."""
        with self._lock:
            fuel, vigv = self._cmd
            s = self._sim.step(fuel, vigv)
            t = self._t_offset + s.t
            self._t_last = t
            k = self._k + self._gap
            self._k = k + 1
            self._gap = 0
        self._publish(s, k, t)
        self._published_wall = time.monotonic()
        if self._duration > 0.0 and t >= self._duration:
            self._lockstep_live = False
            self._finished.set()
        return t

    def _run(self) -> None:
        try:
            self._wait_peers()
            self._wall0 = time.monotonic()
            if bool(self.get_parameter("lockstep").value):
                # From here on the command callback and the watchdog timer drive the simulation.
                self._lockstep_live = True
                self._advance()
                return
            while not self._stop.is_set() and not self._finished.is_set():
                rtf = float(self.get_parameter("real_time_factor").value)
                t = self._advance()
                if rtf > 0.0:
                    delay = self._wall0 + t / rtf - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
        except Exception as exc:  # a crash of the stepping thread must end the node visibly
            self.get_logger().error(f"simulation stopped: {exc!r}")
            self._last_reason = f"simulation error: {exc}"
            self._finished.set()

    def _publish(self, s: Sample, k: int, t: float) -> None:
        unit = self.get_parameter("unit_id").value
        m = TurbineSignals()
        _stamp(m, t)
        m.header.frame_id = unit
        m.sample_index = k
        m.sample_period_s = self._dt
        m.load_fraction = s.load_fraction
        m.n_gp_pct = s.n_gp
        m.speed_ref_pct = s.speed_ref + s.r_e   # the reference C11 sees: set point + r_e (TurbineSignals.msg)
        m.t5_k = s.t5
        m.t5_ref_k = s.t5_ref
        m.p2_kpa = s.p2
        m.fuel_demand_pct = s.fuel_demand
        m.vigv_cmd_deg = s.vigv_cmd
        m.load_power_mw = s.load_power
        m.lube_oil_pressure_kpa = s.lube_oil_pressure
        m.t_brg23_k = s.t_brg23
        m.t_gpthrust_k = s.t_gpthrust
        e = Excitation()
        e.header = m.header
        e.sample_index = k
        e.active = self._sim.excitation.active
        e.r_e_pct, e.u_e1_pct, e.u_e2_deg, e.omega_d_mw = s.r_e, s.u_e1, s.u_e2, s.omega_d
        tr = SimTruth()
        tr.header = m.header
        tr.sample_index = k
        tr.w, tr.f0_u, tr.delta_f = s.w, s.f0_u, s.delta_f
        cont = self._sim.contamination
        tr.fault_active = cont is not None
        tr.fault_scale = float(cont.scale) if cont is not None else 0.0
        clk = Clock()
        clk.clock = m.header.stamp
        self.pub_clock.publish(clk)
        self.pub_exc.publish(e)
        self.pub_truth.publish(tr)
        self.pub_signals.publish(m)

    # -- services -----------------------------------------------------------------------------
    def _apply(self, what: str, fn, response):
        try:
            with self._lock:
                msg = fn()
            response.success, response.message = True, msg
            self.get_logger().info(f"{what}: {msg}")
        except (ValueError, TypeError) as exc:
            response.success, response.message = False, f"refused: {exc}"
            self.get_logger().warn(f"{what} refused: {exc}")
        return response

    def _srv_load(self, req, res):
        return self._apply("set_load", lambda: sc.apply_load(self._sim, req.load_fraction, req.ramp_per_s), res)

    def _srv_fault(self, req, res):
        return self._apply(
            "set_fault",
            lambda: sc.apply_fault(self._sim, req.enabled, req.scale, req.kappa, req.c_pct, req.sigma),
            res,
        )

    def _srv_excitation(self, req, res):
        return self._apply(
            "set_excitation",
            lambda: sc.apply_excitation(
                self._sim, req.enabled, req.r_e_amp_pct, req.fuel_amp_fraction, req.vigv_amp_fraction,
                req.load_amp_fraction, req.seed,
            ),
            res,
        )

    def _srv_scenario(self, req, res):
        def restart() -> str:
            params = {**self._params, **sc.parse_scenario(req.scenario_yaml)}
            config = sc.config_from_parameters(params)
            if abs(1.0 / config.sample_rate_hz - self._dt) > 1e-12:
                raise ValueError("a scenario cannot change rate_hz of a running simulator")
            self._sim = Simulator(config)
            self._params = params
            self._t_offset = self._t_last + self._dt
            self._gap = 1  # a restart is a segment break: the sample index jumps
            return f"restarted at load {config.load_fraction:.2f}, seed {config.seed}"

        return self._apply("set_scenario", restart, res)

    # -- diagnostics --------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = f"{self.get_name()}: simulator"
        st.hardware_id = str(self.get_parameter("unit_id").value)
        new_timeouts = self._timeouts - self._timeouts_reported
        self._timeouts_reported = self._timeouts
        wall = max(time.monotonic() - self._wall0, 1e-9)
        t = self._t_last
        if self._finished.is_set() and "error" in self._last_reason:
            st.level, st.message = DiagnosticStatus.ERROR, self._last_reason
        elif new_timeouts:
            st.level = DiagnosticStatus.WARN
            st.message = f"lockstep: {new_timeouts} outer-loop command(s) late, went on with the last command"
        else:
            st.level, st.message = DiagnosticStatus.OK, "running"
        cont = self._sim.contamination
        values = {
            "sample_index": self._k,
            "sim_time_s": f"{t:.2f}",
            "real_time_factor": f"{t / wall:.1f}",
            "load_fraction": f"{self._sim.load_setpoint:.3f}",
            "fault_scale": f"{cont.scale:.3f}" if cont is not None else "off",
            "excitation": "on" if self._sim.excitation.active else "off",
            "lockstep_timeouts_total": self._timeouts,
        }
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def finished(self) -> bool:
        return self._finished.is_set()

    def summary(self) -> dict:
        """Run figures: samples, sim and wall time, real-time factor, lockstep latency and timeouts."""
        wall = max(time.monotonic() - self._wall0, 1e-9)
        lat = sorted(self._latencies)

        def pct(q: float) -> float:
            return round(1e3 * lat[min(len(lat) - 1, int(q * len(lat)))], 3) if lat else float("nan")

        return {"samples": self._k, "sim_s": round(self._t_last, 3), "wall_s": round(wall, 3),
                "rtf": round(self._t_last / wall, 1), "latency_p50_ms": pct(0.5), "latency_p99_ms": pct(0.99),
                "lockstep_timeouts": self._timeouts}

    def shutdown(self) -> None:
        self._stop.set()
        self._lockstep_live = False
        self._thread.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    try:
        node = SimNode()
    except (ValueError, TypeError, OSError) as exc:
        print(f"gt_sim: bad configuration: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    # The events executor cuts the lockstep round trip 2-4x; GT_ROS_EXECUTOR=single falls back.
    executor = SingleThreadedExecutor() if os.environ.get("GT_ROS_EXECUTOR") == "single" else EventsExecutor()
    executor.add_node(node)
    node.start()
    try:
        while rclpy.ok() and not node.finished():
            executor.spin_once(timeout_sec=0.1)
        if node.finished():
            node.get_logger().info("gt_sim finished: " + json.dumps(node.summary()))
            # let the last messages reach reliable readers before the participant goes away
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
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
