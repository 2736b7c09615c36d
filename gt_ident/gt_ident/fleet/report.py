"""Fleet valve-health outputs: the window table, plots and the prognosis per unit, a Markdown summary (no ROS).

``DIR/windows.parquet`` (one row per window, `gt_ident.fleet.valve.row_schema`), ``DIR/trend-<unit>.png``
(max |ΔΨ| over calendar time with τ and the confidence band, 3.6.4), ``DIR/prognosis-<unit>.json`` and
``DIR/prognosis-<unit>.png`` (the unit's trend and τ crossing, as ``gt-valve-health`` writes them:
`gt_ident.online.prognosis_report`), ``DIR/summary.md`` (units with a fault and their first flagged
window, baselines, failed files, and the units ranked by when their trend crosses τ). `summary` gives
the figures of the last JSON line of ``gt-fleet valve-health``.
"""
from __future__ import annotations

import json
import math
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from gt_ident.fleet.jobs import ValveHealthRun
from gt_ident.fleet.store import write_atomic
from gt_ident.fleet.valve import FAILED
from gt_ident.online import Verdict, format_t, is_epoch, plot_trend, prognosis_json, rank_key

COLORS = {Verdict.HEALTHY.value: "tab:green", Verdict.FAULT.value: "tab:red",
          Verdict.NO_BASELINE.value: "tab:gray", Verdict.INVALID.value: "tab:orange"}


def prognosis_docs(run: ValveHealthRun) -> dict[str, dict]:
    """Each unit's `prognosis_json` (with its ``unit``)."""
    return {u: {"unit": u, **prognosis_json(tr)} for u, tr in run.trends.items()}


def ranking(docs: dict[str, dict]) -> list[str]:
    """Units by when their trend crosses τ: above τ already first, then the earliest forecast; no trend last."""
    return sorted(docs, key=lambda u: rank_key(u, docs[u]))


def summary(run: ValveHealthRun) -> dict:
    rows = run.table.to_pylist()
    docs = prognosis_docs(run)
    n = Counter(r["verdict"] for r in rows)
    flagged = sorted({r["unit"] for r in rows if r["verdict"] == Verdict.FAULT.value})
    return {"units": len({r["unit"] for r in rows} | set(run.baselines)),
            "windows": sum(v for k, v in n.items() if k != FAILED),
            "faults": n[Verdict.FAULT.value], "healthy": n[Verdict.HEALTHY.value],
            "invalid": n[Verdict.INVALID.value], "skipped_unexcited": sum(bool(r["skipped"]) for r in rows),
            "no_baseline": n[Verdict.NO_BASELINE.value], "failed": n[FAILED], "units_flagged": flagged,
            "crossing_ranking": ranking(docs), "units_warned": sorted(u for u, d in docs.items() if d["warning"]),
            "seconds": round(run.seconds, 3)}


def _when(ms: int | datetime | None) -> str:
    if ms is None:
        return "-"
    t = ms if isinstance(ms, datetime) else datetime.fromtimestamp(ms / 1000.0, tz=timezone.utc)
    return t.strftime("%Y-%m-%d %H:%M")


def markdown(run: ValveHealthRun) -> str:
    s = summary(run)
    rows = run.table.to_pylist()
    lines = ["# Fleet valve health", "",
             f"{s['units']} units, {s['windows']} windows ({s['skipped_unexcited']} without excitation, skipped), "
             f"{s['faults']} fault, {s['invalid']} invalid, {s['failed']} failed files, {s['seconds']:.1f} s.", "",
             "| unit | windows | faults | first window flagged | max abs dPsi | baseline |", "|---|---|---|---|---|---|"]
    for u in sorted(run.baselines | {r["unit"]: None for r in rows}):
        mine = [r for r in rows if r["unit"] == u and r["verdict"] != FAILED]
        faults = sorted((r for r in mine if r["verdict"] == Verdict.FAULT.value), key=lambda r: r["start_time"])
        first = f"{faults[0]['source']} {faults[0]['window_start']}..{faults[0]['window_end']} " \
                f"({_when(faults[0]['start_time'])})" if faults else "-"
        vals = [r["max_abs_dpsi"] for r in mine if r["max_abs_dpsi"] is not None]
        b = run.baselines.get(u)
        lines.append(f"| {u} | {len(mine)} | {len(faults)} | {first} | {max(vals) if vals else float('nan'):.4f} | "
                     f"{b.note if b else 'none'} |")
    lines += _prognosis_lines(run)
    bad = [r for r in rows if r["verdict"] == FAILED]
    if bad or run.notes:
        lines += ["", "## Not analysed", ""]
        lines += [f"- {r['unit']}: `{r['source']}`: {r['reason']}" for r in bad]
        lines += [f"- {n}" for n in run.notes]
    return "\n".join(lines) + "\n"


def _prognosis_row(k: int, doc: dict) -> str:
    epoch = doc["as_of_t"] is not None and is_epoch(doc["as_of_t"])
    when = format_t(doc["crossing_t"], epoch) if doc["status"] in ("crossed", "forecast") else "-"
    upper = math.inf if doc["upper_unbounded"] else doc["upper_t"]
    span = f"{format_t(doc['lower_t'], epoch)} .. {format_t(upper, epoch)}" if doc["status"] == "forecast" else "-"
    rate = "-" if doc["rate_per_day"] is None else f"{doc['rate_per_day']:+.2e} +- {doc['rate_se_per_day']:.1e}"
    return (f"| {k} | {doc['unit']} | {doc['status']} | {when} | {span} | {rate} | {doc['windows']} | "
            f"{doc['warning'] or '-'} |")


def _prognosis_lines(run: ValveHealthRun) -> list[str]:
    docs = prognosis_docs(run)
    if not docs:
        return []
    level = next(iter(docs.values()))["level"]
    return ["", "## When each valve's trend crosses tau (earliest first)", "",
            f"Trend of max |dPsi| of the judged windows since the last cleaning detected; crossing time of the "
            f"trend's mean with its {100 * level:g} % interval.", "",
            "| rank | unit | status | crossing | interval | rate per day | windows | warning |",
            "|---|---|---|---|---|---|---|---|",
            *(_prognosis_row(k + 1, docs[u]) for k, u in enumerate(ranking(docs)))]


def write_prognosis(run: ValveHealthRun, d: Path) -> dict[str, Path]:
    """``prognosis-<unit>.json`` and, with a judged window, ``prognosis-<unit>.png`` per unit."""
    made = {}
    for u, doc in prognosis_docs(run).items():
        made[f"prognosis-{u}"] = d / f"prognosis-{u}.json"
        write_atomic(made[f"prognosis-{u}"], lambda tmp, doc=doc: Path(tmp).write_text(json.dumps(doc, indent=1)))
        tr = run.trends[u]
        if tr.samples:
            made[f"prognosis-plot-{u}"] = d / f"prognosis-{u}.png"
            write_atomic(made[f"prognosis-plot-{u}"],
                         lambda tmp, tr=tr, u=u: plot_trend(tr, tmp, f"{u}: valve-health trend and tau crossing"))
    return made


def trend_plot(run: ValveHealthRun, unit: str, path: Path) -> Path | None:
    """max |ΔΨ| of every compared window over its end time, τ, and the band (when the fit gives one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in run.table.to_pylist() if r["unit"] == unit and r["max_abs_dpsi"] is not None]
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(8, 3.6))
    band_label = "confidence band"
    for verdict, color in COLORS.items():
        sel = [r for r in rows if r["verdict"] == verdict]
        if not sel:
            continue
        t = [r["end_time"] for r in sel]
        y = np.array([r["max_abs_dpsi"] for r in sel])
        band = np.array([np.nan if r["band"] is None else r["band"] for r in sel])
        ax.scatter(t, y, color=color, label=verdict, zorder=3)
        if np.any(np.isfinite(band)):
            ax.errorbar(t, y, yerr=np.nan_to_num(band), fmt="none", ecolor="k", capsize=4, alpha=0.6,
                        label=band_label)
            band_label = None
    taus = {r["tau"] for r in rows}
    for tau in taus:
        ax.axhline(tau, color="k", ls="--", lw=1, label=f"tau = {tau:g}")
    ax.set_ylabel("max |dPsi| [flow area]")
    ax.set_title(f"{unit}: valve health trend (3.6.4)")
    ax.legend(loc="upper left", fontsize=8)
    fig.autofmt_xdate()
    fig.tight_layout()
    write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
    return path


def write_outputs(run: ValveHealthRun, out: str | Path) -> dict[str, Path]:
    """Table, trend plots and summary under ``out``; returns what was written."""
    import pyarrow.parquet as pq

    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    made = {"table": d / "windows.parquet", "summary": d / "summary.md"}
    write_atomic(made["table"], lambda tmp: pq.write_table(run.table, tmp))
    write_atomic(made["summary"], lambda tmp: Path(tmp).write_text(markdown(run)))
    for u in sorted(set(run.table.column("unit").to_pylist())):
        p = trend_plot(run, u, d / f"trend-{u}.png")
        if p is not None:
            made[f"trend-{u}"] = p
    made.update(write_prognosis(run, d))
    return made
