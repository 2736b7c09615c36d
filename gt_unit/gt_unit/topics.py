"""What a live node reads from gt's messages, by the unit profile (no ROS).

The live graph carries one unit's stream as ``TurbineSignals`` (``/gt/signals``) and, where the unit
logs it, ``Excitation`` (``/gt/excitation``): gt_sim publishes both, ``gt-import`` writes a unit's
CSV/Parquet export as ``TurbineSignals`` in gt's canonical units. The profile says which field holds
which role (`gt_unit.profile.ROLES`); `reader` returns the field and the affine conversion to gt's
units (none for a tabular profile: its data reach the graph through gt-import, already converted).
Roles on other topics (one ``std_msgs/Float64`` per signal) are offline inputs: a live node refuses
them with the reason.

`resolve_profile` is how both nodes read their ``unit_profile`` parameter: a path to a YAML file,
or ``gt_sim`` for the simulator's shipped profile (found through the ament index, so gt_ident and
gt_control never import gt_sim); empty is refused with what to set.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gt_unit.profile import ROLES, ProfileError, UnitProfile, load_profile, shipped_profile_path

SIGNALS_TOPIC, EXCITATION_TOPIC = "/gt/signals", "/gt/excitation"
#: A profile names gt's topics as a bag under the default namespace holds them; in a live graph they are the
#: node's own ``signals`` / ``excitation``, resolved in its namespace (``/plant2/signals`` under ``/plant2``).
LIVE_NAMES = {SIGNALS_TOPIC: "signals", EXCITATION_TOPIC: "excitation"}
NEEDS_PROFILE = ("no unit profile: set the read-only parameter unit_profile to the unit's profile YAML "
                 "(docs/guides/unit_profiles.md), or unit_profile:=gt_sim for the simulator's shipped profile")


def resolve_profile(value: str) -> UnitProfile:
    """The profile named by a ``unit_profile`` parameter value (ProfileError says what is wrong)."""
    v = str(value).strip()
    if not v:
        raise ProfileError(NEEDS_PROFILE)
    if v == "gt_sim":
        return load_profile(shipped_profile_path("gt_sim"))
    return load_profile(Path(v).expanduser())


@dataclass(frozen=True)
class FieldReader:
    """One role as a message field: canonical = scale * msg.<field> + offset."""

    role: str
    topic: str
    field: str
    scale: float = 1.0
    offset: float = 0.0

    def read(self, msg: Any) -> float:
        return self.scale * float(getattr(msg, self.field)) + self.offset


def reader(profile: UnitProfile, role: str) -> FieldReader:
    """How a live node reads ``role``; ProfileError if the profile lacks it or puts it elsewhere."""
    spec = profile.signal(role)
    gt_topic, gt_field = ROLES[role][1], ROLES[role][2]
    if spec.column is not None:     # tabular unit: gt-import wrote the role to gt's own field, converted
        return FieldReader(role, gt_topic, gt_field)
    topic = spec.topic or gt_topic
    if topic not in (SIGNALS_TOPIC, EXCITATION_TOPIC):
        raise ProfileError(f"{profile.source}: signals.{role}: topic {topic} is not read by the live graph "
                           f"(it reads {SIGNALS_TOPIC} TurbineSignals and {EXCITATION_TOPIC} Excitation); "
                           "convert such data with gt-import, or use the offline tools")
    return FieldReader(role, topic, spec.field or gt_field, spec.conversion.scale, spec.conversion.offset)


def optional_reader(profile: UnitProfile, role: str) -> FieldReader | None:
    """`reader` for a role the node can do without (None when the profile lacks it)."""
    return reader(profile, role) if profile.has(role) else None


def excitation_logged(profile: UnitProfile, role: str) -> bool:
    """True when ``role`` reaches the live node on the Excitation topic."""
    r = optional_reader(profile, role)
    return r is not None and r.topic == EXCITATION_TOPIC
