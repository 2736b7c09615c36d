"""The /diagnostics message of a gt node (diagnostic_msgs, no rclpy): its statuses in one array, stamped.

``diagnostics_array`` builds the usual one-status array from its parts (level by name); ``stamped_array``
wraps statuses a node built itself. ``now`` is a builtin_interfaces Time (``node.get_clock().now().to_msg()``
or a sample's stamp).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ["diagnostics_array", "stamped_array"]


def stamped_array(statuses: Sequence[DiagnosticStatus], now: Any) -> DiagnosticArray:
    """A /diagnostics message of ``statuses`` stamped ``now``."""
    arr = DiagnosticArray()
    arr.header.stamp = now
    arr.status = list(statuses)
    return arr


def diagnostics_array(name: str, hardware_id: str, level: str, message: str, values: Mapping[str, Any],
                      now: Any) -> DiagnosticArray:
    """One /diagnostics status (level OK / WARN / ERROR by name, values as text) stamped ``now``."""
    st = DiagnosticStatus()
    st.name, st.hardware_id = name, hardware_id
    st.level, st.message = getattr(DiagnosticStatus, level), message
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return stamped_array([st], now)
