"""The plant emulator's valve alarm as an OPC UA Alarms & Conditions condition (asyncua; the state machine is
`gt_sim.alarm_condition`, this module only puts it into the address space and its events).

One condition instance of OffNormalAlarmType, ``gt_sim.Gt.ValveFault`` (`CONDITION`), a component of the
object ``Gt`` that gt's tags sit in, referenced from it by HasCondition; ``Gt`` is its source and event
notifier (OPC UA Part 9 4.10, 5.12). Its state is both the variables under the condition node (EventId,
Message, Severity 800, Retain, EnabledState/Id, ActiveState/Id, AckedState/Id, ShelvingState/CurrentState/Id,
UnshelveTime, SuppressedOrShelved, Comment, ClientUserId, ...), written on every change, and the fields of
the events it sends from ``Gt``: each event a new EventId, ConditionId (the event's NodeId) the condition,
BranchId null, ConditionName ``ValveFault``, Time the plant's time of the change (the sample time the
emulator stamps its tags with), ReceiveTime the server's clock.

What the verdict does (`on_verdict`, from the emulator's write callback) and what the methods do: see
`gt_sim.alarm_condition`. The methods are the standard ones, bound both on the condition's own method nodes
and on the type declarations Part 9 lets a client call with the condition as the object:

- Acknowledge(EventId, Comment) (AcknowledgeableConditionType, i=9111) on the condition;
- OneShotShelve(), TimedShelve(ShelvingTime [ms]), Unshelve() (ShelvedStateMachineType, i=2948/2949/2947)
  on the condition's ShelvingState;
- ConditionRefresh(SubscriptionId) and ConditionRefresh2(SubscriptionId, MonitoredItemId) (ConditionType,
  i=3875/12912): a RefreshStartEvent, the condition's current state (its last event, same EventId) while it
  is retained, a RefreshEndEvent, to that subscription (Part 9 5.5.7).

asyncua 2.1 instantiates the whole OffNormalAlarmType (optional parts included) but binds none of its
methods; its own ConditionRefresh (``bind_condition_methods``) sends RefreshStart/End from the Server object,
which a subscription to ``Gt`` never gets, so this module binds its own: RefreshStart/End come from ``Gt``.
asyncua evaluates a monitored item's where-clause on them too: a client that filters on OffNormalAlarmType
gets the refreshed condition without them unless it selects RefreshStartEventType and RefreshEndEventType as
well. asyncua does not tell a method which session calls it: the user is `gt_plant.security.caller`, and it
cannot check that a refreshed subscription is the caller's own. Who may call what is the server's ruleset
(`gt_plant.security`: operators acknowledge and shelve, gt's users only refresh); the emulator's console does
the same as an operator (`console`). Methods of the type this module does not model (Confirm, AddComment,
Enable, Disable, Suppress, Silence, ...) answer BadNothingToDo.
"""
from __future__ import annotations

import logging
import math
import uuid
from datetime import datetime, timedelta, timezone
from typing import Any, Callable

from asyncua import Node, Server, ua

from gt_plant.errors import PlantError
from gt_plant.security import caller

from . import alarm_condition as ac
from . import plant_tags as tags

__all__ = ["CONDITION", "OPERATOR_METHODS", "PlantAlarm", "SEVERITY"]

_log = logging.getLogger("gt-opcua-plant")
#: The condition's name below the unit's prefix (its node id is ``ns=2;s=gt_sim.Gt.ValveFault``).
CONDITION = f"{tags.ALARM_SOURCE}.ValveFault"
SEVERITY = 800
_OID = ua.ObjectIds
#: The condition's own method nodes the operators may call (besides the standard declarations).
_OWN_METHODS = {"Acknowledge": "ack", "ShelvingState.OneShotShelve": "one_shot",
                "ShelvingState.TimedShelve": "timed", "ShelvingState.Unshelve": "unshelve"}
OPERATOR_METHODS = tuple(tags.node_id(f"{CONDITION}.{m}") for m in _OWN_METHODS)
_TYPE_METHODS = {_OID.AcknowledgeableConditionType_Acknowledge: "ack",
                 _OID.ShelvedStateMachineType_OneShotShelve: "one_shot",
                 _OID.AlarmConditionType_ShelvingState_OneShotShelve: "one_shot",
                 _OID.ShelvedStateMachineType_TimedShelve: "timed",
                 _OID.AlarmConditionType_ShelvingState_TimedShelve: "timed",
                 _OID.ShelvedStateMachineType_Unshelve: "unshelve",
                 _OID.AlarmConditionType_ShelvingState_Unshelve: "unshelve"}
_STATE_IDS = {ac.UNSHELVED: _OID.ShelvedStateMachineType_Unshelved,
              ac.ONE_SHOT: _OID.ShelvedStateMachineType_OneShotShelved,
              ac.TIMED: _OID.ShelvedStateMachineType_TimedShelved}
#: A refusal in the operator's words (the console).
_WORDS = {"BadEventIdUnknown": "no alarm to acknowledge", "BadConditionBranchAlreadyAcked": "already acknowledged",
          "BadConditionAlreadyShelved": "already shelved that way", "BadConditionNotShelved": "not shelved",
          "BadShelvingTimeOutOfRange": f"the shelving time must be > 0 and at most {ac.MAX_TIME_SHELVED_S:g} s"}
V = ua.VariantType


def _nid(path: str = "") -> ua.NodeId:
    return ua.NodeId.from_string(tags.node_id(CONDITION + (f".{path}" if path else "")))


def _text(s: str) -> ua.LocalizedText:
    return ua.LocalizedText(s, "en")


def _status(name: str) -> ua.StatusCode:
    return ua.StatusCode(getattr(ua.StatusCodes, name))


class PlantAlarm:
    """The condition (module docstring). ``clock``: the plant's time [s] since ``epoch()`` (the emulator's
    simulated time and the wall time it started at); `build` once, then `on_verdict` / `tick` / `console` and
    the methods over OPC UA."""

    def __init__(self, server: Server, clock: Callable[[], float], epoch: Callable[[], datetime]) -> None:
        self.server = server
        self._clock = clock
        self._epoch = epoch
        self.state = ac.ConditionState()
        self.node_id = _nid()
        self._source: ua.NodeId | None = None
        self._event: Any = None
        self._refresh: dict[int, Any] = {}

    # -- the address space -------------------------------------------------------------------------
    async def build(self, source: Node) -> None:
        """The condition under ``source`` (HasCondition), its events' templates and its methods bound."""
        self._source = source.nodeid
        await source.add_object(self.node_id, CONDITION.rsplit(".", 1)[-1], objecttype=_OID.OffNormalAlarmType)
        await source.add_reference(self.node_id, _OID.HasCondition)
        self._event = (await self.server.get_event_generator(_OID.OffNormalAlarmType, source)).event
        for etype in (_OID.RefreshStartEventType, _OID.RefreshEndEventType):
            self._refresh[etype] = (await self.server.get_event_generator(etype, source)).event
        session = self.server.iserver.isession
        calls = {"ack": self._acknowledge, "one_shot": self._one_shot, "timed": self._timed,
                 "unshelve": self._unshelve}
        for path, what in _OWN_METHODS.items():
            session.add_method_callback(_nid(path), calls[what])
        for oid, what in _TYPE_METHODS.items():
            session.add_method_callback(ua.NodeId(oid), calls[what])
        for oid in (_OID.ConditionType_ConditionRefresh, _OID.ConditionType_ConditionRefresh2):
            session.add_method_callback(ua.NodeId(oid), self._condition_refresh)
        await self._write_variables(self._fields())

    def _time(self, t: float) -> datetime:
        return self._epoch() + timedelta(seconds=t if math.isfinite(t) else self._clock())

    def _fields(self) -> dict[str, tuple[Any, ua.VariantType]]:
        """The condition's fields now: event field (browse path) -> (value, type)."""
        s, now = self.state, self._clock()
        return {
            "EventId": (s.event_id or None, V.ByteString),
            "EventType": (ua.NodeId(_OID.OffNormalAlarmType), V.NodeId),
            "SourceNode": (self._source, V.NodeId), "SourceName": (tags.ALARM_SOURCE, V.String),
            "Time": (self._time(s.time), V.DateTime), "ReceiveTime": (datetime.now(timezone.utc), V.DateTime),
            "Message": (_text(s.message or "gt fuel valve: no FAULT"), V.LocalizedText),
            "Severity": (SEVERITY, V.UInt16),
            "ConditionName": (CONDITION.rsplit(".", 1)[-1], V.String), "BranchId": (ua.NodeId(), V.NodeId),
            "Retain": (s.retain, V.Boolean), "EnabledState": (_text("Enabled"), V.LocalizedText),
            "EnabledState/Id": (True, V.Boolean),
            "ActiveState": (_text("Active" if s.active else "Inactive"), V.LocalizedText),
            "ActiveState/Id": (s.active, V.Boolean),
            "AckedState": (_text("Acknowledged" if s.acked else "Unacknowledged"), V.LocalizedText),
            "AckedState/Id": (s.acked, V.Boolean), "SuppressedOrShelved": (s.shelved, V.Boolean),
            "ShelvingState/CurrentState": (_text(s.shelving), V.LocalizedText),
            "ShelvingState/CurrentState/Id": (ua.NodeId(_STATE_IDS[s.shelving]), V.NodeId),
            "ShelvingState/UnshelveTime": (s.unshelve_time_s(now) * 1000.0, V.Double),
            "MaxTimeShelved": (ac.MAX_TIME_SHELVED_S * 1000.0, V.Double),
            "Comment": (_text(s.comment), V.LocalizedText), "ClientUserId": (s.user, V.String),
        }

    async def _write_variables(self, fields: dict[str, tuple[Any, ua.VariantType]]) -> None:
        for name, (value, kind) in fields.items():
            if name != "ReceiveTime":
                await self.server.write_attribute_value(_nid(name.replace("/", ".")),
                                                        ua.DataValue(ua.Variant(value, kind)))

    # -- transitions -------------------------------------------------------------------------------
    async def _apply(self, t: ac.Transition, what: str) -> ua.StatusCode | list:
        """Take a transition: the state, its variables and (when due) its event; a refusal's status code."""
        if not t.ok:
            return _status(t.status)
        changed, self.state = t.state != self.state, t.state
        if t.notify:
            self.state = ac.event_sent(self.state, uuid.uuid4().bytes)
            fields = self._fields()
            for name, (value, kind) in fields.items():
                self._event.add_property(name, value, kind)
            self._event.NodeId = self.node_id
            await self.server.iserver.subscription_service.trigger_event(self._event)
            await self._write_variables(fields)
        elif changed:
            await self._write_variables(self._fields())
        if changed:
            s = self.state
            _log.log(logging.WARNING if s.active and not s.acked else logging.INFO, "alarm %s: %s%s (%s)%s",
                     CONDITION, what, "" if t.notify else " (shelved: no event)",
                     ", ".join(k for k, on in (("active", s.active), ("acked", s.acked), ("retained", s.retain),
                                               (s.shelving, s.shelved)) if on) or "inactive", f": {s.message}")
        return []

    async def on_verdict(self, fault: bool, text: str, max_abs_dpsi: float, location_pct: float) -> None:
        """The verdict gt wrote (FAULT or not) with the message tag's text and the size and place of max |dPsi|."""
        msg = ac.compose_message(text, max_abs_dpsi, location_pct, fault)
        await self._apply(ac.verdict(self.state, fault, msg, self._clock()), "FAULT" if fault else "verdict not FAULT")

    async def tick(self) -> None:
        """The plant's clock moved on: a timed shelve may end."""
        await self._apply(ac.tick(self.state, self._clock()), "timed shelve over")

    async def console(self, verb: str, comment: str = "", seconds: float | None = None) -> str:
        """An operator's ``ack`` / ``shelve`` / ``unshelve`` line (`gt_sim.plant_tags.alarm_command`); what was
        done, or PlantError with the refusal."""
        now = self._clock()
        if verb == "ack":
            t = ac.acknowledge(self.state, self.state.event_id, comment, "console", now)
        elif verb == "unshelve":
            t = ac.unshelve(self.state, now)
        elif seconds is None:
            t = ac.one_shot_shelve(self.state, now)
        else:
            t = ac.timed_shelve(self.state, seconds, now)
        res = await self._apply(t, f"{verb} (console)")
        if isinstance(res, ua.StatusCode):
            raise PlantError(f"{verb}: {_WORDS.get(t.status, t.status)}")
        return {"ack": "alarm acknowledged", "unshelve": "alarm unshelved"}.get(
            verb, "alarm shelved " + ("until it clears" if seconds is None else f"for {seconds:g} s"))

    # -- the methods -------------------------------------------------------------------------------
    def _object(self, parent: ua.NodeId, shelving: bool) -> ua.StatusCode | None:
        """None when ``parent`` is the condition (or its ShelvingState for a shelving method)."""
        return None if parent in ((self.node_id, _nid("ShelvingState")) if shelving else (self.node_id,)) \
            else _status("BadNodeIdInvalid")

    async def _acknowledge(self, parent: ua.NodeId, *args: ua.Variant) -> ua.StatusCode | list:
        if (bad := self._object(parent, False)) is not None:
            return bad
        if len(args) != 2:
            return _status("BadArgumentsMissing" if len(args) < 2 else "BadTooManyArguments")
        event_id, comment = args[0].Value, args[1].Value
        text = comment.Text if isinstance(comment, ua.LocalizedText) else str(comment or "")
        if not isinstance(event_id, (bytes, type(None))):
            return _status("BadInvalidArgument")
        who = caller.get() or ""
        return await self._apply(ac.acknowledge(self.state, event_id or b"", text or "", who, self._clock()),
                                 f"acknowledged by {who}")

    async def _shelving(self, parent: ua.NodeId, change: Callable[[ac.ConditionState, float], ac.Transition],
                        what: str) -> ua.StatusCode | list:
        """A ShelvedStateMachine method: refused off the condition, else ``change(state, now)`` taken and said as
        ``what`` by the caller."""
        if (bad := self._object(parent, True)) is not None:
            return bad
        return await self._apply(change(self.state, self._clock()), f"{what} by {caller.get()}")

    async def _one_shot(self, parent: ua.NodeId, *args: ua.Variant) -> ua.StatusCode | list:
        return await self._shelving(parent, ac.one_shot_shelve, "one-shot shelved")

    async def _timed(self, parent: ua.NodeId, *args: ua.Variant) -> ua.StatusCode | list:
        bad = self._object(parent, True)
        if bad is None and (len(args) != 1 or not isinstance(args[0].Value, (int, float))):
            bad = _status("BadArgumentsMissing" if not args else "BadInvalidArgument")
        if bad is not None:
            return bad
        s = float(args[0].Value) / 1000.0
        return await self._shelving(parent, lambda state, now: ac.timed_shelve(state, s, now), f"shelved for {s:g} s")

    async def _unshelve(self, parent: ua.NodeId, *args: ua.Variant) -> ua.StatusCode | list:
        return await self._shelving(parent, ac.unshelve, "unshelved")

    async def _condition_refresh(self, parent: ua.NodeId, *args: ua.Variant) -> ua.StatusCode | list:
        """ConditionRefresh(SubscriptionId) / ConditionRefresh2(SubscriptionId, MonitoredItemId)."""
        subs = self.server.iserver.subscription_service.subscriptions
        if not args or not isinstance(args[0].Value, int) or args[0].Value not in subs:
            return _status("BadSubscriptionIdInvalid")
        items = subs[args[0].Value].monitored_item_srv
        mid = args[1].Value if len(args) > 1 else None
        now = datetime.now(timezone.utc)
        events = [self._refresh[_OID.RefreshStartEventType], *([self._event] if self.state.retain else []),
                  self._refresh[_OID.RefreshEndEventType]]
        for ev in events:
            if ev is not self._event:
                ev.EventId, ev.Time, ev.ReceiveTime, ev.Severity = uuid.uuid4().bytes, now, now, 1
                ev.Message = _text("ConditionRefresh")
            await items.trigger_event(ev, mid)
        return []
