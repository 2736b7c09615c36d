"""Model order from the weighted singular values (4.8): the automatic choice and what the data support.

* ``choose_order`` (the automatic order): the largest gap log(σ_k/σ_{k+1}), 1 <= k <= n_max, with values
  below 1e-12 σ_1 taken as 1e-12 σ_1 so that exact data give their true order.
* ``supported_order``: the last clear drop of the singular values: the largest k whose gap
  log(σ_k/σ_{k+1}) is at least half the largest gap.  Beyond it the singular values fall off no faster
  than the noise part does, so further states cannot be told from the discarded ones.  (Unlike the
  automatic choice it keeps a weaker true mode behind a dominant one: for σ = 100, 1, 0.5, 0.01, ... the
  automatic order is 1, the supported order 3.)
* ``order_excess``: for a requested order above the supported one, the sentence the ``OrderWarning`` carries.
  The model is returned either way (as SLICOT's n4sid returns one with a warning): extra singular values at
  the noise floor give states that fit noise, extra values zero to rounding (exact data of a lower order)
  give states the data do not determine, which the regularised regression leaves without input-output
  effect (a non-minimal model with the true Markov parameters).
* ``stabilise`` (over-specified orders only): the excess states fit noise, and the shift-invariance step
  (4.11) can give them eigenvalues outside the unit circle, over which the filtered regressors (4.14)-(4.16)
  overflow on long records.  Each such eigenvalue is reflected into the unit circle, λ -> 1/conj(λ) (the
  same magnitude response up to an all-pass factor), on the real Schur form; the B/D regression then runs
  regularised (``regression.solve_regression(regularise=True)``), so the model's input-output behaviour is
  carried by the supported states and the excess ones stay small.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from gt_ident.subspace.identifiability import IdentifiabilityError

__all__ = ["GAP_FRACTION", "OrderWarning", "choose_order", "order_excess", "reflect_unstable", "stabilise",
           "supported_order"]

GAP_FRACTION = 0.5
ZERO_RTOL = 1e-10


class OrderWarning(UserWarning):
    """A model was returned at an order above what the singular values support."""


class UnstableEstimateWarning(UserWarning):
    """Â at a supported order had eigenvalues outside the unit circle (noise on lightly damped modes); they
    were reflected into it and B, D, x0 fitted for the reflected Â."""


def choose_order(sv: np.ndarray, n_max: int) -> int:
    """Order at the largest gap log(σ_k / σ_{k+1}), 1 <= k <= n_max (σ below 1e-12 σ_1 taken as 1e-12 σ_1)."""
    sv = np.asarray(sv, dtype=float)
    if sv.size == 0 or sv[0] <= 0:
        raise IdentifiabilityError("the projected output is zero: nothing to identify")
    k = min(n_max, sv.size - 1)
    if k < 1:
        return 1
    s = np.maximum(sv[: k + 1], 1e-12 * sv[0])
    return int(np.argmax(np.log(s[:-1] / s[1:])) + 1)


def supported_order(sv: np.ndarray, n_max: int) -> int:
    """The largest k <= n_max whose gap log(σ_k/σ_{k+1}) is at least ``GAP_FRACTION`` of the largest gap
    (values below 1e-12 σ_1 taken as 1e-12 σ_1): the last clear drop of the singular values."""
    sv = np.asarray(sv, dtype=float)
    if sv.size == 0 or sv[0] <= 0:
        return 0
    k = min(n_max, sv.size - 1)
    if k < 1:
        return 1
    s = np.maximum(sv[: k + 1], 1e-12 * sv[0])
    gaps = np.log(s[:-1] / s[1:])
    return int(np.flatnonzero(gaps >= GAP_FRACTION * gaps.max())[-1] + 1)


def order_excess(sv: np.ndarray, order: int, supported: int) -> str:
    """The warning sentence for ``order`` > ``supported``: the excess, the supported order and what the extra
    singular values are (at the noise level, or zero to rounding: exact data of a lower order)."""
    sv = np.asarray(sv, dtype=float)
    rel = sv[supported:order] / sv[0]
    zero = bool(np.all(rel <= ZERO_RTOL))
    what = ("zero to rounding: the extra states are not determined by the data and carry no input-output "
            "behaviour (a non-minimal model)" if zero else
            "past the last clear drop of the singular values (noise level): the extra states fit noise")
    return (f"order {order} is {order - supported} more than the {supported} the singular values support: "
            f"sigma_{supported + 1}..sigma_{order} / sigma_1 = {rel.max():.1e} .. {rel.min():.1e} are {what}; "
            f"the data support order {supported}")


def reflect_unstable(a: np.ndarray) -> tuple[np.ndarray, int]:
    """(Â', k): Â with its k eigenvalues of modulus > 1 replaced by 1/conj(λ), the others kept exactly.

    Real Schur form ordered with the stable part first, Â = Q [[T11, T12], [0, T22]] Q^T; in T22 a 1x1 block
    t becomes 1/t and a 2x2 block (a complex pair λ, conj(λ), determinant |λ|^2) is divided by |λ|^2."""
    a = np.asarray(a, dtype=float)
    if a.size == 0 or np.max(np.abs(np.linalg.eigvals(a))) <= 1.0:
        return a, 0
    t, q, sdim = sla.schur(a, output="real", sort="iuc")
    k, n = int(sdim), a.shape[0]
    while k < n:
        if k + 1 < n and t[k + 1, k] != 0.0:
            t[k:k + 2, k:k + 2] /= abs(np.linalg.det(t[k:k + 2, k:k + 2]))
            k += 2
        else:
            t[k, k] = 1.0 / t[k, k]
            k += 1
    return q @ t @ q.T, n - int(sdim)


def stabilise(a: np.ndarray, cause: str = "from the excess states",
              then: str = "B, D fitted by the regularised regression") -> tuple[np.ndarray, str | None]:
    """``reflect_unstable`` with the sentence for the model's notes (None when Â was stable)."""
    top = float(np.max(np.abs(np.linalg.eigvals(a)))) if np.size(a) else 0.0
    a2, k = reflect_unstable(a)
    if k == 0:
        return a2, None
    return a2, (f"{k} eigenvalue(s) of Â outside the unit circle (largest |λ| = {top:.4g}), {cause}, "
                f"reflected into it (λ -> 1/conj(λ)); {then}")
