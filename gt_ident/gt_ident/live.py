"""The live node's fit worker entry: refit a window by the unit profile's path (no ROS).

A profile's f0 / f0' are closures that do not pickle, so the ident node's fit worker process receives the
profile's path and reads the profile itself, once per path.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any

from gt_ident.hammerstein import known_loop
from gt_unit.profile import UnitProfile, load_profile

__all__ = ["refit_by_profile"]


@lru_cache(maxsize=4)
def _profile_at(path: str) -> UnitProfile:
    return load_profile(path)


def refit_by_profile(window: Any, dt: float, profile_path: str, cfg: Any, baseline: Any,
                     validate_fraction: float, outer: tuple = ()) -> Any:
    """`gt_ident.online.refit` with the KnownLoop (K(q), f0, f0') of the profile at ``profile_path`` and
    the outer-loop controllers ``outer`` (`hammerstein.outer_loop.OuterFuelPath`) published around the window.

    For the node's fit worker process: a profile's f0 / f0' are closures that do not pickle, so the
    worker reads the profile itself (once per path) instead of receiving the loop."""
    from gt_ident.online import refit

    return refit(window, dt, known_loop(_profile_at(str(profile_path))), cfg, baseline, validate_fraction,
                 outer=outer)
