"""Benchmark: full closed-loop Hammerstein refit on gt_sim data (70 % load, 10 Hz, chapter-3 excitation).

N = 8192, M = 9, (n_a*, n_b*) = (3, 2), n_e = 5, <= 10 LM iterations. Goal: refit_s_median < 0.5 s.
Prints one JSON object (last line). Time split: closed-loop simulation (Newton on the banded
closed-loop system), gradient filtering (closed-loop sensitivities, one banded solve with one
right-hand side per parameter), LM linear algebra, initialisation (LS + reduction).
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for pkg in ("gt_sim", "gt_ident", "gt_control"):
    if str(ROOT / pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / pkg))

import numpy as np  # noqa: E402

from gt_sim import controllers, valve  # noqa: E402
from gt_sim.excitation import CHAPTER3  # noqa: E402
from gt_sim.simulator import SimConfig  # noqa: E402
from gt_sim.simulator import simulate as sim_run  # noqa: E402

from gt_ident.hammerstein.model import ClosedLoopData, known_loop_from_tf, simulate, simulate_reference  # noqa: E402
from gt_ident.hammerstein.fit import HammersteinConfig, fit_hammerstein  # noqa: E402

N = 8192
REPEATS = 7


def main() -> dict:
    t0 = time.perf_counter()
    rec = sim_run(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=CHAPTER3, seed=1), N)
    t_sim_data = time.perf_counter() - t0
    data = ClosedLoopData.from_record(rec)
    loop = known_loop_from_tf(controllers.c11(rec.dt), valve.f0, valve.df0)
    cfg = HammersteinConfig(n_a=3, n_b=2, n_e=5, M=9, td=rec.input_delay_samples)  # default cap (25)
    fit_hammerstein(data, loop, cfg)  # warm-up (imports, caches)
    fits, wall = [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fits.append(fit_hammerstein(data, loop, cfg))
        wall.append(time.perf_counter() - t0)
    med = lambda key: float(np.median([f.timing[key] for f in fits]))  # noqa: E731
    f = fits[0]
    total = float(np.median(wall))
    # one closed-loop simulation: fast path vs per-sample reference recursion
    t0 = time.perf_counter()
    tr = simulate(f.model, loop, data.r, data.u_add, u0=data.u0)
    t_newton = time.perf_counter() - t0
    t0 = time.perf_counter()
    y_ref = simulate_reference(f.model, loop, data.r, data.u_add, u0=data.u0)
    t_ref = time.perf_counter() - t0
    res = {
        "N": N,
        "M": cfg.M,
        "orders": [cfg.n_a, cfg.n_b],
        "n_e": cfg.n_e,
        "refit_s_median": total,
        "refit_s_min": float(np.min(wall)),
        "iterations": int(f.iterations),
        "converged": bool(f.converged),
        "status": f.status,
        "max_iter": cfg.max_iter,
        "cov_s": med("cov_s"),
        "s_per_iteration": med("lm_s") / max(f.iterations, 1),
        "init_s": med("init_s"),
        "simulate_s": med("simulate_s"),
        "gradient_s": med("gradient_s"),
        "lm_solve_s": med("solve_s"),
        "simulate_fraction": med("simulate_s") / total,
        "gradient_fraction": med("gradient_s") / total,
        "n_simulations": int(f.timing["n_simulations"]),
        "reduction": f.timing["reduction"],
        "V0": f.V0,
        "V1": f.V1,
        "V_final": f.V,
        "one_sim_newton_s": t_newton,
        "newton_steps_cold": int(tr.newton_steps),
        "one_sim_reference_loop_s": t_ref,
        "newton_vs_reference_max_abs": float(np.max(np.abs(tr.y - y_ref))),
        "gt_sim_record_s": t_sim_data,
        "goal_refit_s_median_lt_0_5": bool(total < 0.5),
        "machine_loadavg_1min": os.getloadavg()[0],
    }
    return res


if __name__ == "__main__":
    print(json.dumps(main()))
