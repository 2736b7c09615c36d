"""The ident node's fit jobs without the node (no ROS): one chapter-3 window to its verdict and one COBRA
experiment window to the plant it may publish, each run through ``call`` (the node's fit worker process,
`online.worker.FitWorker.call`; any ``call(fn, *args)`` runs here too)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable, Sequence

import numpy as np

from gt_ident.cobra import IdentSettings
from gt_ident.hammerstein import HammersteinConfig, IdentificationError, OuterFuelPath, known_loop
from gt_ident.online.pipeline import (BaselineSet, Verdict, WindowVerdict, identify_plant_fields, plant_refusal,
                                      refit)
from gt_ident.windows import Window
from gt_unit.profile import UnitProfile, load_profile

__all__ = ["PlantOutcome", "plant_job", "refit_by_profile", "window_job"]

Call = Callable[..., Any]


@lru_cache(maxsize=4)
def _profile_at(path: str) -> UnitProfile:
    return load_profile(path)


def refit_by_profile(window: Any, dt: float, profile_path: str, cfg: Any, baseline: Any,
                     validate_fraction: float, outer: tuple = ()) -> Any:
    """`gt_ident.online.refit` with the KnownLoop (K(q), f0, f0') of the profile at ``profile_path`` and
    the outer-loop controllers ``outer`` (`hammerstein.outer_loop.OuterFuelPath`) published around the window.

    For the node's fit worker process: a profile's f0 / f0' are closures that do not pickle, so the
    worker reads the profile itself (once per path) instead of receiving the loop."""
    return refit(window, dt, known_loop(_profile_at(str(profile_path))), cfg, baseline, validate_fraction,
                 outer=outer)


def window_job(call: Call, w: Window, dt: float, profile: UnitProfile, cfg: HammersteinConfig,
               base: BaselineSet | None, validate_fraction: float, outer: Sequence[OuterFuelPath]) -> WindowVerdict:
    """`refit_by_profile` of one window; INVALID with the reason when the stream's period is not the profile's
    (K(q) is given at it), the fit refuses the data, or the call failed (a window never ends the worker)."""
    prof_dt = profile.sample_period_s
    try:
        if abs(dt - prof_dt) > 1e-6 * prof_dt:
            raise IdentificationError(f"stream sample period {dt:g} s differs from the profile's "
                                      f"sample_period_s {prof_dt:g} s (K(q) is given at it)")
        return call(refit_by_profile, w, dt, profile.source, cfg, base, validate_fraction, tuple(outer))
    except IdentificationError as exc:
        return WindowVerdict(w.start, w.end, Verdict.INVALID, str(exc), None, None, math.nan, 0.0)
    except Exception as exc:  # never let one window kill the node; say why
        return WindowVerdict(w.start, w.end, Verdict.INVALID, f"refit failed: {exc!r}", None, None, math.nan, 0.0)


@dataclass(frozen=True)
class PlantOutcome:
    """A COBRA window's outcome: the GeneralizedPlant fields to publish (None: nothing), its load bin (None:
    outside the operating range) and what to say (a warning unless ``fields``)."""

    fields: dict | None
    load_bin: float | None
    note: str


def plant_job(call: Call, w: Window, dt: float, profile: UnitProfile, order: int, min_fit_pct: float) -> PlantOutcome:
    """Identify the plant of one whole 5.4 experiment window at its load bin; not published when the load is
    outside the profile's operating range, the identification fails, or `plant_refusal` says why."""
    load = float(np.mean(w["load_fraction"]))
    bin_ = profile.load_bin(load)
    if bin_ is None:
        lo, hi = profile.operating_range
        return PlantOutcome(None, None, f"window from sample {w.start}: load {load:.3f} outside the operating "
                                        f"range [{lo:g}, {hi:g}] of the profile; no model")
    try:
        fields = call(identify_plant_fields, w, dt, IdentSettings(order=int(order)))
    except Exception as exc:  # CobraError/GeneralizedPlantError (ValueError) or a dead worker: say why
        return PlantOutcome(None, bin_, f"window from sample {w.start} (load bin {bin_:.2f}): no model: {exc}")
    why = plant_refusal(fields, min_fit_pct)
    if why:
        return PlantOutcome(None, bin_, f"window from sample {w.start} (load bin {bin_:.2f}): {why}; not published")
    fit = ", ".join(f"{f:.1f}" for f in fields["fit_pct"])
    return PlantOutcome(fields, bin_, f"load bin {bin_:.2f}: G_l published (n={fields['n_x']}, fit {fit} %)")
