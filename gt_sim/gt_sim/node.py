"""gt_sim ROS 2 node: steps the turbine simulator and publishes its signals.

Thin shell around `gt_sim.simulator`: it owns the clock, the stepping thread, the lockstep
handshake with gt_control and the services; all physics is in the core.

Publishes (in its namespace, /gt by default): ``signals`` (TurbineSignals), ``excitation`` (Excitation), ``truth``
(SimTruth), ``/clock`` and ``/diagnostics``. Subscribes ``outer_loop`` (OuterLoopCommand, added to
the controller outputs). Services: ``~/set_load``, ``~/set_fault``, ``~/set_excitation``,
``~/set_scenario``.

Lockstep: after publishing sample k the node waits (at most ``lockstep_timeout_s`` wall seconds) for
the OuterLoopCommand answering sample k before stepping to k+1 (and, with ``real_time_factor`` > 0,
no faster than that); on timeout it goes on with the last command. After ``lockstep_max_timeouts`` timeouts in a row the partner counts as dead: the simulator
free-runs (at ``real_time_factor``, or at the pace lockstep had when that is 0), says so on /diagnostics
(WARN) and takes the partner back into lockstep with its first command.

Parameters are declared with descriptors (description, range, read-only where a change needs a
restart); a runtime change is applied at once or refused with the reason (``_on_set_parameters``). The
services keep their parameters in step (``set_load`` -> ``load_fraction`` ...). The node owns /clock, so
``use_sim_time`` True is refused. /diagnostics is published at a wall-clock rate
(``diagnostics_period_s``), whatever the simulation speed; with a growing deposit (3.38)
(``fault_growth_per_day`` > 0, compressed by ``fault_days_per_hour``) it gives the scale in force
(``fault_scale``) and the deposit's age (``deposit_day``). SIGINT and SIGTERM end it cleanly (exit 0).

Memory: the per-sample writers keep what a reader has not acknowledged (a slow one, or one killed -9
until its participant's lease expires, 20 s by Fast-DDS's default), at most their keep-last depth
(10000) each, and the middleware keeps that memory for later: it grows in steps at some kills, bounded
by that depth (README "Memory when a reader dies", tests/bench/bench_sim_memory.py).
"""
from __future__ import annotations

import collections
import json
import math
import sys
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from gt_ros.diagnostics import status_name
from gt_ros.params import RESTART, describe
from gt_ros.qos import DIAGNOSTICS_QOS
from gt_ros.run import run_node
from gt_interfaces.msg import Excitation, OuterLoopCommand, SimTruth, TurbineSignals
from gt_interfaces.srv import SetExcitation, SetFault, SetLoad, SetScenario

from . import scenario as sc
from .simulator import Sample, Simulator

SIGNAL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
# /clock, one per sample: volatile (a late reader must not get old times), deep enough that a reliable
# reader (the recorder) stalled for a moment loses nothing: 1000 = 2.5 wall seconds at 40x of 10 Hz
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

LATENCY_KEEP = 100_000   # lockstep latencies kept for the summary (the newest ones): bounded memory


# name -> (default, descriptor). Scenario keys take their defaults from scenario.PARAMETER_DEFAULTS.
SIM_PARAMETERS: dict[str, tuple[Any, ParameterDescriptor]] = {
    "rate_hz": (None, describe("output sampling rate [Hz]" + RESTART, 4.0, 10.0, read_only=True)),
    "substeps": (None, describe("integration steps per sample" + RESTART, 1, 100, True, integer=True)),
    "load_fraction": (None, describe("load set point Omega-bar (a change is a step, like set_load)", 0.4, 0.9)),
    "seed": (None, describe("seed of all randomness" + RESTART, 0, 2**32 - 1, True, integer=True)),
    "noise_scale": (None, describe("factor on every sensor noise level" + RESTART, 0.0, 100.0, True)),
    "unit": (None, describe("unit index (bearing / lube-oil parameters)" + RESTART, 0, 2, True, integer=True)),
    "excitation_r_e_amp_pct": (None, describe("excitation half-width on the speed reference [% rated]", 0.0, 20.0)),
    "excitation_fuel_amp": (None, describe("excitation on the fuel command, fraction of its steady value", 0.0, 1.0)),
    "excitation_vigv_amp": (None, describe("excitation on the VIGV command, fraction of its steady value", 0.0, 1.0)),
    "excitation_load_amp": (None, describe("excitation on the load, fraction of max power", 0.0, 1.0)),
    "fault_enabled": (None, describe("valve sulphur contamination (3.38) on/off, like set_fault")),
    "fault_scale": (None, describe("contamination scale factor on kappa (3.38); with growth the scale at deposit day 0 "
                                   "(a change restarts the deposit there, like set_fault)", 0.0, 100.0)),
    "fault_onset_s": (None, describe("simulated time the configured fault appears [s]" + RESTART, 0.0, 1e9, True)),
    "fault_kappa": (None, describe("contamination depths kappa_i (3.38), one per deposit")),
    "fault_c_pct": (None, describe("contamination centres c_i [% span] (3.38)")),
    "fault_sigma": (None, describe("contamination widths sigma_i [(% span)^2] (3.38)")),
    "fault_growth_per_day": (None, describe("growth of the contamination scale (3.38) per deposit day after the onset; "
                                            "0 = a constant deposit, > 0 needs fault_enabled; a change keeps the "
                                            "deposit's scale and changes its slope from now", 0.0, 100.0)),
    "fault_days_per_hour": (None, describe("deposit days per simulated hour, the time compression of the growth "
                                           "(1/24 = real time, 240 = 40 deposit days in 10 minutes)", 0.0,
                                           sc.DAYS_PER_HOUR_MAX)),
    "real_time_factor": (1.0, describe("simulated / wall seconds, at most (also in lockstep); 0 = as fast as "
                                       "possible", 0.0, 10000.0)),
    "lockstep": (False, describe("wait for the outer-loop command of each sample" + RESTART, read_only=True)),
    "lockstep_timeout_s": (1.0, describe("wall seconds to wait for a command before going on", 0.05, 60.0)),
    "lockstep_max_timeouts": (5, describe("timeouts in a row after which the partner counts as dead and the "
                                          "simulator free-runs until it answers again", 1, 10000, integer=True)),
    "lost_partner_ramp": ([5.0, 4.0], describe("while the lockstep partner is lost, its last command ramps to zero "
                                               "at [fuel %/s, VIGV deg/s] (bumpless, like the supervisor's "
                                               "fallback); each > 0")),
    "lockstep_start_timeout_s": (30.0, describe("wall seconds to wait for the peers at start" + RESTART,
                                                0.0, 3600.0, True)),
    "min_subscribers": (0, describe("wait for this many <ns>/signals readers at start" + RESTART, 0, 100, True,
                                    integer=True)),
    "min_excitation_subscribers": (0, describe("... and <ns>/excitation readers" + RESTART, 0, 100, True,
                                               integer=True)),
    "min_truth_subscribers": (0, describe("... and <ns>/truth readers (a recorder)" + RESTART, 0, 100, True,
                                          integer=True)),
    "duration_s": (0.0, describe("simulated seconds, then exit; 0 = forever", 0.0, 1e9)),
    "unit_id": ("unit1", describe("unit name written to header.frame_id")),
    "scenario_file": ("", describe("scenario YAML applied at start" + RESTART, read_only=True)),
    "diagnostics_period_s": (1.0, describe("wall seconds between /diagnostics messages" + RESTART, 0.1, 60.0,
                                           True)),
}
EXCITATION_KEYS = ("excitation_r_e_amp_pct", "excitation_fuel_amp", "excitation_vigv_amp", "excitation_load_amp")
FAULT_KEYS = ("fault_enabled", "fault_scale", "fault_kappa", "fault_c_pct", "fault_sigma")


def _ramp_ok(v: Any) -> bool:
    return len(v) == 2 and all(math.isfinite(r) and r > 0 for r in v)


def _as_type(kind: Parameter.Type, v: Any) -> Any:
    """A value as the declared parameter type wants it (YAML gives 1 for 1.0)."""
    if kind == Parameter.Type.DOUBLE and not isinstance(v, bool):
        return float(v)
    if kind == Parameter.Type.DOUBLE_ARRAY:
        return [float(x) for x in v]
    return v


def _stamp(msg, t: float) -> None:
    sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nsec


class SimNode(Node):
    """The simulator node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("sim", parameter_overrides=[Parameter("use_sim_time", value=False)])
        # The simulator is the clock source: it never runs on sim time itself (True is refused below).
        self.set_parameters([Parameter("use_sim_time", value=False)])
        for name, (default, desc) in SIM_PARAMETERS.items():
            self.declare_parameter(name, sc.PARAMETER_DEFAULTS[name] if default is None else default, desc)
        if not _ramp_ok(self.get_parameter("lost_partner_ramp").value):
            raise ValueError(f"lost_partner_ramp must be 2 values > 0, got {self.get_parameter('lost_partner_ramp').value}")
        self._syncing = False   # True while a service writes its parameters back (already applied)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._lock = threading.Lock()
        self._mode_lock = threading.Lock()   # lockstep <-> free-run hand-over
        self._cmd = (0.0, 0.0)
        self._cmd_seen = False
        self._lockstep_live = False
        self._free_run = threading.Event()   # lockstep partner dead: the stepping thread drives
        self._partner_lost = 0               # how often the partner was declared dead
        self._partner_back = 0               # ... and came back
        self._in_a_row = 0                   # consecutive step timeouts
        self._released = False               # lockstep: command in, step waits for real_time_factor
        self._published_wall = time.monotonic()
        self._command_wall = 0.0   # last command of any sample (monotonic s)
        self._step_wall = collections.deque(maxlen=200)   # wall seconds per lockstep step (free-run pace)
        self._latencies: collections.deque[float] = collections.deque(maxlen=LATENCY_KEEP)
        self._duration = float(self.get_parameter("duration_s").value)
        self._timeouts = 0
        self._timeouts_reported = 0
        self._last_reason = ""
        self._gap = 0
        self._k = 0
        self._stop = threading.Event()
        self._finished = threading.Event()
        self._wall0 = time.monotonic()
        self._pace = (time.monotonic(), 0.0)   # (wall, sim time) the real-time pacing counts from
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
        if scenario_file:
            self._sync_parameters(self._params)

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
        self.create_timer(float(self.get_parameter("diagnostics_period_s").value), self._publish_diagnostics,
                          clock=wall)
        self.create_timer(0.02, self._lockstep_watchdog, clock=wall)
        self._thread = threading.Thread(target=self._run, name="gt_sim_step", daemon=True)
        self.get_logger().info(
            f"gt_sim ready: {config.sample_rate_hz:g} Hz, load {config.load_fraction:.2f}, seed {config.seed}, "
            f"lockstep {self.get_parameter('lockstep').value}, rtf {self.get_parameter('real_time_factor').value}"
        )

    # -- parameters ---------------------------------------------------------------------------
    def _param_dict(self) -> dict:
        return {name: self.get_parameter(name).value for name in sc.PARAMETER_DEFAULTS}

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse what cannot be applied, with the reason (ranges and read-only are checked by rclpy)."""
        if self._syncing:
            return SetParametersResult(successful=True)
        new = {p.name: p.value for p in params}
        for p in params:
            if p.name == "use_sim_time" and p.value:
                return SetParametersResult(successful=False,
                                           reason="use_sim_time: the simulator publishes /clock; it runs on wall time")
        cur = {**self._param_dict(), **new}
        try:
            if any(k in new for k in FAULT_KEYS):
                # the shape must be valid whether the fault is on now or later
                sc.contamination(True, float(cur["fault_scale"]), cur["fault_kappa"], cur["fault_c_pct"],
                                 cur["fault_sigma"])
            if any(k in new for k in (*sc.GROWTH_KEYS, "fault_enabled")):
                sc.growth(cur)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=f"fault parameters refused: {exc}")
        if "lost_partner_ramp" in new and not _ramp_ok(new["lost_partner_ramp"]):
            return SetParametersResult(successful=False,
                                       reason=f"lost_partner_ramp must be 2 values > 0, got {list(new['lost_partner_ramp'])}")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted changes to the running simulator."""
        if self._syncing:
            return
        names = {p.name for p in params}
        cur = self._param_dict()
        with self._lock:
            if "load_fraction" in names:
                sc.apply_load(self._sim, float(cur["load_fraction"]), 0.0)
            if names & set(EXCITATION_KEYS):
                amps = [float(cur[k]) for k in EXCITATION_KEYS]
                sc.apply_excitation(self._sim, any(a > 0 for a in amps), *amps, 0)
            if names & set(FAULT_KEYS):
                sc.apply_fault(self._sim, bool(cur["fault_enabled"]), float(cur["fault_scale"]),
                               cur["fault_kappa"], cur["fault_c_pct"], cur["fault_sigma"])
            if names & set(sc.GROWTH_KEYS):
                sc.apply_growth(self._sim, float(cur["fault_growth_per_day"]), float(cur["fault_days_per_hour"]))
            self._params.update({k: cur[k] for k in names if k in cur})
        if "real_time_factor" in names:
            self._pace = (time.monotonic(), self._t_last)
        if "duration_s" in names:
            self._duration = float(self.get_parameter("duration_s").value)
        self.get_logger().info("parameters applied: " + ", ".join(sorted(names)))

    def _sync_parameters(self, values: dict[str, Any]) -> None:
        """Write state a service (or a scenario) changed back to the parameters, read-only ones included."""
        params = [Parameter(k, value=_as_type(self.get_parameter(k).type_, v))
                  for k, v in values.items() if k in SIM_PARAMETERS]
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

    # -- outer loop ---------------------------------------------------------------------------
    def _on_command(self, msg: OuterLoopCommand) -> None:
        fuel, vigv = float(msg.fuel_pct), float(msg.vigv_deg)
        if not (math.isfinite(fuel) and math.isfinite(vigv)):
            self._last_reason = f"non-finite outer-loop command for sample {msg.sample_index} ignored"
            self.get_logger().warn(self._last_reason, throttle_duration_sec=5.0)
            fuel, vigv = self._cmd
        self._cmd = (fuel, vigv)
        self._cmd_seen = True
        if self._free_run.is_set():
            self._rejoin()
        # Lockstep: the command answering the newest sample releases the next step, right here in the
        # executor thread (no thread hand-off on the hot path).
        self._command_wall = time.monotonic()   # a partner catching up on older samples is alive
        if self._lockstep_live and int(msg.sample_index) == self._k - 1:
            now = time.monotonic()
            self._latencies.append(now - self._published_wall)
            self._in_a_row = 0
            if self._not_before(now) > 0.0:
                self._released = True    # real_time_factor > 0: the watchdog steps when it is time
                return
            self._advance()
            self._step_wall.append(time.monotonic() - now + self._latencies[-1])

    def _not_before(self, now: float) -> float:
        """Wall seconds until the next step is due at real_time_factor (0 when it is 0 or already due).
        Waits of a few ms are slept here (the executor is idle meanwhile in lockstep anyway)."""
        rtf = float(self.get_parameter("real_time_factor").value)
        if rtf <= 0.0:
            return 0.0
        wall0, t0 = self._pace
        delay = wall0 + (self._t_last + self._dt - t0) / rtf - now
        if 0.0 < delay <= 0.005:
            time.sleep(delay)
            return 0.0
        return max(delay, 0.0)

    def _rejoin(self) -> None:
        """A command while free-running: the partner is back; wait for its answer to the newest sample."""
        with self._mode_lock:
            if not self._free_run.is_set():
                return
            self._free_run.clear()
            self._in_a_row = 0
            self._partner_back += 1
            self._published_wall = time.monotonic()
        self._last_reason = f"lockstep partner back at sample {self._k - 1}"
        self.get_logger().info(f"lockstep: partner back, lockstep again from sample {self._k - 1}")

    def _lockstep_watchdog(self) -> None:
        """Wall timer: a command that does not come within lockstep_timeout_s -> step with the last one;
        lockstep_max_timeouts of them in a row -> the partner is dead: free-run without it."""
        if not self._lockstep_live or self._free_run.is_set() or self._finished.is_set():
            return
        if self._released:
            if self._not_before(time.monotonic()) == 0.0:
                self._released = False
                self._advance()
            return
        waited = time.monotonic() - max(self._published_wall, self._command_wall)
        if waited < float(self.get_parameter("lockstep_timeout_s").value):
            return
        self._timeouts += 1
        self._in_a_row += 1
        if self._in_a_row >= int(self.get_parameter("lockstep_max_timeouts").value):
            self._partner_lost += 1
            self._last_reason = (f"lockstep partner lost after {self._in_a_row} step timeouts at sample "
                                 f"{self._k - 1}: free-running until it answers")
            self.get_logger().warn(self._last_reason)
            self._pace = (time.monotonic(), self._t_last)
            self._free_run.set()
            return
        self.get_logger().warn(
            f"lockstep: no outer-loop command for sample {self._k - 1}; going on with the last command",
            throttle_duration_sec=5.0)
        self._advance()

    def _ramp_held_command(self) -> None:
        """A dead partner's last command goes to zero at the lost_partner_ramp rates (no step)."""
        rates = [float(r) * self._dt for r in self.get_parameter("lost_partner_ramp").value]
        self._cmd = tuple(math.copysign(max(abs(u) - r, 0.0), u) for u, r in zip(self._cmd, rates))

    def _free_rtf(self) -> float:
        """Pace while free-running: real_time_factor, or the pace lockstep had (its median step) when 0."""
        rtf = float(self.get_parameter("real_time_factor").value)
        if rtf > 0.0 or not self._step_wall:
            return rtf
        step = sorted(self._step_wall)[len(self._step_wall) // 2]
        return self._dt / max(step, 1e-6)

    def _peers_missing(self) -> list[str]:
        """The peers the start still waits for, by the topic names this node resolves (its namespace)."""
        lockstep = bool(self.get_parameter("lockstep").value)
        need = ((self.pub_signals, max(int(self.get_parameter("min_subscribers").value), 1 if lockstep else 0)),
                (self.pub_exc, int(self.get_parameter("min_excitation_subscribers").value)),
                (self.pub_truth, int(self.get_parameter("min_truth_subscribers").value)))
        missing = [f"{pub.topic_name}: {pub.get_subscription_count()} of {n} readers"
                   for pub, n in need if pub.get_subscription_count() < n]
        outer = self.resolve_topic_name("outer_loop")
        if lockstep and self.count_publishers(outer) < 1:
            missing.append(f"{outer}: no controller (lockstep)")
        return missing

    def _wait_peers(self) -> None:
        """Before the first step: wait for the readers (and in lockstep the controller) to be matched."""
        deadline = time.monotonic() + float(self.get_parameter("lockstep_start_timeout_s").value)
        while not self._stop.is_set() and time.monotonic() < deadline:
            if not self._peers_missing():
                return
            time.sleep(0.02)
        if not self._stop.is_set():
            self.get_logger().warn("peers not matched in time (" + "; ".join(self._peers_missing())
                                   + "); starting anyway")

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
            self._pace = (self._wall0, 0.0)
            if bool(self.get_parameter("lockstep").value):
                self._run_lockstep()
            else:
                self._run_free(lambda: float(self.get_parameter("real_time_factor").value))
        except Exception as exc:  # a crash of the stepping thread must end the node visibly
            if self._stop.is_set() or not self.context.ok():
                return   # shutting down: publishers may already be gone
            self.get_logger().error(f"simulation stopped: {exc!r}")
            self._last_reason = f"simulation error: {exc}"
            self._finished.set()

    def _run_lockstep(self) -> None:
        """The command callback and the watchdog drive the steps; this thread steps while the partner is dead."""
        self._lockstep_live = True
        self._advance()
        while not self._stop.is_set() and not self._finished.is_set():
            if self._free_run.wait(0.1):
                self._run_free(self._free_rtf, while_free=True)

    def _run_free(self, rtf_now, while_free: bool = False) -> None:
        """Step at real_time_factor (0: as fast as possible); while_free: only while the partner is dead."""
        while not self._stop.is_set() and not self._finished.is_set():
            with self._mode_lock:
                if while_free and not self._free_run.is_set():
                    return
                if while_free:
                    self._ramp_held_command()
                t = self._advance()
            rtf = rtf_now()
            if rtf > 0.0:
                wall0, t0 = self._pace
                delay = wall0 + (t - t0) / rtf - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)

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
        scale = self._sim.deposit_scale   # the scale this sample's valve map used (grows with the deposit)
        tr.fault_active = scale is not None
        tr.fault_scale = float(scale) if scale is not None else 0.0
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
        res = self._apply("set_load", lambda: sc.apply_load(self._sim, req.load_fraction, req.ramp_per_s), res)
        if res.success:
            self._sync_parameters({"load_fraction": float(self._sim.load_setpoint)})
        return res

    def _srv_fault(self, req, res):
        res = self._apply(
            "set_fault",
            lambda: sc.apply_fault(self._sim, req.enabled, req.scale, req.kappa, req.c_pct, req.sigma),
            res,
        )
        if res.success:
            cont = self._sim.contamination
            values: dict[str, Any] = {"fault_enabled": cont is not None,
                                      "fault_growth_per_day": self._sim.contamination_growth_per_day}
            if cont is not None:
                values.update(fault_scale=float(cont.scale), fault_kappa=list(cont.kappa), fault_c_pct=list(cont.c),
                              fault_sigma=list(cont.sigma))
            self._sync_parameters(values)
        return res

    def _srv_excitation(self, req, res):
        res = self._apply(
            "set_excitation",
            lambda: sc.apply_excitation(
                self._sim, req.enabled, req.r_e_amp_pct, req.fuel_amp_fraction, req.vigv_amp_fraction,
                req.load_amp_fraction, req.seed,
            ),
            res,
        )
        if res.success:
            exc = self._sim.excitation
            self._sync_parameters(dict(zip(EXCITATION_KEYS, (exc.speed_ref, exc.fuel, exc.vigv, exc.load))))
        return res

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

        res = self._apply("set_scenario", restart, res)
        if res.success:
            self._sync_parameters(self._params)
        return res

    # -- diagnostics --------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = status_name(self.get_fully_qualified_name(), "simulator")
        st.hardware_id = str(self.get_parameter("unit_id").value)
        new_timeouts = self._timeouts - self._timeouts_reported
        self._timeouts_reported = self._timeouts
        wall = max(time.monotonic() - self._wall0, 1e-9)
        t = self._t_last
        if self._finished.is_set() and "error" in self._last_reason:
            st.level, st.message = DiagnosticStatus.ERROR, self._last_reason
        elif self._free_run.is_set():
            st.level, st.message = DiagnosticStatus.WARN, self._last_reason
        elif new_timeouts:
            st.level = DiagnosticStatus.WARN
            st.message = f"lockstep: {new_timeouts} outer-loop command(s) late, went on with the last command"
        else:
            st.level, st.message = DiagnosticStatus.OK, "running"
        scale = self._sim.deposit_scale
        values = {
            "sample_index": self._k,
            "sim_time_s": f"{t:.2f}",
            "real_time_factor": f"{t / wall:.1f}",
            "load_fraction": f"{self._sim.load_setpoint:.3f}",
            "fault_scale": f"{scale:.3f}" if scale is not None else "off",
            **self._growth_diagnostics(),
            "excitation": "on" if self._sim.excitation.active else "off",
            "lockstep_timeouts_total": self._timeouts,
            "lockstep_partner": ("n/a" if not self._lockstep_live else "lost" if self._free_run.is_set() else "ok"),
            "partner_lost_total": self._partner_lost,
            "partner_back_total": self._partner_back,
        }
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    def _growth_diagnostics(self) -> dict[str, str]:
        """While the deposit grows: its age in deposit days and its growth (the scale is fault_scale)."""
        growth, day = self._sim.contamination_growth_per_day, self._sim.deposit_day
        if growth <= 0.0 or day is None:
            return {}
        return {"deposit_day": f"{day:.2f}", "deposit_growth_per_day": f"{growth:g}",
                "deposit_days_per_hour": f"{self._sim.deposit_days_per_hour:g}"}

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
                "lockstep_timeouts": self._timeouts, "partner_lost": self._partner_lost,
                "partner_back": self._partner_back}

    def shutdown(self) -> None:
        self._stop.set()
        self._lockstep_live = False
        self._thread.join(timeout=5.0)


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
