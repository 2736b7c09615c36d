"""The valve-health prognosis as the offline tools show it: JSON, a text summary, a figure, a fleet ranking.

`gt-valve-health` and `gt-fleet valve-health` both call `valve_trend` (judged windows -> `prognose`) and
render its result with the functions here, so a unit's prognosis reads the same from either tool. The
policy (trend, crossing interval, cleanings, warning) is `gt_ident.online.prognosis`; this module only
collects the windows and formats what it says. No ROS; matplotlib is imported by `plot_trend` only.

JSON (`prognosis_json`): numbers, with NaN / inf as null (``upper_unbounded`` says an upper end is inf):
``status``, ``reason``, ``rate_per_day``, ``rate_se_per_day``, ``crossing_t``, ``lower_t``, ``upper_t``,
``upper_unbounded``, ``level``, ``tau``, ``windows`` (in the trend's segment), ``judged_windows`` (all),
``segment_start_t``, ``resets``, ``pending_reset_t``, ``located_v``, ``located`` {``status``,
``crossing_t``, ``lower_t``, ``upper_t``, ``upper_unbounded``}, ``as_of_t`` (the last judged window),
``horizon_days`` and ``warning`` ("" when none). Times are the data's seconds.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable

import numpy as np

from gt_ident.hammerstein import ValveHealth
from gt_ident.online.pipeline import Verdict
from gt_ident.online.prognosis import (DAY_S, Forecast, HealthSample, Prognosis, PrognosisConfig,
                                       prognose, urgency)

__all__ = ["ValveTrend", "add_prognosis_options", "format_t", "is_epoch", "judged_sample", "plot_trend", "prognosis_config",
           "prognosis_json", "rank_key", "summary_lines", "valve_trend"]

#: Times above this are taken as UNIX seconds (shown as dates), below as seconds of the data's own clock.
EPOCH_MIN_S = 1e9


@dataclass(frozen=True)
class ValveTrend:
    """One valve's judged windows (in time order), their prognosis and the configuration it used."""

    samples: tuple[HealthSample, ...]
    prognosis: Prognosis
    cfg: PrognosisConfig

    @property
    def as_of_t(self) -> float:
        return self.samples[-1].t if self.samples else math.nan

    @property
    def warning(self) -> str:
        return self.prognosis.warning(self.as_of_t, self.cfg.horizon_s) if self.samples else ""


def judged_sample(t: float, verdict: Verdict | str, health: ValveHealth | None) -> HealthSample | None:
    """`HealthSample.of_window` for the tools' verdicts (a `Verdict` or its value, any case)."""
    return HealthSample.of_window(t, str(getattr(verdict, "value", verdict)).lower(), health)


def valve_trend(samples: Iterable[HealthSample], cfg: PrognosisConfig) -> ValveTrend:
    """The prognosis of one valve from its judged windows (any order; one valve = one series)."""
    ordered = tuple(sorted(samples, key=lambda s: s.t))
    return ValveTrend(ordered, prognose(ordered, cfg), cfg)


# -- options -------------------------------------------------------------------------------------------
def add_prognosis_options(ap: argparse.ArgumentParser) -> None:
    """``--level`` and ``--horizon-days``, with `PrognosisConfig`'s defaults (the same for every tool)."""
    d = PrognosisConfig()
    ap.add_argument("--level", type=float, default=d.level,
                    help=f"level of the tau-crossing interval (default {d.level:g})")
    ap.add_argument("--horizon-days", type=float, default=d.horizon_s / DAY_S,
                    help=f"warn when the crossing interval starts within this many days of the last judged "
                         f"window (default {d.horizon_s / DAY_S:g})")


def prognosis_config(args: argparse.Namespace) -> PrognosisConfig:
    """The configuration of the options (ValueError with the reason on bad values)."""
    if not math.isfinite(args.horizon_days):
        raise ValueError(f"--horizon-days must be a finite number of days, got {args.horizon_days}")
    try:
        return PrognosisConfig(level=args.level, horizon_s=args.horizon_days * DAY_S)
    except ValueError as exc:
        raise ValueError(f"--level {args.level:g} / --horizon-days {args.horizon_days:g}: {exc}") from None


# -- JSON ----------------------------------------------------------------------------------------------
def _num(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _interval_json(f: Forecast) -> dict:
    return {"status": f.status, "crossing_t": _num(f.crossing_t), "lower_t": _num(f.lower_t),
            "upper_t": _num(f.upper_t), "upper_unbounded": math.isinf(f.upper_t)}


def prognosis_json(trend: ValveTrend) -> dict:
    """The prognosis as plain JSON (module docstring)."""
    p, f = trend.prognosis, trend.prognosis.max_abs
    return {**_interval_json(f), "reason": f.reason, "rate_per_day": _num(f.rate_per_day),
            "rate_se_per_day": _num(f.rate_se_per_day), "level": f.level, "tau": _num(f.tau), "windows": f.n,
            "judged_windows": p.n_samples, "segment_start_t": _num(p.segment_start_t),
            "resets": [float(t) for t in p.resets], "pending_reset_t": _num(p.pending_reset_t),
            "located_v": _num(p.located_v), "located": _interval_json(p.located), "as_of_t": _num(trend.as_of_t),
            "horizon_days": trend.cfg.horizon_s / DAY_S, "warning": trend.warning}


# -- text ----------------------------------------------------------------------------------------------
def is_epoch(t: float) -> bool:
    return math.isfinite(t) and t > EPOCH_MIN_S


def format_t(t: float | None, epoch: bool) -> str:
    """A time of the data: an ISO date (UTC) for UNIX seconds, else seconds and days of the data's clock."""
    if t is None or math.isnan(t):
        return "-"
    if math.isinf(t):
        return "unbounded"
    if epoch:
        return datetime.fromtimestamp(60.0 * round(t / 60.0), tz=timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return f"t={t:.0f} s (day {t / DAY_S:.1f})"


def _crossing_text(f: Forecast, epoch: bool) -> str:
    if f.status == "forecast":
        return (f"crosses tau {f.tau:g} at {format_t(f.crossing_t, epoch)} ({100 * f.level:g} % interval "
                f"{format_t(f.lower_t, epoch)} .. {format_t(f.upper_t, epoch)})")
    if f.status == "crossed":
        return f"above tau {f.tau:g} since {format_t(f.crossing_t, epoch)}"
    return f.reason


def _rate_text(f: Forecast) -> str:
    if not math.isfinite(f.rate_per_day):
        return ""
    return f", rate {f.rate_per_day:+.3e} +- {f.rate_se_per_day:.1e} per day"


def summary_lines(trend: ValveTrend) -> list[str]:
    """The "trend:" lines printed after the window table."""
    p, f = trend.prognosis, trend.prognosis.max_abs
    epoch = is_epoch(trend.as_of_t)
    span = f" over {f.n} judged window(s) since {format_t(p.segment_start_t, epoch)}" if f.n else ""
    lines = [f"trend: max |dPsi| {f.status}{_rate_text(f)}{span}; {_crossing_text(f, epoch)}"]
    if math.isfinite(p.located_v):
        lines.append(f"trend: at w {p.located_v:.4f} (where the last window peaks) {p.located.status}"
                     f"{_rate_text(p.located)}; {_crossing_text(p.located, epoch)}")
    cleanings = ", ".join(format_t(t, epoch) for t in p.resets) or "none"
    pending = "; last window may be one, waiting for the next" if math.isfinite(p.pending_reset_t) else ""
    lines.append(f"trend: cleanings detected: {cleanings}{pending}")
    if trend.warning:
        lines.append(f"trend: WARNING: {trend.warning}")
    return lines


# -- fleet ranking -------------------------------------------------------------------------------------
def rank_key(unit: str, doc: dict) -> tuple[int, float, str]:
    """Sort key of a unit's `prognosis_json`: `prognosis.urgency`, then the unit's name."""
    return (*urgency(str(doc.get("status", "")), doc.get("crossing_t")), unit)


# -- figure --------------------------------------------------------------------------------------------
def _cone_end(trend: ValveTrend) -> float:
    return trend.prognosis.max_abs.cone_end(trend.cfg.horizon_s)


def _draw_cone(ax, trend: ValveTrend, t0: float) -> None:
    f = trend.prognosis.max_abs
    if not f.coef:
        return
    t = np.linspace(f.t_first, _cone_end(trend), 400)
    mean, lo, hi = f.cone(t)
    d = (t - t0) / DAY_S
    ax.plot(d, mean, color="tab:blue", lw=1.4, label=f"trend ({f.status})")
    ax.fill_between(d, lo, hi, color="tab:blue", alpha=0.15, lw=0, label=f"{100 * f.level:g} % band")
    if f.status == "forecast":
        upper = _cone_end(trend) if math.isinf(f.upper_t) else f.upper_t
        ax.axvspan((f.lower_t - t0) / DAY_S, (upper - t0) / DAY_S, color="tab:orange", alpha=0.2,
                   label="crossing interval" + (" (unbounded)" if math.isinf(f.upper_t) else ""))
        ax.axvline((f.crossing_t - t0) / DAY_S, color="tab:orange", lw=1.0, ls=":")


def _draw_samples(ax, trend: ValveTrend, t0: float) -> None:
    d = np.array([(s.t - t0) / DAY_S for s in trend.samples])
    y = np.array([s.max_abs for s in trend.samples])
    fault = y >= np.array([s.tau for s in trend.samples])
    old = d < (trend.prognosis.segment_start_t - t0) / DAY_S
    for sel, color, name in ((~fault & ~old, "tab:green", "judged window"), (fault & ~old, "tab:red", "above tau"),
                             (old, "0.6", "before the last cleaning")):
        if sel.any():
            ax.scatter(d[sel], y[sel], color=color, s=18, zorder=3, label=name)
    for k, t in enumerate(trend.prognosis.resets):
        ax.axvline((t - t0) / DAY_S, color="k", lw=1.0, label="cleaning" if k == 0 else None)


def plot_trend(trend: ValveTrend, path: str | Path, title: str,
               marks: Iterable[tuple[float, str]] = ()) -> Path | None:
    """max |ΔΨ| of the judged windows over time [days], τ, the trend's band and mean up to the crossing
    interval's upper end or the horizon (`_cone_end`), the interval shaded, cleanings as vertical lines,
    ``marks`` (time [s], label) as dotted vertical lines (None: no window)."""
    if not trend.samples:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = trend.samples[0].t
    fig, ax = plt.subplots(figsize=(9, 4))
    _draw_samples(ax, trend, t0)
    _draw_cone(ax, trend, t0)
    for t, label in marks:
        ax.axvline((t - t0) / DAY_S, color="tab:purple", ls=":", lw=1.5, label=label)
    tau = trend.samples[-1].tau
    ax.axhline(tau, color="k", ls="--", lw=1, label=f"tau = {tau:g}")
    top = max(max(s.max_abs for s in trend.samples), tau)
    ax.set_ylim(-0.1 * top, 1.6 * top)                 # the band far out may be wide: keep the data readable
    origin = format_t(t0, True) if is_epoch(t0) else f"t={t0:.0f} s"
    ax.set_xlabel(f"days since {origin}")
    ax.set_ylabel("max |dPsi|  [flow area]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, format="png", dpi=110)
    plt.close(fig)
    return path

