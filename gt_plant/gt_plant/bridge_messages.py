"""The bridge's ROS messages, built from the plant's rows and the session's counters (message types only,
no rclpy): pure functions the node calls and the tests check without a graph.

A row read from the plant becomes a TurbineSignals on ``signals`` and, when the profile reads excitation
roles, an Excitation on ``excitation``: each role in the field its profile entry names
(``signals.<role>.field``), the value as the plant gave it (the profile's unit: readers convert), NaN for a
Bad or missing sample and for every float field the plant does not serve, ``header.stamp`` the row's OPC UA
source timestamp, ``frame_id`` the unit. What the plant applied (its echo tags) goes out as an
OuterLoopCommand on ``plant/applied``. ``bridge_health`` and ``diagnostic_values`` say what the session did on
/diagnostics (one status, `gt_ros.status_msgs.diagnostics_array`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Mapping

from gt_interfaces.msg import Excitation, OuterLoopCommand, TurbineSignals, ValveHealth
from rosgraph_msgs.msg import Clock

from gt_unit.profile import UnitProfile

from .errors import PlantError

if TYPE_CHECKING:
    from .sampler import Row
    from .session import SessionStats

__all__ = ["TopicFields", "applied_msg", "alarm_text", "bridge_health", "clock_msg", "diagnostic_values",
           "excitation_msg", "export_values", "set_stamp", "signals_msg", "topic_fields", "unread_roles",
           "verdict_text"]

#: The topics the bridge publishes a role on, by the last part of the profile's topic name.
_TOPICS = {"signals": TurbineSignals, "excitation": Excitation}


@dataclass(frozen=True)
class TopicFields:
    """Which role goes into which field: role -> TurbineSignals field, role -> Excitation field."""

    signals: Mapping[str, str]
    excitation: Mapping[str, str]


def topic_fields(profile: UnitProfile) -> TopicFields:
    """The fields of every role the profile's ``opcua.read`` names; PlantError when one is on a topic the
    bridge does not publish or names a field its message does not have (no opcua section: PlantError too)."""
    if profile.opcua is None:
        raise PlantError(f"{profile.source}: the profile has no opcua: section (the endpoint and tags the "
                         "bridge reads); see docs/guides/unit_profiles.md")
    out: dict[str, dict[str, str]] = {k: {} for k in _TOPICS}
    for role in profile.opcua.read:
        spec = profile.signals[role]
        topic = str(spec.topic).rstrip("/").rsplit("/", 1)[-1]
        if topic not in _TOPICS:
            raise PlantError(f"opcua.read.{role}: signals.{role} is on topic {spec.topic}; the bridge publishes "
                             f"only {sorted(_TOPICS)}")
        fields = _TOPICS[topic].get_fields_and_field_types()
        if spec.field not in fields or spec.field in ("header", "sample_index"):
            raise PlantError(f"opcua.read.{role}: {_TOPICS[topic].__name__} has no field {spec.field!r}")
        out[topic][role] = str(spec.field)
    return TopicFields(MappingProxyType(out["signals"]), MappingProxyType(out["excitation"]))


def unread_roles(profile: UnitProfile) -> tuple[str, ...]:
    """Roles the profile logs on a topic that ``opcua.read`` does not name (their fields stay NaN)."""
    read = profile.opcua.read if profile.opcua is not None else {}
    return tuple(sorted(r for r, s in profile.signals.items() if s.topic is not None and r not in read))


def _sec_nsec(t: float) -> tuple[int, int]:
    """Whole seconds and nanoseconds of ``t`` (a negative time is clipped to 0). The fraction is taken before
    scaling: a POSIX time times 1e9 is beyond a double's integers."""
    t = max(0.0, float(t))
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    return (sec + 1, 0) if nsec >= 1_000_000_000 else (sec, nsec)


def set_stamp(msg: Any, t: float) -> None:
    """``msg.header.stamp`` = ``t`` seconds (to the nanosecond)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = _sec_nsec(t)


def _nan_floats(msg: Any) -> None:
    for name, kind in msg.get_fields_and_field_types().items():
        if kind == "double" and name != "sample_period_s":
            setattr(msg, name, math.nan)


def _value(row: Row, role: str) -> float:
    v = row.values.get(role, math.nan)
    return float(v) if v is not None else math.nan


def signals_msg(row: Row, fields: TopicFields, unit: str, period_s: float) -> TurbineSignals:
    """The TurbineSignals of ``row`` (module docstring)."""
    m = TurbineSignals()
    _nan_floats(m)
    set_stamp(m, row.stamp_s)
    m.header.frame_id = unit
    m.sample_index = int(row.sample_index)
    m.sample_period_s = float(period_s)
    for role, name in fields.signals.items():
        setattr(m, name, _value(row, role))
    return m


def excitation_msg(row: Row, fields: TopicFields, header: Any) -> Excitation:
    """The Excitation of ``row`` with ``header`` (the TurbineSignals' own); ``active`` is true for a finite
    value above 0.5 (a flag tag), false for a Bad or missing one."""
    m = Excitation()
    _nan_floats(m)
    m.header = header
    m.sample_index = int(row.sample_index)
    m.active = False
    for role, name in fields.excitation.items():
        v = _value(row, role)
        if name == "active":
            m.active = bool(math.isfinite(v) and v > 0.5)
        else:
            setattr(m, name, v)
    return m


def applied_msg(index: int, stamp_s: float, fuel: float, vigv: float, active: bool, unit: str) -> OuterLoopCommand:
    """What the plant applied, as the command it answers: ``sample_index`` ``index`` (the row's index - 1),
    mode ACTIVE when gt's active flag is on at the plant or an applied offset is not zero, else BYPASS."""
    m = OuterLoopCommand()
    set_stamp(m, stamp_s)
    m.header.frame_id = unit
    m.sample_index = max(0, int(index))
    m.fuel_pct, m.vigv_deg = float(fuel), float(vigv)
    applying = any(math.isfinite(x) and x != 0.0 for x in (fuel, vigv))
    m.mode = OuterLoopCommand.MODE_ACTIVE if (active or applying) else OuterLoopCommand.MODE_BYPASS
    return m


def clock_msg(stamp_s: float) -> Clock:
    """The /clock tick of the plant's time ``stamp_s`` (the row's source timestamp, as the headers)."""
    c = Clock()
    c.clock.sec, c.clock.nanosec = _sec_nsec(stamp_s)
    return c


def _located(msg: ValveHealth) -> float:
    """The band half-width at the cell of max |Delta-Psi| (NaN when the window has no cells)."""
    dp, band = list(msg.delta_psi), list(msg.band)
    cells = [i for i, x in enumerate(dp) if math.isfinite(x) and i < len(band)]
    if not cells:
        return math.nan
    return float(band[max(cells, key=lambda i: abs(dp[i]))])


def export_values(msg: ValveHealth, unit: str) -> dict[str, float | int | str]:
    """A verdict as the export tags take it: verdict code, max |Delta-Psi|, its valve position [%], the band
    there and ``message``, the verdict in words (`verdict_text`)."""
    return {"verdict": int(msg.verdict), "max_abs_dpsi": float(msg.max_abs_delta_psi),
            "location_pct": float(msg.argmax_u), "band": _located(msg), "message": verdict_text(msg, unit)}


def alarm_text(msg: ValveHealth, unit: str) -> str:
    """The message of the plant alarm a FAULT verdict raises: unit, size and place, window, reason."""
    return (f"gt valve health FAULT on {unit}: max |dPsi| {msg.max_abs_delta_psi:.4g} >= tau {msg.tau:.4g} at "
            f"{msg.argmax_u:.1f} % valve span, window samples {msg.window_start}..{msg.window_end}"
            + (f": {msg.reason}" if msg.reason else ""))


#: ValveHealth verdict code -> its name in a verdict's text.
_VERDICTS = {ValveHealth.VERDICT_HEALTHY: "HEALTHY", ValveHealth.VERDICT_FAULT: "FAULT",
             ValveHealth.VERDICT_NO_BASELINE: "NO_BASELINE", ValveHealth.VERDICT_INVALID: "INVALID"}


def verdict_text(msg: ValveHealth, unit: str) -> str:
    """One line for the ``message`` export: for a FAULT `alarm_text`, for any other verdict the same shape
    (verdict name, max |dPsi|, location, window, reason)."""
    if msg.verdict == ValveHealth.VERDICT_FAULT:
        return alarm_text(msg, unit)
    name = _VERDICTS.get(msg.verdict, f"verdict {msg.verdict}")
    return (f"gt valve health {name} on {unit}: max |dPsi| {msg.max_abs_delta_psi:.4g} (tau {msg.tau:.4g}) at "
            f"{msg.argmax_u:.1f} % valve span, window samples {msg.window_start}..{msg.window_end}"
            + (f": {msg.reason}" if msg.reason else ""))


def bridge_health(now: SessionStats, before: SessionStats | None) -> tuple[str, str]:
    """The /diagnostics level and message from the counters now and at the last report: ERROR while it never
    connected, WARN while reconnecting and when Bad values, gaps or refused writes came since the last
    report (the newest of them said), else OK with what the command path does."""
    b = before if before is not None else type(now)()
    if not now.connected:
        why = f": {now.last_error}" if now.last_error else ""
        if now.connects == 0:
            return "ERROR", f"cannot connect to {now.endpoint}{why}"
        return "WARN", f"connection to {now.endpoint} lost, reconnecting{why}"
    if now.bad_samples > b.bad_samples:
        return "WARN", f"{now.last_bad} ({now.bad_samples - b.bad_samples} sample(s) since the last report)"
    if now.gaps > b.gaps:
        return "WARN", f"{now.gap_samples - b.gap_samples} sample(s) missing in {now.gaps - b.gaps} gap(s) " \
                       f"before sample {now.last_index}"
    if now.write_failures > b.write_failures:
        return "WARN", now.last_write_error
    if now.callback_errors > b.callback_errors:
        return "ERROR", f"publishing a sample failed: {now.last_callback_error}"
    if not now.reason:
        return "OK", f"connected to {now.endpoint}"
    return "OK", f"connected to {now.endpoint}; " + ("writing" if now.active else f"not writing: {now.reason}")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def diagnostic_values(stats: SessionStats) -> dict[str, str]:
    """The counters as /diagnostics key-values (clock skew: host - plant source time, median and range)."""
    keys = ("connected", "connects", "reconnects", "connect_failures", "losses", "samples", "bad_samples",
            "missing_samples", "gaps", "gap_samples", "stale_rows", "torn_reads", "last_index", "held_steps",
            "steps", "writes", "write_failures", "heartbeat", "permissive", "active", "fuel_offset",
            "vigv_offset", "limit_fuel", "limit_vigv", "rate_fuel", "rate_vigv", "refused_requests",
            "stale_requests", "drops", "exports", "alarms", "plant_alarms", "callback_errors")
    out = {"endpoint": stats.endpoint, "clock_skew_s": _fmt(stats.skew_offset_s),
           "clock_skew_spread_s": _fmt(stats.skew_spread_s), "clock_skew_n": str(stats.skew_n)}
    out |= {k: _fmt(getattr(stats, k)) for k in keys}
    out |= {"clamps": str(stats.limit_fuel + stats.limit_vigv + stats.rate_fuel + stats.rate_vigv),
            "command_reason": stats.reason, "last_bad": stats.last_bad, "last_error": stats.last_error,
            "last_write_error": stats.last_write_error, "last_callback_error": stats.last_callback_error}
    return out
