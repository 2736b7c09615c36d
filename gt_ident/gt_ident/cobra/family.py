"""The family of generalized plants G_l over the load range (dissertation 5.4, Figs 5.4-5.8, Table 5.1).

One contiguous record per load: the first `n_ident` samples identify G_l by COBRA, the rest validate
it (the model runs through the identification part from x = 0 and only the validation part is
scored, so no validation output is used).  Scalings: per unit at the operating point, then (by
default) the output-gain normalisation of generalized_plant.py; `scaling="unit"` keeps physical
units (means removed only), the baseline that shows what the scaling buys.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping, Sequence

import control
import numpy as np

from gt_ident.cobra.estimate import (CobraError, RealizeSettings, choose_order, cross_covariance, order_cap,
                                     validation_fit)
from gt_ident.cobra.lag import AUTO, PROVISIONAL_WINDOW, choose_lag_window
from gt_ident.cobra.order import OrderChoice, cobra, default_fit, gap_candidates, holdout_fit, pick_order
from gt_ident.cobra.generalized_plant import (GeneralizedPlant, OperatingPointScaling, Partition, PhysicalSignals,
                                ScalingSchedule, freq_response, normalise_output_gains,
                                per_unit_scaling, unit_scaling)
from gt_ident.subspace import identify as subspace_identify

Array = np.ndarray


@dataclass(frozen=True)
class IdentSettings:
    """Pipeline settings.  feedthrough=False fixes D = 0: in gt_sim (and on the plant) y(k) is sampled
    before u(k) and w(k) act, so G_l is strictly proper; this also gives D11 = D22 = 0 (Assumption 7).
    On the 5.4 experiment the validation fits are equal to those with D estimated (within 0.2 %)."""

    order: int | None = None          # None: the automatic order (gt_ident.cobra.order; one order per family)
    lag_window: tuple[int, int] | str = AUTO   # "auto": chosen per record by span and held-out fit (cobra.lag)
    block_rows: int = 10
    n_ident: int = 1500
    feedthrough: bool = False          # y(k) is measured before u(k), w(k) act: G_l strictly proper
    bd: str = "auto"                 # covariance-domain B/D where the window allows it, else time domain
    scaling: str = "per_unit"          # "per_unit" or "unit"
    normalise_gains: bool = True
    normalise_columns: str = "w"       # see generalized_plant.normalise_output_gains


def make_scaling(signals: PhysicalSignals, n_ident: int, kind: str,
                 partition: Partition = Partition()) -> OperatingPointScaling:
    eta, nu = signals.eta[:n_ident], signals.nu[:n_ident]
    if kind == "per_unit":
        return per_unit_scaling(signals.omega_bar, eta, nu, signals.u_operating, signals.z_reference,
                                signals.omega_max, partition)
    if kind == "unit":
        return unit_scaling(signals.omega_bar, eta, nu, partition)
    raise CobraError(f"scaling must be 'per_unit' or 'unit', got {kind!r}")


def identify_generalized_plant(signals: PhysicalSignals, settings: IdentSettings = IdentSettings(),
                               partition: Partition = Partition()) -> GeneralizedPlant:
    """COBRA model of one operating point with its scaling and validation fit (Figs 5.4-5.6)."""
    n_id = int(settings.n_ident)
    n_tot = signals.eta.shape[0]
    if n_id >= n_tot:
        raise CobraError(f"n_ident={n_id} leaves no validation samples (record has {n_tot})")
    sc = make_scaling(signals, n_id, settings.scaling, partition)
    eta_g, nu_g = sc.scale_eta(signals.eta), sc.scale_nu(signals.nu)
    window = _window_for(eta_g[:n_id], nu_g[:n_id], settings, signals.dt, partition)
    res = cobra(eta_g[:n_id], nu_g[:n_id], settings.order, lag_window=window,
                block_rows=settings.block_rows, dt=signals.dt, feedthrough=settings.feedthrough,
                bd=settings.bd)
    fit, _ = validation_fit(res.system, eta_g[n_id:], nu_g[n_id:], eta_before=eta_g[:n_id])
    plant = GeneralizedPlant(
        system=res.system, partition=partition, scaling=sc, order=res.order,
        lag_window=res.lag_window, block_rows=res.block_rows,
        fit_z=tuple(float(f) for f in fit[partition.z]), fit_y=tuple(float(f) for f in fit[partition.y]),
        stable=res.stable, max_abs_eig=res.max_abs_eig,
        singular_values=tuple(float(s) for s in res.singular_values[:20]))
    if settings.normalise_gains:
        plant = normalise_output_gains(plant, settings.normalise_columns)
    return plant


def _window_for(eta: Array, nu: Array, settings: IdentSettings, dt: float, partition: Partition) -> tuple[int, int]:
    """The lag window for one record: the given one, or with ``AUTO`` the one of best held-out z fit at the
    order (the automatic one, found with the paper's window, when none is given)."""
    if settings.lag_window != AUTO:
        return tuple(settings.lag_window)
    order = settings.order
    if order is None:
        order = cobra(eta, nu, None, lag_window=PROVISIONAL_WINDOW, block_rows=settings.block_rows, dt=dt,
                      feedthrough=settings.feedthrough, bd=settings.bd).order
    return choose_lag_window(eta, nu, order, dt, settings.block_rows, settings.feedthrough, settings.bd).window


def _order_window(settings: IdentSettings) -> tuple[int, int]:
    return PROVISIONAL_WINDOW if settings.lag_window == AUTO else tuple(settings.lag_window)


def family_order(records: Mapping[float, PhysicalSignals], settings: IdentSettings = IdentSettings(),
                 partition: Partition = Partition()) -> OrderChoice:
    """One automatic order for the family (``gt_ident.cobra.order``): the singular-value-gap candidates of every
    load, each scored by the fit of z on the last third of the identification samples, averaged over the
    loads; the smallest within 2 %-points of the best.  The validation samples (after ``n_ident``) are not used."""
    data, cands, gap = [], set(), []
    for key in sorted(records, reverse=True):
        sig = records[key]
        sc = make_scaling(sig, settings.n_ident, settings.scaling, partition)
        eta, nu = sc.scale_eta(sig.eta)[:settings.n_ident], sc.scale_nu(sig.nu)[:settings.n_ident]
        fit = default_fit(None, RealizeSettings(_order_window(settings), settings.block_rows, sig.dt, settings.feedthrough,
                                                settings.bd))
        sv = fit(eta, nu, 1).singular_values
        cap = order_cap(sv, nu, settings.block_rows)
        cands |= set(gap_candidates(sv, cap))
        gap.append(choose_order(sv, cap))
        data.append((fit, eta, nu))
    order = tuple(sorted(cands))
    fits = tuple(float(np.mean([holdout_fit(f, e, v, k, partition.z) for f, e, v in data])) for k in order)
    return OrderChoice(order=pick_order(order, fits), candidates=order, holdout_fit=fits,
                       gap_order=max(set(gap), key=gap.count))


def identify_family(records: Mapping[float, PhysicalSignals], settings: IdentSettings = IdentSettings(),
                    ) -> tuple[GeneralizedPlant, ...]:
    """G_l for every load of `records` (key: nominal load fraction), sorted by decreasing load; with
    ``settings.order`` None all at the family's automatic order (``family_order``)."""
    if settings.order is None:
        settings = dataclasses.replace(settings, order=family_order(records, settings).order)
    return tuple(identify_generalized_plant(records[k], settings) for k in sorted(records, reverse=True))


# ------------------------------------------------------------------------------ analysis
def eigenvalue_table(plants: Sequence[GeneralizedPlant]) -> Array:
    """Table 5.1: rows = plants, columns = |lambda(A)| sorted ascending."""
    return np.array([np.sort(np.abs(np.linalg.eigvals(p.A))) for p in plants])


def step_w_to_z(plant: GeneralizedPlant, n_steps: int = 200, physical: bool = False) -> Array:
    """Step response from w to z (Fig. 5.7), shape (n_steps, n_z); scaled unless physical=True."""
    sys = plant.physical_system() if physical else plant.system
    p = plant.partition
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    b, c, d = B[:, p.w].sum(axis=1), C[p.z], D[p.z, p.w].sum(axis=1)
    x = np.zeros(A.shape[0])
    out = np.empty((n_steps, p.n_z))
    for k in range(n_steps):
        out[k] = c @ x + d
        x = A @ x + b
    return out


def sensitivity_w_to_z(plant: GeneralizedPlant, omega: Array, physical: bool = False) -> Array:
    """|G_zw(e^{j omega})| (Fig. 5.8), shape (len(omega), n_z)."""
    sys = plant.physical_system() if physical else plant.system
    p = plant.partition
    return np.abs(freq_response(sys, omega)[:, p.z, p.w][:, :, 0])


def peak_spread(plants: Sequence[GeneralizedPlant], physical: bool = False, n_steps: int = 200) -> Array:
    """Per z channel: max/min over the family of the step-response peak |z| (1 = identical)."""
    peaks = np.array([np.abs(step_w_to_z(p, n_steps, physical)).max(axis=0) for p in plants])
    return peaks.max(axis=0) / peaks.min(axis=0)


def sensitivity_spread(plants: Sequence[GeneralizedPlant], physical: bool = False,
                       omega: Array | None = None) -> Array:
    """Per z channel: max over frequency of the family's std of |G_zw(e^{j omega})|, divided by the
    peak of the family-mean curve (0 = identical curves; c for curves that differ only by gains with
    coefficient of variation c).  Not in log scale, so notches do not dominate."""
    om = np.logspace(-3, np.log10(np.pi), 200) if omega is None else omega
    mags = np.array([sensitivity_w_to_z(p, om, physical) for p in plants])     # (L, F, n_z)
    return mags.std(axis=0).max(axis=0) / mags.mean(axis=0).max(axis=0)


@dataclass(frozen=True)
class FamilyShape:
    """Fig. 5.7 compared on the *physical* step responses w -> z (W_O G W_I, no output normalisation).

    Per z channel: ``peak_gain_spread`` = max/min over the family of the physical peak |z| (the gain
    variation the scaling has to absorb); ``shape_spread`` = max over time of the family's std of the
    responses each divided by its own signed peak (0 = the same shape and time scale; gain-free by
    construction of the metric, not of the models); ``t_peak_s`` = time of the peak per plant [s].
    """

    peak_gain_spread: Array
    shape_spread: Array
    t_peak_s: Array


def family_shape(plants: Sequence[GeneralizedPlant], n_steps: int = 200) -> FamilyShape:
    """Compare the family's physical w -> z step responses (the 5.4.1 claim: alike up to gains)."""
    if len(plants) < 2:
        raise CobraError("family_shape needs at least two plants")
    resp = np.array([step_w_to_z(p, n_steps, physical=True) for p in plants])     # (L, T, n_z)
    idx = np.abs(resp).argmax(axis=1)                                             # (L, n_z)
    peak = np.take_along_axis(resp, idx[:, None, :], axis=1)[:, 0, :]             # signed peaks
    if np.any(np.abs(peak) <= 0) or not np.all(np.isfinite(peak)):
        raise CobraError("a plant has a zero or non-finite step response from w to z")
    shapes = resp / peak[:, None, :]
    dts = np.array([p.dt for p in plants])
    return FamilyShape(peak_gain_spread=np.abs(peak).max(axis=0) / np.abs(peak).min(axis=0),
                       shape_spread=shapes.std(axis=0).max(axis=0), t_peak_s=idx * dts[:, None])


def lag_window_study(signals: PhysicalSignals, windows: Sequence[tuple[int, int]],
                     settings: IdentSettings = IdentSettings(order=6)
                     ) -> tuple[tuple[tuple[int, int], bool, float, float], ...]:
    """For each lag window: (window, stable, max|lambda|, mean z fit %) — the 5.4.1 window choice, at the
    paper's order 6 by default (the automatic order scores on the last third of the identification samples,
    which leaves too few samples for a +-400 window: that window would be reported as not identifiable)."""
    out = []
    for win in windows:
        s = IdentSettings(**{**settings.__dict__, "lag_window": tuple(win)})
        try:
            g = identify_generalized_plant(signals, s)
            out.append((tuple(win), g.stable, g.max_abs_eig, float(np.mean(g.fit_z))))
        except CobraError:
            out.append((tuple(win), False, float("nan"), float("nan")))
    return tuple(out)


def covariance_envelope(signals: PhysicalSignals, max_lag: int, n_ident: int = 1500,
                        scaling: str = "per_unit") -> tuple[Array, Array]:
    """Fig. 5.3: lags and max_{i,k} |R_nu_xi(tau)_{ik}| (scaled signals, xi = eta) for |tau| <= max_lag."""
    sc = make_scaling(signals, n_ident, scaling)
    eta_g = sc.scale_eta(signals.eta[:n_ident])
    nu_g = sc.scale_nu(signals.nu[:n_ident])
    xi = eta_g - eta_g.mean(axis=0)
    r = cross_covariance(nu_g, xi, -max_lag, max_lag, common=False)
    r = r / (nu_g.std(axis=0)[None, :, None] * xi.std(axis=0)[None, None, :])
    return np.arange(-max_lag, max_lag + 1), np.abs(r).max(axis=(1, 2))


def schedule_from(plants: Sequence[GeneralizedPlant]) -> ScalingSchedule:
    return ScalingSchedule.from_plants(plants)


@dataclass(frozen=True)
class MethodComparison:
    """COBRA against an open-loop subspace method on the same (eta, nu) data of one load."""

    omega_bar: float
    method: str
    order: int
    fit_z_cobra: tuple[float, ...]
    fit_z_open_loop: tuple[float, ...]
    max_abs_eig_cobra: float
    max_abs_eig_open_loop: float


def open_loop_comparison(signals: PhysicalSignals, settings: IdentSettings = IdentSettings(),
                         method: str = "moesp", rows: int = 10) -> MethodComparison:
    """Identify the same scaled (eta, nu) by COBRA and by gt_ident.subspace.ssi (MOESP / N4SID, past inputs
    and outputs as instruments) and score both on the validation half (same rule as COBRA's fit)."""
    g = identify_generalized_plant(signals, settings)
    sc = make_scaling(signals, settings.n_ident, settings.scaling)
    eta_g, nu_g = sc.scale_eta(signals.eta), sc.scale_nu(signals.nu)
    n_id = settings.n_ident
    res = subspace_identify(eta_g[:n_id], nu_g[:n_id], order=settings.order, rows=rows, method=method, dt=signals.dt)
    fit, _ = validation_fit(res.sys, eta_g[n_id:], nu_g[n_id:], eta_before=eta_g[:n_id])
    p = g.partition
    return MethodComparison(
        omega_bar=g.omega_bar, method=method, order=settings.order, fit_z_cobra=g.fit_z,
        fit_z_open_loop=tuple(float(f) for f in fit[p.z]), max_abs_eig_cobra=g.max_abs_eig,
        max_abs_eig_open_loop=float(np.max(np.abs(np.linalg.eigvals(np.asarray(res.sys.A))))))


def informative_lag(signals: PhysicalSignals, max_lag: int = 450, n_ident: int = 1500,
                    smooth: int = 10, n_sigma: float = 3.0) -> int:
    """First positive lag where the normalised envelope max|R_nu_xi(tau)| (moving average over `smooth`
    lags) falls to the noise floor: mean + n_sigma std of the same smoothed envelope over negative lags
    (eta is exogenous, so nu cannot correlate with future excitation: R_nu_xi(tau < 0) is estimation
    noise).  The automated form of reading Fig. 5.3; a window [-tau, tau] somewhat above it is the
    choice of 5.4.1."""
    lags, env = covariance_envelope(signals, max_lag, n_ident)
    sm = np.convolve(env, np.ones(smooth) / smooth, mode="same")
    inner = (np.abs(lags) < max_lag - smooth)
    neg = sm[(lags < 0) & inner]
    floor = neg.mean() + n_sigma * neg.std()
    pos = np.flatnonzero((lags > 0) & inner & (sm <= floor))
    return int(lags[pos[0]]) if pos.size else int(max_lag)


def truth_error(plant: GeneralizedPlant, truth_y: control.StateSpace, n_freq: int = 300) -> Array:
    """Per measured output y_i: max_omega |G_yi(e^jw) - T_yi(e^jw)| / max_omega |T_yi| of the physical
    model (W_O G W_I, rows y) against a known linear truth `truth_y` from physical [w; u] to y (e.g.
    the simulator's local linearisation).  Used to measure bias on the closed-loop turbine."""
    om = np.linspace(1e-3, np.pi, n_freq)
    p = plant.partition
    h = freq_response(plant.physical_system(), om)[:, p.y]
    h0 = freq_response(truth_y, om)
    if h0.shape[1:] != h.shape[1:]:
        raise CobraError(f"truth has shape {h0.shape[1:]}, model y-block {h.shape[1:]}")
    return np.abs(h - h0).max(axis=0).max(axis=1) / np.abs(h0).max(axis=0).max(axis=1)

