"""The COBRA lag window chosen for the data: by span in seconds and a held-out fit.

The paper's window is +-100 lags at T_s = 0.25 s, i.e. +-25 s. At another sample period the same number of
lags covers another span (+-10 s at 10 Hz), and with the instrument xi = eta the negative lags carry only
estimation noise (the outputs do not anticipate the excitation). So the candidates are one-sided (0, L) and
symmetric (-L, L) windows for spans of ``LAG_SPANS_S`` seconds at the record's sample period, each scored like
the order (``gt_ident.cobra.order.holdout_fit``): the model identified on the first two thirds of the
identification samples, its fit of z on the last third; the validation samples are not used. The paper's
window (``PAPER_WINDOW``, +-100 lags) is a candidate too and is kept unless another is better by more than
``LAG_TOLERANCE`` %-points; otherwise the best wins, and within the tolerance of it the one with fewer lags.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gt_ident.cobra.estimate import CobraError, RealizeSettings, check_window
from gt_ident.cobra.order import HOLDOUT, default_fit, holdout_fit

__all__ = ["AUTO", "LAG_SPANS_S", "LAG_TOLERANCE", "LagChoice", "PAPER_WINDOW", "PROVISIONAL_WINDOW", "choose_lag_window",
           "lag_candidates"]

#: ``IdentSettings.lag_window`` value that asks for the window chosen here
AUTO = "auto"
#: spans [s] of the candidate windows: 25 s is the paper's (+-100 lags at 0.25 s), 10 s a shorter memory
LAG_SPANS_S = (10.0, 25.0)
#: held-out fit margin [%-points] within which the window with fewer lags is preferred
LAG_TOLERANCE = 1.0
#: the paper's number of lags (5.4.1), kept unless the data say otherwise
PAPER_WINDOW = (-100, 100)
#: the window the automatic order is chosen with before the window itself
PROVISIONAL_WINDOW = PAPER_WINDOW


@dataclass(frozen=True)
class LagChoice:
    """The chosen ``window``, every ``candidates`` window and its ``holdout_fit`` (mean z fit %, -inf when it
    could not be fitted)."""

    window: tuple[int, int]
    candidates: tuple[tuple[int, int], ...]
    holdout_fit: tuple[float, ...]


def lag_candidates(dt: float, n_samples: int, block_rows: int,
                   spans_s: Sequence[float] = LAG_SPANS_S) -> tuple[tuple[int, int], ...]:
    """The paper's window, then (0, L) and (-L, L) with L = span / dt for each span: those a record of
    ``n_samples`` (the part the held-out score identifies on) can carry."""
    if not (np.isfinite(dt) and dt > 0):
        raise CobraError(f"sample period must be positive, got {dt!r}")
    out: list[tuple[int, int]] = []
    wins = [PAPER_WINDOW]
    for span in sorted(spans_s):
        lags = max(2 * int(block_rows) + 1, int(round(float(span) / dt)))
        wins += [(0, lags), (-lags, lags)]
    for win in wins:
        try:
            check_window(n_samples, win)
        except CobraError:
            continue
        if win not in out:
            out.append(win)
    if not out:
        raise CobraError(f"{n_samples} samples carry no lag window of the spans {tuple(spans_s)} s at {dt:g} s")
    return tuple(out)


def choose_lag_window(eta: np.ndarray, nu: np.ndarray, order: int, dt: float, block_rows: int,
                      feedthrough: bool, bd: str, channels: Sequence[int] | slice | None = None,
                      tol: float = LAG_TOLERANCE) -> LagChoice:
    """The window of best held-out fit over ``channels`` at ``order`` (module docstring)."""
    n_fit = eta.shape[0] - int(round(HOLDOUT * eta.shape[0]))
    cands = lag_candidates(dt, n_fit, block_rows)
    fit_at = lambda w: default_fit(None, RealizeSettings(w, block_rows, dt, feedthrough, bd))  # noqa: E731
    fits = tuple(holdout_fit(fit_at(w), eta, nu, order, channels) for w in cands)
    f = np.array([v if np.isfinite(v) else -np.inf for v in fits])
    if not np.isfinite(f.max()):
        raise CobraError(f"no lag window of {cands} could be fitted and scored on the held-out samples")
    ok = [w for w, v in zip(cands, f) if v >= f.max() - tol]
    best = PAPER_WINDOW if PAPER_WINDOW in ok else min(ok, key=lambda w: (w[1] - w[0], -w[0]))
    return LagChoice(window=best, candidates=cands, holdout_fit=fits)
