"""Evaluation: fuel-valve contamination detection with the local Delta Psi (3.6.4) and its band, on gt_sim.

70 % load, chapter-3 excitation, 10 Hz, N = 8192 per record, tau = 0.02, 99 % band. Prints one JSON
object (last line):
- detection_rate {scale: rate} at contamination scales 0.5, 1, 2 of (3.38) (30 noise seeds each,
  against one healthy baseline); a FAULT needs |Delta Psi| >= tau and outside the band, so 0.5
  (true max 0.015 < tau) is *not* to be flagged; invalid_rate says how many windows gave no verdict
  and invalid_reasons why; located_rate the fraction of valid windows whose argmax_u lies inside the
  deposit (52..63 %), operating_point_shift_u_pct_median the valve-command shift at the same load
  (the healthy reference is continued past the baseline's range there, valve_health.compare);
- false_alarm_rate over 100 independent healthy pairs (goal 0);
- window_false_significant_rate: share of those pairs the window verdict calls significant (Delta Psi outside
  the simultaneous 99 % band at some judged cell, valve_health's module docstring; goal <= 0.02), next to
  window_false_significant_rate_pointwise (outside the pointwise band anywhere, what a per-cell band would say)
  and window_false_significant_rate_excited_range (the simultaneous band over every cell of the excited range
  with the operating point's std taken as exact: the verdict without its two calibration steps);
  z_simultaneous_median, judged_share_median (judged cells / cells) and noise_floor_median (min over the
  judged cells of c s: the smallest |Delta Psi| the band alone could flag, i.e. min_detectable without tau);
- small_deposit_significant_rate {scale: rate} at 0.005 and 0.01 x (3.38) (true max |Delta_f| 1.8e-4 and
  3.7e-4, one to a few noise floors; 30 seeds each against the baseline of the detection runs): what the calibration costs in power, next to
  small_deposit_significant_rate_excited_range (the uncalibrated verdict, with its false share above);
- band_coverage: fraction of cells of those pairs inside the 99 % band (goal 0.99 +- 0.05), and
  z_std, the spread of Delta Psi / s (1 for an exact band, < 1 conservative);
- dpsi_rel_err_median: median |max|Delta Psi| - max|Delta_f|| / max|Delta_f| against the true local
  distortion -Delta_f(f0^{-1}(v)) over the valid contaminated runs (goal <= 0.15), and the
  median shape correlation;
- converged_fraction of the default fit on gt_sim's default experiment (goal 1.0) and the
  iterations (median, max; cap 25);
- bridge_scale_err_max: max |chained max|Delta Psi| / same-design max|Delta Psi| - 1| over the growth cases of
  tests/gt_ident/bridge_cases.py (exact models of a valve fouling after one and two outer-loop redesigns, the
  deposit above and below the operating point; goal <= 0.05), bridge_scale_err_unit_slope the same with the
  first window's own unit slope as the carried scale (what the fitted scale corrects), and
  bridge_scale_err_gtsim on gt_sim with the loop ACTIVE (half the (3.38) deposit at the bridge, the whole one
  later; noise included, tests/gt_ident/online/test_baseline_bridge.py);
- refit_s_median: online.refit of an 8192-sample window (75 % identification, 25 % validation,
  compare), warm, median of 9 windows (goal < 0.5 s).
"""
from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for pkg in ("gt_sim", "gt_ident", "gt_control", "tests/gt_ident", "tests/gt_ident/hammerstein"):
    if str(ROOT / pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / pkg))

import numpy as np  # noqa: E402

from gt_sim import controllers, valve  # noqa: E402
from gt_sim.excitation import CHAPTER3  # noqa: E402
from gt_sim.simulator import SimConfig  # noqa: E402
from gt_sim.simulator import simulate as sim_run  # noqa: E402

from gt_ident.hammerstein import (ClosedLoopData, HammersteinConfig, IdentificationError, compare,  # noqa: E402
                                  fit_hammerstein, known_loop_from_tf, make_baseline)
from gt_ident.online import pipeline  # noqa: E402
from gt_ident.windows import Window  # noqa: E402

N = 8192
LOOP = known_loop_from_tf(controllers.c11(0.1), valve.f0, valve.df0)
U_GRID = np.linspace(0.0, 100.0, 200001)
SCALES = (0.5, 1.0, 2.0)
SMALL_SCALES = (0.005, 0.01)
SEEDS = int(os.environ.get("BENCH_VH_SEEDS", 30))
PAIRS = int(os.environ.get("BENCH_VH_PAIRS", 100))


def record(seed: int, scale: float | None = None):
    cont = None if scale is None else valve.Contamination(scale=scale)
    return sim_run(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=CHAPTER3, seed=seed, contamination=cont), N)


def fit(rec):
    return fit_hammerstein(ClosedLoopData.from_record(rec), LOOP, HammersteinConfig(td=rec.input_delay_samples))


def truth(v: np.ndarray, scale: float) -> np.ndarray:
    """-Delta_f(f0^{-1}(v)), f0 inverted by dense tabulation (independent of gt_ident)."""
    return -valve.delta_f(np.interp(v, valve.f0(U_GRID), U_GRID), valve.Contamination(scale=scale))


def contaminated(base, fits_status: list) -> tuple[dict, dict, list, list, Counter]:
    rate, invalid, rel, corr, why = {}, {}, [], [], Counter()
    loc, shift = {}, {}
    for k, sc in enumerate(SCALES):
        hits = bad = located = 0
        shifts = []
        for j in range(SEEDS):
            try:
                f = fit(record(5000 + 100 * k + j, sc))
                if not f.converged:
                    raise IdentificationError(f"LM {f.status}")
                h = compare(f.model, base, covariance=f.covariance, f0=valve.f0)
            except IdentificationError as exc:
                bad += 1
                why[str(exc).split(":")[0][:60]] += 1
                continue
            hits += int(h.contaminated)
            located += int(52.0 <= h.argmax_u <= 63.0)
            shifts.append(h.shift_u)
            t = truth(h.v, sc)
            rel.append(abs(h.max_abs - np.max(np.abs(t))) / np.max(np.abs(t)))
            corr.append(float(np.corrcoef(h.delta_psi, t)[0, 1]))
        rate[str(sc)] = hits / SEEDS
        invalid[str(sc)] = bad / SEEDS
        loc[str(sc)] = located / max(SEEDS - bad, 1)
        shift[str(sc)] = float(np.median(shifts)) if shifts else float("nan")
    return rate, invalid, rel, corr, why, loc, shift


def uncalibrated(f):
    """The fit's covariance with the operating point's std taken as exact (the verdict without step 1)."""
    return dataclasses.replace(f.covariance, w_bar_dof=float("inf"))


def healthy_pairs(fits_status: list) -> dict:
    alarms, inside, z, worst, sig, sig_pw, sig_all, c, share, floor = 0, [], [], 0.0, 0, 0, 0, [], [], []
    for i in range(PAIRS):
        fa, fb = fit(record(1000 + 2 * i)), fit(record(1001 + 2 * i))
        fits_status += [fa, fb]
        h = compare(fb.model, make_baseline(fa.model, covariance=fa.covariance), covariance=fb.covariance)
        alarms += int(h.contaminated)
        sig += int(h.significant)
        sig_pw += int(np.any(np.abs(h.delta_psi) > h.band))
        sig_all += int(compare(fb.model, make_baseline(fa.model, covariance=uncalibrated(fa)), covariance=uncalibrated(fb),
                               judged_tail=0.0).significant)
        c.append(h.z_simultaneous)
        share.append(float(np.mean(h.judged)))
        floor.append(float(np.min(h.z_simultaneous * h.std[h.judged])))
        inside.append(float(np.mean(np.abs(h.delta_psi) <= h.band)))
        z.append(h.delta_psi / h.std)
        worst = max(worst, h.max_abs)
    return {"false_alarm_rate": alarms / PAIRS, "window_false_significant_rate": sig / PAIRS,
            "window_false_significant_rate_pointwise": sig_pw / PAIRS,
            "window_false_significant_rate_excited_range": sig_all / PAIRS, "z_simultaneous_median": float(np.median(c)),
            "judged_share_median": float(np.median(share)), "noise_floor_median": float(np.median(floor)),
            "band_coverage": float(np.mean(inside)),
            "band_coverage_min_pair": float(np.min(inside)), "z_std": float(np.std(np.concatenate(z))),
            "healthy_max_abs_dpsi": worst}


def small_deposits(f1, fits_status: list) -> dict:
    """Share of windows called significant at deposits of a few noise floors, calibrated and not."""
    base = make_baseline(f1.model, covariance=f1.covariance, f0=valve.f0)
    raw = make_baseline(f1.model, covariance=uncalibrated(f1), f0=valve.f0)
    rate, rate_all = {}, {}
    for k, sc in enumerate(SMALL_SCALES):
        hits = hits_all = n = 0
        for j in range(SEEDS):
            f = fit(record(5900 + 100 * k + j, sc))
            fits_status.append(f)
            if not f.converged:
                continue
            n += 1
            hits += int(compare(f.model, base, covariance=f.covariance, f0=valve.f0).significant)
            hits_all += int(compare(f.model, raw, covariance=uncalibrated(f), f0=valve.f0, judged_tail=0.0).significant)
        rate[str(sc)], rate_all[str(sc)] = hits / max(n, 1), hits_all / max(n, 1)
    return {"small_deposit_significant_rate": rate, "small_deposit_significant_rate_excited_range": rate_all}


def window_of(rec) -> Window:
    cols = pipeline.SIGNAL_COLUMNS + pipeline.EXCITATION_COLUMNS
    # TurbineSignals.speed_ref (what C11 sees) includes r_e; the record's speed_ref is the set point
    data = np.column_stack([rec.n_gp, rec.speed_ref + rec.r_e, rec.fuel_demand, np.full(N, 0.7), rec.r_e, rec.u_e1,
                            np.zeros(N)])
    return Window(start=0, columns=cols, data=data)


def refit_times(base, k: int = 9) -> tuple[list, list]:
    cfg = HammersteinConfig(td=record(1).input_delay_samples)
    wins = [window_of(record(7000 + i)) for i in range(k + 1)]
    pipeline.refit(wins[0], 0.1, LOOP, cfg, base)  # warm-up
    times, verdicts = [], []
    for w in wins[1:]:
        t0 = time.perf_counter()
        r = pipeline.refit(w, 0.1, LOOP, cfg, base)
        times.append(time.perf_counter() - t0)
        verdicts.append(r.verdict.value)
    return times, verdicts


def bridge_scale() -> dict:
    """The carried reference's scale on exact growth cases (fitted k, and the unit slope it replaces) and on
    gt_sim."""
    import bridge_cases as bc
    from gt_ident.hammerstein import valve_health as vh

    fitted = [bc.growth_case(c, d, seed=i).scale_err for i, (c, d) in enumerate(bc.CASES)]
    real_rescaled = vh._rescaled
    vh._rescaled = lambda m, unit, scale, cov: real_rescaled(m, unit, dataclasses.replace(scale, k=1.0), cov)
    try:
        unit = [bc.growth_case(c, d, seed=i).scale_err for i, (c, d) in enumerate(bc.CASES)]
    finally:
        vh._rescaled = real_rescaled
    return {"bridge_scale_err_max": max(fitted), "bridge_scale_err_unit_slope": max(unit),
            "bridge_cases": len(fitted), "bridge_scale_err_gtsim": bridge_scale_gtsim()}


def bridge_scale_gtsim() -> float:
    import outer_sim
    from outer_sim import CFG
    from outer_sim import sim_loop as _loop

    from gt_control.design import design_outer_loop

    def run(design, seed, baselines, scale):
        w, paths, _ = outer_sim.closed_loop_window(design, seed=seed, scale=scale)
        return pipeline.refit(w, outer_sim.DT, _loop(), CFG, baselines, outer=paths)

    a = outer_sim.design_at_signal_rate()
    b = design_outer_loop(list(outer_sim.family_points(seed=2)), 0.6)
    root = pipeline.baseline_from(run(a, 30, None, None), 0.02, _loop())
    bridged = pipeline.bridge_from(run(a, 53, pipeline.BaselineSet(root), 0.5), run(b, 54, pipeline.BaselineSet(root), 0.5),
                                   0.02, _loop())
    later = run(b, 55, pipeline.BaselineSet(root, (bridged,)), 1.0)
    same = run(a, 55, pipeline.BaselineSet(root), 1.0)
    return abs(later.health.max_abs / same.health.max_abs - 1.0)


def main() -> dict:
    t0 = time.perf_counter()
    f1 = fit(record(1))
    base = make_baseline(f1.model, covariance=f1.covariance, f0=valve.f0)
    fits_status = [f1]
    times, verdicts = refit_times(base)
    rate, invalid, rel, corr, why, loc, shift = contaminated(base, fits_status)
    true_max = {str(sc): float(np.max(valve.delta_f(U_GRID, valve.Contamination(scale=sc)))) for sc in SCALES}
    pairs = healthy_pairs(fits_status)
    small = small_deposits(f1, fits_status)
    its = [f.iterations for f in fits_status]
    return {
        "detection_rate": rate,
        "invalid_rate": invalid,
        "invalid_reasons": dict(why),
        "located_rate": loc, "operating_point_shift_u_pct_median": shift,
        "true_max_abs_delta_f": true_max,
        "note_0.5": "0.5 x (3.38): true local distortion max 0.015 < tau 0.02, below tau by design (not a FAULT)",
        **pairs,
        **small,
        **bridge_scale(),
        "dpsi_rel_err_median": float(np.median(rel)) if rel else float("nan"),
        "shape_corr_median": float(np.median(corr)) if corr else float("nan"),
        "converged_fraction": float(np.mean([f.converged for f in fits_status])),
        "iterations_median": float(np.median(its)), "iterations_max": int(max(its)),
        "refit_s_median": float(np.median(times)), "refit_verdicts": dict(Counter(verdicts)),
        "seeds_per_scale": SEEDS, "healthy_pairs": PAIRS, "tau": base.tau, "confidence": base.confidence,
        "machine_loaded": os.getloadavg()[0], "elapsed_s": time.perf_counter() - t0,
    }


if __name__ == "__main__":
    print(json.dumps(main()))
