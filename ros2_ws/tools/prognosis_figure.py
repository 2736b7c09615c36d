"""The valve-health prognosis on gt_sim's growing deposit, drawn by the code that makes it.

One unit of bench_prognosis's scenario (`gt_sim.deposit_growth`: the (3.38) deposit growing 0.025 of its
scale per day, one chapter-3 test a day at 70 % load, tau 0.02) judged window by window through the live
pipeline, and its prognosis (`gt_ident.online.prognosis`) drawn by `prognosis_report.plot_trend`:

- ``prognosis_half_way.png``: the trend at the first test where the true deposit is half of tau, with the
  forecast cone, the crossing interval and the true crossing (dotted);
- ``prognosis_cleaning.png``: a unit whose valve is cleaned on day 15: the new trend after it.

    python ros2_ws/tools/prognosis_figure.py --docs          # docs/img/ (or: make docs-figures)
    python ros2_ws/tools/prognosis_figure.py --out DIR [--seed 0]

Prints one JSON object per figure (status, crossing day and interval, the true crossing day)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "bench"))

import bench_prognosis as bench  # noqa: E402  (the measured scenario, the same seeds)
from gt_ident.online.prognosis import DAY_S  # noqa: E402
from gt_ident.online.prognosis_report import plot_trend, valve_trend  # noqa: E402


def figure(kind: str, seed: int, out: Path, upto_half_way: bool) -> dict:
    unit = bench.run_unit((kind, seed))
    j = bench.half_way_index(unit) if upto_half_way else None
    trend = valve_trend(bench.samples_of(unit, j), bench.CFG)
    truth = bench.true_crossing_s(unit) if kind == "growth" else float("nan")
    name = "prognosis_half_way.png" if upto_half_way else "prognosis_cleaning.png"
    title = ("gt_sim, deposit growing 0.025 of (3.38) per day: the trend at half of tau"
             if upto_half_way else f"gt_sim, valve cleaned on day {bench.CLEAN_DAY:g}: a new trend after it")
    marks = [(truth, "true crossing (deposit)")] if upto_half_way else []
    path = plot_trend(trend, out / name, title, marks)
    f = trend.prognosis.max_abs
    return {"figure": str(path), "status": f.status, "crossing_day": f.crossing_t / DAY_S,
            "interval_days": [f.lower_t / DAY_S, f.upper_t / DAY_S], "true_crossing_day": truth / DAY_S,
            "resets_day": [t / DAY_S for t in trend.prognosis.resets], "windows": f.n}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--docs", action="store_true", help="write docs/img/prognosis_*.png")
    ap.add_argument("--out", default=None, help="folder for the figures")
    ap.add_argument("--seed", type=int, default=0, help="seed of the growth unit (the cleaning unit: 200 + seed)")
    a = ap.parse_args(argv)
    if not a.docs and not a.out:
        ap.error("give --docs or --out DIR")
    out = ROOT / "docs" / "img" if a.docs else Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for kind, seed, half in (("growth", a.seed, True), ("clean", 200 + a.seed, False)):
        print(json.dumps(figure(kind, seed, out, half)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
