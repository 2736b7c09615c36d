"""Report figures for segmented subspace identification, like Figs. 4.4-4.6 (PNG, matplotlib Agg).

* ``plot_rank_tests``: singular values of Ū_L per segment and of the concatenation (top), of W̄_L
  (bottom), normalised by the largest, with the tolerance and the ranks (4.41)/(4.42) asks for (Fig. 4.4).
* ``plot_predictions``: measured outputs against the simulated outputs of several models (Fig. 4.5).
* ``plot_magnitudes``: |G_ij(e^{jω})| per input (columns) and output (rows) for several models (Fig. 4.6).
* ``plot_theorem1``: Theorem 1 as stated (ℓ block rows): singular values of Ū_ℓ (4.41), of Ȳ_ℓ Π⊥_Ū (the
  state directions of (4.42), with the noise floor) and of the regressor Φ̄ (4.34), per segment and
  concatenated (Fig. 4.4 plots U and Φ).
* ``plot_singular_values``: the weighted singular values (4.8) with the automatic order (largest gap), the
  order the data support and the order used.
* ``write_ssi_report``: the figures for a concatenated model against a single-segment one.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import control
import numpy as np

from gt_ident.subspace.identifiability import RankTest
from gt_ident.subspace.order import choose_order, supported_order
from gt_ident.subspace.regression import RegressionRankTest
from gt_ident.subspace.ssi import SSIResult, max_order
from gt_ident.subspace.invariants import frequency_response, prediction_error, simulate

__all__ = ["plot_magnitudes", "plot_predictions", "plot_rank_tests", "plot_singular_values", "plot_theorem1",
           "write_ssi_report"]

_MARKERS = ("s", "D", "^", "v", "<", ">", "p", "h")


def _plt():
    """matplotlib.pyplot on the Agg backend, imported when a figure is drawn (not with the package)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _folder(folder: str | Path) -> Path:
    p = Path(folder)
    p.mkdir(parents=True, exist_ok=True)
    return p


def plot_rank_tests(folder: str | Path, segment_tests: Sequence[RankTest], concat_test: RankTest,
                    labels: Sequence[str] | None = None, filename: str = "ssi_rank_tests.png") -> Path:
    """Fig. 4.4: normalised singular values of Ū_L and W̄_L per segment (open markers) and concatenated (o)."""
    plt = _plt()
    out = _folder(folder) / filename
    labels = list(labels) if labels is not None else [f"segment {k + 1}" for k in range(len(segment_tests))]
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5))
    for ax, key, need, title in ((axes[0], "sv_u", concat_test.need_u, "U"),
                                 (axes[1], "sv_w", concat_test.need_w, "W")):
        for k, (t, lab) in enumerate(zip(segment_tests, labels)):
            sv = getattr(t, key)
            ax.semilogy(np.arange(1, sv.size + 1), np.maximum(sv / sv[0], 1e-18), _MARKERS[k % len(_MARKERS)],
                        mfc="none", label=f"{lab} (rank {t.rank_u if key == 'sv_u' else t.rank_w})")
        sv = getattr(concat_test, key)
        ax.semilogy(np.arange(1, sv.size + 1), np.maximum(sv / sv[0], 1e-18), "o", color="k", mfc="none",
                    ms=8, label=f"concatenated (rank {concat_test.rank_u if key == 'sv_u' else concat_test.rank_w})")
        ax.axhline(concat_test.rtol, color="r", ls="--", lw=1, label=f"tolerance {concat_test.rtol:g}")
        if need is not None:
            ax.axvline(need + 0.5, color="gray", ls=":", lw=1, label=f"required rank {need}")
        ax.set_ylabel(r"$\sigma_i / \sigma_1$")
        ax.set_title(f"singular values of {title}$_{{{concat_test.window}}}$ "
                     + ("(4.41)" if title == "U" else "(4.42)"))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    axes[1].set_xlabel("index i")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_predictions(folder: str | Path, u: np.ndarray, y: np.ndarray, models: Mapping[str, control.StateSpace],
                     output_names: Sequence[str] | None = None, filename: str = "ssi_predictions.png"
                     ) -> tuple[Path, dict[str, np.ndarray]]:
    """Fig. 4.5: measured y (black) and each model's simulated output (x0 fitted by least squares).

    Returns the file and the RMS prediction error per output for each model."""
    plt = _plt()
    out = _folder(folder) / filename
    y = np.asarray(y, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    names = list(output_names) if output_names is not None else [f"y{i + 1}" for i in range(y.shape[1])]
    fig, axes = plt.subplots(y.shape[1], 2, figsize=(12, 2.6 * y.shape[1]), sharex=True, squeeze=False,
                             gridspec_kw={"width_ratios": [3, 2]})
    rms_all: dict[str, np.ndarray] = {}
    colors = ("tab:blue", "tab:red", "tab:green", "tab:orange")
    t = np.arange(y.shape[0])
    for o in range(y.shape[1]):
        axes[o, 0].plot(t, y[:, o], color="k", lw=1.2, label="measured")
    for k, (name, sys_) in enumerate(models.items()):
        rms, _, x0 = prediction_error(sys_, u, y)
        rms_all[name] = rms
        yh = simulate(sys_, u, x0)
        for o in range(y.shape[1]):
            axes[o, 0].plot(t, yh[:, o], color=colors[k % len(colors)], lw=1.0,
                            label=f"{name} (RMS {rms[o]:.3g})")
            axes[o, 1].plot(t, y[:, o] - yh[:, o], color=colors[k % len(colors)], lw=0.8, label=name)
    for o in range(y.shape[1]):
        axes[o, 0].set_ylabel(names[o])
        axes[o, 0].legend(fontsize=7, loc="upper right")
        axes[o, 1].set_ylabel(f"{names[o]} - prediction")
        for ax in axes[o]:
            ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("sample")
    axes[-1, 1].set_xlabel("sample")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out, rms_all


def plot_magnitudes(folder: str | Path, models: Mapping[str, control.StateSpace], omega: np.ndarray | None = None,
                    input_names: Sequence[str] | None = None, output_names: Sequence[str] | None = None,
                    filename: str = "ssi_magnitudes.png") -> Path:
    """Fig. 4.6: magnitude of each input (column) to output (row) channel for every model."""
    plt = _plt()
    out = _folder(folder) / filename
    first = next(iter(models.values()))
    n_y, n_u = np.asarray(first.D).shape
    dt = 1.0 if first.dt in (None, True, 0) else float(first.dt)
    if omega is None:
        omega = np.logspace(-3, np.log10(np.pi), 200) / dt
    ins = list(input_names) if input_names is not None else [f"u{j + 1}" for j in range(n_u)]
    outs = list(output_names) if output_names is not None else [f"y{i + 1}" for i in range(n_y)]
    fig, axes = plt.subplots(n_y, n_u, figsize=(3.2 * n_u, 2.5 * n_y), squeeze=False, sharex=True)
    shades = ("k", "0.55", "tab:red", "tab:blue")
    for k, (name, sys_) in enumerate(models.items()):
        g = frequency_response(sys_, omega)
        for i in range(n_y):
            for j in range(n_u):
                axes[i, j].loglog(omega, np.abs(g[:, i, j]), color=shades[k % len(shades)], lw=1.2, label=name)
    for i in range(n_y):
        for j in range(n_u):
            axes[i, j].grid(True, which="both", alpha=0.3)
            if i == 0:
                axes[i, j].set_title(ins[j])
            if j == 0:
                axes[i, j].set_ylabel(f"|{outs[i]}|")
            if i == n_y - 1:
                axes[i, j].set_xlabel("ω [rad / time unit]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _sv_series(ax, sv: np.ndarray, marker: str, label: str, **kw) -> None:
    sv = np.asarray(sv, dtype=float)
    if sv.size and sv[0] > 0:
        ax.semilogy(np.arange(1, sv.size + 1), np.maximum(sv / sv[0], 1e-18), marker, label=label, **kw)


def plot_theorem1(folder: str | Path, segment_tests: Sequence[RankTest], concat_test: RankTest,
                  phi_tests: Sequence[RegressionRankTest] | None = None, labels: Sequence[str] | None = None,
                  filename: str = "ssi_theorem1.png") -> Path:
    """Theorem 1 as stated: U_l (4.41), the state directions of W_l (4.42) and Φ̄ (4.34); ``phi_tests`` are the
    regressor tests per segment followed by the concatenated one."""
    plt = _plt()
    out = _folder(folder) / filename
    labels = list(labels) if labels is not None else [f"segment {k + 1}" for k in range(len(segment_tests))]
    panels = 3 if phi_tests else 2
    fig, axes = plt.subplots(panels, 1, figsize=(7.5, 3.1 * panels))
    ax = axes[0]
    for k, (t, lab) in enumerate(zip(segment_tests, labels)):
        _sv_series(ax, t.sv_u, _MARKERS[k % len(_MARKERS)], f"{lab} (rank {t.rank_u})", mfc="none")
    _sv_series(ax, concat_test.sv_u, "o", f"concatenated (rank {concat_test.rank_u})", color="k", mfc="none", ms=8)
    ax.axhline(concat_test.rtol, color="r", ls="--", lw=1, label=f"tolerance {concat_test.rtol:g}")
    ax.axvline(concat_test.need_u + 0.5, color="gray", ls=":", lw=1, label=f"n_u l = {concat_test.need_u}")
    ax.set_title(f"(4.41): singular values of U$_{{{concat_test.window}}}$")
    ax = axes[1]
    for k, (t, lab) in enumerate(zip(segment_tests, labels)):
        if t.sv_state is not None:
            _sv_series(ax, t.sv_state, _MARKERS[k % len(_MARKERS)], f"{lab} ({t.rank_state} above floor)", mfc="none")
    if concat_test.sv_state is not None and concat_test.sv_state.size:
        top = concat_test.sv_state[0]
        _sv_series(ax, concat_test.sv_state, "o", f"concatenated ({concat_test.rank_state} above floor)", color="k",
                   mfc="none", ms=8)
        if top > 0:
            ax.axhline(concat_test.noise_floor / top, color="r", ls="--", lw=1, label="noise floor (concatenated)")
    if concat_test.n is not None:
        ax.axvline(concat_test.n + 0.5, color="gray", ls=":", lw=1, label=f"n = {concat_test.n}")
    ax.set_title(f"(4.42): state directions, singular values of Y$_{{{concat_test.window}}}$ $\\Pi^\\perp_U$ "
                 f"(rank W = n_u l + n = {concat_test.need_w}?)")
    if phi_tests:
        ax = axes[2]
        plab = labels[:len(phi_tests) - 1] + ["concatenated"]
        for k, (t, lab) in enumerate(zip(phi_tests, plab)):
            last = k == len(phi_tests) - 1
            _sv_series(ax, t.sv, "o" if last else _MARKERS[k % len(_MARKERS)],
                       f"{lab} (rank {t.rank} / {t.need})", mfc="none", **({"color": "k", "ms": 8} if last else {}))
        ax.axhline(phi_tests[-1].rtol, color="r", ls="--", lw=1, label=f"tolerance {phi_tests[-1].rtol:g}")
        ax.set_title(r"(4.34): singular values of the regressor $\bar\Phi$ (B, D, initial states)")
    for ax in axes:
        ax.set_ylabel(r"$\sigma_i / \sigma_1$")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    axes[-1].set_xlabel("index i")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_singular_values(folder: str | Path, result: SSIResult, filename: str = "ssi_singular_values.png") -> Path:
    """The weighted singular values (4.8) with the automatic order, the supported order and the order used."""
    plt = _plt()
    out = _folder(folder) / filename
    sv = np.asarray(result.singular_values, dtype=float)
    n_y = np.asarray(result.sys.C).shape[0]
    n_max = max_order(result.rows, n_y)
    auto = choose_order(sv, n_max)
    sup = supported_order(sv, n_max)
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    k = np.arange(1, sv.size + 1)
    ax.semilogy(k, np.maximum(sv / sv[0], 1e-18), "o-", color="k", mfc="none", lw=0.8, label="singular values")
    for n, style, lab in ((auto, ("tab:blue", "--"), f"automatic order {auto} (largest gap)"),
                          (sup, ("tab:green", ":"), f"supported order {sup} (last clear drop)"),
                          (result.order, ("tab:red", "-"), f"order used {result.order}")):
        ax.axvline(n + 0.5, color=style[0], ls=style[1], lw=1.2, label=lab)
    ax.semilogy([result.order], [max(sv[result.order - 1] / sv[0], 1e-18)], "o", color="tab:red", ms=9)
    ax.set_xlabel("index k")
    ax.set_ylabel(r"$\sigma_k / \sigma_1$")
    ax.set_title(f"weighted singular values (4.8), {result.method}, l = {result.rows}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_ssi_report(folder: str | Path, concatenated: SSIResult, single: SSIResult,
                     validation: tuple[np.ndarray, np.ndarray], single_name: str = "single segment",
                     input_names: Sequence[str] | None = None, output_names: Sequence[str] | None = None
                     ) -> tuple[list[Path], dict[str, np.ndarray]]:
    """Write Figs. 4.4-4.6 for ``concatenated`` (needs ``segment_tests``) vs ``single``; returns the files and
    the validation RMS per output of each model."""
    models = {single_name: single.sys, "concatenated": concatenated.sys}
    files = []
    if concatenated.segment_tests:
        files.append(plot_rank_tests(folder, concatenated.segment_tests, concatenated.rank_test))
    if concatenated.theorem1 is not None:
        files.append(plot_theorem1(folder, concatenated.segment_theorem1, concatenated.theorem1))
    files.append(plot_singular_values(folder, concatenated))
    p, rms = plot_predictions(folder, validation[0], validation[1], models, output_names)
    files.append(p)
    files.append(plot_magnitudes(folder, models, input_names=input_names, output_names=output_names))
    return files, rms
