"""gt dashboard node: the live unit in the browser (``ros2 run gt_ident dashboard``).

Subscribes (relative to its namespace, /gt in the graph) to ``signals``, ``excitation``, ``outer_loop``,
``control/status``, ``ident/valve_health``, ``ident/plant`` and to ``/diagnostics`` (of which it shows the
statuses of its own namespace's nodes); each callback only
translates the message into a row of the bounded `DashboardState` (O(1), short lock). The Bokeh server runs
in its own thread (`gt_ident.dashboard.server`), so the ROS side never waits for a page and a slow or
disconnected browser costs the graph nothing. The per-sample streams are *polled*, not called back: their
readers (BEST_EFFORT, keep-last 1, raw) belong to a helper node (``<name>_taps``, named after the dashboard
node whatever the launch remaps) that no executor spins,
and a wall-clock timer takes the newest sample of each at most ``max_rate_hz`` times per second. The
dashboard can never hold back a reliable publisher, and a graph running 100x faster than real time costs
it ``max_rate_hz`` Python calls per stream and second, not one per sample (at the unit's real rate, below
``max_rate_hz``, it still gets every sample). Samples it did not take (sample-index gaps) are counted on
/diagnostics (``thinned``), malformed ones too (``dropped_malformed``).

Parameters (all read-only: the page is served with them): ``port`` (5006), ``address`` (127.0.0.1),
``window_s`` (strip-chart width in seconds of unit time), ``update_ms`` (page refresh period), ``max_samples``
(rows kept per stream), ``max_rate_hz`` (samples decoded per second and stream), ``unit`` (shown in the title;
empty: the signals' header.frame_id). Off loopback the page needs TLS and a login
(`gt_ident.dashboard.access`): ``certfile`` / ``keyfile`` (PEM), ``users_file`` (owner-only, made with
``gt-dashboard passwd``), ``cookie_secret_file`` (optional) and ``require_login`` (the same on loopback); without
them an off-loopback ``address`` is refused (exit 2, the reason on one line). Login events go to the node's log.
"""
from __future__ import annotations

import logging
import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from gt_ros.diagnostics import in_namespace, status_name
from gt_ros.run import run_node
from gt_ros.status_msgs import stamped_array
from gt_interfaces.msg import (ControllerStatus, Excitation, GeneralizedPlant, OuterLoopCommand, TurbineSignals,
                               ValveHealth)
from gt_ident.dashboard.access import NODE, Access
from gt_ident.dashboard.errors import DashboardAccessError
from gt_ident.dashboard.server import DashboardServerError, serve
from gt_ident.dashboard.priority import lower_priority
from gt_ros.qos import DIAGNOSTICS_QOS, EVENT_QOS, LATCHED_QOS, TAP_QOS
from gt_ident.dashboard.state import Curve, DashboardState, Plant, as_tuple, band_at, trend_of



def take_raw(sub) -> bytes | None:
    """The serialized message a subscription holds (None if none): what an executor does before calling the
    callback (rclpy's own ``take_message``), done here on demand for a subscription no executor spins."""
    with sub.handle:
        got = sub.handle.take_message(sub.msg_type, True)
    return None if got is None else got[0]


def stamp(msg) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def level_of(status: DiagnosticStatus) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def curve_of(m: ValveHealth) -> Curve:
    """A ValveHealth message as the page's curve (band / location fields are optional in older messages)."""
    band = as_tuple(getattr(m, "band", None))
    return Curve(t=stamp(m), window=(int(m.window_start), int(m.window_end)), v=as_tuple(m.v),
                 delta_psi=as_tuple(m.delta_psi), band=band, verdict=int(m.verdict), reason=m.reason,
                 max_abs=float(m.max_abs_delta_psi), tau=float(m.tau),
                 argmax_v=float(getattr(m, "argmax_v", math.nan)), argmax_u=float(getattr(m, "argmax_u", math.nan)))


class DashboardNode(Node):
    def __init__(self) -> None:
        super().__init__("dashboard")
        ro = dict(read_only=True)
        self.declare_parameter("port", 5006, ParameterDescriptor(
            description="TCP port of the page (0: any free port)", integer_range=[IntegerRange(
                from_value=0, to_value=65535, step=1)], **ro))
        self.declare_parameter("address", "127.0.0.1", ParameterDescriptor(
            description="address the page is served on (loopback by default)", **ro))
        self.declare_parameter("window_s", 300.0, ParameterDescriptor(
            description="strip-chart width [s of unit time]", floating_point_range=[FloatingPointRange(
                from_value=5.0, to_value=86400.0)], **ro))
        self.declare_parameter("update_ms", 1000, ParameterDescriptor(
            description="page refresh period [ms]", integer_range=[IntegerRange(from_value=100, to_value=5000,
                                                                                step=1)], **ro))
        self.declare_parameter("max_samples", 6000, ParameterDescriptor(
            description="rows kept per stream, in the node and in each page", integer_range=[IntegerRange(
                from_value=100, to_value=200000, step=1)], **ro))
        self.declare_parameter("max_rate_hz", 50.0, ParameterDescriptor(
            description="samples decoded per wall-clock second and stream (display thinning)",
            floating_point_range=[FloatingPointRange(from_value=1.0, to_value=10000.0)], **ro))
        self.declare_parameter("unit", "", ParameterDescriptor(
            description="unit id shown in the title (empty: the signals' header.frame_id)", **ro))
        self.declare_parameter("cpu_priority", "low", ParameterDescriptor(
            description="CPU priority of the dashboard process: normal (as the graph), low (nice 10) or idle "
                        "(SCHED_IDLE: only CPU time nobody else wants), so that serving pages never competes "
                        "with sim, ident and control for a core", additional_constraints="normal | low | idle",
            **ro))
        self.declare_parameter("certfile", "", ParameterDescriptor(
            description="TLS certificate (PEM): the page is https (required off loopback)", **ro))
        self.declare_parameter("keyfile", "", ParameterDescriptor(
            description="private key of certfile (PEM, no passphrase), unless in certfile", **ro))
        self.declare_parameter("users_file", "", ParameterDescriptor(
            description="users file of PBKDF2 hashes (owner-only; `gt-dashboard passwd FILE USER`): log in to see "
                        "the page (required off loopback)", **ro))
        self.declare_parameter("cookie_secret_file", "", ParameterDescriptor(
            description="key signing login cookies (owner-only, >= 32 bytes); empty: a new one at each start", **ro))
        self.declare_parameter("require_login", False, ParameterDescriptor(
            description="TLS and login on loopback too", **ro))
        self.add_on_set_parameters_callback(self._on_set)
        p = {n: self.get_parameter(n).value for n in ("port", "address", "window_s", "update_ms", "max_samples",
                                                       "unit")}
        self.state = DashboardState(max_samples=int(p["max_samples"]), unit=str(p["unit"]))
        access = Access(**{n: self.get_parameter(n).value for n in ("certfile", "keyfile", "users_file",
                                                                     "cookie_secret_file", "require_login")})
        self._login_log = RosLog(self.get_logger())
        if access.login:
            login_logger = logging.getLogger("gt_ident.dashboard.auth")
            login_logger.setLevel(logging.INFO)
            login_logger.addHandler(self._login_log)
        self.server = serve(self.state, port=int(p["port"]), address=str(p["address"]),
                            source=f"live {self.get_namespace()}", window_s=float(p["window_s"]),
                            update_ms=int(p["update_ms"]), max_rows=int(p["max_samples"]),
                            keep_s=float(p["window_s"]), access=access, names=NODE)
        self.dropped = 0
        self.thinned = 0
        # The helper node takes no command-line arguments: a launch's `__node:=` remap would rename it too (two
        # nodes of one name); it reads the topics under the names the dashboard node itself resolves them to.
        self._taps_node = Node(f"{self.get_name()}_taps", namespace=self.get_namespace(), context=self.context,
                               start_parameter_services=False, use_global_arguments=False)
        self._taps = [(self._taps_node.create_subscription(typ, self.resolve_topic_name(topic), lambda _m: None,
                                                           TAP_QOS, raw=True), typ, cb)
                      for typ, topic, cb in ((TurbineSignals, "signals", self._on_signals),
                                             (Excitation, "excitation", self._on_excitation),
                                             (OuterLoopCommand, "outer_loop", self._on_outer))]
        self._last_index: dict[int, int] = {}
        self.create_timer(1.0 / float(self.get_parameter("max_rate_hz").value), self._poll,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_subscription(ControllerStatus, "control/status", self._on_status, EVENT_QOS)
        self.create_subscription(ValveHealth, "ident/valve_health", self._on_health, LATCHED_QOS)
        self.create_subscription(GeneralizedPlant, "ident/plant", self._on_plant, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, EVENT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))  # wall, 1 Hz
        try:
            lower_priority(str(self.get_parameter("cpu_priority").value))   # every thread so far: DDS, Bokeh
        except ValueError as exc:
            self.server.stop()
            raise DashboardServerError(str(exc)) from exc
        self.get_logger().info(f"dashboard at {self.server.url}")

    def _on_set(self, params) -> SetParametersResult:
        names = ", ".join(p.name for p in params if p.name != "use_sim_time")
        if names:
            return SetParametersResult(successful=False, reason=f"{names}: read-only (restart the dashboard)")
        return SetParametersResult(successful=True)

    # -- callbacks: translate, append, return ------------------------------------------------------
    def _poll(self) -> None:
        """Take the newest sample of each polled stream (if a new one came), decode it, append it."""
        for i, (sub, typ, cb) in enumerate(self._taps):
            data = take_raw(sub)
            if data is None:
                continue
            try:
                msg = deserialize_message(data, typ)
                k = int(msg.sample_index)
            except Exception:          # noqa: BLE001 - a malformed message is dropped and counted
                self.dropped += 1
                continue
            last = self._last_index.get(i)
            if last is not None and k > last + 1:
                self.thinned += k - last - 1
            self._last_index[i] = k
            cb(msg)

    def _on_signals(self, m: TurbineSignals) -> None:
        self.state.name_unit(m.header.frame_id)
        self.state.append("signals", stamp(m), n_gp=m.n_gp_pct, speed_ref=m.speed_ref_pct, t5=m.t5_k,
                          t5_ref=m.t5_ref_k, fuel=m.fuel_demand_pct, vigv=m.vigv_cmd_deg,
                          load_fraction=m.load_fraction, load_mw=m.load_power_mw)

    def _on_excitation(self, m: Excitation) -> None:
        self.state.append("excitation", stamp(m), r_e=m.r_e_pct, u_e1=m.u_e1_pct, u_e2=m.u_e2_deg,
                          omega_d=m.omega_d_mw)

    def _on_outer(self, m: OuterLoopCommand) -> None:
        self.state.append("outer", stamp(m), fuel=m.fuel_pct, vigv=m.vigv_deg)

    def _on_status(self, m: ControllerStatus) -> None:
        t = stamp(m)
        self.state.append("mode", t, mode=m.mode, load_fraction=m.load_fraction,
                          design_load_fraction=m.design_load_fraction)
        self.state.set_control(mode=int(m.mode), reason=m.reason, enabled=bool(m.enabled), sigma=as_tuple(m.sigma),
                               design_load_fraction=m.design_load_fraction, load_fraction=m.load_fraction)

    def _on_health(self, m: ValveHealth) -> None:
        c = curve_of(m)
        self.state.append("health", c.t, max_abs=c.max_abs, tau=c.tau, band=band_at(c),
                          detectable=float(getattr(m, "min_detectable", math.nan)), verdict=c.verdict,
                          argmax_v=c.argmax_v, argmax_u=c.argmax_u)
        self.state.set_curve(c)
        self.state.set_trend(trend_of(m))

    def _on_plant(self, m: GeneralizedPlant) -> None:
        self.state.set_plant(Plant(float(m.load_fraction), int(m.n_x), bool(m.stable), float(m.max_abs_eig),
                                   as_tuple(m.fit_pct)))

    def _on_diagnostics(self, m: DiagnosticArray) -> None:
        for st in m.status:       # the unit's own nodes only: /diagnostics is shared by every unit on the domain
            if in_namespace(st.name, self.get_namespace()):
                self.state.set_diagnostic(st.hardware_id, st.name, level_of(st), st.message)

    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus(name=status_name(self.get_fully_qualified_name(), "page"), hardware_id=self.get_name(),
                              level=DiagnosticStatus.OK, message=f"serving {self.server.url}")
        sizes = self.state.sizes()
        st.values = [KeyValue(key="url", value=self.server.url), KeyValue(key="pages", value=str(self.server.sessions)),
                     KeyValue(key="thinned", value=str(self.thinned)),
                     KeyValue(key="dropped_malformed", value=str(self.dropped))] + [
            KeyValue(key=f"rows_{k}", value=str(v)) for k, v in sizes.items()]
        self._diag_pub.publish(stamped_array([st], self.get_clock().now().to_msg()))

    def shutdown(self) -> None:
        self.server.stop()
        logging.getLogger("gt_ident.dashboard.auth").removeHandler(self._login_log)
        self._taps_node.destroy_node()


class RosLog(logging.Handler):
    """Python log records (the login log) into the node's ROS log."""

    def __init__(self, logger) -> None:
        super().__init__(logging.INFO)
        self.ros = logger

    def emit(self, record: logging.LogRecord) -> None:
        write = (self.ros.error if record.levelno >= logging.ERROR else
                 self.ros.warning if record.levelno >= logging.WARNING else self.ros.info)
        write(record.getMessage())


def main(args: list[str] | None = None) -> int:
    # wait-set executor: each spin takes at most what every subscription holds (bounded by its depth), so a
    # dashboard starved of CPU drops stream samples instead of queueing events, and a verdict waits one pass
    return run_node(DashboardNode, "gt_ident dashboard", args, config_errors=(DashboardServerError, DashboardAccessError),
                    events=False)


if __name__ == "__main__":
    sys.exit(main())
