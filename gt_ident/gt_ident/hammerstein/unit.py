"""Chapter 3 of one unit: its known loop and its HammersteinConfig, read from the unit profile (no ROS).

The profile holds names and numbers; what they mean for chapter 3 is decided here: K(q) (3.4) and the
valve map f0, f0' (3.1) make the `KnownLoop`, and ``identification.model`` overrides the fields of
`HammersteinConfig` (with u_range the valve map's domain). An override HammersteinConfig refuses is a
`ProfileError` naming the profile and the key.
"""
from __future__ import annotations

from dataclasses import fields

from gt_ident.hammerstein.fit import HammersteinConfig
from gt_ident.hammerstein.model import IdentificationError, KnownLoop
from gt_unit.profile import ProfileError, UnitProfile

__all__ = ["hammerstein_config", "known_loop"]

#: HammersteinConfig fields a profile may not set (they come from the valve map or are fixed by the method).
NOT_FROM_PROFILE = frozenset({"u_range", "excited_quantiles"})


def known_loop(profile: UnitProfile) -> KnownLoop:
    """The unit's K(q) (3.4) and f0, f0' (3.1)."""
    return KnownLoop(num=profile.controller.num.copy(), den=profile.controller.den.copy(),
                     f0=profile.valve_map.f0, df0=profile.valve_map.df0)


def hammerstein_config(profile: UnitProfile) -> HammersteinConfig:
    """`HammersteinConfig` with the profile's ``identification.model`` overrides and u_range = the valve
    map's domain; ProfileError (naming the file and the key) for an override it cannot take."""
    model = dict(profile.identification.model)
    allowed = {f.name for f in fields(HammersteinConfig)} - NOT_FROM_PROFILE
    unknown = sorted(set(model) - allowed)
    if unknown:
        raise ProfileError(f"{profile.source}: identification.model: unknown key(s) {unknown} "
                           f"(allowed: {sorted(allowed)})")
    try:
        return HammersteinConfig(**model, u_range=profile.valve_map.u_range)
    except (IdentificationError, TypeError) as exc:
        raise ProfileError(f"{profile.source}: identification.model: {exc}") from None
