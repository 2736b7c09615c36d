"""``gt-valve-health``: the offline chapter-3 tool -- fuel-valve health of any unit from its data.

    gt-valve-health --profile P.yaml --baseline HEALTHY DATA [DATA ...] [--window N --hop N]
                    [--tau X] [--level L --horizon-days D] [--report DIR] [--json] [--no-progress]

HEALTHY and DATA are bags (folder or .mcap), CSV or Parquet files, read as the unit profile says
(`gt_ident.data`: gaps, NaN, out-of-range rows are segment breaks, never interpolated). The first valid
window of HEALTHY is the baseline model; then every window of every DATA, in the order given, goes through the
same one-window pipeline as the live node (`gt_ident.online.pipeline.refit`: closed-loop Hammerstein fit
(3.35)-(3.36), validation, ΔΨ against the baseline (3.6.4)) and is judged by the same valve monitor
(`gt_ident.online.monitor`): a window whose outer-loop condition changed (a controller redesign inside the
known loop) is judged against the reference carried over from the last judged window if that ended at most
``--bridge-max-gap-s`` (default 1800 s of the data's time) before, else it is INVALID with the reason. A bag
that holds gt_control's ``outer_loop`` and ``control/controller`` topics gives each window the outer-loop
command applied at each sample and the controllers published up to its end (`gt_ident.data`), so its condition
is the node's; the baseline is keyed by the condition HEALTHY was taken under (`online.record_baseline`). It prints a table (source, window, verdict, max |ΔΨ|,
location on the valve stroke, band, fit %, converged).

The judged windows (HEALTHY or FAULT) of all DATA, in time order, are one valve's series: their trend
(`gt_ident.online.prognosis`: max |ΔΨ| and ΔΨ where the last window peaks, since the last cleaning it
detects) and when it crosses τ, with an interval at ``--level`` (default 0.9), are printed as "trend:"
lines after the table: status, rate per day, the crossing time (a date when the data's times are UNIX
seconds, else seconds and days of the data's clock) and its interval, the cleanings detected, and a
warning when the interval starts within ``--horizon-days`` (default 14) of the last judged window. DATA
files whose windows overlap in time (each with a clock of its own) are named in a note: one series mixes them.

With ``--json``, one JSON object as the last line: ``{"results": [{"source", "start", "end", "verdict":
"HEALTHY"|"FAULT"|"INVALID", "max_abs_dpsi", "reason", ...}], "prognosis": {"status":
"too_few"|"no_trend"|"crossed"|"forecast", "reason", "rate_per_day", "rate_se_per_day", "crossing_t",
"lower_t", "upper_t", "upper_unbounded", "level", "windows", "segment_start_t", "resets", "located_v",
"located": {"status", "crossing_t", "lower_t", "upper_t"}, "warning", ...}}`` (times in seconds of the
data's time; NaN / inf as null). ``--report DIR`` writes ``trend.png`` (max |ΔΨ| per window with τ),
``dpsi.png`` (ΔΨ(v) of every compared window), ``prognosis.png`` (max |ΔΨ| of the judged windows over
days, τ, the trend's band and mean, the crossing interval shaded, cleanings) and ``results.json``
(with the same ``prognosis``).

Exit status: 0 when it ran (whatever the verdicts), 2 on bad input (profile, files, options) with the reason.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from gt_ident.data import DataError, DataWindow, UnitData, chapter3_roles, hammerstein_windows, load_data
from gt_ident.hammerstein import IdentificationError, ValveBaseline
from gt_ident.online import (HealthSample, MonitorSettings, MonitorUnit, PrognosisConfig, ValveMonitor, ValveTrend,
                             Verdict, WindowVerdict, add_prognosis_options, judged_sample, plot_trend,
                             prognosis_config, prognosis_json, record_baseline, summary_lines, valve_trend)
from gt_unit.profile import ProfileError, UnitProfile, load_profile

__all__ = ["WindowResult", "judge_windows", "run", "main", "trend_of"]


@dataclass(frozen=True)
class WindowResult:
    """One row of the table / one entry of the JSON results."""

    source: str
    window: int
    start: float
    end: float
    start_index: int
    verdict: str
    max_abs_dpsi: float
    reason: str
    w_at_max: float
    location_u_pct: float
    band: float
    fit_pct: float
    converged: bool | None
    status: str = ""
    warnings: tuple[str, ...] = ()
    v: np.ndarray | None = None
    delta_psi: np.ndarray | None = None
    u: np.ndarray | None = None               # f0^-1(v): the valve stroke [% span]
    band_curve: np.ndarray | None = None      # band half-width per cell
    sample: HealthSample | None = None        # the trend's sample (judged windows only), t = window middle

    def as_json(self) -> dict:
        def num(x: float) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        return {"source": self.source, "window": self.window, "start": self.start, "end": self.end,
                "start_index": self.start_index, "verdict": self.verdict, "max_abs_dpsi": num(self.max_abs_dpsi),
                "reason": self.reason, "w_at_max": num(self.w_at_max), "location_u_pct": num(self.location_u_pct),
                "band": num(self.band), "fit_pct": num(self.fit_pct), "converged": self.converged,
                "status": self.status, "warnings": list(self.warnings)}


def _band_at_max(health) -> float:
    """Half-width of the ΔΨ confidence band at the cell of max |ΔΨ| (NaN without a band)."""
    band = health.band
    if np.size(band) == 0:
        return float("nan")
    i = int(np.argmax(np.abs(np.asarray(health.delta_psi))))
    return float(np.asarray(band, dtype=float)[i])


def _location(health, profile: UnitProfile) -> float:
    """Where on the stroke [% span]: u = f0^{-1}(v) of the maximum (the health's own, else the profile's)."""
    u = health.argmax_u
    return float(u) if np.isfinite(u) else float(profile.stroke_location(health.argmax_v))


_VERDICT = {Verdict.HEALTHY: "HEALTHY", Verdict.FAULT: "FAULT", Verdict.INVALID: "INVALID",
            Verdict.NO_BASELINE: "INVALID"}


def _result(source: str, k: int, t0: float, t1: float, res: WindowVerdict, profile: UnitProfile) -> WindowResult:
    h = res.health
    w_max = float(h.argmax_v) if h is not None else float("nan")
    loc = _location(h, profile) if h is not None else float("nan")
    return WindowResult(source, k, t0, t1, int(res.start), _VERDICT[res.verdict],
                        float(h.max_abs) if h is not None else float("nan"), res.reason, w_max, loc,
                        _band_at_max(h) if h is not None else float("nan"), float(res.fit_pct),
                        None if res.fit is None else _converged(res), res.status, tuple(res.warnings),
                        None if h is None else np.asarray(h.v), None if h is None else np.asarray(h.delta_psi),
                        None if h is None else np.asarray(h.u, dtype=float),
                        None if h is None else np.asarray(h.band, dtype=float), judged_sample(0.5 * (t0 + t1), res.verdict, h))


def _converged(res: WindowVerdict) -> bool:
    return res.converged if res.status else bool(res.fit.converged)


def _no_window(data: UnitData, length: int) -> WindowResult:
    why = (f"no gap-free stretch of {length} samples (longest {data.longest_segment}, "
           f"{len(data.segments)} segment(s))")
    t0 = float(data.t[0]) if len(data) else float("nan")
    t1 = float(data.t[-1]) if len(data) else float("nan")
    nan = float("nan")
    return WindowResult(data.source, -1, t0, t1, -1, "INVALID", nan, why, nan, nan, nan, nan, None)


def run(profile: UnitProfile, baseline: UnitData, datas: Sequence[UnitData], length: int, hop: int, tau: float,
        progress: bool = False, bridge_max_gap_s: float = MonitorSettings.bridge_max_gap_s
        ) -> tuple[list[WindowResult], WindowVerdict]:
    """Fit the baseline, then every window of every data set (see module docstring)."""
    vf = profile.identification.validate_fraction
    base, base_res, _ = record_baseline(baseline, profile, length, hop, tau, vf)
    jobs = [(d.source, hammerstein_windows(d, profile, length, hop), d) for d in datas]
    return judge_windows(profile, base, jobs, tau, length, progress, bridge_max_gap_s), base_res


def judge_windows(profile: UnitProfile, base: ValveBaseline, jobs: Sequence[tuple[str, Sequence[DataWindow], Any]],
                  tau: float, length: int, progress: bool = False,
                  bridge_max_gap_s: float = MonitorSettings.bridge_max_gap_s) -> list[WindowResult]:
    """The windows of each job (source, its DataWindows in time order, its UnitData or None) judged in order by
    one valve monitor (`gt_ident.online.monitor`, as the live node judges them) from the baseline ``base``: a
    window under another outer-loop condition gets the reference carried over within ``bridge_max_gap_s``.
    A job's optional fourth item is the outer-loop controllers published around its windows."""
    from tqdm import tqdm

    vf = profile.identification.validate_fraction
    mon = ValveMonitor(MonitorUnit.of(profile), MonitorSettings(tau=tau, bridge_max_gap_s=bridge_max_gap_s))
    mon.install(base, "--baseline")
    results: list[WindowResult] = []
    bar = tqdm(total=sum(len(j[1]) for j in jobs), desc="windows", unit="window", disable=not progress,
               file=sys.stderr)
    for source, windows, data, *outer in jobs:
        if not windows and data is not None:
            results.append(_no_window(data, length))
        for k, dw in enumerate(windows):
            res = mon.assess(dw, vf, outer[0] if outer else ()).result
            results.append(_result(source, k, dw.t_start, dw.t_end, res, profile))
            bar.update(1)
    bar.close()
    return results


def trend_of(results: Sequence[WindowResult], cfg: PrognosisConfig) -> ValveTrend:
    """The prognosis of the judged windows of all data sets (one valve, one series in time order)."""
    return valve_trend((r.sample for r in results if r.sample is not None), cfg)


def overlap_note(results: Sequence[WindowResult]) -> str:
    """Why the series may mix data sets ("" if their windows' time spans do not overlap)."""
    spans: dict[str, tuple[float, float]] = {}
    for r in results:
        if r.window >= 0:
            a, b = spans.get(r.source, (math.inf, -math.inf))
            spans[r.source] = (min(a, r.start), max(b, r.end))
    ordered = sorted(spans.items(), key=lambda kv: kv[1])
    clash = [(x[0], y[0]) for x, y in zip(ordered, ordered[1:]) if y[1][0] < x[1][1]]
    if not clash:
        return ""
    return (f"trend: note: {Path(clash[0][0]).name} and {Path(clash[0][1]).name} overlap in time: one series "
            f"in time order mixes them (give each file its own clock, e.g. UNIX time)")


def print_trend(trend: ValveTrend, results: Sequence[WindowResult], out) -> None:
    note = overlap_note(results)
    for line in summary_lines(trend) + ([note] if note else []):
        print(line, file=out)


def _fmt(x: float, spec: str) -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def print_table(results: Sequence[WindowResult], out) -> None:
    head = f"{'source':<28} {'window':>6} {'verdict':<8} {'max|dPsi|':>9} {'location':>16} {'band':>7} " \
           f"{'fit %':>6} {'conv':>5}"
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in results:
        src = r.source if len(r.source) <= 28 else "..." + r.source[-25:]
        loc = "-" if not math.isfinite(r.location_u_pct) else f"u {r.location_u_pct:5.1f} % (w {r.w_at_max:.3f})"
        conv = "-" if r.converged is None else ("yes" if r.converged else "no")
        win = "-" if r.window < 0 else str(r.window)
        print(f"{src:<28} {win:>6} {r.verdict:<8} {_fmt(r.max_abs_dpsi, '9.4f'):>9} {loc:>16} "
              f"{_fmt(r.band, '7.4f'):>7} {_fmt(r.fit_pct, '6.1f'):>6} {conv:>5}", file=out)
        if r.verdict == "INVALID":
            print(f"{'':<28} {'':>6} reason: {r.reason}", file=out)


def _finish(fig, ax, path: Path, xlabel: str, ylabel: str, title: str, legend_loc: str) -> Path:
    """Label ``ax`` (legend at ``legend_loc``, a light grid), write ``fig`` to ``path`` and close it."""
    import matplotlib.pyplot as plt

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc=legend_loc)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(folder: str | Path, results: Sequence[WindowResult], tau: float, unit: str,
                 trend: ValveTrend | None = None) -> list[Path]:
    """trend.png, dpsi.png, prognosis.png (with ``trend`` and a judged window) and results.json in ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(9, 4))
    sources = list(dict.fromkeys(r.source for r in results))
    x0 = 0
    colors = {"HEALTHY": "tab:green", "FAULT": "tab:red", "INVALID": "0.6"}
    for s in sources:
        rs = [r for r in results if r.source == s and r.window >= 0]
        xs = np.arange(x0, x0 + len(rs))
        ys = [r.max_abs_dpsi if math.isfinite(r.max_abs_dpsi) else 0.0 for r in rs]
        ax.plot(xs, ys, color="0.7", lw=0.8)
        for x, y, r in zip(xs, ys, rs):
            ax.scatter([x], [y], color=colors[r.verdict], marker="o" if r.verdict != "INVALID" else "x", zorder=3)
        if rs:
            ax.annotate(Path(s).name, (xs[0], max(ys) if ys else 0), fontsize=7, rotation=20)
        x0 += len(rs) + 1
    ax.axhline(tau, color="k", ls="--", lw=1, label=f"tau = {tau:g}")
    files.append(_finish(fig, ax, folder / "trend.png", "window (per source, in time order)", "max |dPsi|  [flow area]",
                         f"{unit}: valve health per window (green healthy, red fault, x invalid)", "upper left"))
    fig, ax = plt.subplots(figsize=(9, 4))
    for r in results:
        if r.v is None:
            continue
        on_u = r.u is not None and np.all(np.isfinite(r.u))
        x = r.u if on_u else r.v
        ax.plot(x, r.delta_psi, color=colors[r.verdict], lw=1.2, alpha=0.9)
        if r.band_curve is not None and np.all(np.isfinite(r.band_curve)):
            ax.fill_between(x, r.delta_psi - r.band_curve, r.delta_psi + r.band_curve, color=colors[r.verdict],
                            alpha=0.15, lw=0)
    ax.axhline(tau, color="k", ls="--", lw=0.8, label=f"+-tau = {tau:g}")
    ax.axhline(-tau, color="k", ls="--", lw=0.8)
    ax.axhline(0.0, color="0.5", lw=0.5)
    files.append(_finish(fig, ax, folder / "dpsi.png", "valve stroke u = f0^-1(v)  [% span]", "dPsi  [flow area]",
                         "dPsi of every compared window with its band (3.6.4): where on the stroke the valve lost area",
                         "lower left"))
    if trend is not None and plot_trend(trend, folder / "prognosis.png", f"{unit}: valve-health trend and tau crossing"):
        files.append(folder / "prognosis.png")
    files.append(folder / "results.json")
    doc = {"unit": unit, "tau": tau, "results": [r.as_json() for r in results]}
    if trend is not None:
        doc["prognosis"] = prognosis_json(trend)
    files[-1].write_text(json.dumps(doc, indent=1))
    return files


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gt-valve-health", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("data", nargs="+", help="bags, CSV or Parquet files to assess")
    ap.add_argument("--profile", required=True, help="unit profile YAML")
    ap.add_argument("--baseline", required=True, help="healthy data (bag, CSV or Parquet)")
    ap.add_argument("--window", type=int, default=None, help="window length [samples] (profile default)")
    ap.add_argument("--hop", type=int, default=None, help="hop between windows [samples] (profile default)")
    ap.add_argument("--tau", type=float, default=None, help="threshold on max |dPsi| (profile default)")
    ap.add_argument("--bridge-max-gap-s", type=float, default=MonitorSettings.bridge_max_gap_s,
                    help="carry the reference across an outer-loop redesign only from a judged window that ended at "
                         "most this long before (the ident node's bridge_max_gap_s; 0: never)")
    add_prognosis_options(ap)
    ap.add_argument("--report", default=None, help="write trend.png, dpsi.png, prognosis.png, results.json here")
    ap.add_argument("--json", action="store_true", help="print one JSON object of the results as the last line")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def _inputs(args) -> tuple[UnitProfile, UnitData, list[UnitData], int, int, float]:
    profile = load_profile(args.profile)
    profile.require_chapter3()
    ident = profile.identification
    length = ident.window if args.window is None else args.window
    hop = ident.hop if args.hop is None else args.hop
    tau = ident.tau if args.tau is None else args.tau
    if length < 100 or hop < 1:
        raise ValueError(f"--window must be >= 100 and --hop >= 1, got {length}, {hop}")
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"--tau must be a positive number, got {tau}")
    if not args.bridge_max_gap_s >= 0.0:
        raise ValueError(f"--bridge-max-gap-s must be >= 0, got {args.bridge_max_gap_s}")
    roles = chapter3_roles(profile)
    baseline = load_data(args.baseline, profile, roles, outer_loop=True)
    datas = [load_data(p, profile, roles, outer_loop=True) for p in args.data]
    return profile, baseline, datas, length, hop, tau


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = sys.stdout
    try:
        cfg = prognosis_config(args)
        profile, baseline, datas, length, hop, tau = _inputs(args)
    except (ProfileError, DataError, ValueError, OSError) as exc:
        print(f"gt-valve-health: {exc}", file=sys.stderr)
        return 2
    for d in [baseline, *datas]:
        print(d.report(), file=out)
    try:
        results, base = run(profile, baseline, datas, length, hop, tau,
                            progress=not args.no_progress and sys.stderr.isatty(),
                            bridge_max_gap_s=args.bridge_max_gap_s)
    except IdentificationError as exc:
        print(f"gt-valve-health: baseline: {exc}", file=sys.stderr)
        return 2
    print(f"baseline: {baseline.source} window at sample {base.start}: fit {base.fit_pct:.1f} %, "
          f"tau {tau:g}, window {length}, hop {hop}", file=out)
    print_table(results, out)
    trend = trend_of(results, cfg)
    print_trend(trend, results, out)
    if args.report:
        try:
            files = write_report(args.report, results, tau, profile.unit, trend)
        except OSError as exc:
            print(f"gt-valve-health: --report: {exc}", file=sys.stderr)
            return 2
        print(f"report: {', '.join(str(f) for f in files)}", file=out)
    if args.json:
        print(json.dumps({"results": [r.as_json() for r in results], "prognosis": prognosis_json(trend)}), file=out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
