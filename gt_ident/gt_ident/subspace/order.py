"""Model order from the weighted singular values (4.8): the automatic choice and what the data support.

* ``choose_order`` (the automatic order): the largest gap log(σ_k/σ_{k+1}), 1 <= k <= n_max, with values
  below 1e-12 σ_1 taken as 1e-12 σ_1 so that exact data give their true order.
* ``supported_order``: the last clear drop of the singular values: the largest k whose gap
  log(σ_k/σ_{k+1}) is at least half the largest gap.  Beyond it the singular values fall off no faster
  than the noise part does, so further states cannot be told from the discarded ones.  (Unlike the
  automatic choice it keeps a weaker true mode behind a dominant one: for σ = 100, 1, 0.5, 0.01, ... the
  automatic order is 1, the supported order 3.)
* ``order_excess``: for a requested order above the supported one, the sentence a warning or an error carries.
  An order whose extra singular values are zero to rounding is refused (the extra states would be arbitrary);
  one whose extra values sit at the noise floor returns a model with an ``OrderWarning`` naming the excess.
"""
from __future__ import annotations

import numpy as np

from gt_ident.subspace.identifiability import IdentifiabilityError

__all__ = ["GAP_FRACTION", "OrderWarning", "choose_order", "order_excess", "supported_order"]

GAP_FRACTION = 0.5
ZERO_RTOL = 1e-10


class OrderWarning(UserWarning):
    """A model was returned at an order above what the singular values support."""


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


def order_excess(sv: np.ndarray, order: int, supported: int) -> tuple[str, bool]:
    """(sentence, refuse) for ``order`` > ``supported``: refuse when the extra singular values are zero to
    rounding (exact data of a lower order)."""
    sv = np.asarray(sv, dtype=float)
    rel = sv[supported:order] / sv[0]
    refuse = bool(np.all(rel <= ZERO_RTOL))
    what = "zero to rounding" if refuse else "past the last clear drop of the singular values (noise level)"
    msg = (f"order {order} is {order - supported} more than the {supported} the singular values support: "
           f"sigma_{supported + 1}..sigma_{order} / sigma_1 = {rel.max():.1e} .. {rel.min():.1e} are {what}")
    return msg, refuse
