"""Benchmark of the scaled H2 outer loop core (gt_control): design time and per-step cost.

    design_s : discrete H2 synthesis on the nominal plant + output scaling (5.29) over six plants
               (median of several runs), goal < 1 s
    step_us  : one OuterLoop.tick in ACTIVE mode (supervisor checks + schedule lookup + controller
               step + saturation/rate limit: the node's code path per sample), goal < 1000 us
Plants: the COBRA family identified by gt_ident from the gt_sim 5.4 experiment (order 6, loads
0.4..0.9, strictly proper), as the node would receive them; the synthetic (5.7)-shaped family of
tests/gt_control/synthetic_plants.py is timed too (``design_s_synthetic``).  The identified_* figures
are on the identified linear plants (Figs 5.9-5.11); the nonlinear_* figures come from 5 % load
steps on the nonlinear gt_sim (sensor noise on; the stability verdict -- never left ACTIVE, settled
without oscillation after 2 min -- from a noise-free repeat) with the outer loop run through OuterLoop.tick
(tests/gt_control/nonlinear_runs.py): peak changes w.r.t. the existing controllers alone.
The shipped_* figures are the design gt ships (`nominal.best_nominal_design`: the design plant of lowest family
cost J) on every family of ros2_ws/tools/nominal_study.py -- the offline gt_sim families of its seeds (0.1 s,
order 6) and the live families saved from demos in tests/gt_control/data -- each through 5 % load steps at every
identified load on gt_sim at 10 Hz with sensor noise and the node's supervisor settings
(`nominal_study.peak_changes`): the mean and the worst change of the speed and T5 peaks per family, and the worst
over all of them (goal: <= 0, no load worse than the existing controllers alone).
Prints one JSON object as its last line.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "gt_sim", ROOT / "gt_ident", ROOT / "gt_control", ROOT / "tests" / "gt_control",
          ROOT / "ros2_ws" / "tools"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import numpy as np  # noqa: E402

import nonlinear_runs as nl  # noqa: E402
import synthetic_plants as sp  # noqa: E402
from gt_control.closed_loop import summarize  # noqa: E402
from gt_control.control_report import evaluate_design  # noqa: E402
from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402
from gt_control.runtime import ControllerRuntime  # noqa: E402
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig  # noqa: E402


def timed_design(pts, n: int = 5):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        d = design_outer_loop(pts)
        times.append(time.perf_counter() - t0)
    return d, float(np.median(times))


def identified_points():
    from gt_ident.cobra.experiment import family_signals
    from gt_ident.cobra.family import IdentSettings, identify_family
    fam = identify_family(family_signals(seed=0), IdentSettings(order=6, feedthrough=False))
    return [OperatingPoint.from_identified(g) for g in fam]


def shipped_design_figures() -> dict:
    """The shipped design's load-step peak changes on nominal_study's families (see the module docstring)."""
    from gt_control.nominal import best_nominal_design
    from gt_control.plant_io import load_family
    from gt_ident.cobra.experiment import FAMILY_LOADS
    from nominal_study import SEEDS, peak_changes
    from outer_rate_study import family

    fams = [(f.stem, [r.to_operating_point() for r in load_family(f)])
            for f in sorted((ROOT / "tests" / "gt_control" / "data").glob("live_family_*.json"))]
    fams += [(f"gt_sim seed {s}", family(FAMILY_LOADS, 10.0, seed=s)[1]) for s in SEEDS]
    base: dict = {}
    rows = {}
    for name, pts in fams:
        d = best_nominal_design(pts, 0.6)
        rows[name] = {"chosen": round(d.nominal_omega, 2), **peak_changes(d, pts, base)}
    worst = lambda k: max(r[k] for r in rows.values())  # noqa: E731
    return {"shipped_families": rows,
            "shipped_speed_worst_point_change_pct": worst("speed_worst_pct"),
            "shipped_temp_worst_point_change_pct": worst("t5_worst_pct"),
            "shipped_speed_peak_change_mean_pct": round(float(np.mean([r["speed_mean_pct"] for r in rows.values()])), 1),
            "shipped_temp_peak_change_mean_pct": round(float(np.mean([r["t5_mean_pct"] for r in rows.values()])), 1),
            "shipped_no_load_worse": worst("speed_worst_pct") <= 0.0 and worst("t5_worst_pct") <= 0.0}


def main() -> None:
    syn = [OperatingPoint.unscaled(L, P) for L, P in sp.family(6)]
    _, design_s_synthetic = timed_design(syn)
    pts = identified_points()
    d, design_s = timed_design(pts)

    ol = OuterLoop(SupervisorConfig(dt=d.dt), enabled=True)
    ol.set_model(d)
    t = 0.0
    rng = np.random.default_rng(0)
    y0 = float(pts[0].y_bar[0])
    ys = y0 + 0.05 * rng.standard_normal(20000)
    oms = 0.45 + 0.4 * rng.random(20000)
    for _ in range(20):
        ol.tick(t, Measurement(t, (y0,), 0.6))
        t += sp.TS
    assert ol.mode == Mode.ACTIVE
    meas = [Measurement(t + k * sp.TS, (float(ys[k]),), float(oms[k])) for k in range(ys.size)]
    t0 = time.perf_counter()
    for k, m in enumerate(meas):
        c = ol.tick(m.stamp, m)
    step_us = (time.perf_counter() - t0) / len(meas) * 1e6
    assert c.mode == Mode.ACTIVE

    rt = ControllerRuntime(d.controller, (5.0, 3.0), (2.0, 1.0))
    rt.set_point((1.0, 1.0), (y0,), (float(pts[0].w_y[0]),), tuple(float(v) for v in pts[0].w_u))
    t0 = time.perf_counter()
    for y in ys:
        rt.step((float(y),))
    runtime_step_us = (time.perf_counter() - t0) / ys.size * 1e6

    s = summarize(evaluate_design(pts, d))

    t0 = time.perf_counter()
    ch_sc, ch_nom, ok = [], [], []
    nom = nl.nominal_only(d)
    for L in nl.LOADS:
        base = nl.run_step(L, None, noise=True)
        r_sc = nl.run_step(L, d, noise=True)
        r_nom = nl.run_step(L, nom, noise=True)
        ch_sc.append(r_sc.peak / base.peak - 1.0)
        ch_nom.append(r_nom.peak / base.peak - 1.0)
        # stability verdict on a noise-free repeat (sensor noise would dominate the tail test)
        ok.append(all(m == Mode.ACTIVE for m in r_sc.modes) and nl.settled_and_active(nl.run_step(L, d)))
    ch_sc, ch_nom = np.array(ch_sc), np.array(ch_nom)
    nonlinear_s = time.perf_counter() - t0
    figures = {
        "design_s": round(design_s, 4),
        "design_s_synthetic": round(design_s_synthetic, 4),
        "step_us": round(step_us, 2),
        "runtime_step_us": round(runtime_step_us, 2),
        "n_plants": len(pts),
        "controller_order": int(d.controller.nstates),
        "h2_norm_nominal": round(d.h2.h2_norm, 6),
        "sigma": {f"{r.omega_bar:.2f}": [round(float(v), 4) for v in r.sigma] for r in d.sigmas},
        "enabled_loads": int(sum(r.enabled for r in d.sigmas)),
        "hinf_open": [round(r.hinf_open, 4) for r in d.sigmas],
        "hinf_nominal": [round(r.hinf_nominal, 4) for r in d.sigmas],
        "hinf_scaled": [round(r.hinf_scaled, 4) for r in d.sigmas],
        "identified_speed_peak_reduction_mean": round(s.speed_peak_reduction_mean, 4),
        "identified_temp_peak_reduction_mean": round(s.temp_peak_reduction_mean, 4),
        "identified_nominal_speed_peak_reduction_mean": round(s.nominal_speed_peak_reduction_mean, 4),
        "identified_nominal_temp_peak_reduction_mean": round(s.nominal_temp_peak_reduction_mean, 4),
        "identified_worst_point_change": round(s.worst_point_change, 4),
        "identified_stable_all_loads": s.stable_all_loads,
        "nonlinear_speed_peak_reduction_mean": round(float(-ch_sc[:, 0].mean()), 4),
        "nonlinear_temp_peak_reduction_mean": round(float(-ch_sc[:, 1].mean()), 4),
        "nonlinear_worst_point_change": round(float(ch_sc.max()), 4),
        "nonlinear_stable_all_loads": bool(all(ok)),
        "nonlinear_nominal_speed_peak_reduction_mean": round(float(-ch_nom[:, 0].mean()), 4),
        "nonlinear_nominal_temp_peak_reduction_mean": round(float(-ch_nom[:, 1].mean()), 4),
        "nonlinear_nominal_worst_point_change": round(float(ch_nom.max()), 4),
        "nonlinear_s": round(nonlinear_s, 2),
        "plants": "COBRA order 6 from gt_sim 5.4 experiment (seed 0)",
        "design_goal_met": design_s < 1.0,
        "step_goal_met": step_us < 1000.0,
    }
    t0 = time.perf_counter()
    figures.update(shipped_design_figures())
    figures["shipped_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
