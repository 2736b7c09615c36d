#!/usr/bin/env python3
"""The outer loop at the signals' rate (0.1 s on gt_sim's 10 Hz stream): two ways, measured.

(a) identify the COBRA family at 0.1 s and design K_p there;
(b) identify at 0.2 s (the previous one-stream setting), design there, resample K_p to 0.1 s (Tustin
    d2c, then c2d), check it stable on the family identified at 0.1 s.

Figures: COBRA validation fits (z1, z2) per load at 0.1 / 0.2 / 0.25 s; 5 % load-step peaks of |speed
error| and |T5 error| on the nonlinear gt_sim at 10 Hz (noise on) for the existing controllers alone,
(a), (b) and the 0.2 s design held over 2 samples (what ran before); spectral radius of (b) on the 0.1 s
family. Prints one JSON object as its last line.

    python ros2_ws/tools/outer_rate_study.py [--loads 0.6 0.7 0.8]
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import control
import numpy as np

from gt_control.design import OperatingPoint, design_outer_loop
from gt_control.h2 import closed_loop_matrices
from gt_control.supervisor import Measurement, OuterLoop, SupervisorConfig
from gt_ident.cobra.experiment import family_signals
from gt_ident.cobra.family import IdentSettings, identify_family
from gt_sim.simulator import SimConfig, Simulator

CFG = dict(u_max=(5.0, 5.0), rate_max=(5.0, 4.0), recover_s=0.0)


def family(loads, rate_hz: float, seed: int = 0):
    fam = identify_family(family_signals(loads=loads, seed=seed, n_samples=3000, sample_rate_hz=rate_hz),
                          IdentSettings(order=6, feedthrough=False))
    return fam, [OperatingPoint.from_identified(g) for g in fam]


def tustin_resample(K: control.StateSpace, dt_new: float) -> control.StateSpace:
    """Discrete K at K.dt -> continuous (inverse Tustin) -> discrete at dt_new (Tustin)."""
    A, B, C, D = (np.asarray(M, float) for M in (K.A, K.B, K.C, K.D))
    T = float(K.dt)
    F = np.linalg.inv(np.eye(A.shape[0]) + A)
    Ac, Bc, Cc, Dc = (2.0 / T) * (A - np.eye(A.shape[0])) @ F, (2.0 / T) * F @ B, 2.0 * C @ F, D - C @ F @ B
    return control.sample_system(control.ss(Ac, Bc, Cc, Dc), dt_new, method="tustin")


def step_peak(load: float, design, hold: int = 1, seed: int = 0, n_pre: int = 300, n_post: int = 1200):
    sim = Simulator(SimConfig(sample_rate_hz=10.0, load_fraction=load, seed=seed))
    ol = None
    if design is not None:
        ol = OuterLoop(SupervisorConfig(dt=float(design.dt), **CFG), enabled=True)
        assert ol.set_model(design) == "", "design refused"
    u, e, active = (0.0, 0.0), [], True
    for k in range(n_pre + n_post):
        if k == n_pre:
            sim.step_load(0.05 if load + 0.05 <= 0.9 else -0.05)
        s = sim.step(*u)
        if ol is not None and k % hold == 0:
            c = ol.tick(s.t, Measurement(s.t, (s.n_gp,), s.load_fraction))
            u = c.u
            active = active and (k < n_pre // 2 or c.mode.value == "ACTIVE")
        e.append((s.speed_ref - s.n_gp, s.t5_ref - s.t5))
    e = np.array(e)
    z = np.abs(e[n_pre:] - e[n_pre - 20:n_pre].mean(axis=0))
    return [round(float(v), 4) for v in z.max(axis=0)], bool(active)


def spectral_radius(points, K, design) -> list[float]:
    """Spectral radius of F_l(G_l, diag(sigma_l) K) on each plant (sigma of ``design`` at that load)."""
    out = []
    for p in points:
        P = p.plant.select_measurements([0])
        sig = min(design.sigmas, key=lambda r: abs(r.omega_bar - p.omega_bar)).sigma
        S = np.diag(np.nan_to_num(np.asarray(sig, float)))
        Acl = closed_loop_matrices(P, K.A, K.B, S @ np.asarray(K.C), S @ np.asarray(K.D))[0]
        out.append(round(float(np.max(np.abs(np.linalg.eigvals(Acl)))), 4))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=float, nargs="+", default=[0.6, 0.7, 0.8])
    a = ap.parse_args(argv)
    loads = tuple(a.loads)
    out: dict = {"loads": list(loads)}
    fams = {}
    for dt in (0.1, 0.2, 0.25):
        fam, pts = family(loads, 1.0 / dt)
        fams[dt] = pts
        out[f"cobra_fit_pct_{dt:g}s"] = {f"{g.scaling.omega_bar:.2f}": [round(float(f), 1) for f in g.fit_pct]
                                         for g in fam}
    d01 = design_outer_loop(fams[0.1], 0.6)
    d02 = design_outer_loop(fams[0.2], 0.6)
    k_res = tustin_resample(d02.controller, 0.1)
    d_res = replace(d02, controller=k_res)
    out["resampled_spectral_radius_on_0.1s_family"] = spectral_radius(fams[0.1], k_res, d02)
    out["identified_0.1s_spectral_radius"] = spectral_radius(fams[0.1], d01.controller, d01)
    out["sigma_0.1s"] = {f"{s.omega_bar:.2f}": [round(float(v), 3) for v in s.sigma] for s in d01.sigmas}
    out["sigma_0.2s"] = {f"{s.omega_bar:.2f}": [round(float(v), 3) for v in s.sigma] for s in d02.sigmas}
    peaks = {}
    for load in loads:
        row = {"existing": step_peak(load, None)[0]}
        for name, d, hold in (("identified_0.1s", d01, 1), ("resampled_0.1s", d_res, 1), ("held_0.2s", d02, 2)):
            try:
                row[name], row[name + "_active"] = step_peak(load, d, hold)
            except (AssertionError, ValueError) as exc:
                row[name] = f"failed: {exc}"
        peaks[f"{load:.2f}"] = row
    out["step_peaks_speed_t5"] = peaks
    for name in ("identified_0.1s", "resampled_0.1s", "held_0.2s"):
        red = [1 - r[name][0] / r["existing"][0] for r in peaks.values() if isinstance(r[name], list)]
        red5 = [1 - r[name][1] / r["existing"][1] for r in peaks.values() if isinstance(r[name], list)]
        out[f"mean_peak_reduction_{name}"] = [round(float(np.mean(red)), 3) if red else math.nan,
                                               round(float(np.mean(red5)), 3) if red5 else math.nan]
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
