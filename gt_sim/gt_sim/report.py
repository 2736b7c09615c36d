"""PNG report of the simulator's must-show figures (matplotlib Agg).

    python -m gt_sim.report OUTDIR        (from gt_sim/ on sys.path)

Each function writes one PNG into `folder` and returns its path.
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .archive import ArchiveRecord  # noqa: E402
from .scenarios import (LoadStepMetrics, chapter3_experiment, coherence_w_y,  # noqa: E402
                        load_step_experiment)
from .simulator import Record  # noqa: E402

__all__ = ["plot_load_step", "plot_load_dependence", "plot_histograms", "plot_coherence", "plot_archive",
           "write_report"]


def _out(folder: str | Path, name: str) -> Path:
    p = Path(folder)
    p.mkdir(parents=True, exist_ok=True)
    return p / name


def plot_load_step(rec: Record, m: LoadStepMetrics, k_step: int, folder: str | Path,
                   name: str = "load_step.png") -> Path:
    t = rec.t - rec.t[k_step]
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    ax[0].plot(t, rec.n_gp, "k")
    ax[0].axhspan(rec.speed_ref[0] - m.band_pct, rec.speed_ref[0] + m.band_pct, color="g", alpha=0.15)
    ax[0].set_ylabel("N_GP [%]")
    ax[0].set_title(f"load step {m.load_from:.2f} -> {m.load_to:.2f}: dip {m.speed_dip_pct:.2f} % at "
                    f"{m.dip_time_s:.1f} s, recovery {m.recovery_time_s:.1f} s, T5 {m.t5_excursion_k:+.1f} K")
    ax[1].plot(t, rec.t5, "k", label="T5")
    ax[1].plot(t, rec.t5_ref, "r--", label="T5 ref")
    ax[1].set_ylabel("T5 [K]")
    ax[1].legend()
    ax[2].plot(t, rec.fuel_demand, "b")
    ax[2].set_ylabel("u [% span]")
    ax[3].plot(t, rec.vigv_cmd, "m")
    ax[3].set_ylabel("VIGV [deg]")
    ax[3].set_xlabel("time after step [s]")
    fig.tight_layout()
    p = _out(folder, name)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def plot_load_dependence(folder: str | Path, loads: tuple[float, ...] = (0.4, 0.5, 0.6, 0.7, 0.8, 0.85),
                         name: str = "load_dependence.png") -> Path:
    """5 % load-step peaks and ||omega_d -> z||_inf of the linearised loop vs load fraction."""
    import control

    from .linearize import linearize
    from .simulator import SimConfig

    ms = [load_step_experiment(x, 0.05, post_s=60.0)[1] for x in loads]
    lms = [linearize(SimConfig(), x) for x in loads]
    h = [[control.norm(m.to_ss()[j, 2], "inf") for j in (0, 1)] for m in lms]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(loads, [-m.speed_dip_pct for m in ms], "o-k", label="speed dip [%]")
    ax[0].plot(loads, [m.t5_excursion_k / 10.0 for m in ms], "s-r", label="T5 excursion [10 K]")
    ax[0].set_xlabel("load fraction")
    ax[0].set_title("5 % load step, existing C11/C22")
    ax[0].legend()
    ax[1].plot(loads, [x[0] for x in h], "o-k", label="omega_d -> N_GP [%/MW]")
    ax[1].plot(loads, [x[1] / 10.0 for x in h], "s-r", label="omega_d -> T5 [10 K/MW]")
    ax[1].set_xlabel("load fraction")
    ax[1].set_title("H-infinity norm of the linearised loop")
    ax[1].legend()
    fig.tight_layout()
    p = _out(folder, name)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def plot_histograms(healthy: Record, contaminated: Record, folder: str | Path,
                    name: str = "histograms_u_w.png") -> Path:
    """Fig. 3.4: histograms of u and w, uncontaminated (top) and contaminated (bottom)."""
    fig, ax = plt.subplots(2, 2, figsize=(9, 6))
    for row, (rec, lab) in enumerate(((healthy, "uncontaminated"), (contaminated, "contaminated"))):
        ax[row, 0].hist(rec.fuel_demand, bins=60, color="0.3")
        ax[row, 0].set_title(f"u(t) [% span], {lab}")
        ax[row, 1].hist(rec.w, bins=60, color="0.3")
        ax[row, 1].set_title(f"w(t) = f(u), {lab}")
    fig.tight_layout()
    p = _out(folder, name)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def plot_coherence(records: dict[str, Record], folder: str | Path, name: str = "coherence_w_y.png") -> Path:
    """Fig. 3.7-style coherence (3.40) of w -> y for each record."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for lab, rec in records.items():
        f, g = coherence_w_y(rec)
        ax.semilogx(f[1:], g[1:], label=lab)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("coherence w -> y")
    ax.set_ylim(0, 1.05)
    ax.legend()
    fig.tight_layout()
    p = _out(folder, name)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def plot_archive(arc: ArchiveRecord, folder: str | Path, name: str | None = None) -> Path:
    hours = arc.k.astype(float)
    fig, ax = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for seg in arc.segments():
        ax[0].plot(hours[seg], arc.n_gp[seg], "k", lw=0.8)
        ax[1].plot(hours[seg], arc.vigv_cmd[seg], "m", lw=0.8)
        ax[2].plot(hours[seg], arc.lube_oil_pressure[seg], "b", lw=0.8)
        ax[3].plot(hours[seg], arc.t_brg23[seg], "r", lw=0.8)
        ax[3].plot(hours[seg], arc.t_gpthrust[seg], "g", lw=0.8)
    ax[0].set_ylabel("N_GP [%]")
    ax[1].set_ylabel("GV_C [deg]")
    ax[2].set_ylabel("P_L [kPa]")
    ax[3].set_ylabel("T_BRG23 (r), T_GPTHRUST (g) [K]")
    ax[3].set_xlabel("hour")
    ax[0].set_title(f"unit U{arc.unit + 1}: {len(arc)} hourly samples, {len(arc.segments())} segments")
    fig.tight_layout()
    p = _out(folder, name or f"archive_unit{arc.unit + 1}.png")
    fig.savefig(p, dpi=80)
    plt.close(fig)
    return p


def write_report(folder: str | Path) -> list[Path]:
    """Run the standard experiments and write all PNGs."""
    from .archive import ArchiveConfig, generate_archive

    out = []
    rec, m, k = load_step_experiment(0.7, 0.05)
    out.append(plot_load_step(rec, m, k, folder))
    out.append(plot_load_dependence(folder))
    h = chapter3_experiment(False)
    c = chapter3_experiment(True)
    out.append(plot_histograms(h, c, folder))
    out.append(plot_coherence({"uncontaminated": h, "contaminated": c}, folder))
    for u in range(3):
        out.append(plot_archive(generate_archive(ArchiveConfig(unit=u)), folder))
    return out


if __name__ == "__main__":  # pragma: no cover
    for path in write_report(sys.argv[1] if len(sys.argv) > 1 else "sim_report"):
        print(path)
