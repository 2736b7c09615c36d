"""gt_sim.alarm_condition without a server: the valve alarm's state machine (OPC UA Part 9) call by call."""
from __future__ import annotations

import math

import pytest

from gt_sim import alarm_condition as ac

ID1, ID2 = b"event-1", b"event-2"


def _raised(now: float = 10.0) -> ac.ConditionState:
    t = ac.verdict(ac.ConditionState(), True, "FAULT text", now)
    assert t.ok and t.notify
    return ac.event_sent(t.state, ID1)


def test_a_fault_raises_the_alarm_once_and_its_end_keeps_it_retained_until_acknowledged():
    s0 = ac.ConditionState()
    assert (s0.active, s0.acked, s0.retain, s0.shelved) == (False, True, False, False)
    assert ac.verdict(s0, False, "healthy", 1.0) == ac.Transition(s0)          # no change, no event
    s = _raised()
    assert (s.active, s.acked, s.retain, s.message, s.time, s.event_id) == (True, False, True, "FAULT text", 10.0, ID1)
    assert ac.verdict(s, True, "another FAULT", 11.0) == ac.Transition(s)      # still the same alarm
    t = ac.verdict(s, False, "healthy", 12.0)
    assert t.notify and (t.state.active, t.state.acked, t.state.retain, t.state.message) == (False, False, True,
                                                                                            "healthy")
    s = ac.event_sent(t.state, ID2)
    t = ac.acknowledge(s, ID2, "seen", "op", 13.0)
    assert t.ok and t.notify and (t.state.acked, t.state.retain, t.state.comment, t.state.user) == (True, False,
                                                                                                   "seen", "op")


def test_acknowledge_wants_the_newest_event_id_and_an_unacknowledged_alarm():
    s = _raised()
    for bad in (ID2, b"", None):
        assert ac.acknowledge(s, bad, "", "op", 11.0) == ac.Transition(s, False, "BadEventIdUnknown")
    assert ac.acknowledge(ac.ConditionState(), b"", "", "op", 1.0).status == "BadEventIdUnknown"
    t = ac.acknowledge(s, ID1, "on it", "op", 11.0)
    assert (t.state.active, t.state.acked, t.state.retain) == (True, True, True)     # active: still retained
    acked = ac.event_sent(t.state, ID2)
    assert ac.acknowledge(acked, ID2, "", "op", 12.0) == ac.Transition(acked, False, "BadConditionBranchAlreadyAcked")
    assert ac.acknowledge(acked, ID1, "", "op", 12.0).status == "BadEventIdUnknown"          # an old id
    t = ac.verdict(acked, False, "healthy", 13.0)
    assert t.notify and (t.state.active, t.state.retain) == (False, False)                # acked, inactive: gone
    t = ac.verdict(ac.event_sent(t.state, b"3"), True, "FAULT again", 14.0)
    assert (t.state.acked, t.state.retain, t.state.comment) == (False, True, "")          # a new alarm


def test_a_one_shot_shelve_hides_the_alarm_until_it_next_clears():
    t = ac.one_shot_shelve(ac.ConditionState(), 1.0)
    assert t.notify and t.state.shelving == ac.ONE_SHOT and t.state.shelved
    assert ac.one_shot_shelve(t.state, 2.0).status == "BadConditionAlreadyShelved"
    t = ac.verdict(t.state, True, "FAULT", 3.0)
    assert not t.notify and t.state.active and t.state.shelved                          # no event while shelved
    t = ac.verdict(t.state, False, "healthy", 4.0)
    assert t.notify and t.state.shelving == ac.UNSHELVED and t.state.retain            # cleared: one shot over
    t = ac.verdict(ac.event_sent(t.state, ID1), True, "FAULT", 5.0)
    assert t.notify


def test_a_timed_shelve_ends_on_the_plants_clock_or_by_unshelve():
    s = _raised(10.0)
    t = ac.timed_shelve(s, 30.0, 11.0)
    assert t.notify and t.state.shelving == ac.TIMED and t.state.unshelve_at == 41.0
    assert t.state.unshelve_time_s(31.0) == 10.0 and ac.ConditionState().unshelve_time_s(21.0) == 0.0
    assert ac.timed_shelve(t.state, 5.0, 12.0).status == "BadConditionAlreadyShelved"
    for bad in (0.0, -1.0, math.nan, math.inf, ac.MAX_TIME_SHELVED_S + 1.0):
        assert ac.timed_shelve(s, bad, 11.0) == ac.Transition(s, False, "BadShelvingTimeOutOfRange")
    shelved = t.state
    t = ac.verdict(shelved, False, "healthy", 20.0)
    assert not t.notify and not t.state.active and t.state.shelving == ac.TIMED       # a timed shelve stays
    assert ac.tick(t.state, 40.9) == ac.Transition(t.state)
    t = ac.tick(t.state, 41.0)
    assert t.notify and t.state.shelving == ac.UNSHELVED and math.isnan(t.state.unshelve_at) and t.state.retain
    t = ac.unshelve(shelved, 15.0)
    assert t.notify and not t.state.shelved and t.state.active
    assert ac.unshelve(t.state, 16.0).status == "BadConditionNotShelved"
    t = ac.one_shot_shelve(shelved, 16.0)                                  # timed -> one shot is a transition
    assert t.ok and t.state.shelving == ac.ONE_SHOT and math.isnan(t.state.unshelve_at)
    assert ac.timed_shelve(t.state, 5.0, 17.0).state.shelving == ac.TIMED


def test_acknowledge_works_while_shelved():
    s = ac.event_sent(ac.timed_shelve(_raised(), 60.0, 11.0).state, ID2)
    t = ac.acknowledge(s, ID2, "", "op", 12.0)
    assert t.notify and t.state.acked and t.state.shelved


@pytest.mark.parametrize("text, fault, expected", [
    ("  gt valve health FAULT on u: window samples 1..2 \n", True, "gt valve health FAULT on u: window samples 1..2"),
    ("", True, "gt: fuel valve FAULT, max |dPsi| 0.0310 at 58.0 % of the valve span"),
    ("", False, "gt: fuel valve no FAULT, max |dPsi| nan at nan % of the valve span"),
])
def test_the_message_is_gts_text_else_composed(text, fault, expected):
    dpsi, loc = (0.031, 58.0) if fault else (math.nan, math.nan)
    assert ac.compose_message(text, dpsi, loc, fault) == expected
