"""The archival example of 4.5.2 reproduced against gt_sim's truth.

Run from the repo root:  python tests/bench/bench_ssi_archive.py [--plot DIR]
Last stdout line: one JSON object.  For each of ``SEEDS`` scenarios (`gt_sim.archive.generate_joint_archive`,
units U1..U3 in turn) two training stretches that each fail Theorem 1 (one input held constant) are
identified together (n = 3, ℓ = 4 as in the paper), alone (the inputs that move) and glued end to end, and
validated on held-out stretches (`gt_ident.archive_study`).  Keys (worst case over the seeds):

* ``gain_rel_err_max``: max over seeds and the 2 x 3 gains of |K̂ - K| / |K| (goal <= 0.10);
* ``rms_improvement_vs_best_single``: min over seeds and outputs of 1 - RMS(concatenated) / RMS(best single)
  (goal >= 0.09, the paper's smaller figure); ``..._median_per_output`` beside the paper's [0.26, 0.09];
* ``rms_improvement_vs_glued``: the same against the glued record (goal > 0);
* ``single_segments_identifiable``: training stretches that pass Theorem 1 as stated (ℓ = 4 block rows,
  ``gt_ident.subspace.theorem1_test``) alone, summed (goal 0); ``union_identifiable``: seeds whose union passes;
* ``tau_heating_rel_err_max``, ``omega_rel_err_max``, ``zeta_abs_err_max``: the recovered modes;
* ``study_s_median``: warm wall time of one study (3 identifications + validation), median of ``k`` runs.

The keys above are on the default scenario, where no training stretch is identifiable alone: it shows that the
union is identifiable where no segment is, and its improvement over single segments (models that lack an input
which moves in validation) is large by construction. ``paper_like`` is the dissertation's situation
(`gt_sim.archive.PAPER_LIKE`: a 150 h stretch where every input moves, identifiable alone, between 300 h and
280 h stretches that are not; the same seeds and units): ``rms_improvement_vs_best_identifiable_single``
(median per output beside the paper's [0.26, 0.09], and the minimum), ``single_segments_identifiable`` (goal
>= 1 per seed) and ``improved_seeds`` (seeds where the concatenation is better on both outputs).
``--plot DIR`` writes archive_study.png (Fig. 4.5 analogue: held-out T_BRG23 / T_GPTHRUST, the three models).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for pkg in ("gt_sim", "gt_ident"):
    if str(ROOT / pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / pkg))

import numpy as np  # noqa: E402

from timing import median_time  # noqa: E402
from gt_ident.archive_study import PAPER_IMPROVEMENT, run_archive_study  # noqa: E402
from gt_sim.archive import PAPER_LIKE, JointArchiveConfig, generate_joint_archive  # noqa: E402

SEEDS = 6
TIMING_RUNS = 5


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.abs(b))) if a.shape == b.shape else float("inf")


def main(plot_dir: Path | None = None) -> dict:
    studies, joints = [], []
    for seed in range(SEEDS):
        j = generate_joint_archive(JointArchiveConfig(seed=seed, unit=seed % 3))
        joints.append(j)
        studies.append(run_archive_study(j))
    imp_s = np.array([s.improvement_vs_best_single for s in studies])
    imp_g = np.array([s.improvement_vs_glued for s in studies])
    out = {
        "seeds": SEEDS, "order": 3, "rows": 4,
        "gain_rel_err_max": round(float(max(s.gain_rel_err.max() for s in studies)), 4),
        "rms_improvement_vs_best_single": round(float(imp_s.min()), 4),
        "rms_improvement_vs_glued": round(float(imp_g.min()), 4),
        "single_segments_identifiable": int(sum(t.passes for s in studies for t in s.theorem1_segments)),
        "union_identifiable": int(sum(s.theorem1_union.passes for s in studies)),
        "single_segments_pass_algorithm_window": int(sum(t.passes for s in studies for t in s.segment_tests)),
        "union_passes_algorithm_window": int(sum(s.union_test.passes for s in studies)),
        "identifiability": "Theorem 1 as stated (l = 4 block rows, sensor noise level given) for the keys above; "
                           "the algorithm's window (2l block rows) in *_algorithm_window",
        "rms_improvement_vs_best_single_median_per_output": np.round(np.median(imp_s, axis=0), 3).tolist(),
        "rms_improvement_vs_glued_median_per_output": np.round(np.median(imp_g, axis=0), 3).tolist(),
        "paper_improvement_per_output": list(PAPER_IMPROVEMENT),
        "outputs": ["T_BRG23", "T_GPTHRUST"],
        "rms_concatenated_k_median": np.round(np.median([s.rms_concatenated for s in studies], axis=0), 3).tolist(),
        "rms_best_single_k_median": np.round(np.median([s.rms_single.min(axis=0) for s in studies], axis=0),
                                             3).tolist(),
        "rms_glued_k_median": np.round(np.median([s.rms_glued for s in studies], axis=0), 3).tolist(),
        "tau_heating_rel_err_max": round(max(_rel(s.modes.tau_h, s.modes_truth.tau_h) for s in studies), 4),
        "omega_rel_err_max": round(max(_rel(s.modes.omega_rad_s, s.modes_truth.omega_rad_s) for s in studies), 4),
        "zeta_abs_err_max": round(max(float(np.max(np.abs(s.modes.zeta - s.modes_truth.zeta)))
                                      if s.modes.zeta.shape == s.modes_truth.zeta.shape else float("inf")
                                      for s in studies), 4),
        "single_segment_inputs": [list(map(list, s.single_inputs)) for s in studies[:1]],
    }
    out["paper_like"] = paper_like()
    out["study_s_median"] = round(median_time(lambda: run_archive_study(joints[0]), TIMING_RUNS), 4)
    out["timing"] = f"warm (one untimed call first), median of k={TIMING_RUNS} runs, perf_counter, seed 0"
    out["goals_met"] = bool(out["gain_rel_err_max"] <= 0.10 and out["rms_improvement_vs_best_single"] >= 0.09
                            and out["rms_improvement_vs_glued"] > 0 and out["single_segments_identifiable"] == 0)
    if plot_dir is not None:
        out["plot"] = str(_plot(joints[0], studies[0], plot_dir))
    return out


def paper_like() -> dict:
    """The concatenation against the best segment identifiable on its own (`PAPER_LIKE`, seeds 0..SEEDS-1)."""
    from dataclasses import replace

    studies = [run_archive_study(generate_joint_archive(replace(PAPER_LIKE, seed=seed, unit=seed % 3)))
               for seed in range(SEEDS)]
    imp = np.array([s.improvement_vs_best_identifiable_single for s in studies])
    return {
        "rms_improvement_vs_best_identifiable_single_median_per_output": np.round(np.nanmedian(imp, axis=0), 3).tolist(),
        "rms_improvement_vs_best_identifiable_single_min": round(float(np.nanmin(imp)), 3),
        "single_segments_identifiable": [len(s.identifiable_singles) for s in studies],
        "improved_seeds": int(np.sum(np.all(imp > 0, axis=1))),
        "gain_rel_err_max": round(float(max(s.gain_rel_err.max() for s in studies)), 4),
        "paper_improvement_per_output": list(PAPER_IMPROVEMENT),
    }


def _plot(joint, study, plot_dir: Path) -> Path:
    """Held-out stretch 1: measured rise over ambient and the three models' aligned predictions."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gt_ident.archive_study import single_segment_model
    from gt_ident.subspace import identify, identify_segments

    rec = joint.record
    segs = rec.segments()
    u_all, y_all = rec.inputs(), rec.temperature_rise()
    tr = [(u_all[segs[i]], y_all[segs[i]]) for i in joint.train]
    concat = identify_segments(tr, order=3, rows=4, dt=3600.0).sys
    best = int(np.argmin(study.rms_single.mean(axis=1)))
    single, cols = single_segment_model(*tr[best], 3, 4)
    glued = identify(np.vstack([u for u, _ in tr]), np.vstack([y for _, y in tr]), order=3, rows=4, dt=3600.0).sys
    s = segs[joint.validation[0]]
    u, y = u_all[s], y_all[s]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    hours = np.arange(u.shape[0])
    for name, sys_, uu, style in (("concatenated", concat, u, "r-"), (f"best single (segment {best + 1})",
                                  single.sys, u[:, cols], "b--"), ("glued", glued, u, "g:")):
        yh = _aligned(sys_, uu, y)
        for k in range(2):
            axes[k].plot(hours, yh[:, k], style, lw=1.2, label=name)
    for k, name in enumerate(("T_BRG23", "T_GPTHRUST")):
        axes[k].plot(hours, y[:, k], "k-", lw=0.8, label="archive")
        axes[k].set_ylabel(f"{name} - T_amb [K]")
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("hours into held-out stretch")
    fig.suptitle("4.5.2 with a truth: held-out prediction (RMS improvement concatenated vs best single "
                 f"{np.round(100 * study.improvement_vs_best_single).astype(int).tolist()} %, paper [26, 9] %)",
                 fontsize=9)
    plot_dir.mkdir(parents=True, exist_ok=True)
    path = plot_dir / "archive_study.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _aligned(sys_, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Prediction with the initial state and level fitted on this stretch (as in `held_out_rms`)."""
    from gt_ident.archive_study import held_out_rms  # noqa: F401  (same convention, shown here explicitly)

    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
    x = np.zeros(a.shape[0])
    ca = c.copy()
    y0, free = np.empty_like(y), np.empty((y.shape[0], y.shape[1], a.shape[0]))
    for t in range(y.shape[0]):
        y0[t] = c @ x + d @ u[t]
        free[t] = ca
        x = a @ x + b @ u[t]
        ca = ca @ a
    reg = np.concatenate([free.reshape(-1, a.shape[0]), np.tile(np.eye(y.shape[1]), (y.shape[0], 1))], axis=1)
    theta = np.linalg.lstsq(reg, (y - y0).reshape(-1), rcond=None)[0]
    return y0 + (reg @ theta).reshape(y.shape)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--plot", type=Path, default=None, help="folder for archive_study.png")
    print(json.dumps(main(ap.parse_args().plot)))
