"""Figs 3.5-3.9 of chapter 3 on gt_sim records, drawn by the code that judges the valve.

70 % load, chapter-3 excitation, 10 Hz, N = 8192: a healthy record (the baseline) and a record with the (3.38)
deposit at ``scale``; both fits must converge by (3.37), the baseline and the comparison carry their fits'
covariance (the band) and f0 (the valve-position axis). The demo's report (stage 7) and the README's figures
(``--docs``: docs/img/fig3_9_delta_psi.png at 1 x, fig3_9_delta_psi_2x.png at 2 x) come from here.

    python ros2_ws/tools/hammerstein_figures.py --docs         # or: make docs-figures
    python ros2_ws/tools/hammerstein_figures.py --out DIR [--scale 2 --fouled-seed 5202]

Prints one JSON object per case (max |dPsi|, its location, the verdict, the excited ranges)."""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for pkg in ("gt_sim", "gt_ident"):
    if str(ROOT / pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / pkg))

import numpy as np  # noqa: E402

from gt_ident.hammerstein.fit import HammersteinConfig, fit_hammerstein  # noqa: E402
from gt_ident.hammerstein.model import ClosedLoopData, known_loop_from_tf  # noqa: E402
from gt_ident.hammerstein.report import write_hammerstein_report  # noqa: E402
from gt_ident.hammerstein.valve_health import compare, make_baseline  # noqa: E402
from gt_sim import controllers, valve  # noqa: E402
from gt_sim.excitation import CHAPTER3  # noqa: E402
from gt_sim.simulator import SimConfig, simulate  # noqa: E402

#: the README's two cases: (fouled seed, deposit scale, file name of Fig. 3.9 in docs/img)
DOCS_CASES = ((2, 1.0, "fig3_9_delta_psi.png"), (5202, 2.0, "fig3_9_delta_psi_2x.png"))


class FitNotConverged(RuntimeError):
    """A fit of the figures did not converge by (3.37): its figures would show an unfinished model."""


@dataclass(frozen=True)
class Case:
    pngs: tuple[Path, ...]
    summary: dict


def hammerstein_case(folder: Path, fouled_seed: int = 2, scale: float = 1.0, healthy_seed: int = 1) -> Case:
    """Write Figs 3.5-3.9 into ``folder`` for the healthy record ``healthy_seed`` and the fouled one."""
    loop = known_loop_from_tf(controllers.c11(0.1), valve.f0, valve.df0)
    cont = valve.Contamination(scale=scale)

    def rec(seed: int, contamination=None):
        return simulate(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=CHAPTER3, seed=seed,
                                  contamination=contamination), 8192)

    def fit(r, what: str):
        f = fit_hammerstein(ClosedLoopData.from_record(r), loop, HammersteinConfig(td=r.input_delay_samples))
        if not f.converged:
            raise FitNotConverged(f"the {what} fit stopped {f.status} after {f.iterations} iterations")
        return f

    healthy, fouled = rec(healthy_seed), rec(fouled_seed, cont)
    f1, f2 = fit(healthy, "healthy"), fit(fouled, "fouled")
    base = make_baseline(f1.model, covariance=f1.covariance, f0=valve.f0)
    health = compare(f2.model, base, covariance=f2.covariance, f0=valve.f0)
    grid = np.linspace(0.0, 100.0, 20001)
    dfv = valve.delta_f(np.interp(health.v, valve.f0(grid), grid), cont)
    pngs = write_hammerstein_report(folder, f1, ClosedLoopData.from_record(healthy), loop, w_true=healthy.w,
                                    fit_contaminated=f2, baseline=base, health=health,
                                    true_dpsi=-dfv, true_delta_f=dfv)   # (3.6.4): dPsi = -Delta_f(f0^-1(v))
    summary = {
        "scale": scale, "healthy_seed": healthy_seed, "fouled_seed": fouled_seed,
        "max_abs_delta_psi": round(health.max_abs, 4), "argmax_u_pct": round(health.argmax_u, 1),
        "true_max_abs_delta_f": round(float(np.max(np.abs(dfv))), 4),
        "verdict": "FAULT" if health.contaminated else "HEALTHY",
        "baseline_u_range_pct": [round(float(np.nanmin(base.u)), 1), round(float(np.nanmax(base.u)), 1)],
        "shift_u_pct": round(health.shift_u, 2), "extended_cells": health.extended_cells,
        "iterations": [f1.iterations, f2.iterations],
    }
    return Case(tuple(Path(p) for p in pngs), summary)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--docs", action="store_true", help="write the README's Fig. 3.9 cases into docs/img")
    ap.add_argument("--out", type=Path, help="folder for Figs 3.5-3.9 of one case")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--fouled-seed", type=int, default=2)
    a = ap.parse_args(argv)
    if not a.docs and a.out is None:
        ap.error("give --docs or --out DIR")
    try:
        if a.out is not None:
            print(json.dumps(hammerstein_case(a.out, a.fouled_seed, a.scale).summary))
        if a.docs:
            work = ROOT / "runs" / "docs_figures"
            for seed, scale, name in DOCS_CASES:
                case = hammerstein_case(work / name.removesuffix(".png"), seed, scale)
                shutil.copyfile(next(p for p in case.pngs if p.name == "fig3_9_delta_psi.png"),
                                ROOT / "docs" / "img" / name)
                print(json.dumps({"figure": f"docs/img/{name}", **case.summary}))
    except FitNotConverged as exc:
        print(f"hammerstein_figures: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
