"""A fleet unit: its name and unit profile, as a small picklable task argument (no ROS).

Tasks get the profile's *path* and its content hash, and load it on the worker with
``gt_unit.profile.load_profile`` (cached per process): the cluster shares the filesystem, the profile is
the only place that knows which column is which signal (DESIGN.md), and the hash keys the results (an
edited profile recomputes).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from gt_unit.profile import ProfileError, UnitProfile, load_profile

__all__ = ["FleetUnit", "ProfileError", "load_unit"]


@dataclass(frozen=True)
class FleetUnit:
    name: str
    profile_path: str
    profile_sha: str

    def profile(self) -> UnitProfile:
        return _load(self.profile_path, self.profile_sha)

    def config_doc(self) -> dict:
        return {"profile_sha256": self.profile_sha}


@lru_cache(maxsize=64)
def _load(path: str, sha: str) -> UnitProfile:
    p = Path(path)
    try:
        now = hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise ProfileError(f"cannot read profile {p}: {exc}") from exc
    if now != sha:
        raise ProfileError(f"{p} changed while the job ran")
    prof = load_profile(p)
    prof.require_chapter3()
    return prof


def load_unit(path: str | Path, name: str) -> FleetUnit:
    """Check the profile here (ProfileError with the reason) and describe it for the tasks."""
    p = Path(path)
    try:
        sha = hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise ProfileError(f"cannot read profile {p}: {exc}") from exc
    unit = FleetUnit(name, str(p.resolve()), sha)
    unit.profile()
    return unit
