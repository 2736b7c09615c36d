#!/usr/bin/env python3
"""Which identified plant K_p is designed on: the dissertation's fixed 0.6 plant against the plant of lowest
family cost J (`gt_control.nominal`), measured on the nonlinear gt_sim.

For every family (plant-family JSON files written by `plant_io.save_family`, e.g. a demo's plants.json, and
families identified offline from gt_sim's 5.4 experiment at 0.1 s, 3000 samples per load, one per seed):
both designs, then a 5 % load step at every identified load on gt_sim at 10 Hz with sensor noise, through the
supervisor with the node's defaults (limits, 10 s load filter, schedule step). Figures per family: the
chosen plant, every candidate's J, and for each design the mean and worst change of the speed and T5
peaks against the existing controllers alone (T5 at loads >= 0.5: at 0.4 the T5 loop is off its limit).
Prints one JSON object as its last line.

    python ros2_ws/tools/nominal_study.py [--family plants.json ...] [--seeds 0 10 20 30]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gt_control.design import design_outer_loop
from gt_bringup.evaluation import run_step
from gt_control.nominal import best_nominal_design
from gt_control.plant_io import load_family
from gt_control.supervisor import SupervisorConfig
from gt_ident.cobra.experiment import FAMILY_LOADS
from outer_rate_study import family   # the offline COBRA family at a rate (order 6, 3000 samples)

NODE_CFG = SupervisorConfig(dt=0.1, u_max=(5.0, 5.0), rate_max=(20.0, 20.0), recover_s=2.0, schedule_step=0.02)
SEEDS = (0, 10, 20, 30)   # the offline families' seeds
STEP = dict(n_pre=600, n_post=1200, noise=True, cfg=NODE_CFG, sample_rate_hz=10.0, load_filter_s=10.0)


def peak_changes(design, points, base: dict) -> dict:
    """Relative change of the speed and T5 peaks against the existing controllers, per load."""
    speed, t5 = [], []
    for p, s in zip(sorted(points, key=lambda p: p.omega_bar), design.sigmas):
        load = round(p.omega_bar, 2)
        if load not in base:
            base[load] = run_step(load, None, **STEP).peak
        pk = run_step(load, design, **STEP).peak if s.enabled else base[load]
        speed.append(float(pk[0] / base[load][0] - 1.0))
        if load >= 0.45:
            t5.append(float(pk[1] / base[load][1] - 1.0))
    r = lambda v: round(100.0 * float(v), 1)  # noqa: E731
    return {"speed_mean_pct": r(np.mean(speed)), "speed_worst_pct": r(max(speed)),
            "t5_mean_pct": r(np.mean(t5)), "t5_worst_pct": r(max(t5))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--family", nargs="*", default=[], help="plant-family JSON files")
    ap.add_argument("--seeds", nargs="*", type=int, default=list(SEEDS), help="offline families' seeds")
    a = ap.parse_args()
    fams = [(Path(f).name, [r.to_operating_point() for r in load_family(f)]) for f in a.family]
    fams += [(f"gt_sim seed {s}", family(FAMILY_LOADS, 10.0, seed=s)[1]) for s in a.seeds]
    base: dict = {}
    out = []
    for name, pts in fams:
        fixed, best = design_outer_loop(pts, 0.6), best_nominal_design(pts, 0.6)
        row = {"family": name, "chosen": round(best.nominal_omega, 2),
               "J": {f"{s.omega_bar:.2f}": round(s.cost, 3) for s in best.nominal_scores},
               "fixed_0.6": peak_changes(fixed, pts, base), "chosen_plant": peak_changes(best, pts, base)}
        print(f"{name}: chosen {row['chosen']:.2f}, J {row['J']}\n  fixed 0.6 {row['fixed_0.6']}\n"
              f"  chosen    {row['chosen_plant']}", flush=True)
        out.append(row)
    print(json.dumps({"families": out}))


if __name__ == "__main__":
    main()
