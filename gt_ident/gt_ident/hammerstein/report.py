"""PNG figures in the manner of dissertation Figs. 3.5-3.9 (matplotlib Agg).

    write_hammerstein_report(folder, fit, data, loop, ...) -> list of written paths

3.5 prediction (actual, high-order theta_0, reduced theta_s) and prediction errors
3.6 FRF w -> y (3.39) against the frequency responses of G(theta_0) and G(theta_s)
3.7 coherence (3.40) of w -> y in the data and of delta_w -> y_hat in the model
3.8 identified delta(v), healthy and contaminated (if a second fit is given)
3.9 Psi(v) and |Delta Psi(v)| with the threshold tau against the true contamination (if given)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from gt_ident.hammerstein.frf import coherence, frf, model_response
from gt_ident.hammerstein.model import ClosedLoopData, KnownLoop, init_length, predict
from gt_ident.hammerstein.fit import HammersteinFit
from gt_ident.hammerstein.valve_health import ValveBaseline, ValveHealth, scaled_delta


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_hammerstein_report(
    folder: str | Path,
    fit: HammersteinFit,
    data: ClosedLoopData,
    loop: KnownLoop,
    w_true: np.ndarray | None = None,
    fit_contaminated: HammersteinFit | None = None,
    baseline: ValveBaseline | None = None,
    health: ValveHealth | None = None,
    true_dpsi: np.ndarray | None = None,
    true_delta_f: np.ndarray | None = None,
    n_show: int = 400,
    nperseg: int = 512,
) -> list[Path]:
    """Write fig3_5..fig3_9 PNGs into ``folder``; figures whose inputs are missing are skipped.

    ``w_true`` is the true effective flow area (simulation only; else f0(u) is used for the FRF);
    ``true_dpsi`` / ``true_delta_f`` are reference curves on ``health.v``.
    """
    plt = _plt()
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    t = np.arange(data.N) * data.dt
    n0 = init_length(loop, fit.model_high)
    tr_hi = predict(fit.model_high, loop, data, check_grid=False, n_init=n0)
    tr_lo = predict(fit.model, loop, data, check_grid=False, n_init=n0)
    n = min(n_show, data.N)

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax[0].plot(t[:n], data.y[:n], "k", lw=1, label="actual y(t)")
    ax[0].plot(t[:n], tr_hi.y[:n], "b", lw=1, label=f"high order ({fit.model_high.n_a},{fit.model_high.n_b})")
    ax[0].plot(t[:n], tr_lo.y[:n], "g", lw=1, label=f"reduced ({fit.model.n_a},{fit.model.n_b}), s={fit.iterations}")
    ax[0].set_ylabel("speed error [%]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t[:n], (data.y - tr_hi.y)[:n], "b", lw=1)
    ax[1].plot(t[:n], (data.y - tr_lo.y)[:n], "g", lw=1)
    ax[1].set_ylabel("prediction error [%]")
    ax[1].set_xlabel("t [s]")
    fig.suptitle("Fig. 3.5: closed-loop Hammerstein prediction")
    written.append(_save(fig, out / "fig3_5_prediction.png", plt))

    w = loop.f0(data.u) if w_true is None else np.asarray(w_true, dtype=float)
    est = frf(w - w.mean(), data.y - data.y.mean(), data.dt, nperseg)
    keep = est.f_hz > 0
    f = est.f_hz[keep]
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax[0].loglog(f, np.abs(est.G[keep]), "k", lw=1, label="FRF w -> y (data)")
    for m, col, lab in ((fit.model_high, "b", "G(theta_0)"), (fit.model, "g", "G(theta_s)")):
        G = model_response(m.Bd, m.A, f, data.dt)
        ax[0].loglog(f, np.abs(G), col, lw=1, label=lab)
        ax[1].semilogx(f, np.degrees(np.unwrap(np.angle(G))), col, lw=1)
    ax[1].semilogx(f, np.degrees(np.unwrap(np.angle(est.G[keep]))), "k", lw=1)
    ax[0].set_ylabel("|G|")
    ax[1].set_ylabel("phase [deg]")
    ax[1].set_xlabel("f [Hz]")
    ax[0].legend(fontsize=8)
    fig.suptitle("Fig. 3.6: frequency response")
    written.append(_save(fig, out / "fig3_6_frf.png", plt))

    c_raw = coherence(w, data.y, data.dt, nperseg)
    c_mod = coherence(tr_lo.h, tr_lo.y, data.dt, nperseg)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogx(c_raw.f_hz[1:], c_raw.gamma2[1:], "k", lw=1, label="w -> y (data)")
    ax.semilogx(c_mod.f_hz[1:], c_mod.gamma2[1:], "b", lw=1, label="delta_w -> y_hat (reduced model)")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("gamma^2")
    ax.legend(fontsize=8)
    fig.suptitle("Fig. 3.7: coherence")
    written.append(_save(fig, out / "fig3_7_coherence.png", plt))

    if baseline is not None:
        v = baseline.v
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(v, baseline.delta, "-o", ms=3, markevery=10, label="uncontaminated (baseline)")
        if fit_contaminated is not None:
            lo, hi = fit_contaminated.model.w_excited
            vk = v[(v >= lo) & (v <= hi)]
            ax.plot(vk, scaled_delta(fit_contaminated.model, baseline, vk), "-s", ms=3, markevery=10, label="contaminated")
        ax.set_xlabel("v (effective flow area)")
        ax.set_ylabel("delta(v)")
        ax.legend(fontsize=8)
        fig.suptitle("Fig. 3.8: identified delta(v)")
        written.append(_save(fig, out / "fig3_8_delta.png", plt))

    if baseline is not None and health is not None:
        written.append(_fig3_9(out, plt, baseline, health, true_dpsi, true_delta_f))
    return written


def _fig3_9(out: Path, plt, baseline: ValveBaseline, health: ValveHealth, true_dpsi, true_delta_f) -> Path:
    """Fig. 3.9: [top] Psi_1, Psi_2 per cell; [bottom] Delta Psi with its band, the true -Delta_f
    (``true_dpsi``, if known) and +-tau, against the valve position u (flow area v if f0 is unknown)."""
    x = health.u if np.all(np.isfinite(health.u)) else health.v
    xlabel = "valve position u = f0^-1(v) [% span]" if x is health.u else "v (effective flow area)"
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax[0].plot(x, health.psi - health.delta_psi, label="Psi_1 (baseline)")
    ax[0].plot(x, health.psi, label="Psi_2")
    ax[0].set_ylabel("Psi (local, flow area)")
    ax[0].legend(fontsize=8)
    if health.band_complete:
        ax[1].fill_between(x, health.delta_psi - health.band, health.delta_psi + health.band, color="b", alpha=0.2,
                           label=f"{100 * health.confidence:g} % pointwise band")
        sim = health.z_simultaneous * health.std
        if health.judged is not None:   # the verdict's band only where it judges (valve_health.judged_cells)
            sim = np.where(health.judged, sim, np.nan)
        if np.any(np.isfinite(sim)):
            ax[1].plot(x, health.delta_psi - sim, "b:", lw=0.8, label="simultaneous band (the verdict's, judged cells)")
            ax[1].plot(x, health.delta_psi + sim, "b:", lw=0.8)
    ax[1].plot(x, health.delta_psi, "b", label="Delta Psi(v)")
    if true_dpsi is not None:
        ax[1].plot(x, true_dpsi, "k--", label="true -Delta_f(f0^-1(v))")
    elif true_delta_f is not None:
        ax[1].plot(x, -np.asarray(true_delta_f), "k--", label="true -Delta_f")
    for sgn in (1, -1):
        ax[1].axhline(sgn * health.tau, color="m", ls=":", label="+-tau" if sgn > 0 else None)
    ax[1].axvline(health.argmax_u if x is health.u else health.argmax_v, color="r", lw=0.8, label="max |Delta Psi|")
    ax[1].set_xlabel(xlabel)
    ax[1].set_ylabel("Delta Psi (flow area)")
    ax[1].legend(fontsize=8)
    verdict = "FAULT" if health.contaminated else ("not significant" if health.exceeds_tau else "healthy")
    where = f"u = {health.argmax_u:.1f} %" if x is health.u else f"v = {health.argmax_v:.4f}"
    band = "" if health.band_complete else " (no band: a fit without covariance)"
    fig.suptitle(f"Fig. 3.9: max |Delta Psi| = {health.max_abs:.3g} at {where} -> {verdict}{band}")
    return _save(fig, out / "fig3_9_delta_psi.png", plt)


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
