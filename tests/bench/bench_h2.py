"""Benchmark of the scaled H2 outer loop core (gt_control): design time and per-step cost.

    design_s : discrete H2 synthesis on the nominal plant + output scaling (5.29) over six plants
               (median of several runs), goal < 1 s
    step_us  : one OuterLoop.tick in ACTIVE mode (supervisor checks + schedule lookup + controller
               step + saturation/rate limit: the node's code path per sample), goal < 1000 us
Plants: the synthetic (5.7)-shaped family of tests/gt_control/synthetic_plants.py (order 6, loads
0.4..0.9) until identified COBRA plants are wired in.  Prints one JSON object as its last line.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "gt_sim", ROOT / "gt_ident", ROOT / "gt_control", ROOT / "tests" / "gt_control"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import numpy as np  # noqa: E402

import synthetic_plants as sp  # noqa: E402
from gt_control.closed_loop import summarize  # noqa: E402
from gt_control.control_report import evaluate_design  # noqa: E402
from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402
from gt_control.runtime import ControllerRuntime  # noqa: E402
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig  # noqa: E402


def main() -> None:
    pts = [OperatingPoint.unscaled(L, P) for L, P in sp.family(6)]
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        d = design_outer_loop(pts)
        times.append(time.perf_counter() - t0)
    design_s = float(np.median(times))

    ol = OuterLoop(SupervisorConfig(dt=sp.TS), enabled=True)
    ol.set_model(d)
    t = 0.0
    rng = np.random.default_rng(0)
    ys = 0.05 * rng.standard_normal(20000)
    oms = 0.45 + 0.4 * rng.random(20000)
    for _ in range(20):
        ol.tick(t, Measurement(t, (0.0,), 0.6))
        t += sp.TS
    assert ol.mode == Mode.ACTIVE
    meas = [Measurement(t + k * sp.TS, (float(ys[k]),), float(oms[k])) for k in range(ys.size)]
    t0 = time.perf_counter()
    for k, m in enumerate(meas):
        c = ol.tick(m.stamp, m)
    step_us = (time.perf_counter() - t0) / len(meas) * 1e6
    assert c.mode == Mode.ACTIVE

    rt = ControllerRuntime(d.controller, (5.0, 3.0), (2.0, 1.0))
    t0 = time.perf_counter()
    for y in ys:
        rt.step((float(y),))
    runtime_step_us = (time.perf_counter() - t0) / ys.size * 1e6

    s = summarize(evaluate_design(pts, d))
    figures = {
        "design_s": round(design_s, 4),
        "step_us": round(step_us, 2),
        "runtime_step_us": round(runtime_step_us, 2),
        "n_plants": len(pts),
        "controller_order": int(d.controller.nstates),
        "h2_norm_nominal": round(d.h2.h2_norm, 6),
        "sigma": {f"{r.omega_bar:.1f}": [round(float(v), 4) for v in r.sigma] for r in d.sigmas},
        "hinf_open": [round(r.hinf_open, 4) for r in d.sigmas],
        "hinf_nominal": [round(r.hinf_nominal, 4) for r in d.sigmas],
        "hinf_scaled": [round(r.hinf_scaled, 4) for r in d.sigmas],
        "synthetic_speed_peak_reduction_mean": round(s.speed_peak_reduction_mean, 4),
        "synthetic_temp_peak_reduction_mean": round(s.temp_peak_reduction_mean, 4),
        "synthetic_worst_point_change": round(s.worst_point_change, 4),
        "synthetic_stable_all_loads": s.stable_all_loads,
        "plants": "synthetic (tests/gt_control/synthetic_plants.py)",
        "design_goal_met": design_s < 1.0,
        "step_goal_met": step_us < 1000.0,
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
