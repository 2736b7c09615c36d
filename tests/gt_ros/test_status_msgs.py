"""The /diagnostics message of a gt node (gt_ros.status_msgs): one status from its parts, or a node's own
statuses, stamped."""
from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus

from gt_ros.status_msgs import diagnostics_array, stamped_array


def test_diagnostics_array_carries_level_message_and_values_as_text():
    arr = diagnostics_array("/gt/sim: simulator", "unit1", "WARN", "late", {"a": "1", "gaps": 2},
                            Time(sec=3, nanosec=500_000_000))
    (st,) = arr.status
    assert st.level == DiagnosticStatus.WARN and st.message == "late"
    assert (st.name, st.hardware_id) == ("/gt/sim: simulator", "unit1")
    assert [(kv.key, kv.value) for kv in st.values] == [("a", "1"), ("gaps", "2")]
    assert arr.header.stamp.sec == 3 and arr.header.stamp.nanosec == 500_000_000


def test_stamped_array_keeps_the_statuses_in_order():
    a, b = DiagnosticStatus(name="a"), DiagnosticStatus(name="b", level=DiagnosticStatus.ERROR)
    arr = stamped_array((a, b), Time(sec=7))
    assert [s.name for s in arr.status] == ["a", "b"] and arr.status[1].level == DiagnosticStatus.ERROR
    assert arr.header.stamp.sec == 7
