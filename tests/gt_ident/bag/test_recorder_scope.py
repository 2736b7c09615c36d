"""What the recorder takes of a shared domain by default (gt_ident.bag.scope, gt_ident.bag.recorder): its
namespace's topics, the clock it follows and /diagnostics, and of /diagnostics its unit's statuses only."""
from __future__ import annotations

import re

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message

from gt_ident.bag.recorder import unit_diagnostics
from gt_ident.bag.scope import default_regex


@pytest.mark.parametrize("ns, clock, topic, taken", [
    ("/plant2", "/clock", "/plant2/signals", True),
    ("/plant2", "/clock", "/plant2/ident/valve_health", True),
    ("/plant2", "/clock", "/plant1/signals", False),
    ("/plant2", "/clock", "/plant20/signals", False),
    ("/plant2", "/clock", "/gt/signals", False),
    ("/plant2", "/clock", "/clock", True),
    ("/plant2", "/plant2/clock", "/clock", False),            # a unit clock: the domain's /clock is another's
    ("/plant2", "/plant2/clock", "/plant2/clock", True),
    ("/plant2", "/clock", "/diagnostics", True),
    ("/plant2", "/clock", "/diagnostics_agg", False),
    ("/plant2", "/clock", "/rosout", False),
    ("/", "/clock", "/anything/at/all", True),                  # the root namespace records every topic
    ("/a.b", "/clock", "/aXb/signals", False),                  # the namespace is a literal, not a pattern
])
def test_default_regex_takes_the_units_topics_only(ns, clock, topic, taken):
    assert bool(re.search(default_regex(ns, "/diagnostics", clock), topic)) is taken


def _array(*names: str) -> bytes:
    return bytes(serialize_message(DiagnosticArray(status=[
        DiagnosticStatus(name=n, level=DiagnosticStatus.WARN, message=f"m {n}", hardware_id="h",
                         values=[KeyValue(key="k", value=n)]) for n in names])))


def test_a_message_of_the_unit_is_written_byte_for_byte():
    data = _array("/plant2/ident: valve health", "/plant2/sim: simulator")
    assert unit_diagnostics(data, "/plant2") == (data, 0)


def test_a_message_of_another_unit_is_left_out_and_counted():
    assert unit_diagnostics(_array("/plant1/ident: valve health", "/plant1/sim: simulator"), "/plant2") == (None, 2)
    assert unit_diagnostics(_array("driver: temperature"), "/plant2") == (None, 1)   # no namespace: not the unit's


def test_a_mixed_message_keeps_the_units_statuses_whole():
    kept, left = unit_diagnostics(_array("/plant1/ident: valve health", "/plant2/ident: valve health",
                                         "/plant2/control: outer loop"), "/plant2")
    assert left == 1
    arr = deserialize_message(kept, DiagnosticArray)
    assert [s.name for s in arr.status] == ["/plant2/ident: valve health", "/plant2/control: outer loop"]
    assert arr.status[1].message == "m /plant2/control: outer loop" and arr.status[1].values[0].value == arr.status[1].name
    assert arr.status[0].level == DiagnosticStatus.WARN


def test_bytes_that_are_no_diagnostic_array_are_recorded_as_received():
    for bad in (b"", b"\x00\x01\x00\x00\xff\xff\xff", _array("/plant2/a: b")[:9]):
        assert unit_diagnostics(bad, "/plant2") == (bad, 0)


# -- reading a bag recorded in another namespace with a profile (gt_ident.bag.join.recorded_names) ------------
from gt_ident.bag.join import recorded_names  # noqa: E402


def test_gt_topics_are_found_under_the_one_namespace_that_holds_them():
    bag = ["/plant2/signals", "/plant2/excitation", "/plant2/truth", "/diagnostics", "/plant2/clock"]
    assert recorded_names(bag, ["/gt/excitation", "/gt/signals"]) == {"/gt/excitation": "/plant2/excitation",
                                                                      "/gt/signals": "/plant2/signals"}
    assert recorded_names(["/site/u7/signals"], ["/gt/signals"]) == {"/gt/signals": "/site/u7/signals"}


@pytest.mark.parametrize("bag, asked", [
    (["/gt/signals", "/plant2/signals"], ["/gt/signals"]),                       # the bag has it as named
    (["/plant1/signals", "/plant2/signals"], ["/gt/signals"]),                    # two units: which one is not guessed
    (["/plant2/signals"], ["/gt/signals", "/gt/excitation"]),                     # no namespace holds all of them
    (["/signals"], ["/gt/signals"]),                                              # the root namespace is no unit
    (["/plant2/speed"], ["/unit7/speed"]),                                        # not gt's own topics: as named
])
def test_names_stay_as_given_where_no_single_namespace_fits(bag, asked):
    assert recorded_names(bag, asked) == {t: t for t in asked}
