"""Evaluation: valve-health prognosis (`gt_ident.online.prognosis`) on gt_sim's growing deposit.

Scenario (`gt_sim.deposit_growth`): the (3.38) deposit grows linearly, 0.025 of its scale per day, for 30 days;
the unit runs at a random dispatch load between tests; once a day it goes to 70 % load and runs the chapter-3
experiment (r_e U[-4, 4] %, 10 Hz, 8192 samples). Every test is one window through the live node's pipeline
(`online.pipeline.refit` against a healthy baseline of the same seed, tau 0.02, 99 % band). Seeds run in a
pool of 2 processes. Prints one JSON object (last line):

- crossing_time_rel_err_median: at the first test where the true deposit (max |Delta_f(f0^-1(v))| on the
  window's cells, `deposit_growth.true_max_dpsi`) is half of tau, |estimated - true crossing| / true crossing
  time since onset, over the growth seeds (goal <= 0.2); `_of_time_to_go` divides by the time still to go;
  next to the same for a peer: an unweighted least-squares line through max |dPsi| of all windows (what a
  bare slope gives), `peer_ols_rel_err_median`;
- interval_coverage: share of growth seeds whose interval at that point holds the true crossing (goal within
  0.05 of `level`); `interval_coverage_all` the same over every test from there to the crossing;
  `_alarm` variants against the crossing of the seed-mean estimate of max |dPsi| (when gt's FAULT comes, which
  is not the deposit's own crossing: the first-order dPsi reads the deposit a few % high);
- false_warnings: evaluations (after every judged window, as the node does) on healthy runs of the same
  length whose warning (interval within the 14-day horizon) is non-empty (goal 0), and `false_trends` those
  with a significant trend at all;
- cleaning_detected: share of cleaning runs (valve cleaned on day 15) in which a new segment starts at the
  first judged window after the cleaning, found within 2 judged windows (goal 1.0); false_resets on the
  growth and healthy runs (goal 0);
- prognose_ms_median: one `prognose` over 30 windows, warm, median of 9.
Environment: BENCH_PROG_SEEDS (20), BENCH_PROG_HEALTHY (20), BENCH_PROG_CLEAN (10), BENCH_PROG_WORKERS (2),
BENCH_PROG_CACHE (a JSON file keeping the judged windows, to re-run the evaluation only).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for pkg in ("gt_sim", "gt_ident"):
    if str(ROOT / pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / pkg))

import numpy as np  # noqa: E402

from gt_sim import controllers, valve  # noqa: E402
from gt_sim.deposit_growth import (DepositGrowthConfig, daily_tests, scale_at, true_crossing_day,  # noqa: E402
                                   true_max_dpsi)
from gt_sim.excitation import CHAPTER3  # noqa: E402
from gt_sim.simulator import SimConfig, simulate  # noqa: E402

from gt_ident.hammerstein import HammersteinConfig, known_loop_from_tf  # noqa: E402
from gt_ident.online import pipeline  # noqa: E402
from gt_ident.online.prognosis import DAY_S, HealthSample, PrognosisConfig, prognose  # noqa: E402
from gt_ident.windows import Window  # noqa: E402

TAU = 0.02
N = 8192
DAYS = 30.0
RATE = 0.025
CLEAN_DAY = 15.0
HORIZON_S = 14 * DAY_S
CFG = PrognosisConfig()
LOOP = known_loop_from_tf(controllers.c11(0.1), valve.f0, valve.df0)
SEEDS = int(os.environ.get("BENCH_PROG_SEEDS", 20))
HEALTHY = int(os.environ.get("BENCH_PROG_HEALTHY", 20))
CLEAN = int(os.environ.get("BENCH_PROG_CLEAN", 10))
WORKERS = int(os.environ.get("BENCH_PROG_WORKERS", 2))


def window_of(rec, load: float) -> Window:
    cols = pipeline.SIGNAL_COLUMNS + pipeline.EXCITATION_COLUMNS
    n = len(rec.n_gp)
    data = np.column_stack([rec.n_gp, rec.speed_ref + rec.r_e, rec.fuel_demand, np.full(n, load), rec.r_e, rec.u_e1,
                            np.zeros(n)])
    return Window(start=0, columns=cols, data=data)


def scenario(kind: str, seed: int) -> DepositGrowthConfig:
    rate = 0.0 if kind == "healthy" else RATE
    return DepositGrowthConfig(days=DAYS, scale_per_day=rate, seed=seed, n_samples=N,
                               clean_day=CLEAN_DAY if kind == "clean" else None)


def run_unit(job: tuple[str, int]) -> dict:
    """One unit's scenario: its baseline, then every daily test judged (samples + truth per judged window)."""
    kind, seed = job
    cfg = scenario(kind, seed)
    hcfg = HammersteinConfig(td=simulate(SimConfig(sample_rate_hz=10.0), 10).input_delay_samples)
    base_rec = simulate(SimConfig(sample_rate_hz=10.0, load_fraction=cfg.test_load, excitation=CHAPTER3,
                                  seed=900_000 + seed), N)
    res = pipeline.refit(window_of(base_rec, cfg.test_load), 0.1, LOOP, hcfg, None)
    base = pipeline.baseline_from(res, TAU, LOOP)
    rows = []
    for test in daily_tests(cfg):
        r = pipeline.refit(window_of(test.record, cfg.test_load), 0.1, LOOP, hcfg, base)
        row = {"day": test.day, "t": test.t_s, "scale": test.scale, "verdict": r.verdict.value}
        if r.health is not None:
            h = r.health
            row.update(sample=HealthSample.from_health(test.t_s, h).as_json(),
                       true_max=true_max_dpsi(np.asarray(h.v), test.scale) if test.scale > 0 else 0.0)
        rows.append(row)
    return {"kind": kind, "seed": seed, "rows": rows}


def samples_of(unit: dict, upto: int | None = None) -> list[HealthSample]:
    rows = unit["rows"][: None if upto is None else upto + 1]
    return [HealthSample.from_json(r["sample"]) for r in rows if "sample" in r]


def true_crossing_s(unit: dict) -> float:
    """The deposit's own crossing of tau on the cells of the judged window nearest to it [s]."""
    cfg = scenario(unit["kind"], unit["seed"])
    judged = [r for r in unit["rows"] if "sample" in r]
    v = np.asarray(judged[-1]["sample"]["v"])
    day = float("nan")
    for _ in range(3):
        day = true_crossing_day(cfg, v, TAU)
        if math.isnan(day):
            return float("nan")
        near = min(judged, key=lambda r: abs(r["day"] - day))
        v = np.asarray(near["sample"]["v"])
    return day * DAY_S


def alarm_crossing_s(units: list[dict]) -> float:
    """Where the seed-mean max |dPsi| per test crosses tau (linear interpolation between tests) [s]: the
    crossing of what the estimator reads on average (its large-sample value, not one seed's)."""
    days = np.array([r["day"] for r in units[0]["rows"]])
    ys = np.full((len(units), days.size), np.nan)
    for i, u in enumerate(units):
        for j, r in enumerate(u["rows"]):
            if "sample" in r:
                ys[i, j] = HealthSample.from_json(r["sample"]).max_abs
    m = np.nanmean(ys, axis=0)
    k = np.flatnonzero((m[:-1] < TAU) & (m[1:] >= TAU))
    if k.size == 0:
        return float("nan")
    j = int(k[0])
    return float(days[j] + (TAU - m[j]) / (m[j + 1] - m[j]) * (days[j + 1] - days[j])) * DAY_S


def peer_ols(samples: list[HealthSample]) -> float:
    """Crossing time of an unweighted least-squares line through max |dPsi| (NaN if not rising)."""
    t = np.array([s.t for s in samples])
    y = np.array([s.max_abs for s in samples])
    b, a = np.polyfit(t, y, 1)
    return float((TAU - a) / b) if b > 0 else float("nan")


def half_way_index(unit: dict) -> int | None:
    for j, r in enumerate(unit["rows"]):
        if "sample" in r and r["true_max"] >= TAU / 2:
            return j
    return None


def growth_metrics(units: list[dict]) -> dict:
    alarms = []
    rel, rel_go, peer, cover, cover_alarm, cover_all, cover_all_alarm, statuses = [], [], [], [], [], [], [], []
    for i, u in enumerate(units):
        truth = true_crossing_s(u)
        alarm = alarm_crossing_s(units[:i] + units[i + 1:]) if len(units) > 1 else float("nan")   # leave one out
        alarms.append(alarm)
        j = half_way_index(u)
        if j is None or math.isnan(truth):
            statuses.append("no_half_way")
            continue
        hist = samples_of(u, j)
        f = prognose(hist, CFG).max_abs
        statuses.append(f.status)
        t_now = u["rows"][j]["t"]
        onset = scenario(u["kind"], u["seed"]).onset_day * DAY_S
        est = f.crossing_t if f.status == "forecast" else float("inf")
        rel.append(abs(est - truth) / (truth - onset))
        rel_go.append(abs(est - truth) / (truth - t_now))
        po = peer_ols(hist)
        peer.append(abs(po - truth) / (truth - onset) if math.isfinite(po) else float("inf"))
        cover.append(f.status == "forecast" and f.lower_t <= truth <= f.upper_t)
        cover_alarm.append(f.status == "forecast" and f.lower_t <= alarm <= f.upper_t)
        for k in range(j, len(u["rows"])):
            if u["rows"][k]["t"] >= truth or "sample" not in u["rows"][k]:
                continue
            g = prognose(samples_of(u, k), CFG).max_abs
            cover_all.append(g.status == "forecast" and g.lower_t <= truth <= g.upper_t)
            cover_all_alarm.append(g.status == "forecast" and g.lower_t <= alarm <= g.upper_t)
    return {"crossing_time_rel_err_median": float(np.median(rel)) if rel else None,
            "crossing_time_rel_err_max": float(np.max(rel)) if rel else None,
            "crossing_time_rel_err_of_time_to_go_median": float(np.median(rel_go)) if rel_go else None,
            "peer_ols_rel_err_median": float(np.median(peer)) if peer else None,
            "interval_coverage": float(np.mean(cover)) if cover else None,
            "interval_coverage_all": float(np.mean(cover_all)) if cover_all else None,
            "interval_coverage_alarm": float(np.mean(cover_alarm)) if cover_alarm else None,
            "interval_coverage_all_alarm": float(np.mean(cover_all_alarm)) if cover_all_alarm else None,
            "evaluations_all": len(cover_all),
            "status_at_half_way": {s: statuses.count(s) for s in sorted(set(statuses))},
            "true_crossing_day_median": float(np.median([true_crossing_s(u) for u in units]) / DAY_S),
            "alarm_crossing_day": alarm_crossing_s(units) / DAY_S,
            "alarm_minus_true_days_median": float(np.median([(a - true_crossing_s(u)) / DAY_S
                                                             for a, u in zip(alarms, units)]))}


def sequential(unit: dict) -> list:
    """The prognosis after every judged window, as the node computes it."""
    out = []
    judged = [j for j, r in enumerate(unit["rows"]) if "sample" in r]
    for j in judged:
        p = prognose(samples_of(unit, j), CFG)
        out.append((j, p))
    return out


def healthy_metrics(units: list[dict]) -> dict:
    warns, trends, resets, evals, runs_warned = 0, 0, 0, 0, 0
    for u in units:
        seq = sequential(u)
        w = [bool(p.warning(u["rows"][j]["t"], HORIZON_S)) for j, p in seq]
        warns += sum(w)
        runs_warned += any(w)
        trends += sum(p.max_abs.status == "forecast" for _, p in seq)
        resets += len(seq[-1][1].resets) if seq else 0
        evals += len(seq)
    return {"false_warnings": warns, "false_warning_runs": runs_warned, "false_trends": trends,
            "healthy_evaluations": evals, "healthy_resets": resets}


def cleaning_metrics(units: list[dict]) -> dict:
    detected, late = [], []
    for u in units:
        after = [j for j, r in enumerate(u["rows"]) if r["day"] >= CLEAN_DAY and "sample" in r]
        if len(after) < 2:
            detected.append(False)
            continue
        t_first = u["rows"][after[0]]["t"]
        p2 = prognose(samples_of(u, after[1]), CFG)
        detected.append(t_first in p2.resets)
        p_end = prognose(samples_of(u), CFG)
        late.append(len(p_end.resets))
    return {"cleaning_detected": float(np.mean(detected)) if detected else None, "cleaning_runs": len(detected),
            "resets_per_cleaning_run": late}


def simulate_units(jobs: list[tuple[str, int]]) -> list[dict]:
    """Every unit's judged windows, from BENCH_PROG_CACHE (a JSON file) if it holds these jobs, else simulated
    (and written there when the variable is set): the evaluation can be re-run without the simulations."""
    cache = os.environ.get("BENCH_PROG_CACHE", "")
    if cache and Path(cache).is_file():
        units = json.loads(Path(cache).read_text())
        if [(u["kind"], u["seed"]) for u in units] == [tuple(j) for j in jobs]:
            return units
    with ProcessPoolExecutor(WORKERS) as pool:
        units = list(pool.map(run_unit, jobs))
    if cache:
        Path(cache).write_text(json.dumps(units))
    return units


def main() -> dict:
    t0 = time.perf_counter()
    jobs = ([("growth", s) for s in range(SEEDS)] + [("healthy", 100 + s) for s in range(HEALTHY)]
            + [("clean", 200 + s) for s in range(CLEAN)])
    units = simulate_units(jobs)
    by = {k: [u for u in units if u["kind"] == k] for k in ("growth", "healthy", "clean")}
    verdicts = [r["verdict"] for u in units for r in u["rows"]]
    growth = growth_metrics(by["growth"])
    hist = samples_of(by["growth"][0])
    prognose(hist, CFG)
    times = []
    for _ in range(9):
        s = time.perf_counter()
        prognose(hist, CFG)
        times.append(time.perf_counter() - s)
    false_resets = sum(len(prognose(samples_of(u), CFG).resets) for u in by["growth"])
    return {**growth, **healthy_metrics(by["healthy"]), **cleaning_metrics(by["clean"]),
            "false_resets": false_resets + 0, "level": CFG.level, "horizon_days": HORIZON_S / DAY_S,
            "windows": len(verdicts), "invalid_windows": verdicts.count("invalid"),
            "scale_at_day_30": float(scale_at(scenario("growth", 0), DAYS)),
            "seeds": SEEDS, "healthy_runs": HEALTHY, "cleaning_runs_requested": CLEAN,
            "prognose_ms_median": 1e3 * float(np.median(times)), "machine_loaded": os.getloadavg()[0],
            "elapsed_s": time.perf_counter() - t0}


if __name__ == "__main__":
    print(json.dumps(main()))
