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

from .design import OperatingPoint, OuterLoopDesign, can_design_on, design_outer_loop
from .h2 import H2AssumptionError
from .scaling import ScalingOptions
from .weights import DesignWeights

#: J(p) must beat the requested nominal plant's by this much (absolute, in the mean ratio) to replace it.
MIN_GAIN = 0.02


@dataclass(frozen=True)
class NominalScore:
    """One candidate design plant: its load, family cost J (inf if its design failed) and why it failed."""

    omega_bar: float
    cost: float
    reason: str = ""          # "" if the design succeeded, else why it failed


def family_cost(design: OuterLoopDesign) -> float:
    """J(p) above: mean over the design's loads of hinf_scaled / hinf_open, 1 where the loop is off."""
    ratios = [s.hinf_scaled / s.hinf_open
              if s.enabled and math.isfinite(s.hinf_scaled) and s.hinf_open > 0 and math.isfinite(s.hinf_open)
              else 1.0 for s in design.sigmas]
    return float(np.mean(ratios)) if ratios else math.inf


def best_nominal_design(points: Sequence[OperatingPoint], nominal_omega: float = 0.6,
                        weights: DesignWeights = DesignWeights(), opts: ScalingOptions = ScalingOptions(),
                        drop_feedthrough: bool = False, min_gain: float = MIN_GAIN) -> OuterLoopDesign:
    """The design of lowest J(p) over the stable identified plants p (see module docstring); its
    ``nominal_scores`` list every candidate.  Raises H2AssumptionError if no candidate can be designed on."""
    if not (math.isfinite(min_gain) and min_gain >= 0):
        raise ValueError(f"min_gain must be finite and >= 0, got {min_gain}")
    cands = sorted((p for p in points if can_design_on(p)), key=lambda p: p.omega_bar)
    if not cands:
        return design_outer_loop(points, nominal_omega, weights, opts, drop_feedthrough)  # raises with the reason
    scores, done = [], []
    for p in cands:
        try:
            d = design_outer_loop(points, p.omega_bar, weights, opts, drop_feedthrough)
        except (H2AssumptionError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            scores.append(NominalScore(float(p.omega_bar), math.inf, f"design failed: {exc}"))
            continue
        scores.append(NominalScore(float(d.nominal_omega), family_cost(d)))
        done.append((scores[-1], d))
    if not done:
        raise H2AssumptionError("no identified plant could be designed on: "
                                + "; ".join(f"{s.omega_bar:.2f}: {s.reason}" for s in scores))
    distance = lambda sd: abs(sd[0].omega_bar - nominal_omega)  # noqa: E731
    best = min(done, key=lambda sd: (sd[0].cost, distance(sd)))
    pref = min(done, key=distance)          # the requested plant (the nearest one that could be designed on)
    chosen = best if best[0].cost < pref[0].cost - min_gain else pref
    return replace(chosen[1], nominal_scores=tuple(scores))
