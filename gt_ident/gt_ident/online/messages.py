"""What the ident node publishes, as plain fields (no ROS): the HammersteinModel and ValveHealth message
fields of a window result, the trend fields of its prognosis and the /diagnostics key-values of the valve.

The node sets each key of these dicts on its message (every key a field of it, every value of the field's
type), so the contents are tested without a ROS graph and shared with whatever else renders them.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from gt_ident.online.monitor import ERROR, OK, WARN
from gt_ident.online.pipeline import Verdict, WindowVerdict
from gt_ident.online.prognosis import DAY_S, HealthSample, Prognosis

__all__ = ["CONE_POINTS", "TREND_KEYS", "VERDICT_CODES", "diagnostic_values", "health_fields", "health_values",
           "model_fields",
           "trend_fields", "trend_values", "with_trend_warning"]

#: /diagnostics keys of the valve-health trend (`trend_values`).
TREND_KEYS = ("trend", "crossing_in_days", "crossing_interval_days", "trend_rate_per_day", "trend_windows",
              "trend_resets")
#: Points of the forecast cone in a ValveHealth message.
CONE_POINTS = 60
#: ValveHealth.verdict of each verdict (VERDICT_HEALTHY, VERDICT_FAULT, VERDICT_NO_BASELINE, VERDICT_INVALID).
VERDICT_CODES = {Verdict.HEALTHY: 0, Verdict.FAULT: 1, Verdict.NO_BASELINE: 2, Verdict.INVALID: 3}


def trend_fields(p: Prognosis | None, horizon_s: float, history: Sequence[HealthSample] = ()) -> dict[str, Any]:
    """The trend fields of a ValveHealth message from the prognosis of max |ΔΨ| (None: no trend; status "").

    The cone: CONE_POINTS times from the segment's first window to `Forecast.cone_end` (the last window plus
    ``horizon_s``, or the crossing interval's upper end if later, capped), empty without a fitted trend. The
    history: the windows of ``history`` from the segment's start on (all of them when it has none)."""
    nan = math.nan
    out: dict[str, Any] = dict(trend_status="", trend_reason="", trend_rate_per_day=nan, trend_rate_se_per_day=nan,
                               crossing_time=nan, crossing_lower=nan, crossing_upper=nan, trend_level=nan,
                               trend_windows=0, trend_start=nan, located_crossing_time=nan, forecast_t=[],
                               forecast_mean=[], forecast_lower=[], forecast_upper=[], history_t=[],
                               history_max_abs=[])
    if p is None:
        return out
    f = p.max_abs
    out.update(trend_status=f.status, trend_reason=f.reason, trend_rate_per_day=float(f.rate_per_day),
               trend_rate_se_per_day=float(f.rate_se_per_day), crossing_time=float(f.crossing_t),
               crossing_lower=float(f.lower_t), crossing_upper=float(f.upper_t), trend_level=float(f.level),
               trend_windows=int(f.n), trend_start=float(p.segment_start_t),
               located_crossing_time=float(p.located.crossing_t))
    seg = [s for s in sorted(history, key=lambda s: s.t) if not (s.t < p.segment_start_t)]
    out.update(history_t=[float(s.t) for s in seg], history_max_abs=[s.max_abs for s in seg])
    if f.coef and math.isfinite(f.t_first) and math.isfinite(f.t_last):
        t = np.linspace(f.t_first, f.cone_end(horizon_s), CONE_POINTS)
        mean, lo, hi = f.cone(t)
        out.update(forecast_t=t.tolist(), forecast_mean=mean.tolist(), forecast_lower=lo.tolist(),
                   forecast_upper=hi.tolist())
    return out


def _days_from(t: float, now: float) -> str:
    d = (t - now) / DAY_S
    return "inf" if math.isinf(d) else f"{d:.1f}"


def trend_values(p: Prognosis | None, now: float) -> dict[str, str]:
    """/diagnostics key-values (`TREND_KEYS`) of the max |ΔΨ| trend at ``now`` [s, the samples' epoch]:
    the status and its reason, days until the crossing and its interval (negative: in the past), the rate ±
    its standard error, the windows in the trend and the cleanings detected ("" each without a trend)."""
    if p is None:
        return dict.fromkeys(TREND_KEYS, "")
    f = p.max_abs
    fin = math.isfinite
    resets = f"{len(p.resets)}" + (" (+1 unconfirmed)" if fin(p.pending_reset_t) else "")
    return {"trend": f"{f.status}: {f.reason}",
            "crossing_in_days": _days_from(f.crossing_t, now) if fin(f.crossing_t) else "",
            "crossing_interval_days": (f"{_days_from(f.lower_t, now)} .. {_days_from(f.upper_t, now)} "
                                       f"({100 * f.level:g} %)" if fin(f.lower_t) else ""),
            "trend_rate_per_day": (f"{f.rate_per_day:+.3e} +- {f.rate_se_per_day:.1e}" if fin(f.rate_per_day)
                                   else ""),
            "trend_windows": str(f.n), "trend_resets": resets}


def with_trend_warning(level: bytes, message: str, warning: str) -> tuple[bytes, str]:
    """The /diagnostics level and message with the trend's warning (`Prognosis.warning`, "" for none): an OK
    status becomes WARN with the warning, a WARN adds it to its message, an ERROR (a fault) stays as it is."""
    if not warning or level == ERROR:
        return level, message
    if level == OK:
        return WARN, warning
    return level, f"{message}; {warning}"


def model_fields(r: WindowVerdict, n_e: int) -> dict[str, Any]:
    """The HammersteinModel fields of a window with a trusted model (``n_e``: the noise model order)."""
    f = r.fit
    m = f.model
    return dict(window_start=int(r.start), window_end=int(r.end), n_a=int(m.n_a), n_b=int(m.n_b), t_d=int(m.td),
                a=[float(v) for v in m.A], b=[float(v) for v in m.b],
                rbf_centers=[float(v) for v in np.asarray(m.basis.centers)], rbf_sigma=float(m.basis.sigma),
                mu=[float(v) for v in m.mu], w_bar=float(m.basis.w_bar), n_e=int(n_e), cost=float(f.V),
                iterations=int(f.iterations), converged=bool(f.converged), fit_pct=float(r.fit_pct))


def health_fields(r: WindowVerdict, tau: float) -> dict[str, Any]:
    """The ValveHealth fields of a window (valid or not) without the trend: ΔΨ(v), u, the band, the location
    of max |ΔΨ| and the verdict (``tau``: the node's, for a window not compared)."""
    nan = math.nan
    out: dict[str, Any] = dict(window_start=int(r.start), window_end=int(r.end), tau=float(tau),
                               max_abs_delta_psi=nan, argmax_v=nan, argmax_u=nan, min_detectable=nan,
                               confidence=nan)
    h = r.health
    if h is not None:
        out.update(v=[float(x) for x in h.v], u=[float(x) for x in h.u],
                   delta_psi=[float(x) for x in h.delta_psi], band=[float(x) for x in h.band],
                   confidence=float(h.confidence), tau=float(h.tau), max_abs_delta_psi=float(h.max_abs),
                   argmax_v=float(h.argmax_v), argmax_u=float(h.argmax_u), min_detectable=float(h.min_detectable),
                   exceeds_tau=bool(h.exceeds_tau), significant=bool(h.significant))
    out.update(converged=bool(r.converged), iterations=int(r.iterations), fit_pct=float(r.fit_pct),
               verdict=VERDICT_CODES[r.verdict], reason=r.reason)
    return out


def health_values(r: WindowVerdict | None) -> dict[str, str]:
    """/diagnostics key-values of the last window's valve health: location and band."""
    h = None if r is None else r.health
    if h is None:
        return {"max_abs_delta_psi": "", "argmax_v": "", "argmax_u_pct": "", "band_at_argmax": "",
                "min_detectable": "", "z_simultaneous": "", "operating_point_shift_u_pct": "",
                "extended_cells": "", "fit_status": "" if r is None else f"{r.status} ({r.iterations} it)"}
    i = int(np.argmax(np.abs(h.delta_psi)))
    return {"max_abs_delta_psi": f"{h.max_abs:.4f}", "argmax_v": f"{h.argmax_v:.4f}",
            "argmax_u_pct": f"{h.argmax_u:.2f}", "band_at_argmax": f"{h.band[i]:.4f} ({100 * h.confidence:g} %)",
            "min_detectable": f"{h.min_detectable:.4f}", "z_simultaneous": f"{h.z_simultaneous:.3f}",
            "operating_point_shift_u_pct": f"{h.shift_u:+.2f}",
            "extended_cells": f"{h.extended_cells} of {h.v.size}", "fit_status": f"{r.status} ({r.iterations} it)"}


def diagnostic_values(monitor: Any, now: float, stats: Any, streams: dict[str, Any], extra: dict[str, Any]
                      ) -> dict[str, Any]:
    """The valve-health status's key-values: the trend (`trend_values` at ``now``), the monitor's counts, the
    window buffer's ``stats`` (`windows.BufferStats`), the last window's health; ``streams`` (the busy skips)
    and ``extra`` (plants, COBRA, outer loop, unit) as the node gives them."""
    r = monitor.last_result
    return {**trend_values(monitor.prognosis, now), "windows_done": monitor.windows_done, **streams,
            "samples": stats.rows, "gaps": stats.gaps, "rejected_nonfinite_rows": stats.rejected_nonfinite,
            "restarts": stats.restarts, "unmatched_dropped": stats.unmatched_dropped, "baseline": monitor.note,
            "carried_references": len(monitor.bridges), "last_window": "" if r is None else f"{r.start}..{r.end}",
            **health_values(r), "fit_pct": "" if r is None else f"{r.fit_pct:.1f}", **extra}
