"""Exact synthetic Hammerstein models of a valve that keeps fouling across outer-loop redesigns.

Each design changes the plant seen from the valve (its own G = q^-1 B/A) and each model splits the gain
between delta and G at random, as an identification does; the valve's distortion is the (3.38)-like bump
of depth ``k`` at ``center`` (above or below the operating point w_bar). Chaining the comparison across
designs (`bridge_baseline`) must then give the same Delta Psi as the first design's own comparison of the
same valve, which is computed here from the first design's models alone."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gt_ident.hammerstein.model import HammersteinModel
from gt_ident.hammerstein.rbf import make_grid
from gt_ident.hammerstein.uncertainty import ParameterCovariance
from gt_ident.hammerstein.valve_health import bridge_baseline, compare, make_baseline

W_BAR = 0.33
W_EXC = (0.29, 0.37)
#: the plants seen from the valve under three outer-loop designs (poles, numerator)
DESIGNS = (
    (np.real(np.poly([0.9, 0.75 + 0.2j, 0.75 - 0.2j])), np.array([1.0, 0.6, 0.2])),
    (np.real(np.poly([0.85, 0.6 + 0.3j, 0.6 - 0.3j])), np.array([0.8, 0.9, 0.1])),
    (np.real(np.poly([0.95, 0.5])), np.array([1.3, 0.2])),
)
#: deposit centres above and below the operating point
ABOVE, BELOW = 0.355, 0.305


def healthy(w):
    return (w - W_BAR) + 2.0 * (w - W_BAR) ** 2


def fouled(k: float, center: float):
    return lambda w: healthy(w) - k * np.exp(-(((w - center) / 0.015) ** 2))


def model(delta_fn, design: int, gain: float) -> HammersteinModel:
    """The exact model of ``delta_fn`` behind design ``design``'s plant, with ``gain`` moved into G."""
    a, b = DESIGNS[design]
    basis = make_grid(0.27, 0.39, W_BAR, M=11)
    mu = np.linalg.solve(basis.omega(), delta_fn(basis.centers) - delta_fn(np.array([W_BAR]))[0])
    mu = basis.offset_correction(mu)
    return HammersteinModel(a=a[1:], b=b * gain, mu=mu / gain, basis=basis, td=1, u_bar=57.0, dt=0.1,
                            w_excited=W_EXC)


def tiny_covariance(m: HammersteinModel, var: float = 1e-12) -> ParameterCovariance:
    """A covariance too small to matter (a bridge needs one), over p = [mu, a, b]."""
    n = m.mu.size + m.a.size + m.b.size
    return ParameterCovariance(cov=var * np.eye(n), Z=np.eye(m.mu.size), sigma2=var, dof=1000, rank=n)


@dataclass(frozen=True)
class GrowthCase:
    center: float
    depths: tuple[float, ...]    # deposit depth at each bridge (one per design after the first), then the last
    chained: float               # max |Delta Psi| of the last window, judged through the bridges
    same_design: float           # max |Delta Psi| of the same valve under the first design, its own baseline

    @property
    def scale_err(self) -> float:
        return abs(self.chained / self.same_design - 1.0)


def growth_case(center: float, depths: tuple[float, ...], seed: int = 0) -> GrowthCase:
    """Baseline healthy under design 0; at each depths[i] (i < last) the last window of design i and the first
    of design i + 1 (same valve), the reference carried over; the last window (depths[-1]) under the last design."""
    rng = np.random.default_rng(seed)
    gain = lambda: float(rng.uniform(0.5, 2.0))  # noqa: E731
    m0 = model(healthy, 0, gain())
    ref = make_baseline(m0, covariance=tiny_covariance(m0))
    for i, k in enumerate(depths[:-1]):
        last = model(fouled(k, center), i, gain())
        prev = compare(last, ref, covariance=tiny_covariance(last))
        first = model(fouled(k, center), i + 1, gain())
        ref = bridge_baseline(first, prev, covariance=tiny_covariance(first))
    design = len(depths) - 1
    end = model(fouled(depths[-1], center), design, gain())
    chained = compare(end, ref, covariance=tiny_covariance(end)).max_abs
    same = model(fouled(depths[-1], center), 0, gain())
    same_design = compare(same, make_baseline(m0, covariance=tiny_covariance(m0)),
                          covariance=tiny_covariance(same)).max_abs
    return GrowthCase(center, tuple(depths), float(chained), float(same_design))


#: (centre, depths): one and two bridges, deposit above and below the operating point
CASES = tuple((c, d) for c in (ABOVE, BELOW) for d in ((0.03, 0.06), (0.02, 0.04, 0.06), (0.04, 0.05)))
