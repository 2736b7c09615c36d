"""COBRA's automatic model order: singular-value-gap candidates chosen by a held-out fit; ``cobra``, the
realization of ``estimate`` at a given order or at the order chosen here.

The dominant gap of the singular values (5.22) alone (``estimate.choose_order``, the SSI rule) picks n = 2
on gt_sim's 5.4 experiment (the speed / T5 pair), while the validation fits of Fig. 5.6 keep improving up
to n = 7.  The rule here:

1. candidates (``gap_candidates``): every k <= n_max at which the gap log(s_k / s_{k+1}) is a local maximum
   and at least ``GAP_FRACTION`` of the largest gap (the clear drops of the singular values; for gt_sim at
   0.9 load: k = 2, 5, 7, the noise floor starts after 7);
2. each candidate is identified on the first 2/3 of the identification data and scored on the last third
   (the model runs from x = 0 through the first part, so no held-out output sets its state;
   ``estimate.validation_fit``): the mean fit % over the scored channels;
3. the order is the smallest candidate whose held-out fit is within ``TOLERANCE`` (2 %-points) of the best
   (parsimony: a larger order must earn its place), and the model is identified on all the data.  On gt_sim
   (seeds 0, 1) the held-out fits of n = 7 and n = 14 differ by 1.4 / 0.6 points where the validation
   half differs by 0.5 / 0.05: a 2-point tolerance keeps the held-out noise from buying 7 more states.

A family (``select_family_order``) gets one order for all loads (Table 5.1, one state dimension for the
nominal design): the candidates of every load, scored by the mean held-out fit over the loads.  The data
used for the final validation (the samples after ``n_ident``) are never seen by the choice.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from gt_ident.cobra.estimate import (CobraError, CobraResult, RealizeSettings, checked_inputs, choose_order, order_cap,
                                     realize, validation_fit)

Array = np.ndarray

GAP_FRACTION = 0.25
TOLERANCE = 2.0
HOLDOUT = 1.0 / 3.0

__all__ = ["GAP_FRACTION", "HOLDOUT", "OrderChoice", "TOLERANCE", "cobra", "default_fit", "gap_candidates",
           "holdout_fit", "pick_order", "select_order"]


@dataclass(frozen=True)
class OrderChoice:
    """The automatic order: ``candidates`` with their ``holdout_fit`` (mean fit %), the ``order`` picked,
    the dominant-gap order ``gap_order`` for comparison, and the model at ``order`` on all data (``result``;
    None for a family choice)."""

    order: int
    candidates: tuple[int, ...]
    holdout_fit: tuple[float, ...]
    gap_order: int
    result: CobraResult | None = None


def gap_candidates(sv: Array, n_max: int, fraction: float = GAP_FRACTION) -> tuple[int, ...]:
    """Orders k <= n_max at a local maximum of log(s_k / s_{k+1}) that is >= ``fraction`` of the largest gap
    (values below 1e-12 s_1 taken as 1e-12 s_1, as in ``choose_order``); always includes that order."""
    sv = np.asarray(sv, dtype=float)
    k = min(int(n_max), sv.size - 1)
    if sv.size == 0 or sv[0] <= 0 or k < 1:
        return (1,)
    s = np.maximum(sv[: k + 2] if sv.size > k + 1 else sv, 1e-12 * sv[0])
    gaps = np.log(s[:-1] / s[1:])
    g = gaps[:k]
    nxt = np.append(gaps[1:k + 1], -np.inf)[:k]
    prev = np.concatenate(([-np.inf], g[:-1]))
    keep = (g > prev) & (g >= nxt) & (g >= fraction * g.max())
    out = {int(i) + 1 for i in np.flatnonzero(keep)} | {int(np.argmax(g)) + 1}
    return tuple(sorted(out))


def pick_order(candidates: Sequence[int], fits: Sequence[float], tol: float = TOLERANCE) -> int:
    """The smallest candidate whose fit is within ``tol`` of the best (non-finite fits never win)."""
    f = np.array([v if np.isfinite(v) else -np.inf for v in fits])
    if not np.isfinite(f.max()):
        raise CobraError("no candidate order could be fitted and scored on the held-out data")
    return int(min(c for c, v in zip(candidates, f) if v >= f.max() - tol))


def holdout_fit(fit: Callable[[Array, Array, int], CobraResult], eta: Array, nu: Array, order: int,
                channels: Sequence[int] | slice | None = None, holdout: float = HOLDOUT) -> float:
    """Mean fit % over ``channels`` on the last ``holdout`` of (eta, nu) of the model ``fit(eta, nu, order)``
    identified on the rest (state carried through the identification part; -inf when it cannot be fitted)."""
    n_fit = eta.shape[0] - int(round(holdout * eta.shape[0]))
    try:
        res = fit(eta[:n_fit], nu[:n_fit], order)
        f, _ = validation_fit(res.system, eta[n_fit:], nu[n_fit:], eta_before=eta[:n_fit])
    except CobraError:
        return float("-inf")
    f = f if channels is None else f[channels]
    return float(np.nanmean(f)) if np.any(np.isfinite(f)) else float("-inf")


def select_order(eta: Array, nu: Array, fit: Callable[[Array, Array, int], CobraResult],
                 block_rows: int, channels: Sequence[int] | slice | None = None, tol: float = TOLERANCE) -> OrderChoice:
    """The automatic order for one record (module docstring); ``fit(eta, nu, order)`` runs COBRA with the
    caller's settings."""
    sv = fit(eta, nu, 1).singular_values
    cap = order_cap(sv, nu, block_rows)
    cands = gap_candidates(sv, cap)
    fits = tuple(holdout_fit(fit, eta, nu, k, channels) for k in cands)
    n = pick_order(cands, fits, tol)
    return OrderChoice(order=n, candidates=cands, holdout_fit=fits, gap_order=choose_order(sv, cap),
                       result=fit(eta, nu, n))


def default_fit(xi: Array | None, settings: RealizeSettings) -> Callable[[Array, Array, int], CobraResult]:
    """``fit(eta, nu, order)`` = ``realize`` with these settings (the instrument cut to the same samples)."""
    def fit(eta: Array, nu: Array, order: int) -> CobraResult:
        return realize(eta, nu, order, None if xi is None else xi[: eta.shape[0]], settings)
    return fit


def cobra(
    eta: Array,
    nu: Array,
    order: int | None,
    xi: Array | None = None,
    lag_window: tuple[int, int] = (-100, 100),
    block_rows: int = 10,
    dt: float = 1.0,
    feedthrough: bool = True,
    bd: str = "auto",
) -> CobraResult:
    """COBRA identification of nu = G eta (5.10) by (5.11)-(5.24): ``estimate.realize`` at ``order``.

    ``order`` None: the automatic order (`select_order`: singular-value-gap candidates chosen by the fit on the
    last third of the data), the model identified on all of it.  The other arguments and the errors are those
    of `realize` (`RealizeSettings`; see there for ``feedthrough`` and ``bd``); the inputs are checked before any order is tried.
    """
    settings = RealizeSettings(lag_window, int(block_rows), dt, feedthrough, bd)
    if order is not None:
        return realize(eta, nu, order, xi, settings)
    eta, nu, xi_2d, window = checked_inputs(eta, nu, xi, lag_window, bd, order)
    fit = default_fit(None if xi_2d is eta else xi_2d, replace(settings, lag_window=window))
    return select_order(eta, nu, fit, int(block_rows)).result  # type: ignore[return-value]
