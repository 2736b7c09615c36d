"""The plant emulator's valve alarm as an OPC UA alarm condition, without OPC UA: its state and transitions
(no asyncua; the server side is `gt_sim.plant_alarm`).

One condition, no branches (BranchId null), always enabled, following OPC UA Part 9 (Alarms & Conditions):

- the verdict: a FAULT written while the condition is not active makes it Active, not Acked and Retained
  (5.8.2, 4.4); the verdict leaving FAULT makes it inactive, and it stays Retained until acknowledged;
- `acknowledge` (AcknowledgeableConditionType.Acknowledge, 5.7.3) with the EventId of the newest event:
  Acked, the comment and the user kept; inactive and acked is no longer Retained. Another EventId is
  BadEventIdUnknown, an acked condition BadConditionBranchAlreadyAcked;
- shelving (ShelvedStateMachineType, 5.8.10): `one_shot_shelve` until the alarm next returns to inactive,
  `timed_shelve` for a time on the plant's clock (`tick` ends it), `unshelve`. Shelving the way it already is
  shelved is BadConditionAlreadyShelved, unshelving an unshelved condition BadConditionNotShelved, a shelving
  time that is not > 0 and at most `MAX_TIME_SHELVED_S` BadShelvingTimeOutOfRange. A shelved condition
  (SuppressedOrShelved) sends no event for what the verdict does; the operator's own calls (acknowledge,
  shelve, unshelve) and the end of a shelving always send one, with the state as it is then.

Every function returns a `Transition`: the new state, whether an event is due (the caller then gives it a
new EventId: `ConditionState.event_id` is the newest one sent) and the OPC UA status name (``"Good"`` or the
refusal; a refusal leaves the state as it was). Times are the plant's clock [s].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

__all__ = ["ConditionState", "MAX_TIME_SHELVED_S", "ONE_SHOT", "TIMED", "Transition", "UNSHELVED", "acknowledge",
           "compose_message", "event_sent", "one_shot_shelve", "tick", "timed_shelve", "unshelve", "verdict"]

#: ShelvingState/CurrentState names (the states of ShelvedStateMachineType).
UNSHELVED, ONE_SHOT, TIMED = "Unshelved", "OneShotShelved", "TimedShelved"
#: The longest TimedShelve (the condition's MaxTimeShelved) [s]: a shift.
MAX_TIME_SHELVED_S = 8 * 3600.0


@dataclass(frozen=True)
class ConditionState:
    """The condition now. ``event_id``: of the newest event sent (b"" before the first); ``time``: when the
    state last changed; ``unshelve_at``: when a timed shelve ends (NaN otherwise)."""

    active: bool = False
    acked: bool = True
    retain: bool = False
    shelving: str = UNSHELVED
    unshelve_at: float = math.nan
    message: str = ""
    comment: str = ""
    user: str = ""
    event_id: bytes = b""
    time: float = math.nan

    @property
    def shelved(self) -> bool:
        """SuppressedOrShelved."""
        return self.shelving != UNSHELVED

    def unshelve_time_s(self, now: float) -> float:
        """ShelvingState/UnshelveTime [s]: what is left of a timed shelve, 0 when not timed shelved."""
        return max(self.unshelve_at - now, 0.0) if self.shelving == TIMED else 0.0


@dataclass(frozen=True)
class Transition:
    """What one call did: the new state, whether an event of it is due, and the status (``"Good"`` or the
    OPC UA status code name of the refusal)."""

    state: ConditionState
    notify: bool = False
    status: str = "Good"

    @property
    def ok(self) -> bool:
        return self.status == "Good"


def _refused(state: ConditionState, status: str) -> Transition:
    return Transition(state, False, status)


def event_sent(state: ConditionState, event_id: bytes) -> ConditionState:
    """The state after its event went out with ``event_id`` (the id `acknowledge` takes from now on)."""
    return replace(state, event_id=bytes(event_id))


def verdict(state: ConditionState, fault: bool, message: str, now: float) -> Transition:
    """The verdict written: FAULT while not active raises the alarm, leaving FAULT while active clears it; a
    one-shot shelve ends as the alarm clears. No event while shelved; any other verdict changes nothing."""
    if fault == state.active:
        return Transition(state)
    if fault:
        new = replace(state, active=True, acked=False, retain=True, message=message, comment="", user="",
                      time=now)
        return Transition(new, not new.shelved)
    shelving = UNSHELVED if state.shelving == ONE_SHOT else state.shelving
    new = replace(state, active=False, retain=not state.acked, message=message, shelving=shelving, time=now)
    return Transition(new, not new.shelved)


def acknowledge(state: ConditionState, event_id: bytes, comment: str, user: str, now: float) -> Transition:
    """Acknowledge(EventId, Comment) by ``user`` (5.7.3)."""
    if not state.event_id or bytes(event_id or b"") != state.event_id:
        return _refused(state, "BadEventIdUnknown")
    if state.acked:
        return _refused(state, "BadConditionBranchAlreadyAcked")
    new = replace(state, acked=True, retain=state.active, comment=comment, user=user, time=now)
    return Transition(new, True)


def one_shot_shelve(state: ConditionState, now: float) -> Transition:
    """OneShotShelve: shelved until the alarm next returns to inactive (or `unshelve`)."""
    if state.shelving == ONE_SHOT:
        return _refused(state, "BadConditionAlreadyShelved")
    return Transition(replace(state, shelving=ONE_SHOT, unshelve_at=math.nan, time=now), True)


def timed_shelve(state: ConditionState, shelving_time_s: float, now: float) -> Transition:
    """TimedShelve(ShelvingTime): shelved for ``shelving_time_s`` of the plant's clock (or until `unshelve`)."""
    if state.shelving == TIMED:
        return _refused(state, "BadConditionAlreadyShelved")
    if not (math.isfinite(shelving_time_s) and 0.0 < shelving_time_s <= MAX_TIME_SHELVED_S):
        return _refused(state, "BadShelvingTimeOutOfRange")
    return Transition(replace(state, shelving=TIMED, unshelve_at=now + shelving_time_s, time=now), True)


def unshelve(state: ConditionState, now: float) -> Transition:
    """Unshelve: the condition reports again; the event says its state now."""
    if not state.shelved:
        return _refused(state, "BadConditionNotShelved")
    return Transition(replace(state, shelving=UNSHELVED, unshelve_at=math.nan, time=now), True)


def tick(state: ConditionState, now: float) -> Transition:
    """The plant's clock at ``now``: a timed shelve whose time is up ends (an event with the state now)."""
    if state.shelving == TIMED and now >= state.unshelve_at:
        return unshelve(state, now)
    return Transition(state)


def compose_message(text: str, max_abs_dpsi: float, location_pct: float, fault: bool) -> str:
    """The condition's Message: the ``message`` tag's text when gt wrote one, else the verdict with max |dPsi|
    and where it is (the window is only in gt's text)."""
    if text.strip():
        return text.strip()
    what = "FAULT" if fault else "no FAULT"
    return f"gt: fuel valve {what}, max |dPsi| {max_abs_dpsi:.4f} at {location_pct:.1f} % of the valve span"
