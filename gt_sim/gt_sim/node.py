"""gt_sim ROS 2 node: steps the turbine simulator and publishes its signals.

A page around `gt_sim.simulator`: it declares the parameters, wires topics, services and timers, and hands
the rest to the core: `parameters` (the table, apply or refuse, the services' mirror), `stepping` (the
stepping thread, free-run and the lockstep handshake with gt_control), `status` and `messages`.

Publishes (in its namespace, /gt by default): ``signals`` (TurbineSignals), ``excitation`` (Excitation),
``truth`` (SimTruth), ``/clock`` and ``/diagnostics``. Subscribes ``outer_loop`` (OuterLoopCommand, added to
the controller outputs). Services: ``~/set_load``, ``~/set_fault``, ``~/set_excitation``, ``~/set_scenario``.

Lockstep: after publishing sample k the node waits (at most ``lockstep_timeout_s`` wall seconds) for the
OuterLoopCommand answering sample k before stepping to k+1 (and, with ``real_time_factor`` > 0, no faster
than that); on timeout it goes on with the last command. After ``lockstep_max_timeouts`` timeouts in a row
the partner counts as dead: the simulator free-runs (at ``real_time_factor``, or at the pace lockstep had
when that is 0), says so on /diagnostics (WARN) and takes the partner back into lockstep with its first command.

Every parameter is declared with a descriptor; a runtime change is applied at once or refused with the
reason. The services keep their parameters in step. The node owns /clock, so ``use_sim_time`` True is
refused. /diagnostics is published at a wall-clock rate (``diagnostics_period_s``), whatever the simulation
speed. SIGINT and SIGTERM end it cleanly (exit 0).

Memory: the per-sample writers keep what a reader has not acknowledged (a slow one, or one killed -9
until its participant's lease expires, 20 s by Fast-DDS's default), at most their keep-last depth
(10000) each, and the middleware keeps that memory for later: it grows in steps at some kills, bounded
by that depth (README "Memory when a reader dies", tests/bench/bench_sim_memory.py).
"""
from __future__ import annotations

import json
import sys
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from gt_ros.diagnostics import status_name
from gt_ros.params import descriptor
from gt_ros.qos import CLOCK_QOS, DIAGNOSTICS_QOS, SIGNAL_QOS
from gt_ros.run import run_node
from gt_ros.status_msgs import diagnostics_array
from gt_interfaces.msg import Excitation, OuterLoopCommand, SimTruth, TurbineSignals
from gt_interfaces.srv import SetExcitation, SetFault, SetLoad, SetScenario

from . import parameters as pm
from . import scenario as sc
from .lockstep import missing_peers, readers_needed
from .messages import sample_messages
from .simulator import Sample, Simulator
from .stepping import Hooks, Stepper

__all__ = ["SimNode", "main"]


def _as_type(kind: Parameter.Type, v: Any) -> Any:
    """A value as the declared parameter type wants it (YAML gives 1 for 1.0)."""
    if kind == Parameter.Type.DOUBLE and not isinstance(v, bool):
        return float(v)
    if kind == Parameter.Type.DOUBLE_ARRAY:
        return [float(x) for x in v]
    return v


class SimNode(Node):
    """The simulator node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("sim", parameter_overrides=[Parameter("use_sim_time", value=False)])
        # The simulator is the clock source: it never runs on sim time itself (True is refused).
        self.set_parameters([Parameter("use_sim_time", value=False)])
        for spec in pm.SIM_PARAMETERS.values():
            self.declare_parameter(spec.name, spec.default, descriptor(spec))
        reason = pm.ramp_refusal(self._value("lost_partner_ramp"))
        if reason:
            raise ValueError(reason)
        self._syncing = False   # True while a service writes its parameters back (already applied)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._params = self._param_dict()
        scenario_file = str(self._value("scenario_file"))
        if scenario_file:
            with open(scenario_file) as fh:
                self._params.update(sc.parse_scenario(fh.read()))
        config = sc.config_from_parameters(self._params)
        self._sim = Simulator(config)
        self._dt = 1.0 / config.sample_rate_hz
        self._stepper = Stepper(Hooks(step=lambda cmd: self._sim.step(*cmd), publish=self._publish,
                                      param=self._value, log=self.get_logger(), peers_missing=self._peers_missing,
                                      context_ok=lambda: self.context.ok()), self._dt)
        if scenario_file:
            self._sync_parameters(self._params)
        self._wire()
        self.get_logger().info(
            f"gt_sim ready: {config.sample_rate_hz:g} Hz, load {config.load_fraction:.2f}, seed {config.seed}, "
            f"lockstep {self._value('lockstep')}, rtf {self._value('real_time_factor')}")

    def _wire(self) -> None:
        """Publishers, the command subscription, the services and the wall-clock timers."""
        self.pub_signals = self.create_publisher(TurbineSignals, "signals", SIGNAL_QOS)
        self.pub_exc = self.create_publisher(Excitation, "excitation", SIGNAL_QOS)
        self.pub_truth = self.create_publisher(SimTruth, "truth", SIGNAL_QOS)
        self.pub_clock = self.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_subscription(OuterLoopCommand, "outer_loop", self._on_command, SIGNAL_QOS)
        self.create_service(SetLoad, "~/set_load", self._srv_load)
        self.create_service(SetFault, "~/set_fault", self._srv_fault)
        self.create_service(SetExcitation, "~/set_excitation", self._srv_excitation)
        self.create_service(SetScenario, "~/set_scenario", self._srv_scenario)
        # Wall-clock timers: their rate must not follow the simulation speed.
        wall = RosClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(float(self._value("diagnostics_period_s")), self._publish_diagnostics, clock=wall)
        self.create_timer(0.02, self._stepper.watchdog, clock=wall)

    # -- parameters ---------------------------------------------------------------------------
    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _param_dict(self) -> dict:
        return {name: self._value(name) for name in sc.PARAMETER_DEFAULTS}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse what cannot be applied, with the reason (ranges and read-only are checked by rclpy)."""
        if self._syncing:
            return SetParametersResult(successful=True)
        reason = pm.refusal({p.name: p.value for p in params}, self._param_dict())
        return SetParametersResult(successful=reason is None, reason=reason or "")

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted changes to the running simulator."""
        if self._syncing:
            return
        names = {p.name for p in params}
        cur = self._param_dict()
        with self._stepper.lock:
            pm.apply_changes(self._sim, names, cur)
            self._params.update({k: cur[k] for k in names if k in cur})
        if "real_time_factor" in names:
            self._stepper.repace()
        if "duration_s" in names:
            self._stepper.duration = float(self._value("duration_s"))
        self.get_logger().info("parameters applied: " + ", ".join(sorted(names)))

    def _sync_parameters(self, values: dict[str, Any]) -> None:
        """Write state a service (or a scenario) changed back to the parameters, read-only ones included."""
        params = [Parameter(k, value=_as_type(self.get_parameter(k).type_, v))
                  for k, v in values.items() if k in pm.SIM_PARAMETERS]
        self._syncing = True
        try:
            # rclpy's internal setter with descriptors given skips the read-only check (as at declaration);
            # the new values were validated by the simulator already.
            res = self._set_parameters_atomically_common(
                params, {p.name: self.describe_parameter(p.name) for p in params})
        finally:
            self._syncing = False
        if not res.successful:
            self.get_logger().warn(f"parameters not kept in step with the simulator: {res.reason}")

    # -- topics -------------------------------------------------------------------------------
    def _on_command(self, msg: OuterLoopCommand) -> None:
        self._stepper.on_command(int(msg.sample_index), float(msg.fuel_pct), float(msg.vigv_deg))

    def _publish(self, s: Sample, k: int, t: float) -> None:
        msgs = sample_messages(s, k, t, self._value("unit_id"), self._dt, self._sim.excitation.active,
                               self._sim.deposit_scale)   # the scale this sample's valve map used
        self.pub_clock.publish(msgs.clock)
        self.pub_exc.publish(msgs.excitation)
        self.pub_truth.publish(msgs.truth)
        self.pub_signals.publish(msgs.signals)

    def _peers_missing(self) -> list[str]:
        """The peers the start still waits for, by the topic names this node resolves (its namespace)."""
        lockstep = bool(self._value("lockstep"))
        need = readers_needed(lockstep, *(int(self._value(n)) for n in (
            "min_subscribers", "min_excitation_subscribers", "min_truth_subscribers")))
        pubs = (self.pub_signals, self.pub_exc, self.pub_truth)
        outer = self.resolve_topic_name("outer_loop")
        return missing_peers([(p.topic_name, p.get_subscription_count(), n) for p, n in zip(pubs, need)], outer,
                             self.count_publishers(outer) if lockstep else None)

    def _publish_diagnostics(self) -> None:
        health, values = self._stepper.diagnostics(self._sim)
        self.pub_diag.publish(diagnostics_array(status_name(self.get_fully_qualified_name(), "simulator"),
                                                str(self._value("unit_id")), health.level, health.message, values,
                                                self.get_clock().now().to_msg()))

    # -- services -----------------------------------------------------------------------------
    def _apply(self, what: str, fn: Callable[[], str], response, mirror: Callable[[], dict[str, Any]]):
        """Run a service's change under the simulator's lock; reply with its message or the reason it was
        refused, and after a success write ``mirror()`` back to the parameters."""
        try:
            with self._stepper.lock:
                msg = fn()
            response.success, response.message = True, msg
            self.get_logger().info(f"{what}: {msg}")
        except (ValueError, TypeError) as exc:
            response.success, response.message = False, f"refused: {exc}"
            self.get_logger().warn(f"{what} refused: {exc}")
        if response.success:
            self._sync_parameters(mirror())
        return response

    def _srv_load(self, req, res):
        return self._apply("set_load", lambda: sc.apply_load(self._sim, req.load_fraction, req.ramp_per_s), res,
                           lambda: pm.load_values(self._sim))

    def _srv_fault(self, req, res):
        return self._apply("set_fault", lambda: sc.apply_fault(self._sim, req.enabled, req.scale, req.kappa,
                                                               req.c_pct, req.sigma),
                           res, lambda: pm.fault_values(self._sim))

    def _srv_excitation(self, req, res):
        return self._apply("set_excitation", lambda: sc.apply_excitation(
            self._sim, req.enabled, req.r_e_amp_pct, req.fuel_amp_fraction, req.vigv_amp_fraction,
            req.load_amp_fraction, req.seed), res, lambda: pm.excitation_values(self._sim))

    def _srv_scenario(self, req, res):
        def restart() -> str:
            params, config = pm.restart_parameters(self._params, req.scenario_yaml, self._dt)
            self._sim = Simulator(config)
            self._params = params
            self._stepper.timeline.restart(self._dt)
            return f"restarted at load {config.load_fraction:.2f}, seed {config.seed}"

        return self._apply("set_scenario", restart, res, lambda: self._params)

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> None:
        self._stepper.start()

    def finished(self) -> bool:
        return self._stepper.finished.is_set()

    def summary(self) -> dict:
        """Run figures: samples, sim and wall time, real-time factor, lockstep latency and timeouts."""
        return self._stepper.summary()

    def shutdown(self) -> None:
        self._stepper.shutdown()


def _finish(node: SimNode, executor, stop) -> None:  # noqa: ARG001 - gt_ros.run.run_node's after()
    if node.finished():
        node.get_logger().info("gt_sim finished: " + json.dumps(node.summary()))
        # let the last messages reach reliable readers before the participant goes away
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, "gt_sim", args, config_errors=(ValueError, TypeError, OSError),
                    finished=lambda n: n.finished(), after=_finish)


if __name__ == "__main__":
    sys.exit(main())
