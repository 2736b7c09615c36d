"""Choice of the design plant G_p among the identified family (5.3; beyond the paper).

The dissertation designs the H2 controller K_p on one identified plant, the one at Omega_bar = 0.6 ("a nominal
dynamic model is selected from the set of identified models to serve as the design model", 5.3), applies it
at every load with the output scaling (5.29) and reports the load-step peaks of Fig. 5.11.  Each identified
G_ell comes from one noisy 5.4 experiment, and K_p inherits the errors of the one model it is designed on.
On families identified from gt_sim at 0.1 s the plant at 0.6 was sometimes a poor design model while another
load's plant was a good one: on the family of a live one-stream demo the 5 % load-step speed peaks on the
nonlinear simulator fell by 6 % on average with K_p designed at 0.6, and by 42 % with K_p designed at 0.8.

``best_nominal_design`` designs K_p on every stable identified plant in turn, scales it to every load by (5.29)
(`design.design_outer_loop`) and keeps the design of lowest family cost

    J(p) = mean over the loads ell of  ||F_l(G_ell, diag(sigma_ell) K_p)||_inf / ||G_ell,11||_inf,

the predicted worst-case disturbance gain with the outer loop relative to the existing controllers alone
(1 at a load where the outer loop is off).  It uses the models only.  The plant nearest the requested nominal
load is kept unless another is better by ``min_gain``, so the paper's choice stands where it is as good.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from .design import OperatingPoint, OuterLoopDesign, design_outer_loop
from .h2 import H2AssumptionError
from .scaling import ScalingOptions
from .weights import DesignWeights

#: J(p) must beat the requested nominal plant's by this much (absolute, in the mean ratio) to replace it.
MIN_GAIN = 0.02


@dataclass(frozen=True)
class NominalScore:
    """One candidate design plant: its load, family cost J (inf if its design failed) and why not chosen."""

    omega_bar: float
    cost: float
    reason: str = ""          # "" if the design succeeded, else why it failed


def family_cost(design: OuterLoopDesign) -> float:
    """J(p) above: mean over the design's loads of hinf_scaled / hinf_open, 1 where the loop is off."""
    ratios = [s.hinf_scaled / s.hinf_open
              if s.enabled and math.isfinite(s.hinf_scaled) and s.hinf_open > 0 and math.isfinite(s.hinf_open)
              else 1.0 for s in design.sigmas]
    return float(np.mean(ratios)) if ratios else math.inf


def _usable(p: OperatingPoint) -> bool:
    P = p.plant
    return p.stable and all(np.all(np.isfinite(M)) for M in (P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21,
                                                             P.D22, p.y_bar, p.w_y, p.w_u))


def best_nominal_design(points: Sequence[OperatingPoint], nominal_omega: float = 0.6,
                        weights: DesignWeights = DesignWeights(), opts: ScalingOptions = ScalingOptions(),
                        drop_feedthrough: bool = False, min_gain: float = MIN_GAIN) -> OuterLoopDesign:
    """The design of lowest J(p) over the stable identified plants p (see module docstring); its
    ``nominal_scores`` list every candidate.  Raises H2AssumptionError if no candidate can be designed on."""
    if not (math.isfinite(min_gain) and min_gain >= 0):
        raise ValueError(f"min_gain must be finite and >= 0, got {min_gain}")
    cands = sorted((p for p in points if _usable(p)), key=lambda p: p.omega_bar)
    if not cands:
        return design_outer_loop(points, nominal_omega, weights, opts, drop_feedthrough)  # raises with the reason
    designs: dict[float, OuterLoopDesign] = {}
    scores = []
    for p in cands:
        try:
            d = design_outer_loop(points, p.omega_bar, weights, opts, drop_feedthrough)
        except (H2AssumptionError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            scores.append(NominalScore(float(p.omega_bar), math.inf, f"design failed: {exc}"))
            continue
        designs[float(d.nominal_omega)] = d
        scores.append(NominalScore(float(d.nominal_omega), family_cost(d)))
    if not designs:
        raise H2AssumptionError("no identified plant could be designed on: "
                                + "; ".join(f"{s.omega_bar:.2f}: {s.reason}" for s in scores))
    preferred = min(cands, key=lambda p: abs(p.omega_bar - nominal_omega)).omega_bar
    best = min((s for s in scores if s.omega_bar in designs), key=lambda s: (s.cost, abs(s.omega_bar - nominal_omega)))
    pref = next(s for s in scores if s.omega_bar == preferred)
    chosen = best if (pref.omega_bar not in designs or best.cost < pref.cost - min_gain) else pref
    return replace(designs[chosen.omega_bar], nominal_scores=tuple(scores))
