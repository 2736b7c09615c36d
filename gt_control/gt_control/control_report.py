"""Report of the outer-loop design on the identified plants: Figs 5.9-5.11 analogues + a table.

``write_report(points, design, folder)`` writes into ``folder``:
    hinf.png     ||T_z1w||_inf, ||T_z2w||_inf vs load: existing, + K_p, + scaled K_p   (Fig 5.9)
    steps.png    step responses of z1, z2 to w at the lowest and highest load          (Fig 5.10)
    peaks.png    peak |z1|, |z2| and their % change w.r.t. the existing controllers     (Fig 5.11)
    sigma.png    sigma(Omega_bar) of (5.29) with disabled loads marked
    table.md     the same figures as a table, plus the summary
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .closed_loop import (EvaluationSummary, LoadEvaluation, evaluate_load, scaled_controller,  # noqa: E402
                          step_response, summarize)
from .design import OperatingPoint, OuterLoopDesign  # noqa: E402
from .h2 import closed_loop_matrices, is_schur  # noqa: E402

LABELS = ("existing", "+ K_p", "+ scaled K_p")


@dataclass(frozen=True)
class ControlReport:
    paths: tuple[Path, ...]
    evaluations: tuple[LoadEvaluation, ...]
    summary: EvaluationSummary


def evaluate_design(points: Sequence[OperatingPoint], design: OuterLoopDesign,
                    n_steps: int = 400) -> tuple[LoadEvaluation, ...]:
    rows = list(design.weights.rows)
    by_load = {s.omega_bar: s for s in design.sigmas}
    out = []
    for p in sorted(points, key=lambda q: q.omega_bar):
        s = by_load.get(p.omega_bar)
        sigma = s.sigma if (s is not None and s.enabled) else None
        out.append(evaluate_load(p.plant.select_measurements(rows), design.controller, sigma,
                                 p.omega_bar, n_steps))
    return tuple(out)


def _series(evals, which: str, attr: str, i: int) -> np.ndarray:
    vals = []
    for e in evals:
        loop = getattr(e, which)
        vals.append(np.nan if loop is None else getattr(loop, attr)[i])
    return np.array(vals)


def write_report(points: Sequence[OperatingPoint], design: OuterLoopDesign, folder: str | Path,
                 n_steps: int = 400) -> ControlReport:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    evals = evaluate_design(points, design, n_steps)
    summ = summarize(evals)
    om = np.array([e.omega_bar for e in evals])
    marks = ("-", "o-", "D-")
    names = ("speed error z1", "T5 error z2")
    paths = []

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for i in range(2):
        for which, m, lab in zip(("open", "nominal", "scaled"), marks, LABELS):
            ax[i].plot(om, _series(evals, which, "hinf", i), m, label=lab)
        ax[i].set_xlabel("load fraction"), ax[i].set_ylabel(f"||T w->{names[i]}||inf")
        ax[i].grid(True)
    ax[0].legend()
    paths.append(folder / "hinf.png")
    fig.tight_layout(), fig.savefig(paths[-1], dpi=110), plt.close(fig)

    rows = list(design.weights.rows)
    pts = sorted(points, key=lambda q: q.omega_bar)
    ends = [pts[0], pts[-1]] if len(pts) > 1 else pts
    fig, ax = plt.subplots(2, len(ends), figsize=(5 * len(ends), 6), squeeze=False)
    t = np.arange(n_steps + 1) * design.dt
    for j, p in enumerate(ends):
        P = p.plant.select_measurements(rows)
        loops = [(P.A, P.B1, P.C1, P.D11),
                 closed_loop_matrices(P, *(np.asarray(M) for M in (design.controller.A, design.controller.B,
                                                                   design.controller.C, design.controller.D)))]
        s = next((r for r in design.sigmas if r.omega_bar == p.omega_bar), None)
        if s is not None and s.enabled:
            Ks = scaled_controller(design.controller, s.sigma)
            loops.append(closed_loop_matrices(P, Ks.A, Ks.B, Ks.C, Ks.D))
        for L, m, lab in zip(loops, marks, LABELS):
            if not is_schur(L[0]):
                continue
            r = step_response(*L, n_steps=n_steps)
            for i in range(2):
                ax[i, j].plot(t, r[:, i], m, markevery=max(1, n_steps // 20), label=lab)
        for i in range(2):
            ax[i, j].set_title(f"load {p.omega_bar:.2f}: {names[i]}"), ax[i, j].grid(True)
            ax[i, j].set_xlabel("t (s)")
    ax[0, 0].legend()
    paths.append(folder / "steps.png")
    fig.tight_layout(), fig.savefig(paths[-1], dpi=110), plt.close(fig)

    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    for i in range(2):
        base = _series(evals, "open", "peak", i)
        for which, m, lab in zip(("open", "nominal", "scaled"), marks, LABELS):
            pk = _series(evals, which, "peak", i)
            ax[i, 0].plot(om, pk, m, label=lab)
            if which != "open":
                ax[i, 1].plot(om, 100 * (pk / base - 1), m, label=lab)
        ax[i, 0].set_ylabel(f"peak |{names[i]}|"), ax[i, 1].set_ylabel("% change vs existing")
        for a in ax[i]:
            a.grid(True), a.set_xlabel("load fraction")
    ax[0, 0].legend(), ax[0, 1].legend()
    paths.append(folder / "peaks.png")
    fig.tight_layout(), fig.savefig(paths[-1], dpi=110), plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    sig = np.array([s.sigma for s in design.sigmas])
    en = np.array([s.enabled for s in design.sigmas])
    som = np.array([s.omega_bar for s in design.sigmas])
    for i, lab in enumerate(("sigma_1 (fuel)", "sigma_2 (VIGV)")):
        ax.plot(som[en], sig[en, i], "o-", label=lab)
    if np.any(~en):
        for o in som[~en]:
            ax.axvline(o, color="r", ls="--")
    ax.set_xlabel("load fraction"), ax.set_ylabel("sigma"), ax.grid(True), ax.legend()
    paths.append(folder / "sigma.png")
    fig.tight_layout(), fig.savefig(paths[-1], dpi=110), plt.close(fig)

    lines = ["| load | sigma | enabled | peak z1 exist / K_p / scaled | peak z2 exist / K_p / scaled "
             "| Hinf z1 exist / K_p / scaled | Hinf z2 exist / K_p / scaled |",
             "|---|---|---|---|---|---|---|"]
    for e, s in zip(evals, design.sigmas):
        def trio(attr, i, e=e):
            return " / ".join("-" if getattr(e, w) is None else f"{getattr(getattr(e, w), attr)[i]:.4g}"
                              for w in ("open", "nominal", "scaled"))
        sg = "-" if not s.enabled else ", ".join(f"{v:.3f}" + (" (bound)" if b else "")
                                                 for v, b in zip(s.sigma, s.on_upper_bound))
        lines.append(f"| {e.omega_bar:.2f} | {sg} | {'yes' if s.enabled else 'no: ' + s.reason} | "
                     f"{trio('peak', 0)} | {trio('peak', 1)} | {trio('hinf', 0)} | {trio('hinf', 1)} |")
    lines += ["", f"speed peak reduction mean (scaled): {summ.speed_peak_reduction_mean:.3f}",
              f"T5 peak reduction mean (scaled): {summ.temp_peak_reduction_mean:.3f}",
              f"speed / T5 peak reduction mean (nominal K_p): {summ.nominal_speed_peak_reduction_mean:.3f}"
              f" / {summ.nominal_temp_peak_reduction_mean:.3f}",
              f"worst point change: {summ.worst_point_change:.3f}",
              f"stable at all loads: {summ.stable_all_loads}"]
    paths.append(folder / "table.md")
    paths[-1].write_text("\n".join(lines) + "\n")
    return ControlReport(tuple(paths), evals, summ)
