"""Report figures of the COBRA family (dissertation Figs 5.3-5.8, Table 5.1) as PNG / CSV files.

Every function writes into a folder given as argument and returns the written path(s).  matplotlib
runs with the Agg backend.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from gt_ident.cobra.estimate import validation_fit  # noqa: E402
from gt_ident.cobra.experiment import FAMILY_LOADS, family_signals  # noqa: E402
from gt_ident.cobra.family import (IdentSettings, covariance_envelope, eigenvalue_table,  # noqa: E402
                           family_shape, identify_family, sensitivity_w_to_z, step_w_to_z)
from gt_ident.cobra.generalized_plant import GeneralizedPlant, PhysicalSignals  # noqa: E402

Z_LABELS = ("z1 speed error", "z2 T5 error")
MARKERS = ("-", "o-", "s-", "^-", "d-", "v-")


def _folder(folder: str | Path) -> Path:
    p = Path(folder)
    p.mkdir(parents=True, exist_ok=True)
    return p


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_cross_covariance(signals: PhysicalSignals, folder: str | Path, windows: Sequence[int] = (100, 400),
                          max_lag: int = 450) -> Path:
    """Fig. 5.3: normalised max |R_nu_xi(tau)| with the candidate lag windows."""
    lags, env = covariance_envelope(signals, max_lag)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(lags * signals.dt, env, "k", lw=0.8)
    for w, c in zip(windows, ("k", "b")):
        ax.axvspan(-w * signals.dt, w * signals.dt, fill=False, ls="--", ec=c, label=f"tau in [-{w}, {w}]")
    ax.set_xlabel("lag tau [s]")
    ax.set_ylabel("max |R_nu_xi| (normalised)")
    ax.set_title(f"Cross-covariance, Omega_bar = {signals.omega_bar:.2f}")
    ax.legend()
    return _save(fig, _folder(folder) / f"fig5_3_cross_covariance_{signals.omega_bar:.1f}.png")


def validation_prediction(plant: GeneralizedPlant, signals: PhysicalSignals, n_ident: int = 1500
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Measured and predicted scaled nu on the validation part (state carried through identification)."""
    eta_g, nu_g = plant.scaling.scale_eta(signals.eta), plant.scaling.scale_nu(signals.nu)
    _, nu_hat = validation_fit(plant.system, eta_g[n_ident:], nu_g[n_ident:], eta_before=eta_g[:n_ident])
    return nu_g[n_ident:], nu_hat


def plot_validation(plants: Sequence[GeneralizedPlant], signals: Mapping[float, PhysicalSignals],
                    folder: str | Path, n_ident: int = 1500, n_show: int = 400) -> Path:
    """Figs 5.4 / 5.5: z1, z2 measured (black) vs model (blue) on validation data, one column per plant."""
    fig, axes = plt.subplots(2, len(plants), figsize=(4.5 * len(plants), 5), squeeze=False)
    for col, g in enumerate(plants):
        key = min(signals, key=lambda k: abs(k - g.omega_bar))
        nu, nu_hat = validation_prediction(g, signals[key], n_ident)
        t = np.arange(n_show) * g.dt
        for row in range(2):
            ax = axes[row, col]
            ax.plot(t, nu[:n_show, row], "k", lw=0.8, label="simulation")
            ax.plot(t, nu_hat[:n_show, row], "b", lw=0.8, label="model")
            ax.set_title(f"{Z_LABELS[row]}, Omega_bar={g.omega_bar:.1f}, n={g.order}, fit {g.fit_z[row]:.0f} %")
            ax.set_xlabel("t [s] (validation)")
    axes[0, 0].legend()
    orders = sorted({g.order for g in plants})
    return _save(fig, _folder(folder) / f"fig5_4_5_validation_n{'_'.join(map(str, orders))}.png")


def plot_fit_summary(families: Mapping[int, Sequence[GeneralizedPlant]],
                     signals: Mapping[float, PhysicalSignals], folder: str | Path, n_ident: int = 1500) -> Path:
    """Fig. 5.6: per load and order, RMS prediction error (bars: its std over the record) of z1, z2."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, (n, fam) in enumerate(sorted(families.items())):
        loads, rms, sd = [], [], []
        for g in fam:
            key = min(signals, key=lambda s: abs(s - g.omega_bar))
            nu, nu_hat = validation_prediction(g, signals[key], n_ident)
            e = nu[:, :2] - nu_hat[:, :2]
            loads.append(g.omega_bar)
            rms.append(np.sqrt((e ** 2).mean(axis=0)))
            sd.append(np.abs(e).std(axis=0))
        rms, sd = np.array(rms), np.array(sd)
        for ch in range(2):
            axes[ch].errorbar(np.array(loads) + 0.01 * k, rms[:, ch], yerr=sd[:, ch], fmt=MARKERS[k % 6],
                              capsize=3, label=f"n = {n}")
    for ch in range(2):
        axes[ch].set_xlabel("Omega_bar")
        axes[ch].set_ylabel(f"RMS prediction error {Z_LABELS[ch]} (scaled)")
        axes[ch].legend()
    return _save(fig, _folder(folder) / "fig5_6_prediction_error.png")


def _per_load_panels(plants: Sequence[GeneralizedPlant], curve: Callable[[GeneralizedPlant], tuple[np.ndarray, np.ndarray]],
                     draw: str, markevery: int, titles: Sequence[str], xlabel: str, **title_kw: float) -> Figure:
    """Two panels (z1, z2) with a curve per plant: ``curve(g)`` gives x and y (columns z1, z2), drawn by the axes
    method ``draw`` (``plot``, ``loglog``) with the plant's marker; each panel titled, labelled, with a legend."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, g in enumerate(plants):
        x, y = curve(g)
        for ch in range(2):
            getattr(axes[ch], draw)(x, y[:, ch], MARKERS[k % 6], ms=3, markevery=markevery,
                                    label=f"Omega_bar={g.omega_bar:.1f}")
    for ch in range(2):
        axes[ch].set_title(titles[ch], **title_kw)
        axes[ch].set_xlabel(xlabel)
        axes[ch].legend(fontsize=8)
    return fig


def plot_step_responses(plants: Sequence[GeneralizedPlant], folder: str | Path, n_steps: int = 160,
                        physical: bool = False) -> Path:
    """Fig. 5.7: step from w to z1, z2 for each load (scaled, or physical units if physical=True)."""
    fig = _per_load_panels(plants, lambda g: (np.arange(n_steps) * g.dt, step_w_to_z(g, n_steps, physical)), "plot",
                           10, [f"step w -> {z}" + (" (physical)" if physical else " (scaled)") for z in Z_LABELS],
                           "t [s]")
    return _save(fig, _folder(folder) / f"fig5_7_step_w_to_z{'_physical' if physical else ''}.png")


def _own_peak_step(g: GeneralizedPlant, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Time and the physical w -> z1, z2 step, each divided by its own signed peak."""
    y = step_w_to_z(g, n_steps, physical=True)[:, :2]
    return np.arange(n_steps) * g.dt, y / y[np.abs(y).argmax(axis=0), [0, 1]]


def plot_step_shapes(plants: Sequence[GeneralizedPlant], folder: str | Path, n_steps: int = 160) -> Path:
    """Fig. 5.7 on physical outputs without normalisation: each w -> z step divided by its own signed peak
    (`family_shape`), so only shape and time scale are compared; the spreads are in the titles."""
    fs = family_shape(plants, n_steps)
    titles = [f"w -> {Z_LABELS[ch]} / own peak (physical): shape spread {fs.shape_spread[ch]:.2f}, "
              f"gain spread {fs.peak_gain_spread[ch]:.2f}x" for ch in range(2)]
    fig = _per_load_panels(plants, lambda g: _own_peak_step(g, n_steps), "plot", 10, titles, "t [s]", fontsize=8)
    return _save(fig, _folder(folder) / "fig5_7_step_shape_physical.png")


def plot_sensitivity(plants: Sequence[GeneralizedPlant], folder: str | Path, physical: bool = False) -> Path:
    """Fig. 5.8: |G_zw(e^{j omega T_s})| of each load."""
    om = np.logspace(-3, np.log10(np.pi), 300)
    fig = _per_load_panels(plants, lambda g: (om / (2 * np.pi * g.dt), sensitivity_w_to_z(g, om, physical)), "loglog",
                           25, [f"|G w -> {z}|" + (" (physical)" if physical else " (scaled)") for z in Z_LABELS],
                           "frequency [Hz]")
    return _save(fig, _folder(folder) / f"fig5_8_sensitivity{'_physical' if physical else ''}.png")


def write_eigenvalue_table(families: Mapping[int, Sequence[GeneralizedPlant]], folder: str | Path) -> Path:
    """Table 5.1 as CSV: order, Omega_bar, |lambda| ascending."""
    lines = ["order,omega_bar,abs_eigenvalues_ascending"]
    for n, fam in sorted(families.items()):
        for g, row in zip(fam, eigenvalue_table(fam)):
            lines.append(f"{n},{g.omega_bar:.3f}," + " ".join(f"{v:.4f}" for v in row))
    path = _folder(folder) / "table5_1_eigenvalues.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_report(signals: Mapping[float, PhysicalSignals], folder: str | Path, orders: Sequence[int] = (4, 6),
                 settings: IdentSettings = IdentSettings()) -> list[Path]:
    """Identify the family for every order and write all figures and the table."""
    fams = {n: identify_family(signals, IdentSettings(**{**settings.__dict__, "order": n})) for n in orders}
    raw = identify_family(signals, IdentSettings(**{**settings.__dict__, "scaling": "unit",
                                                    "normalise_gains": False}))
    low = min(signals)
    four = [g for g in fams[max(orders)] if round(g.omega_bar, 1) in (0.9, 0.7, 0.5, 0.4)]
    out = [plot_cross_covariance(signals[low], folder)]
    for n in orders:
        pick = [g for g in fams[n] if round(g.omega_bar, 1) in (0.9, 0.4)]
        out.append(plot_validation(pick, signals, folder, settings.n_ident))
    per_unit = identify_family(signals, IdentSettings(**{**settings.__dict__, "normalise_gains": False}))
    out += [plot_fit_summary(fams, signals, folder, settings.n_ident),
            plot_step_responses(four, folder), plot_step_responses(raw, folder, physical=True),
            plot_step_shapes(per_unit, folder),
            plot_sensitivity(four, folder), plot_sensitivity(raw, folder, physical=True),
            write_eigenvalue_table(fams, folder)]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: run the 5.4 experiment on gt_sim and write the report, e.g.
    ``python -m gt_ident.cobra.report out/cobra --seed 0``."""
    import argparse

    ap = argparse.ArgumentParser(description="COBRA generalized-plant family report (Figs 5.3-5.8, Table 5.1)")
    ap.add_argument("folder")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    for p in write_report(family_signals(FAMILY_LOADS, seed=args.seed), args.folder):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
