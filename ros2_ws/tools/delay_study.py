#!/usr/bin/env python3
"""Does designing on plants with the one-sample command delay help? Measured on the nonlinear gt_sim.

The command that answers sample k is applied at k + 1; the identified G_l map the applied command to the
outputs, so the loop has one more sample of delay than the design plant. For every family (plant-family JSON
files, e.g. a demo's plants.json, and offline gt_sim families per seed) this designs K_p as gt_control does
(`nominal.best_nominal_design`) on the identified plants and on the same plants with z^-1 on every control
input, and reports the change of the 5 % load-step speed and T5 peaks against the existing controllers
(`nominal_study.peak_changes`: gt_sim at 10 Hz with sensor noise, the node's supervisor settings). Prints one
JSON object as its last line.

    python ros2_ws/tools/delay_study.py [--family plants.json ...] [--seeds 0 10]
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from gt_control.design import OperatingPoint
from gt_control.h2 import H2Plant
from gt_control.nominal import best_nominal_design
from gt_control.plant_io import load_family
from gt_ident.cobra.experiment import FAMILY_LOADS
from nominal_study import peak_changes
from outer_rate_study import family


def delayed(p: OperatingPoint) -> OperatingPoint:
    """``p`` with a one-sample delay on every control input: x_u+ = u, the plant driven by x_u."""
    P = p.plant
    n, nu, nw = P.n, P.n_u, P.n_w
    A = np.block([[P.A, P.B2], [np.zeros((nu, n)), np.zeros((nu, nu))]])
    plant = H2Plant(A=A, B1=np.vstack([P.B1, np.zeros((nu, nw))]),
                             B2=np.vstack([np.zeros((n, nu)), np.eye(nu)]), C1=np.hstack([P.C1, P.D12]),
                             C2=np.hstack([P.C2, P.D22]), D11=P.D11, D12=np.zeros_like(P.D12), D21=P.D21,
                             D22=np.zeros_like(P.D22), dt=P.dt)
    return replace(p, plant=plant)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--family", nargs="*", default=[], help="plant-family JSON files")
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 10], help="offline families' seeds")
    a = ap.parse_args()
    fams = [(Path(f).parent.name or f, [r.to_operating_point() for r in load_family(f)]) for f in a.family]
    fams += [(f"gt_sim seed {s}", family(FAMILY_LOADS, 10.0, seed=s)[1]) for s in a.seeds]
    base: dict = {}
    out = []
    for name, pts in fams:
        as_identified = best_nominal_design(pts, 0.6)
        dpts = [delayed(p) for p in pts]
        with_delay = best_nominal_design(dpts, 0.6)
        row = {"family": name, "as_identified": peak_changes(as_identified, pts, base),
               "with_delay": peak_changes(with_delay, dpts, base)}
        print(f"{name}: as identified {row['as_identified']}\n  with the delay {row['with_delay']}", flush=True)
        out.append(row)
    print(json.dumps({"families": out}))


if __name__ == "__main__":
    main()
