"""The healthy valve baseline of a unit (3.6.4), made the same way everywhere (no ROS).

Two ways in, one result:

* `profile_baseline(result, profile)`: from a valid one-window result (`gt_ident.online.pipeline.refit`) --
  the live ident node's ``~/set_baseline`` and ``auto_baseline``;
* `fit_baseline(data, profile, ...)`: the first valid window of a healthy record -- ``gt-valve-health
  --baseline`` and the fleet's baseline task (``gt-fleet valve-health``).

Either way the baseline carries the fit's parameter covariance (for the confidence band), the valve-position
axis u = f0^-1(v) of the known loop inverted on the profile's valve-map range, and the profile's confidence
level, so a verdict made online, offline or on a cluster is judged against the same curve and band.
"""
from __future__ import annotations

from gt_ident.data import DataWindow, UnitData, hammerstein_windows
from gt_ident.hammerstein.model import IdentificationError, KnownLoop
from gt_ident.hammerstein.valve_health import ValveBaseline
from gt_ident.online.pipeline import WindowVerdict, baseline_from, bridge_from, refit
from gt_ident.profile import UnitProfile

__all__ = ["fit_baseline", "profile_baseline", "profile_bridge"]


def profile_baseline(result: WindowVerdict, profile: UnitProfile, tau: float | None = None,
                     loop: KnownLoop | None = None) -> ValveBaseline:
    """The healthy baseline of a valid window result as the unit profile describes the unit: ``tau``
    (default the profile's ``identification.tau``), the f0 axis of ``loop`` (default the profile's known
    loop) on the valve map's u range, the profile's confidence. IdentificationError for a window without
    a valid model."""
    loop = profile.known_loop() if loop is None else loop
    return baseline_from(result, profile.identification.tau if tau is None else tau, loop,
                         u_range=profile.valve_map.u_range, confidence=profile.identification.confidence)


def profile_bridge(previous: WindowVerdict, new: WindowVerdict, profile: UnitProfile, tau: float | None = None,
                   loop: KnownLoop | None = None) -> ValveBaseline:
    """The reference of ``new``'s outer-loop condition carried over from ``previous`` (`bridge_from`), made
    as `profile_baseline` makes a baseline (tau, f0 axis, u range, confidence of the profile)."""
    loop = profile.known_loop() if loop is None else loop
    return bridge_from(previous, new, profile.identification.tau if tau is None else tau, loop,
                       u_range=profile.valve_map.u_range, confidence=profile.identification.confidence)


def fit_baseline(data: UnitData, profile: UnitProfile, length: int, hop: int, tau: float,
                 validate_fraction: float) -> tuple[ValveBaseline, WindowVerdict, DataWindow]:
    """The first valid window of healthy data -> (ValveBaseline, its WindowVerdict, its DataWindow).

    Windows of ``length`` samples every ``hop`` (`gt_ident.data.hammerstein_windows`: never across a gap)
    go through the live node's one-window pipeline (`refit`, no baseline); IdentificationError with the
    first reasons when none gives a valid model."""
    loop, cfg = profile.known_loop(), profile.hammerstein_config()
    reasons = []
    for dw in hammerstein_windows(data, profile, length, hop):
        res = refit(dw.window, profile.sample_period_s, loop, cfg, None, validate_fraction)
        if res.fit is not None:
            return profile_baseline(res, profile, tau, loop), res, dw
        reasons.append(f"t {dw.t_start:.6g}..{dw.t_end:.6g} s: {res.reason}")
    if not reasons:
        reasons.append(f"no gap-free stretch of {length} samples (longest {data.longest_segment})")
    raise IdentificationError(f"{data.source}: no valid baseline window: " + "; ".join(reasons[:5]))
