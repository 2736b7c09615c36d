"""Benchmark of the outer loop on the NONLINEAR gt_sim (the evaluation beyond the paper).

A step load disturbance of 5 % of maximum power (-5 % at 0.9) at Omega_bar = 0.4 ... 0.9 with
    existing : the existing controllers C11, C22 alone,
    nominal  : + K_p (H2 design on the identified Omega_bar = 0.6 plant, sigma = 1),
    scaled   : + K_p with the output scaling sigma(Omega_bar) of (5.29),
the outer loop run through OuterLoop.tick as in the node (gt_bringup.evaluation).  The plant family is the
COBRA identification (order 6, strictly proper) of gt_sim's 5.4 experiment.

Headline keys (noise-free step runs, identification seed 0; fractions, 0.2 = 20 %):
    speed_peak_reduction_mean, temp_peak_reduction_mean   mean over loads of 1 - peak/peak_existing (scaled)
    worst_point_change      max over loads and both channels of peak/peak_existing - 1 (negative = better)
    stable_all_loads        every scaled run settled and never fell back
    nominal_*               the same for + K_p without scaling
    identified_*            the same three loops on the identified plants (unit step on w, Figs 5.9-5.11)
    noisy_*                 seed 0 again with gt_sim's sensor noise in the runs (verdicts noise-free)
    seeds_*                 min / max of the headline figures over identification seeds 0..4
    eval_s                  wall time of one evaluation (identification + design + 18 runs + model figures)
Goals (nonlinear, scaled): speed >= 0.20, temperature >= 0.31, stable at every load, no load point worse.
Usage: python tests/bench/bench_control_eval.py [--report DIR] [--seeds N]
Prints one JSON object as its last line.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "gt_sim", ROOT / "gt_ident", ROOT / "gt_control"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from gt_bringup.evaluation import evaluate  # noqa: E402

HEADLINE = ("speed_peak_reduction_mean", "temp_peak_reduction_mean", "worst_point_change",
            "nominal_speed_peak_reduction_mean", "nominal_temp_peak_reduction_mean",
            "identified_speed_peak_reduction_mean", "identified_temp_peak_reduction_mean")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, default=None, help="write the figures and table.md here")
    ap.add_argument("--seeds", type=int, default=5, help="identification seeds 0..N-1 (headline: 0)")
    args = ap.parse_args()

    t0 = time.perf_counter()
    ev = evaluate(seed=0)
    eval_s = time.perf_counter() - t0
    fig = ev.figures()
    per_load = fig.pop("per_load")

    noisy = evaluate(seed=0, noise=True, points=ev.points, design=ev.design).figures()
    for k in ("speed_peak_reduction_mean", "temp_peak_reduction_mean", "worst_point_change",
              "stable_all_loads", "nominal_speed_peak_reduction_mean", "nominal_temp_peak_reduction_mean",
              "nominal_worst_point_change"):
        fig[f"noisy_{k}"] = noisy[k]

    others = [evaluate(seed=s).figures() for s in range(1, max(1, args.seeds))]
    allf = [fig] + others
    for k in HEADLINE:
        vals = [f[k] for f in allf]
        fig[f"seeds_{k}_min"], fig[f"seeds_{k}_max"] = min(vals), max(vals)
    fig["seeds_stable_all_loads"] = all(f["stable_all_loads"] for f in allf)
    fig["seeds_goals_met"] = [s for s, f in enumerate(allf) if f["speed_peak_reduction_mean"] >= 0.20
                              and f["temp_peak_reduction_mean"] >= 0.31 and f["stable_all_loads"]
                              and f["worst_point_change"] <= 0.0]
    fig["n_seeds"] = len(allf)

    fig["goal_speed_met"] = fig["speed_peak_reduction_mean"] >= 0.20
    fig["goal_temp_met"] = fig["temp_peak_reduction_mean"] >= 0.31
    fig["goal_stable_met"] = bool(fig["stable_all_loads"])
    fig["goal_no_worse_point_met"] = fig["worst_point_change"] <= 0.0
    fig["sigma"] = {k: v["sigma"] for k, v in per_load.items()}
    fig["change_scaled"] = {k: v["change_scaled"] for k, v in per_load.items()}
    fig["change_nominal"] = {k: v["change_nominal"] for k, v in per_load.items()}
    fig["hinf_identified_total"] = {k: v["hinf_identified_total"] for k, v in per_load.items()}
    fig["eval_s"] = round(eval_s, 3)
    fig["headline_seed"] = 0
    fig["plants"] = "COBRA order 6, feedthrough=False, gt_sim 5.4 experiment"
    if args.report is not None:
        from gt_bringup.evaluation_report import write_report
        rep = write_report(ev, args.report)
        fig["report_files"] = [p.name for p in rep.paths]
        print(f"report written to {args.report}")
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
