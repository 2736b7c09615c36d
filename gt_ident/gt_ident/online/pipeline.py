"""Online valve-health pipeline for one identification window (no ROS).

window (TurbineSignals + Excitation columns) -> ClosedLoopData -> `fit_hammerstein` (chapter 3)
-> validation fit -> ΔΨ against the healthy baseline (3.6.4) -> a `WindowVerdict`.

Nothing here ever returns a model from a window that failed: the verdict is INVALID and the reason
says why (too short, unexciting, non-finite, u outside the grid, unstable estimate, LM not
converged, validation fit poor, ...).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from enum import Enum
from typing import Sequence, Union

import numpy as np

from gt_ident.cobra import CobraError, IdentSettings, identify_generalized_plant, signals_from_record
from gt_ident.hammerstein import (ClosedLoopData, HammersteinConfig, HammersteinFit, IdentificationError, KnownLoop,
                                  OuterFuelPath, ValveBaseline, ValveHealth, bridge_baseline, combined_loop, compare,
                                  excitation_rank_ok, fit_hammerstein, lti_violation, make_baseline, predict,
                                  reference_input, vigv_limited_share)
from gt_ident.windows import Window

#: Columns the node puts in a window, in this order (TurbineSignals first, then Excitation and the
#: outer-loop fuel command applied at that sample, 0 without an outer loop).
SIGNAL_COLUMNS = ("n_gp", "speed_ref", "fuel_demand", "load_fraction")
EXCITATION_COLUMNS = ("r_e", "u_e1", "outer_fuel")
#: Optional column after them: 1 where the outer-loop command applied at that sample came from an ACTIVE loop
#: (its feedback on the speed), 0 where it was a bypass / fallback ramp (an open-loop known input).
OUTER_MODE_COLUMN = "outer_mode"
#: Optional column: the outer-loop VIGV command applied at that sample [deg] (checked against its limits
#: while the loop is ACTIVE, `lti_violation`).
OUTER_VIGV_COLUMN = "outer_vigv"


class Verdict(str, Enum):
    HEALTHY = "healthy"
    FAULT = "fault"
    NO_BASELINE = "no_baseline"
    INVALID = "invalid"


@dataclass(frozen=True)
class WindowVerdict:
    """Outcome of one window. ``status``/``iterations`` describe the LM ("converged" by (3.37),
    "stalled", "max_iter"; "" if no fit was attempted), ``warnings`` what the data checks noticed."""

    start: int
    end: int
    verdict: Verdict
    reason: str
    fit: HammersteinFit | None        # None when no trusted model came out of the window
    health: ValveHealth | None        # None unless compared with a baseline
    fit_pct: float                    # validation fit of the second half [%], NaN if not validated
    seconds: float                    # wall time of the refit
    status: str = ""
    iterations: int = 0
    warnings: tuple[str, ...] = ()
    outer_loop: str = ""              # the outer-loop condition of the window (ValveBaseline.outer_loop)

    @property
    def converged(self) -> bool:
        return self.status == "converged"


#: Validation fit below which a window's model is not trusted (INVALID) [%].
DEFAULT_MIN_FIT_PCT = 50.0


def window_data(window: Window, dt: float) -> ClosedLoopData:
    """ClosedLoopData (3.4) of a window: y = N_GP - set point, r = speed-reference excitation, u = fuel
    command, u_add = u_e1 + outer-loop fuel (what is added to the C11 output that K(q) does not produce).

    ``speed_ref`` is the reference C11 sees *including* r_e (TurbineSignals.speed_ref_pct), so with an
    ``r_e`` column the set point is speed_ref - r_e. Without one (a unit that logs only the applied
    reference) the set point is taken constant, the window median of speed_ref (as offline,
    `gt_ident.data.chapter3_columns`), and r = speed_ref - median:
    r - y = speed_ref - N_GP, the controller's error, either way. Columns ``u_e1`` / ``outer_fuel`` are
    optional (absent = 0)."""
    ref = window["speed_ref"]
    cols = window.columns
    r = window["r_e"] if "r_e" in cols else ref - float(np.median(ref))
    y = window["n_gp"] - (ref - r)
    u_add = np.zeros(ref.size)
    for name in ("u_e1", "outer_fuel"):
        if name in cols:
            u_add = u_add + window[name]
    return ClosedLoopData(r=r, y=y, u=window["fuel_demand"], dt=dt, u_add=u_add)


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """100 (1 - ||y - y_hat|| / ||y - mean(y)||)."""
    den = float(np.linalg.norm(y - np.mean(y)))
    return float("nan") if den == 0.0 else 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / den)


OUTER_LOOP_REASON = ("outer loop ACTIVE in this window: its feedback on speed is not part of the known loop "
                     "K(q) (3.4), so the closed-loop Hammerstein model would be biased; valve health is not judged")


def outer_loop_active(window: Window) -> str:
    """The reason a window is not judged when the outer loop commanded fuel in it and the window does not
    say in which mode ("" otherwise): data without the ``outer_mode`` column (e.g. an export).

    The chapter-3 predictor closes the loop with K(q) only; an ACTIVE outer loop adds a second feedback
    path (its fuel command depends on the measured speed), which, taken as a known input, biases the
    model and gave false FAULT verdicts on healthy valves (integration test with the loop ACTIVE).
    Where the mode and the controller are known, `window_model_inputs` puts it inside the known loop."""
    if ("outer_fuel" in window.columns and OUTER_MODE_COLUMN not in window.columns
            and float(np.ptp(window["outer_fuel"])) > 0.0):
        return OUTER_LOOP_REASON
    return ""


def controller_for(window: Window, outer: Sequence[OuterFuelPath]) -> OuterFuelPath:
    """The one outer-loop controller that answered every sample of the window (IdentificationError with the
    reason if it is unknown or a new design / schedule point took over inside the window)."""
    known = sorted(outer, key=lambda c: c.sample_index)
    inside = [c for c in known if window.start < c.sample_index < window.end]
    if inside:
        c = inside[0]
        raise IdentificationError(f"outer-loop controller switched at sample {c.sample_index} ({c.label}) inside "
                                  "the window: two controllers, not one LTI loop; valve health is not judged")
    before = [c for c in known if c.sample_index <= window.start]
    if not before:
        first = f" (the first one known acts from sample {known[0].sample_index})" if known else ""
        raise IdentificationError("outer loop ACTIVE in this window but the controller it ran is unknown (no "
                                  f"OuterController message for it){first}; valve health is not judged")
    return before[-1]


def window_model_inputs(window: Window, dt: float, loop: KnownLoop, outer: Sequence[OuterFuelPath] = ()
                        ) -> tuple[ClosedLoopData, KnownLoop, OuterFuelPath | None]:
    """The record and the known loop the window's predictor (3.11) uses, and the outer-loop fuel path put
    inside it (None without an ACTIVE outer loop).

    Without an ACTIVE outer loop its fuel (0, or a bypass / fallback ramp, which does not depend on the
    speed) is a known additive input (`window_data`). With the loop ACTIVE over the whole window, its fuel
    path joins the known loop (`hammerstein.outer_loop`): K on r, K - H on y, u_add = u_e1 + H (s0 - y_bar),
    once the outer-loop fuel is checked to be that LTI filter of the speed at the signals' period.
    IdentificationError says why a window cannot be judged (mode change or controller switch inside it,
    unknown controller, saturation, rate limit, another period, a command that does not follow it, the VIGV
    command at a limit)."""
    data = window_data(window, dt)
    why = outer_loop_active(window)
    if why:
        raise IdentificationError(why)
    if OUTER_MODE_COLUMN not in window.columns:
        return data, loop, None
    active = window[OUTER_MODE_COLUMN] > 0.5
    if not active.any():
        return data, loop, None
    if not active.all():
        k = int(np.flatnonzero(active != active[0])[0])
        raise IdentificationError(f"outer loop mode changed inside the window (ACTIVE at {int(active.sum())} of "
                                  f"{active.size} samples, first change at sample {window.start + k}): not one LTI "
                                  "loop; valve health is not judged")
    path = controller_for(window, outer)
    vigv = window[OUTER_VIGV_COLUMN] if OUTER_VIGV_COLUMN in window.columns else None
    why = lti_violation(path, window["n_gp"], window["outer_fuel"], dt, window.start, vigv=vigv)
    if why:
        raise IdentificationError(f"{why}; valve health is not judged")
    set_point = window["speed_ref"] - data.r
    u_add = data.u_add - window["outer_fuel"] + reference_input(path, set_point)
    inner = ClosedLoopData(r=data.r, y=data.y, u=data.u, dt=dt, u_add=u_add)
    return inner, combined_loop(loop, path), path


def _vigv_note(window: Window, path: OuterFuelPath, dt: float) -> str:
    """How much of the window the outer loop's VIGV command spent at a limit (how close to refusal it was)."""
    if OUTER_VIGV_COLUMN not in window.columns:
        return ""
    share, _ = vigv_limited_share(path, window[OUTER_VIGV_COLUMN], dt)
    return "" if math.isnan(share) else f"; VIGV command at a limit at {100 * share:.1f} % of the samples"


def condition_name(key: str) -> str:
    return f"the outer loop ACTIVE ({key})" if key else "no outer loop ACTIVE"


@dataclass(frozen=True)
class BaselineSet:
    """The healthy baseline (``root``, of the condition its record was taken under) and the references
    carried over from it to later outer-loop conditions (``bridges``, `bridge_baseline`); a window is
    compared with the one of its own condition."""

    root: ValveBaseline
    bridges: tuple[ValveBaseline, ...] = ()

    def for_condition(self, key: str) -> ValveBaseline:
        if self.root.outer_loop == key:
            return self.root
        for b in reversed(self.bridges):
            if b.outer_loop == key:
                return b
        return self.root


Baselines = Union[ValveBaseline, BaselineSet]


def baseline_mismatch(baseline: ValveBaseline, key: str) -> str:
    """Why a window taken under outer-loop condition ``key`` is not compared with ``baseline`` ("" if it is):
    the plant seen from the valve differs between conditions (the outer loop's VIGV command also feeds the
    speed back; on gt_sim a bypass baseline puts ACTIVE windows at max |dPsi| ~ 0.028 > tau on a healthy
    valve), so dPsi would be biased."""
    if baseline.outer_loop == key:
        return ""
    return (f"baseline taken with {condition_name(baseline.outer_loop)}, this window with {condition_name(key)}: "
            "the plant seen from the valve differs (the outer loop also moves the VIGV), dPsi would be biased; "
            "set a baseline under this condition (~/set_baseline)")


def _invalid(window: Window, reason: str, t0: float, **kw) -> WindowVerdict:
    return WindowVerdict(window.start, window.end, Verdict.INVALID, reason, None, None,
                         kw.pop("fit_pct", float("nan")), time.perf_counter() - t0, **kw)


def _trust(fit: HammersteinFit, fit_pct: float, cfg: HammersteinConfig, min_fit_pct: float) -> str:
    """Why the window's model cannot be trusted ("" if it can)."""
    if fit.status != "converged":
        what = "stalled (no step lowers V^N)" if fit.status == "stalled" else f"reached the cap of {cfg.max_iter}"
        return f"LM did not converge by (3.37): {what} after {fit.iterations} iterations"
    if np.isfinite(fit_pct) and fit_pct < min_fit_pct:
        return f"validation fit {fit_pct:.1f} % < {min_fit_pct:g} %"
    return ""


def _shift_note(h: ValveHealth) -> str:
    """The operating-point shift against the baseline, when the comparison went past its range."""
    if not h.extended_cells:
        return ""
    du = f" ({h.shift_u:+.2f} % valve command)" if np.isfinite(h.shift_u) else ""
    return (f"; operating point moved by {h.shift_w:+.4f} in f0(u){du} from the baseline's, healthy reference "
            f"continued over {h.extended_cells} of {h.v.size} cells (at the same load a fouled valve needs more command)")


def _health_reason(h: ValveHealth) -> tuple[Verdict, str]:
    """The verdict of a comparison in words: the largest |dPsi|, where, and against which band. The verdict's band
    is the simultaneous one over the judged cells (`gt_ident.hammerstein.valve_health`); a largest |dPsi| in a
    cell that is not judged (too few of the window's data beyond it) says so."""
    a = np.abs(np.asarray(h.delta_psi, dtype=float))
    judged = np.ones(a.size, dtype=bool) if h.judged is None else np.asarray(h.judged, dtype=bool)
    sim = h.z_simultaneous * np.asarray(h.std, dtype=float)
    shift = _shift_note(h)

    def at(i: int) -> str:
        return f"at w = {h.v[i]:.4f} (u = {h.u[i]:.2f} %)"

    def band(i: int) -> str:
        return f"simultaneous {100 * h.confidence:g} % band +-{sim[i]:.4f}"

    i = int(np.argmax(a))
    lo_u, hi_u = h.judged_range_u
    unjudged = (f" (not judged: fewer than {100 * h.judged_tail:g} % of the window's data beyond it; judged "
                f"u = {lo_u:.2f}..{hi_u:.2f} %)")
    if h.contaminated:
        hit = judged & (a >= h.tau) & (a > sim)
        j = int(np.flatnonzero(hit)[np.argmax(a[hit])])
        if j == i:
            return Verdict.FAULT, f"max |dPsi| {h.max_abs:.4f} >= tau {h.tau:g} {at(i)}, outside the {band(i)}{shift}"
        return Verdict.FAULT, (f"|dPsi| {a[j]:.4f} >= tau {h.tau:g} {at(j)}, outside the {band(j)}; max |dPsi| "
                               f"{h.max_abs:.4f} {at(i)}{'' if judged[i] else unjudged}{shift}")
    if h.exceeds_tau:
        if not judged[i]:
            return Verdict.HEALTHY, f"max |dPsi| {h.max_abs:.4f} >= tau {h.tau:g} {at(i)}{unjudged}{shift}"
        return Verdict.HEALTHY, (f"max |dPsi| {h.max_abs:.4f} >= tau {h.tau:g} {at(i)} but inside the {band(i)}: "
                                 f"not significant{shift}")
    return Verdict.HEALTHY, (f"max |dPsi| {h.max_abs:.4f} < tau {h.tau:g} {at(i)}; smallest detectable "
                             f"{h.min_detectable:.4f}{shift}")


def refit(window: Window, dt: float, loop: KnownLoop, cfg: HammersteinConfig,
          baseline: Baselines | None, validate_fraction: float = 0.25, *,
          min_fit_pct: float = DEFAULT_MIN_FIT_PCT, outer: Sequence[OuterFuelPath] = ()) -> WindowVerdict:
    """Identify on the first part of the window, validate on the rest, compare with the baseline.
    INVALID (with the reason) when the data are unusable, the outer loop cannot be put in the known loop
    (`window_model_inputs`; ``outer`` = the outer-loop controllers published around the window), the LM
    did not converge by (3.37), or the validation fit is below ``min_fit_pct``; otherwise FAULT / HEALTHY
    per :func:`gt_ident.hammerstein.compare` (|Delta Psi| >= tau and outside the band), or NO_BASELINE.
    With a `BaselineSet` the window is compared with the reference of its own outer-loop condition."""
    t0 = time.perf_counter()
    key, note = "", ""
    try:
        data, loop, path = window_model_inputs(window, dt, loop, outer)
        if path is not None:
            key, note = path.fingerprint, f"outer loop ACTIVE inside the known loop ({path.label}{_vigv_note(window, path, dt)})"
        n_val = int(round(validate_fraction * data.N))
        ident, val = data.split(data.N - n_val) if n_val >= 50 else (data, None)
        fit = fit_hammerstein(ident, loop, cfg)
        fit_pct = float("nan")
        if val is not None:
            traj = predict(fit.model, loop, val)
            fit_pct = fit_percent(val.y, traj.y)
        info = dict(status=fit.status, iterations=fit.iterations, warnings=fit.warnings)
        why = _trust(fit, fit_pct, cfg, min_fit_pct)
        if why:
            return _invalid(window, why, t0, fit_pct=fit_pct, **info)
        info["outer_loop"] = key
        if isinstance(baseline, BaselineSet):
            baseline = baseline.for_condition(key)
        if baseline is not None and baseline_mismatch(baseline, key):   # a trusted model, not comparable
            return WindowVerdict(window.start, window.end, Verdict.INVALID, baseline_mismatch(baseline, key), fit,
                                 None, fit_pct, time.perf_counter() - t0, **info)
        if baseline is None:   # NO_BASELINE promises a window a baseline can be set from (3.6.4: H2 gain, band)
            try:
                make_baseline(fit.model, covariance=fit.covariance, f0=loop.f0, u_range=cfg.u_range or (0.0, 100.0))
            except IdentificationError as exc:
                raise IdentificationError(f"no baseline can be set from this window: {exc}") from exc
        health = (compare(fit.model, baseline, covariance=fit.covariance, f0=loop.f0,
                          u_range=cfg.u_range or (0.0, 100.0)) if baseline is not None else None)
    except IdentificationError as exc:
        return _invalid(window, str(exc), t0)
    if health is None:
        verdict, reason = Verdict.NO_BASELINE, "no healthy baseline set"
    else:
        verdict, reason = _health_reason(health)
        reason += _bridge_note(baseline)
    if note:
        reason = f"{reason}; {note}"
    return WindowVerdict(window.start, window.end, verdict, reason, fit, health, fit_pct,
                         time.perf_counter() - t0, **info)


def _bridge_note(baseline: ValveBaseline) -> str:
    if not baseline.bridged_from and baseline.carried_max == 0.0:
        return ""
    return (f"; reference carried over from {condition_name(baseline.bridged_from)} (carried max |dPsi| "
            f"{baseline.carried_max:.4f}, scale {baseline.carried_scale:.3f})")


def bridge_from(previous: WindowVerdict, new: WindowVerdict, tau: float, loop: KnownLoop | None = None,
                **kw) -> ValveBaseline:
    """The reference of ``new``'s outer-loop condition carried over from ``previous`` (the last window
    compared under another condition, `bridge_baseline`); ``kw`` (``u_range``, ``confidence``) go to it.
    IdentificationError when ``new`` has no trusted model or ``previous`` was not compared."""
    if new.fit is None:
        raise IdentificationError(f"window {new.start}..{new.end} has no valid model: {new.reason}")
    if previous.health is None:
        raise IdentificationError(f"window {previous.start}..{previous.end} was not compared with a baseline")
    return bridge_baseline(new.fit.model, previous.health, tau=tau, covariance=new.fit.covariance,
                           f0=None if loop is None else loop.f0, outer_loop=new.outer_loop,
                           bridged_from=previous.outer_loop, **kw)


def carry_refusal(last: WindowVerdict | None, new: WindowVerdict, sample_period_s: float, max_gap_s: float,
                  gap_s: float | None = None) -> str:
    """Why the reference of ``new``'s condition is not carried over from ``last`` (the last judged window; ""
    if it may be): none judged yet, or a gap above ``max_gap_s`` (0: never carry), across which the valve may
    have changed unseen. Then nothing is judged under that condition until a baseline is set there, and the
    reason says so. The gap is ``gap_s`` when given (the data's own times), else the sample indices between
    the windows times ``sample_period_s``."""
    if last is None:
        return "no window judged under an earlier condition to carry the reference from"
    if gap_s is None:
        gap_s = max(0, new.start - last.end) * sample_period_s
    if gap_s > max_gap_s or max_gap_s <= 0.0:
        return (f"the last judged window ({last.start}..{last.end}) ended {gap_s:.0f} s before this one "
                f"(> bridge_max_gap_s {max_gap_s:g} s): reference not carried over; the valve is not monitored "
                f"under this condition until a baseline is set (~/set_baseline)")
    return ""


def rejudge(result: WindowVerdict, baseline: ValveBaseline, loop: KnownLoop | None,
            cfg: HammersteinConfig) -> WindowVerdict:
    """A window with a trusted model compared again, with ``baseline`` (e.g. the reference just carried over
    to its condition; ``loop`` None: no valve-position axis); INVALID with the reason if the comparison fails."""
    if result.fit is None:
        return result
    why = baseline_mismatch(baseline, result.outer_loop)
    if why:
        return replace(result, verdict=Verdict.INVALID, reason=why, health=None)
    try:
        health = compare(result.fit.model, baseline, covariance=result.fit.covariance,
                         f0=None if loop is None else loop.f0, u_range=cfg.u_range or (0.0, 100.0))
    except IdentificationError as exc:
        return replace(result, verdict=Verdict.INVALID, reason=str(exc), health=None)
    verdict, reason = _health_reason(health)
    if result.outer_loop:
        reason += f"; outer loop ACTIVE inside the known loop ({result.outer_loop})"
    return replace(result, verdict=verdict, reason=reason + _bridge_note(baseline), health=health)


def excitation_precheck(window: Window, cfg: HammersteinConfig, validate_fraction: float = 0.25) -> str | None:
    """Why `refit` cannot identify this window, or None: a screen for a tiny fraction of a fit's cost.

    Archives are mostly steady operation, which no method can identify (3.6.1 needs the i.i.d.
    excitation r_e / u_e1). The screen applies, to the identification part of the window that
    `refit` would fit, the same data conditions `fit_hammerstein` checks first (enough samples for
    the parameters, u inside f0's domain, excitation persistently exciting of order
    n_a + n_b + 2 n_e + 1), so a window it refuses is one the fit would refuse too; it never
    builds the regressor or runs the predictor (O(N n_lags^2) against the fit's O(N p) per
    Levenberg-Marquardt step).
    """
    r, u_add, u = window["r_e"], window["u_e1"], window["fuel_demand"]
    n = r.shape[0]
    n_val = int(round(validate_fraction * n))
    n_id = n - n_val if n_val >= 50 else n
    r, u_add, u = r[:n_id], u_add[:n_id], u[:n_id]
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(u_add)) and np.all(np.isfinite(u))):
        return "non-finite samples in the window"
    if not (np.any(r != r[0]) or np.any(u_add != u_add[0])):
        return "no excitation: r_e and u_e1 constant over the window (steady operation)"
    na0, nb0 = cfg.n_a + cfg.n_e, cfg.n_b + cfg.n_e
    n_min = max(200, cfg.min_samples_per_param * (na0 + (nb0 + 1) * cfg.M))
    if n_id < n_min:
        return f"record too short: {n_id} samples, need >= {n_min}"
    if cfg.u_range is not None and (u.min() < cfg.u_range[0] or u.max() > cfg.u_range[1]):
        return f"u spans [{u.min():.4g}, {u.max():.4g}], outside f0's domain {cfg.u_range}"
    n_lags = na0 + nb0 + 1
    if not any(excitation_rank_ok(x, n_lags) for x in (r, u_add, r + u_add)):
        return f"no excitation: not persistently exciting of order {n_lags}"
    return None


def screened_refit(window: Window, dt: float, loop: KnownLoop, cfg: HammersteinConfig,
                   baseline: ValveBaseline | None, validate_fraction: float = 0.25, *,
                   outer: Sequence[OuterFuelPath] = ()) -> WindowVerdict:
    """`refit` behind `excitation_precheck`: a window the screen refuses is INVALID with its reason
    (``fit`` None, as `refit` would say), without paying for a fit."""
    t0 = time.perf_counter()
    why = excitation_precheck(window, cfg, validate_fraction)
    if why is not None:
        return _invalid(window, f"skipped: {why}", t0)
    return refit(window, dt, loop, cfg, baseline, validate_fraction, outer=outer)


def baseline_from(result: WindowVerdict, tau: float, loop: KnownLoop | None = None, **kw) -> ValveBaseline:
    """A healthy baseline from a valid window result, with its fit's covariance (for the band) and
    the valve-position axis if ``loop`` is given (raises IdentificationError otherwise); ``kw``
    (``u_range``, ``confidence``) go to `make_baseline`. With a unit profile use
    `gt_ident.online.baseline.profile_baseline`, which takes them from the profile."""
    if result.fit is None:
        raise IdentificationError(f"window {result.start}..{result.end} has no valid model: {result.reason}")
    return make_baseline(result.fit.model, tau=tau, covariance=result.fit.covariance,
                         f0=None if loop is None else loop.f0, outer_loop=result.outer_loop, **kw)


# -- COBRA per operating-load bin (chapter 5.2) -------------------------------------------------------
#: Columns of the COBRA window (TurbineSignals first, then Excitation incl. its "active" flag).
COBRA_SIGNAL_COLUMNS = ("n_gp", "speed_ref", "t5", "t5_ref", "p2", "fuel_demand", "vigv_cmd", "load_power",
                        "load_fraction")
COBRA_EXCITATION_COLUMNS = ("omega_d", "u_e1", "u_e2", "r_e", "active")


def load_bin(load_fraction: float, width: float = 0.1) -> float:
    """The operating-load bin of a window (bins centred on 0.4, 0.5, ... for width 0.1)."""
    return round(round(load_fraction / width) * width, 6)


def identify_plant_window(window: Window, dt: float, settings=None):
    """COBRA generalized plant G_l from one window of a running 5.4 experiment.

    Raises CobraError / GeneralizedPlantError (both ValueError) when the window is not a whole
    identification experiment (excitation off for part of it, no load or control excitation) or the
    data are unusable; never returns a model then.
    """
    from types import SimpleNamespace

    if not np.all(window["active"] > 0.5):
        raise CobraError("identification experiment not running over the whole window")
    for name in ("omega_d", "u_e1", "u_e2"):
        if np.ptp(window[name]) == 0.0:
            raise CobraError(f"no excitation on {name}: COBRA needs load and both control excitations")
    cols = {c: window[c] for c in window.columns}
    if "r_e" in cols:   # z1 is the error from the set point: speed_ref (TurbineSignals) includes r_e
        cols["speed_ref"] = cols["speed_ref"] - cols["r_e"]
    rec = SimpleNamespace(dt=dt, k=np.arange(window.start, window.end + 1), **cols)
    return identify_generalized_plant(signals_from_record(rec), settings or IdentSettings())


def identify_plant_fields(window: Window, dt: float, settings=None) -> dict:
    """`identify_plant_window` as the GeneralizedPlant message fields (picklable: for the fit worker)."""
    return identify_plant_window(window, dt, settings).message_fields()


#: Validation fit (per output, on the held-out half of the COBRA window) below which an identified plant is
#: not published [%]. gt_sim's 5.4 experiments give 60-76 % at 0.1 s; a window the experiment did not excite
#: (its tail, steady operation) gives ~0 % or less, and gt_control designed on such a plant drove its fuel
#: command between its +-5 % limits for hours (24 h soak).
DEFAULT_MIN_PLANT_FIT_PCT = 40.0


def plant_refusal(fields: dict, min_fit_pct: float = DEFAULT_MIN_PLANT_FIT_PCT) -> str:
    """Why an identified plant (`identify_plant_fields`) must not reach the controller, or "": unstable, or a
    validation fit below ``min_fit_pct`` on some output (or not finite)."""
    if not fields.get("stable", False):
        return f"identified model unstable (max |eig| {float(fields.get('max_abs_eig', float('nan'))):.3f})"
    fits = np.asarray(fields.get("fit_pct", []), dtype=float)
    if fits.size == 0 or not np.all(np.isfinite(fits)):
        return "no finite validation fit"
    worst = int(np.argmin(fits))
    if fits[worst] < min_fit_pct:
        return (f"validation fit of output {worst + 1} is {fits[worst]:.1f} % < {min_fit_pct:g} % (cobra_min_fit_pct): "
                "the window was not an informative 5.4 experiment")
    return ""
