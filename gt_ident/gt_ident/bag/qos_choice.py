"""The QoS the recorder subscribes with and the player publishes with, as plain data (no ROS).

Policies are named as rosbag2 names them in its YAML (``keep_last``, ``reliable``, ``transient_local``...);
the node modules turn a `QosChoice` into an rclpy profile (`gt_ros.qos.qos_of`).

* Recording (`subscription_choice`, as rosbag2 adapts): reliable only if every publisher of the topic is,
  transient-local only if every publisher is (so latched messages and what a restarted node published
  before the match are received), KEEP_ALL unless a queue depth is given.  A later publisher that offers
  less makes the recorder subscribe again (`gives_up`); a restarted recorder gets the transient-local
  history again, so the same messages are then in two bags.
* Replaying (`publisher_choice`): the strongest of the recorded offered profiles, so every reader any of
  them matched is matched again; ``reliable_ack`` mode (`ack_choice`): reliable, KEEP_ALL.
* What is recorded of the publishers' offers (`offered_qos`, `topic_spec`): the bag's channel metadata
  and metadata.yaml, from which the player re-offers them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from gt_ident.bag.format import QosProfile, TopicSpec

__all__ = ["QosChoice", "ack_choice", "choice_of", "clock_choice", "gives_up", "offered_qos", "policy_name",
           "publisher_choice", "subscription_choice", "topic_spec"]

_INT64_MAX = 9223372036854775807


@dataclass(frozen=True)
class QosChoice:
    """History, depth, reliability and durability of one subscription or publisher (rosbag2's names)."""

    history: str          # keep_last | keep_all
    depth: int
    reliability: str      # reliable | best_effort
    durability: str       # transient_local | volatile

    @property
    def reliable(self) -> bool:
        return self.reliability == "reliable"

    @property
    def transient_local(self) -> bool:
        return self.durability == "transient_local"


def policy_name(p: object) -> str:
    """An rclpy policy enum (or anything else) as rosbag2 names it: ``ReliabilityPolicy.BEST_EFFORT`` ->
    ``best_effort``."""
    return p.name.lower() if hasattr(p, "name") else str(p).lower()


def _duration(d: object) -> dict:
    """A duration (anything with ``nanoseconds``) as rosbag2's {sec, nsec}; none, zero or infinite ->
    rosbag2's infinity."""
    ns = int(d.nanoseconds) if hasattr(d, "nanoseconds") else 0
    if ns <= 0 or ns >= _INT64_MAX:
        return {"sec": 9223372036, "nsec": 854775807}
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def offered_qos(q: object) -> QosProfile:
    """A publisher's offered profile (an rclpy QoSProfile, read by its attributes) -> the rosbag2 profile."""
    return QosProfile(history=policy_name(q.history), depth=int(q.depth), reliability=policy_name(q.reliability),
                      durability=policy_name(q.durability), liveliness=policy_name(q.liveliness),
                      deadline=_duration(q.deadline), lifespan=_duration(q.lifespan),
                      liveliness_lease_duration=_duration(q.liveliness_lease_duration),
                      avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))


def choice_of(q: object) -> QosChoice:
    """The `QosChoice` of an rclpy QoSProfile (read by its attributes)."""
    return QosChoice(policy_name(q.history), int(q.depth), policy_name(q.reliability), policy_name(q.durability))


def topic_spec(topic: str, type_name: str, offered: Sequence[object], type_hash: object = None) -> TopicSpec:
    """The bag's record of a topic: its type, every publisher's offered profile (rclpy QoSProfiles) and the
    type hash as the middleware reports it ("" when it reports none)."""
    return TopicSpec(topic, type_name, tuple(offered_qos(q) for q in offered), str(type_hash) if type_hash else "")


def subscription_choice(offered: Sequence[QosProfile], depth: int) -> QosChoice:
    """A QoS that matches every offered one (rosbag2's adaptation): reliable / transient-local only if all
    are; KEEP_ALL for ``depth`` <= 0, else keep last ``depth``."""
    rel = all(q.reliability == "reliable" for q in offered)
    tl = all(q.durability == "transient_local" for q in offered)
    return QosChoice("keep_all" if depth <= 0 else "keep_last", max(depth, 1),
                     "reliable" if rel else "best_effort", "transient_local" if tl else "volatile")


def gives_up(have: QosChoice, need: QosChoice) -> bool:
    """Whether a subscription asking ``have`` must become ``need`` to match every publisher: it asks for
    transient-local or reliable and ``need`` does not.  A stronger need is left alone (transient-local
    again would record the history twice)."""
    return ((have.transient_local and need.durability != have.durability)
            or (have.reliable and need.reliability != have.reliability))


def publisher_choice(offered: Sequence[QosProfile]) -> QosChoice:
    """The strongest of the recorded offered profiles (matches every reader any of them matched):
    reliable if any was, transient-local if any was, the largest depth; without a recorded profile
    reliable, volatile, keep last 1000."""
    if not offered:
        return QosChoice("keep_last", 1000, "reliable", "volatile")
    rel = any(q.reliability == "reliable" for q in offered)
    tl = any(q.durability == "transient_local" for q in offered)
    keep_all = any(q.history == "keep_all" for q in offered)
    depth = max(int(q.depth) for q in offered)
    if depth <= 0 or any(q.history not in ("keep_last", "keep_all") for q in offered):
        # DDS discovery does not carry history / depth (rosbag2 records "unknown", 0): latched topics keep
        # their last message
        depth = 1 if tl else 1000
    if not tl:
        # a volatile stream's depth is only the writer's resend queue: deep, so a fast replay does not
        # overwrite samples before reliable readers acknowledged them
        depth = max(depth, 1000)
    return QosChoice("keep_all" if keep_all else "keep_last", depth, "reliable" if rel else "best_effort",
                     "transient_local" if tl else "volatile")


def ack_choice(offered: Sequence[QosProfile]) -> QosChoice:
    """reliable_ack mode: reliable, KEEP_ALL, the recorded durability (transient-local if any was)."""
    tl = any(q.durability == "transient_local" for q in offered)
    return QosChoice("keep_all", 1, "reliable", "transient_local" if tl else "volatile")


def clock_choice(ack: bool) -> QosChoice:
    """The player's /clock: reliable, volatile, keep last 1000 (KEEP_ALL in reliable_ack mode)."""
    return QosChoice("keep_all" if ack else "keep_last", 1000, "reliable", "volatile")
