"""Benchmark of COBRA (dissertation 5.2.2) and the 5.4 family figures.

Run from the repo root:  python tests/bench/bench_cobra.py
Last stdout line: one JSON object.  Key figure: fit_s_median = median wall time of one COBRA fit
(N = 1500, lag window [-100, 100], n = 6, 10 block rows, B by covariance least squares, D = 0) on the gt_sim
experiment at Omega_bar = 0.6 (goal < 0.1 s).  Also reported: the full per-load pipeline time,
validation fits per load and order, stability, the lag-window study, family spreads with and without
scaling, and COBRA vs MOESP on the same data.

``lag_window_auto``: the window `gt_ident.cobra.lag` chooses for each load (span 10 s / 25 s at the sample
period, held-out fit on the identification samples) at 4 Hz (the paper's rate) and at 10 Hz (the live rate),
seeds 0 and 1, with the family's validation z fits before (the paper's +-100 lags) and after, and the mean
change per output.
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

from timing import median_time  # noqa: E402
from gt_ident.cobra import cobra  # noqa: E402
from gt_ident.cobra.experiment import FAMILY_LOADS, family_signals  # noqa: E402
from gt_ident.cobra.family import (IdentSettings, eigenvalue_table, identify_family,  # noqa: E402
                                   identify_generalized_plant, informative_lag, lag_window_study,
                                   make_scaling,
                                   open_loop_comparison, peak_spread, sensitivity_spread,
                                   step_w_to_z)
from gt_ident.cobra.generalized_plant import ScalingSchedule  # noqa: E402


def main() -> dict:
    out: dict = {"N": 1500, "lag_window": [-100, 100], "order": 6, "block_rows": 10}
    t = time.perf_counter()
    sig = family_signals(FAMILY_LOADS, seed=0)
    out["simulate_family_s"] = round(time.perf_counter() - t, 3)
    s06 = sig[0.6]
    sc = make_scaling(s06, 1500, "per_unit")
    eta, nu = sc.scale_eta(s06.eta[:1500]), sc.scale_nu(s06.nu[:1500])
    out["fit_s_median"] = round(median_time(lambda: cobra(eta, nu, 6, lag_window=(-100, 100), block_rows=10,
                                                           dt=0.25, feedthrough=False), 21), 5)
    out["fit_s_median_window400"] = round(median_time(
        lambda: cobra(eta, nu, 6, lag_window=(-400, 400), block_rows=10, dt=0.25, feedthrough=False), 5), 5)
    out["identify_plant_s_median"] = round(median_time(lambda: identify_generalized_plant(s06), 11), 5)
    out["fit_goal_s"] = 0.1
    out["fit_goal_met"] = out["fit_s_median"] < 0.1

    fams = {n: identify_family(sig, IdentSettings(order=n)) for n in (4, 5, 6)}
    for n, fam in fams.items():
        out[f"n{n}_all_stable"] = all(g.stable for g in fam)
        out[f"n{n}_fit_z1"] = [round(g.fit_z[0], 1) for g in fam]
        out[f"n{n}_fit_z2"] = [round(g.fit_z[1], 1) for g in fam]
        out[f"n{n}_max_abs_eig"] = [round(g.max_abs_eig, 4) for g in fam]
    out["loads"] = [round(g.omega_bar, 3) for g in fams[6]]
    out["table_5_1_n6"] = np.round(eigenvalue_table(fams[6]), 4).tolist()
    raw = identify_family(sig, IdentSettings(order=6, scaling="unit", normalise_gains=False))
    out["step_peak_spread_scaled"] = np.round(peak_spread(fams[6]), 3).tolist()
    out["step_peak_spread_unscaled"] = np.round(peak_spread(raw, physical=True), 3).tolist()
    out["sensitivity_spread_scaled"] = np.round(sensitivity_spread(fams[6]), 3).tolist()
    out["sensitivity_spread_unscaled"] = np.round(sensitivity_spread(raw, physical=True), 3).tolist()
    fam_u = identify_family(sig, IdentSettings(order=6, normalise_columns="u"))
    out["step_peak_spread_scaled_on_u_channels"] = np.round(peak_spread(fam_u), 3).tolist()
    pu = identify_family(sig, IdentSettings(order=6, normalise_gains=False))
    sched = ScalingSchedule.from_plants([g for g in fams[6] if round(g.omega_bar, 1) in (0.9, 0.7, 0.5, 0.4)])
    ref = np.array([np.abs(step_w_to_z(g)).max(axis=0) for g in fams[6]]).mean(axis=0)
    out["held_out_peak_rel_error"] = {
        f"{g.omega_bar:.2f}": np.round(np.abs(step_w_to_z(g.rescaled(sched.at(g.omega_bar)))).max(axis=0) / ref - 1,
                                       3).tolist()
        for g in pu if round(g.omega_bar, 1) in (0.8, 0.6)}
    windows = [(-50, 50), (-100, 100), (-200, 200), (-400, 400)]
    study = {}
    for load in FAMILY_LOADS:
        for win, stable, eig, fit in lag_window_study(sig[load], windows):
            study.setdefault(f"{win[0]}_{win[1]}", []).append(
                {"load": load, "stable": bool(stable), "max_abs_eig": round(eig, 4), "fit_z_mean": round(fit, 1)})
    out["lag_window_study"] = study
    out["informative_lag"] = [informative_lag(sig[L]) for L in FAMILY_LOADS]
    cmp_rows = [open_loop_comparison(sig[L], IdentSettings(order=6), "moesp") for L in FAMILY_LOADS]
    out["cobra_fit_z_mean"] = round(float(np.mean([r.fit_z_cobra for r in cmp_rows])), 2)
    out["moesp_fit_z_mean"] = round(float(np.mean([r.fit_z_open_loop for r in cmp_rows])), 2)
    from gt_ident.cobra.family import family_shape
    fs = family_shape(pu)
    out["physical_shape_spread_z1_z2"] = np.round(fs.shape_spread, 3).tolist()
    out["physical_peak_gain_spread_z1_z2"] = np.round(fs.peak_gain_spread, 3).tolist()
    out["physical_t_peak_s_0.9_vs_0.4"] = [fs.t_peak_s[0].tolist(), fs.t_peak_s[-1].tolist()]
    out["order_auto_per_load"] = [identify_generalized_plant(sig[L], IdentSettings(order=None)).order
                                  for L in FAMILY_LOADS]
    from gt_ident.cobra.family import family_order
    fo = family_order(sig)
    out["order_auto_family"] = fo.order
    out["order_auto_candidates_holdout_fit"] = dict(zip(map(str, fo.candidates), np.round(fo.holdout_fit, 1).tolist()))
    out["bd_used_window_0_100"] = cobra(eta, nu, 6, lag_window=(0, 100), block_rows=10, dt=0.25,
                                        feedthrough=False).bd_used
    out["lag_window_auto"] = _lag_window_auto()
    out.update(_synthetic_bias())
    out.update(_linearisation_bias(sig))
    return out


def _lag_window_auto() -> dict:
    from gt_ident.cobra.lag import PAPER_WINDOW

    out = {}
    for rate in (4.0, 10.0):
        rows, d = [], []
        for seed in (0, 1):
            sig = family_signals(FAMILY_LOADS, seed=seed, n_samples=3000, sample_rate_hz=rate)
            paper = identify_family(sig, IdentSettings(order=6, lag_window=PAPER_WINDOW))
            auto = identify_family(sig, IdentSettings(order=6))
            for p, a in zip(paper, auto):
                rows.append({"seed": seed, "load": round(a.omega_bar, 2), "window": list(a.lag_window),
                             "fit_z_paper": [round(v, 1) for v in p.fit_z], "fit_z_auto": [round(v, 1) for v in a.fit_z]})
                d.append(np.array(a.fit_z) - np.array(p.fit_z))
        out[f"{rate:g}_hz"] = {"per_load": rows, "fit_z_change_mean": np.round(np.mean(d, axis=0), 2).tolist(),
                               "fit_z_change_min": np.round(np.min(d, axis=0), 2).tolist(),
                               "windows_changed": sum(r["window"] != list(PAPER_WINDOW) for r in rows)}
    return out


def _linearisation_bias(sig) -> dict:
    """Relative frequency-response error of the y rows (speed, T5, P2) against gt_sim's local
    linearisation, n = 6, per load: COBRA +-100, COBRA +-400, MOESP on the same scaled data."""
    import dataclasses

    import control
    from gt_ident.cobra.family import truth_error
    from gt_ident.subspace.ssi import identify
    from gt_sim.linearize import linearize
    from gt_sim.simulator import SimConfig

    rows: dict = {"cobra_100": [], "cobra_400": [], "moesp": []}
    orders: dict = {n: [] for n in (4, 5, 6, 7, 8)}
    for load in FAMILY_LOADS:
        t = linearize(SimConfig(sample_rate_hz=4.0, load_fraction=load)).to_ss()
        truth = control.ss(t.A, np.asarray(t.B)[:, [2, 0, 1]], np.asarray(t.C)[:3],
                           np.asarray(t.D)[:3][:, [2, 0, 1]], t.dt)
        s = sig[load]
        for n in orders:
            orders[n].append(truth_error(identify_generalized_plant(s, IdentSettings(order=n)), truth))
        g = identify_generalized_plant(s, IdentSettings(order=6))
        rows["cobra_100"].append(truth_error(g, truth))
        rows["cobra_400"].append(truth_error(identify_generalized_plant(
            s, IdentSettings(order=6, lag_window=(-400, 400))), truth))
        sc = make_scaling(s, 1500, "per_unit")
        eg, ng = sc.scale_eta(s.eta), sc.scale_nu(s.nu)
        r = identify(eg[:1500], ng[:1500], order=6, rows=10, method="moesp", dt=0.25)
        rows["moesp"].append(truth_error(dataclasses.replace(g, system=r.sys, scaling=sc), truth))
    out = {f"linearisation_err_{k}_speed_t5_p2": np.round(np.mean(v, axis=0), 3).tolist()
           for k, v in rows.items()}
    out["linearisation_err_cobra_by_order_speed_t5_p2"] = {
        str(n): np.round(np.mean(v, axis=0), 3).tolist() for n, v in orders.items()}
    return out


def _synthetic_bias() -> dict:
    """Exact-truth comparison on the synthetic closed loop: relative frequency-response error of COBRA
    and MOESP (same data, eta exogenous; and eta measured with 50 % noise, xi = true excitation)."""
    from gt_ident.cobra.synthetic import default_loop, simulate_loop
    from gt_ident.cobra.generalized_plant import freq_response
    from gt_ident.subspace.ssi import identify

    loop = default_loop()
    truth = loop.generalized_plant()
    om = np.linspace(1e-3, np.pi, 200)
    h0 = freq_response(truth, om)
    err = lambda s: float(np.abs(freq_response(s, om) - h0).max() / np.abs(h0).max())  # noqa: E731
    e_c, e_m = [], []
    for seed in range(6):
        eta, nu = simulate_loop(loop, 1500, seed=seed, meas_noise=0.02, proc_noise=0.02)
        e_c.append(err(cobra(eta, nu, 6).system))
        e_m.append(err(identify(eta, nu, order=6, rows=10, method="moesp").sys))
    eta, nu = simulate_loop(loop, 30000, seed=1, meas_noise=0.01, proc_noise=0.01)
    eta_m = eta + 0.5 * eta.std(axis=0) * np.random.default_rng(51).standard_normal(eta.shape)
    return {"synthetic_err_cobra_N1500": round(float(np.mean(e_c)), 4),
            "synthetic_err_moesp_N1500": round(float(np.mean(e_m)), 4),
            "synthetic_noisy_input_err_cobra_N30000": round(err(cobra(eta_m, nu, 6, xi=eta).system), 4),
            "synthetic_noisy_input_err_moesp_N30000": round(
                err(identify(eta_m, nu, order=6, rows=10, method="moesp").sys), 4)}


if __name__ == "__main__":
    print(json.dumps(main()))
