"""gt_plant ROS 2 node ``opcua_bridge``: a real unit's control system over OPC UA, as gt's signals and commands.

A page around `gt_plant.session.PlantSession` (the asyncio OPC UA client, in a thread of its own) and the
message builders of `gt_plant.bridge_messages`. The read-only parameter ``unit_profile`` names a profile with
an ``opcua:`` section (without one, with a password, certificate or trust folder that cannot be read, the node
says why and exits 2);
the password comes from the file or environment variable the profile names and is never a parameter.

Publishes (in its namespace, /gt by default): ``signals`` (TurbineSignals) and ``excitation`` (Excitation,
when the profile reads excitation roles) per plant sample, stamped with the OPC UA source timestamp, NaN for
Bad values; ``plant/applied`` (OuterLoopCommand: the offsets the plant's echo tags say it applied, as the
command of the previous sample; the ident node is remapped to it) on a unit with a command path; ``/clock``
(the sample's source time) when the profile has a sample-time tag; ``/diagnostics`` at a wall-clock rate:
connection, reconnects, samples, Bad samples ("bad quality from the plant at ..."), gaps, clock skew,
clamps, heartbeat, permissive, active. Subscribes ``outer_loop`` (the controller's command, volatile: a
restarted bridge never acts on old commands), ``control/status`` (ACTIVE or not, and the mode export) and
``ident/valve_health`` (the verdict exports; a new FAULT window is counted as an alarm).

The node owns /clock, so it never runs on sim time itself. SIGINT/SIGTERM: the session writes zero offsets
and active false to the plant, closes, and the node exits 0.
"""
from __future__ import annotations

import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from gt_interfaces.msg import ControllerStatus, Excitation, OuterLoopCommand, TurbineSignals, ValveHealth
from gt_ros.diagnostics import status_name
from gt_ros.params import descriptor
from gt_ros.qos import CLOCK_QOS, COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, SIGNAL_QOS, STATUS_QOS
from gt_ros.run import run_node
from gt_ros.spec import ParamSpec
from gt_ros.status_msgs import diagnostics_array
from gt_unit.topics import resolve_profile

from .bridge_messages import (alarm_text, applied_msg, bridge_health, clock_msg, diagnostic_values,
                              excitation_msg, export_values, signals_msg, topic_fields, unread_roles)
from .bridge_params import BRIDGE_PARAMETERS, UNIT_PROFILE, settings
from .certs import load_trusted, read_certificate
from .security import password_of
from .session import Applied, PlantSession, SessionCallbacks, SessionStats, SessionThread
from .sampler import Row

__all__ = ["BridgeNode", "main"]

#: How long shutdown waits for the session to write zeros and close, beyond one request's timeout [s].
STOP_MARGIN_S = 2.0


class BridgeNode(Node):
    """The OPC UA bridge node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("opcua_bridge", parameter_overrides=[Parameter("use_sim_time", value=False)])
        self.set_parameters([Parameter("use_sim_time", value=False)])   # the node owns /clock
        self.profile = resolve_profile(str(self._declare(UNIT_PROFILE)))
        self._fields = topic_fields(self.profile)          # PlantError without an opcua: section
        sec = self.profile.opcua
        assert sec is not None
        values = {spec.name: self._declare(spec) for spec in BRIDGE_PARAMETERS}
        self._settings = settings(values, sec.heartbeat_timeout_s)
        self._unit = self.profile.unit
        read_certificate(sec.certificate)                   # CertificateError: gt's files cannot be used
        load_trusted(sec.trusted)
        callbacks = SessionCallbacks(self._on_row, self._on_applied, self._on_log)
        self._session = PlantSession(self.profile, password_of(sec), callbacks,
                                     connect_timeout_s=self._settings.connect_timeout_s,
                                     command_max_age_s=self._settings.command_max_age_s)
        self._thread = SessionThread(self._session)
        self._reported: SessionStats | None = None
        self._fault_windows: set[tuple[int, int]] = set()
        self._crash_said = False

        self.pub_signals = self.create_publisher(TurbineSignals, "signals", SIGNAL_QOS)
        self.pub_excitation = self.create_publisher(Excitation, "excitation", SIGNAL_QOS) \
            if self._fields.excitation else None
        self.pub_applied = self.create_publisher(OuterLoopCommand, "plant/applied", COMMAND_QOS) \
            if sec.writes else None
        self.pub_clock = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS) if sec.sim_time else None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        if sec.writes:
            # volatile: a command published before this node started is never acted on
            self.create_subscription(OuterLoopCommand, "outer_loop", self._on_command, SIGNAL_QOS)
        self.create_subscription(ControllerStatus, "control/status", self._on_status, STATUS_QOS)
        self.create_subscription(ValveHealth, "ident/valve_health", self._on_valve_health, LATCHED_QOS)
        self.create_timer(self._settings.diagnostics_period_s, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))   # wall rate, whatever the plant's time
        unread = unread_roles(self.profile)
        if unread:
            self.get_logger().warn(f"the profile logs {list(unread)} on a topic but opcua.read does not name "
                                   "them: their fields stay NaN")
        self.get_logger().info(
            f"opcua_bridge for unit {self._unit!r}: {sec.endpoint} ({sec.policy} SignAndEncrypt, user "
            f"{sec.user.name}), {len(sec.read)} tag(s) by {sec.sampling}"
            + (" on the sample-time tag" if sec.sim_time else "")
            + ("; command path to the plant" if sec.writes else "; monitoring only"))

    def _declare(self, spec: ParamSpec) -> Any:
        """Declare ``spec`` with its descriptor; its value (the default unless overridden at start)."""
        self.declare_parameter(spec.name, spec.default, descriptor(spec))
        return self.get_parameter(spec.name).value

    # -- from the plant (the session's thread) ----------------------------------------------------
    def _on_row(self, row: Row) -> None:
        msg = signals_msg(row, self._fields, self._unit, self.profile.sample_period_s)
        self.pub_signals.publish(msg)
        if self.pub_excitation is not None:
            self.pub_excitation.publish(excitation_msg(row, self._fields, msg.header))
        if self.pub_clock is not None:
            self.pub_clock.publish(clock_msg(row.stamp_s))

    def _on_applied(self, applied: Applied) -> None:
        if self.pub_applied is not None:
            self.pub_applied.publish(applied_msg(applied.index, applied.stamp_s, applied.fuel, applied.vigv,
                                                 applied.active, self._unit))

    def _on_log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy refuses a call site whose severity changes
        if level == "error":
            self.get_logger().error(text)
        elif level == "warn":
            self.get_logger().warn(text)
        else:
            self.get_logger().info(text)

    # -- from gt -----------------------------------------------------------------------------------
    def _on_command(self, msg: OuterLoopCommand) -> None:
        self._session.offer_command(int(msg.sample_index), msg.fuel_pct, msg.vigv_deg,
                                    msg.mode == OuterLoopCommand.MODE_ACTIVE)

    def _on_status(self, msg: ControllerStatus) -> None:
        self._session.offer_status(msg.mode == ControllerStatus.MODE_ACTIVE, int(msg.mode))

    def _on_valve_health(self, msg: ValveHealth) -> None:
        alarm = None
        window = (int(msg.window_start), int(msg.window_end))
        if msg.verdict == ValveHealth.VERDICT_FAULT and window not in self._fault_windows:
            self._fault_windows.add(window)          # a verdict replayed to a late reader is no new alarm
            alarm = alarm_text(msg, self._unit)
        self._session.offer_export(export_values(msg, self._unit), alarm)

    # -- diagnostics -------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now = self._session.stats()
        level, message = bridge_health(now, self._reported)
        if self._thread.error is not None:
            level, message = "ERROR", f"the OPC UA session ended: {type(self._thread.error).__name__}: " \
                                      f"{self._thread.error}"
            if not self._crash_said:
                self._crash_said = True
                self.get_logger().error(message)
        self._reported = now
        self.pub_diag.publish(diagnostics_array(status_name(self.get_fully_qualified_name(), "plant connection"),
                                                now.endpoint, level, message, diagnostic_values(now),
                                                self.get_clock().now().to_msg()))

    def start(self) -> None:
        self._thread.start()

    def shutdown(self) -> None:
        """Zero offsets and active false to the plant, then close (bounded by the request timeout)."""
        if not self._thread.stop(self._settings.connect_timeout_s + STOP_MARGIN_S):
            self.get_logger().error("the OPC UA session did not stop in time: the plant's watchdog drops gt's "
                                    "offsets when the heartbeat stops")


def main(args: list[str] | None = None) -> int:
    # incl. ProfileError / PlantError: no or a bad unit profile, no opcua: section, an unreadable password
    return run_node(BridgeNode, "gt_plant opcua_bridge", args, config_errors=(ValueError, TypeError))


if __name__ == "__main__":
    sys.exit(main())
