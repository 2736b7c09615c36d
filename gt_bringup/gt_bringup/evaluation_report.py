"""Report of the nonlinear evaluation (evaluation.py): PNGs like Figs 5.9-5.11 and a Markdown table.

``write_report(evaluation, folder)`` writes into ``folder``:
    steps_nonlinear.png     z1 (speed error), z2 (T5 error) after the 5 % load step on gt_sim, one column
                            per load, existing / + K_p / + scaled K_p                     (Figs 5.10 / 5.11)
    peaks_nonlinear.png     peak |z1|, |z2| per load as bars and their % change vs the existing controllers
    commands_nonlinear.png  outer-loop commands (fuel % span, VIGV deg) of + K_p and + scaled K_p
    hinf_identified.png     ||T_{z_i w}||_inf per channel on the identified plants and % change  (Fig 5.9)
    peaks_identified.png    unit-step peaks of z1, z2 on the identified plants and % change    (Fig 5.11)
    table.md                per-load table (sigma, peaks, changes, verdicts, norms) and the summaries
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .evaluation import CASES, CaseSummary, Evaluation  # noqa: E402

LABELS = {"existing": "existing controllers", "nominal": "+ K_p", "scaled": "+ scaled K_p"}
STYLE = {"existing": dict(color="k", ls="-"), "nominal": dict(color="C0", ls="-", marker="o"),
         "scaled": dict(color="C3", ls="-", marker="D")}
CHANNELS = ("speed error z1 (% rated)", "T5 error z2 (K)")
IDENT = {"existing": "open", "nominal": "nominal", "scaled": "scaled"}


@dataclass(frozen=True)
class EvaluationReport:
    paths: tuple[Path, ...]
    evaluation: Evaluation


def _save(fig, path: Path, paths: list) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)


def _steps(ev: Evaluation, path: Path, paths: list) -> None:
    n = len(ev.rows)
    fig, ax = plt.subplots(2, n, figsize=(3.2 * n, 6), squeeze=False)
    for j, row in enumerate(ev.rows):
        for case, run in zip(CASES, row.runs):
            keep = run.t >= -5.0
            every = max(1, int(keep.sum()) // 15)
            for i in range(2):
                st = dict(STYLE[case])
                ax[i, j].plot(run.t[keep], run.z[keep, i], markevery=every, ms=4, lw=1.2,
                              label=LABELS[case], **st)
        for i in range(2):
            ax[i, j].set_title(f"load {row.omega_bar:.1f} ({100 * row.step:+.0f} %)", fontsize=9)
            ax[i, j].grid(True)
            ax[i, j].set_xlabel("t after step (s)")
        ax[0, j].set_ylabel(CHANNELS[0] if j == 0 else "")
        ax[1, j].set_ylabel(CHANNELS[1] if j == 0 else "")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"nonlinear gt_sim, 5 % load step (identification seed {ev.seed}"
                 f"{', sensor noise' if ev.noise else ''})")
    _save(fig, path, paths)


def _bars(ax, loads, values: dict, width: float = 0.027) -> None:
    for k, case in enumerate(values):
        ax.bar(np.asarray(loads) + (k - (len(values) - 1) / 2) * width, values[case], width,
               color=STYLE[case]["color"], label=LABELS[case])
    ax.set_xticks(loads)
    ax.set_xlabel("load fraction")
    ax.grid(True, axis="y")


def _peaks(ev: Evaluation, path: Path, paths: list) -> None:
    om = ev.loads
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    for i in range(2):
        _bars(ax[i, 0], om, {c: [getattr(r, c).peak[i] for r in ev.rows] for c in CASES})
        _bars(ax[i, 1], om, {c: [100 * getattr(r, c).change[i] for r in ev.rows] for c in CASES[1:]})
        ax[i, 0].set_ylabel(f"peak |{CHANNELS[i]}|")
        ax[i, 1].set_ylabel("% change vs existing")
        ax[i, 1].axhline(0, color="k", lw=0.8)
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].legend(fontsize=8)
    fig.suptitle("nonlinear gt_sim: peak after a 5 % load step")
    _save(fig, path, paths)


def _commands(ev: Evaluation, path: Path, paths: list) -> None:
    n = len(ev.rows)
    fig, ax = plt.subplots(2, n, figsize=(3.2 * n, 5), squeeze=False)
    names = ("fuel (% span)", "VIGV (deg)")
    for j, row in enumerate(ev.rows):
        for case, run in zip(CASES[1:], row.runs[1:]):
            t = run.t[: run.commands.shape[0]]
            for i in range(2):
                ax[i, j].plot(t, run.commands[:, i], color=STYLE[case]["color"], lw=1.2, label=LABELS[case])
        for i in range(2):
            ax[i, j].set_title(f"load {row.omega_bar:.1f}", fontsize=9)
            ax[i, j].grid(True)
            ax[i, j].set_xlabel("t after step (s)")
            ax[i, j].set_ylabel(names[i] if j == 0 else "")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("outer-loop commands (additive)")
    _save(fig, path, paths)


def _ident_series(ev: Evaluation, case: str, attr: str, i: int) -> np.ndarray:
    out = []
    for r in ev.rows:
        loop = None if r.identified is None else getattr(r.identified, IDENT[case])
        out.append(np.nan if loop is None else float(getattr(loop, attr)[i]))
    return np.array(out)


def _ident(ev: Evaluation, attr: str, ylabel: str, title: str, path: Path, paths: list) -> None:
    om = np.array(ev.loads)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    for i in range(2):
        base = _ident_series(ev, "existing", attr, i)
        for case in CASES:
            v = _ident_series(ev, case, attr, i)
            ax[i, 0].plot(om, v, label=LABELS[case], **STYLE[case])
            if case != "existing":
                ax[i, 1].plot(om, 100 * (v / base - 1), label=LABELS[case], **STYLE[case])
        ax[i, 0].set_ylabel(f"{ylabel} {CHANNELS[i].split(' (')[0]}")
        ax[i, 1].set_ylabel("% change vs identified plant")
        for a in ax[i]:
            a.grid(True)
            a.set_xlabel("load fraction")
    ax[0, 0].legend(fontsize=8)
    ax[0, 1].legend(fontsize=8)
    fig.suptitle(title)
    _save(fig, path, paths)


def _fmt(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.4g}"


def _summary_line(name: str, s: CaseSummary) -> str:
    return (f"| {name} | {100 * s.speed_peak_reduction_mean:.1f} % | {100 * s.temp_peak_reduction_mean:.1f} % "
            f"| {100 * s.worst_point_change:+.1f} % | {s.stable_all_loads} |")


def table_markdown(ev: Evaluation) -> str:
    """The per-load table and the summaries as Markdown."""
    L = [f"# Outer-loop evaluation on the nonlinear gt_sim (identification seed {ev.seed})", "",
         "5 % load step (of maximum power; -5 % at 0.9) from trim; z1 = speed error (% rated), "
         "z2 = T5 error (K), peaks of the deviation from the pre-step value"
         f"{' (with sensor noise; verdicts from noise-free runs)' if ev.noise else ' (noise-free)'}. "
         "Change = peak / peak(existing controllers) - 1. Stable = settled (last 10 s peak-to-peak "
         "< 2 % of the peak) and never fell back where enabled.", "",
         "| load | sigma (fuel, VIGV) | peak z1 exist / K_p / scaled | change z1 K_p / scaled "
         "| peak z2 exist / K_p / scaled | change z2 K_p / scaled | stable exist / K_p / scaled "
         "| identified Hinf(T_zw) exist / K_p / scaled |",
         "|---|---|---|---|---|---|---|---|"]
    for r in ev.rows:
        sg = ", ".join(f"{v:.3f}" for v in r.sigma) if r.enabled else f"off: {r.reason}"
        def trio(i: int, r=r) -> str:
            return " / ".join(_fmt(getattr(r, c).peak[i]) for c in CASES)

        def duo(i: int, r=r) -> str:
            return " / ".join(f"{100 * getattr(r, c).change[i]:+.1f} %" for c in CASES[1:])

        st = " / ".join("yes" if getattr(r, c).stable else "NO" for c in CASES)
        L.append(f"| {r.omega_bar:.2f} | {sg} | {trio(0)} | {duo(0)} | {trio(1)} | {duo(1)} | {st} | "
                 f"{' / '.join(_fmt(v) for v in r.hinf_total)} |")
    L += ["", "Identified plants (Figs 5.9, 5.11): per-channel ||T_{z_i w}||_inf and unit-step peaks.", "",
          "| load | Hinf z1 exist / K_p / scaled | Hinf z2 exist / K_p / scaled "
          "| step peak z1 exist / K_p / scaled | step peak z2 exist / K_p / scaled |",
          "|---|---|---|---|---|"]
    for k, r in enumerate(ev.rows):
        cells = [" / ".join(_fmt(_ident_series(ev, c, a, i)[k]) for c in CASES)
                 for a in ("hinf", "peak") for i in range(2)]
        L.append(f"| {r.omega_bar:.2f} | " + " | ".join(cells) + " |")
    L += ["", "| summary | mean speed peak reduction | mean T5 peak reduction | worst point change "
          "| stable at all loads |", "|---|---|---|---|---|",
          _summary_line("nonlinear gt_sim, + scaled K_p", ev.scaled),
          _summary_line("nonlinear gt_sim, + K_p", ev.nominal)]
    if ev.identified is not None:
        s = ev.identified
        L += [f"| identified plants, + scaled K_p | {100 * s.speed_peak_reduction_mean:.1f} % | "
              f"{100 * s.temp_peak_reduction_mean:.1f} % | {100 * s.worst_point_change:+.1f} % | "
              f"{s.stable_all_loads} |",
              f"| identified plants, + K_p | {100 * s.nominal_speed_peak_reduction_mean:.1f} % | "
              f"{100 * s.nominal_temp_peak_reduction_mean:.1f} % | - | - |"]
    L += ["", "Paper (identified plants): 14 % / 31 % nominal, 20 % / 31 % scaled.",
          f"Evaluation wall time {ev.wall_s:.2f} s."]
    return "\n".join(L) + "\n"


def write_report(ev: Evaluation, folder: str | Path) -> EvaluationReport:
    """Write the PNGs and table.md of ``ev`` into ``folder`` (created if needed)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    _steps(ev, folder / "steps_nonlinear.png", paths)
    _peaks(ev, folder / "peaks_nonlinear.png", paths)
    _commands(ev, folder / "commands_nonlinear.png", paths)
    _ident(ev, "hinf", "||T w->", "identified plants: ||T_zw||_inf per channel (Fig 5.9)",
           folder / "hinf_identified.png", paths)
    _ident(ev, "peak", "unit-step peak", "identified plants: peak of z for a unit step on w (Fig 5.11)",
           folder / "peaks_identified.png", paths)
    p = folder / "table.md"
    p.write_text(table_markdown(ev))
    paths.append(p)
    return EvaluationReport(tuple(paths), ev)
