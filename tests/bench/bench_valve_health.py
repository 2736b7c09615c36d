"""Evaluation: fuel-valve contamination detection with Delta Psi (dissertation 3.6.4) on gt_sim data.

70 % load, chapter-3 excitation, 10 Hz, N = 8192 per record, tau = 0.02, baseline = one healthy
record. Prints one JSON object (last line) with at least detected, false_alarms, shape_corr and
min_detectable_scale (smallest contamination scale of (3.38) detected in every seed, with every
larger scale detected too, while the healthy pairs raise no alarm).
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

from gt_ident.hammerstein.model import ClosedLoopData, IdentificationError, known_loop_from_tf  # noqa: E402
from gt_ident.hammerstein.fit import HammersteinConfig, fit_hammerstein  # noqa: E402
from gt_ident.hammerstein.valve_health import DEFAULT_TAU, compare, make_baseline, true_delta_psi  # noqa: E402

N = 8192
LOOP = known_loop_from_tf(controllers.c11(0.1), valve.f0, valve.df0)
U_GRID = np.linspace(0.0, 100.0, 20001)
SCALES = (0.02, 0.05, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3, 0.5, 0.75, 1.0)
SEEDS_PER_SCALE = 3
HEALTHY_PAIRS = 20


def fit(seed: int, scale: float | None = None):
    cont = None if scale is None else valve.Contamination(scale=scale)
    rec = sim_run(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=CHAPTER3, seed=seed, contamination=cont), N)
    return fit_hammerstein(ClosedLoopData.from_record(rec), LOOP, HammersteinConfig(td=rec.input_delay_samples)).model


def truth(v: np.ndarray, scale: float, h: float) -> np.ndarray:
    u_of_v = np.interp(v, valve.f0(U_GRID), U_GRID)
    return true_delta_psi(v, valve.delta_f(u_of_v, valve.Contamination(scale=scale)), h)


def main() -> dict:
    t0 = time.perf_counter()
    base = make_baseline(fit(1))
    # default contamination (3.38), three independent records
    det, mx, corr, mag = [], [], [], []
    for seed in (2, 3, 4):
        res = compare(fit(seed, 1.0), base)
        tr = truth(res.v, 1.0, base.h)
        det.append(res.contaminated)
        mx.append(res.max_abs)
        corr.append(float(np.corrcoef(np.abs(res.delta_psi), np.abs(tr))[0, 1]))
        mag.append(res.max_abs / float(np.max(np.abs(tr))))
    # healthy vs healthy, independent seeds
    healthy = []
    for i in range(HEALTHY_PAIRS):
        b_i = make_baseline(fit(1000 + 2 * i))
        healthy.append(compare(fit(1001 + 2 * i), b_i).max_abs)
    false_alarms = int(sum(h >= DEFAULT_TAU for h in healthy))
    # contamination scale scan against the seed-1 baseline
    rate, scan_max, scan_min, errors = {}, {}, {}, 0
    for k, sc in enumerate(SCALES):
        hits, vals = 0, []
        for j in range(SEEDS_PER_SCALE):
            try:
                res = compare(fit(2000 + 10 * k + j, sc), base)
            except IdentificationError:
                errors += 1
                continue
            hits += int(res.contaminated)
            vals.append(res.max_abs)
        rate[sc] = hits / SEEDS_PER_SCALE
        scan_max[sc] = float(np.median(vals)) if vals else float("nan")
        scan_min[sc] = float(np.min(vals)) if vals else float("nan")
    min_scale = None
    if false_alarms == 0:
        for i, sc in enumerate(SCALES):
            if all(rate[s] == 1.0 for s in SCALES[i:]):
                min_scale = sc
                break
    # what the metric's own noise floor would allow: threshold at twice the worst healthy value
    tau_noise = 2.0 * float(max(healthy))
    min_scale_noise = None
    for i, sc in enumerate(SCALES):
        if all(scan_min[s] >= tau_noise for s in SCALES[i:]):
            min_scale_noise = sc
            break
    return {
        "detected": bool(all(det)),
        "detected_runs": [bool(d) for d in det],
        "max_abs_dpsi_default": [float(x) for x in mx],
        "shape_corr": float(min(corr)),
        "shape_corr_runs": corr,
        "magnitude_ratio_vs_truth": [float(x) for x in mag],
        "tau": DEFAULT_TAU,
        "healthy_pairs": HEALTHY_PAIRS,
        "false_alarms": false_alarms,
        "healthy_max_abs_dpsi": float(max(healthy)),
        "healthy_median_abs_dpsi": float(np.median(healthy)),
        "scale_detection_rate": {str(k): v for k, v in rate.items()},
        "scale_median_max_abs_dpsi": {str(k): v for k, v in scan_max.items()},
        "scan_identification_errors": errors,
        "min_detectable_scale": min_scale,
        "tau_noise_floor_x2": tau_noise,
        "min_detectable_scale_at_tau_noise_floor_x2": min_scale_noise,
        "elapsed_s": time.perf_counter() - t0,
    }


if __name__ == "__main__":
    print(json.dumps(main()))
