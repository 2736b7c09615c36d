"""Outer-loop design pipeline of 5.3: nominal H2 controller K_p + output scaling sigma(Omega_bar).

Input is the family of identified generalized plants G_ell with their operating-point data (5.2)-(5.5)
(from gt_ident.cobra, or synthetic ones in tests); output is the SIMO controller y1 = N_GP -> [fuel,
VIGV] on the scaled signals and the load schedule the runtime uses.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import control
import numpy as np

from .h2 import H2Plant, H2AssumptionError, H2Design, h2syn_discrete
from .scaling import Schedule, ScalingOptions, SigmaResult, optimal_sigma
from .weights import DesignWeights, augment


@dataclass(frozen=True)
class OperatingPoint:
    """One identified G_ell with the (5.5) data: y_g = (y - y_bar)/w_y, u_g = w_u (u - u_bar)."""

    omega_bar: float
    plant: H2Plant        # scaled model (5.6), all n_y measurements
    y_bar: np.ndarray              # (n_y,)
    w_y: np.ndarray                # (n_y,) diagonal of W_y
    w_u: np.ndarray                # (n_u,) diagonal of W_u
    stable: bool = True            # the identification's own verdict on the model

    @classmethod
    def unscaled(cls, omega_bar: float, plant: H2Plant) -> "OperatingPoint":
        return cls(omega_bar, plant, np.zeros(plant.n_y), np.ones(plant.n_y), np.ones(plant.n_u))

    @classmethod
    def from_identified(cls, gp) -> "OperatingPoint":
        """Adapter for gt_ident.cobra.generalized_plant.GeneralizedPlant (duck-typed: ``system``,
        ``partition`` (n_w, n_u, n_z, n_y), ``scaling`` (omega_bar, y_bar, W_y, W_u), ``stable``).

        The mean u_bar of the additive excitation is not used: the outer-loop command is additive and
        must be 0 when the controller output is 0 (bypass is bumpless); it is ~0 by construction.
        """
        p, sc = gp.partition, gp.scaling
        plant = H2Plant.from_statespace(gp.system, p.n_w, p.n_u, p.n_z, p.n_y)
        return cls(float(sc.omega_bar), plant, np.asarray(sc.y_bar, float),
                   np.asarray(sc.W_y, float), np.asarray(sc.W_u, float), bool(gp.stable))


@dataclass(frozen=True)
class OuterLoopDesign:
    controller: control.StateSpace     # K_p: scaled measurements y_g[rows] -> u_g
    h2: H2Design                       # synthesis on the augmented nominal plant
    nominal_omega: float
    weights: DesignWeights
    sigmas: tuple[SigmaResult, ...]    # (5.29) per identified load
    schedule: Schedule
    # how the design plant was chosen: () = the plant nearest the requested nominal load (5.3 as in the
    # paper); else one gt_control.nominal.NominalScore per candidate design plant (nominal.best_nominal_design)
    nominal_scores: tuple = ()

    @property
    def dt(self) -> float:
        return float(self.controller.dt)


def finite(p: OperatingPoint) -> bool:
    """Every matrix of the plant and its (5.5) scalings is finite."""
    P = p.plant
    return all(np.all(np.isfinite(M)) for M in (P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12,
                                                P.D21, P.D22, p.y_bar, p.w_y, p.w_u))


def can_design_on(p: OperatingPoint) -> bool:
    """A plant K_p may be designed on: flagged stable by the identification and finite."""
    return p.stable and finite(p)


def design_outer_loop(points: Sequence[OperatingPoint], nominal_omega: float = 0.6,
                      weights: DesignWeights = DesignWeights(),
                      opts: ScalingOptions = ScalingOptions(),
                      drop_feedthrough: bool = False) -> OuterLoopDesign:
    """Design K_p on the plant nearest to ``nominal_omega`` and compute sigma_ell for every plant.

    Loads whose model is flagged unstable by the identification, or is not finite, are disabled
    without optimisation; a load whose scaling fails numerically is disabled with the reason.
    ``drop_feedthrough`` zeroes D11 and D22 of the *synthesis* plant only (an identified model with
    estimated feed-through otherwise violates Assumption 7); scaling and checks use the full model.
    """
    if not points:
        raise H2AssumptionError("no identified plants")
    pts = sorted(points, key=lambda p: p.omega_bar)
    dts = {p.plant.dt for p in pts}
    if len(dts) != 1:
        raise H2AssumptionError(f"plants have different sample times {sorted(dts)}")
    candidates = [p for p in pts if can_design_on(p)]
    if not candidates:
        raise H2AssumptionError("no stable identified plant to design on")
    nom = min(candidates, key=lambda p: abs(p.omega_bar - nominal_omega))
    syn = nom.plant
    if drop_feedthrough:
        syn = replace(syn, D11=np.zeros_like(syn.D11), D22=np.zeros_like(syn.D22))
    h2 = h2syn_discrete(augment(syn, weights))
    K = h2.controller
    nx = nom.plant.n
    if K.nstates != nx + (nom.plant.n_w if weights.disturbance_pole is not None else 0):
        raise H2AssumptionError("unexpected controller order")
    rows = list(weights.rows)
    sigmas = []
    for p in pts:
        reason = "" if finite(p) else "non-finite model or scalings"
        if not reason and not p.stable:
            reason = "identified model flagged unstable"
        if not reason:
            try:
                sigmas.append(optimal_sigma(p.plant.select_measurements(rows), K, p.omega_bar, opts))
                continue
            except (ValueError, np.linalg.LinAlgError) as exc:   # one bad model disables one load
                reason = f"scaling failed: {exc}"
        sigmas.append(SigmaResult(p.omega_bar, np.full(K.noutputs, np.nan), False, reason,
                                  np.inf, np.inf, np.inf, np.nan))
    sched = Schedule(
        omega=np.array([p.omega_bar for p in pts]),
        sigma=np.array([np.nan_to_num(s.sigma) for s in sigmas]),
        enabled=np.array([s.enabled for s in sigmas]),
        y_bar=np.array([np.nan_to_num(np.asarray(p.y_bar, float)[rows]) for p in pts]),
        w_y=np.array([np.nan_to_num(np.asarray(p.w_y, float)[rows], nan=1.0) for p in pts]),
        w_u=np.array([np.nan_to_num(np.asarray(p.w_u, float), nan=1.0) for p in pts]),
        reasons=tuple(s.reason for s in sigmas))
    return OuterLoopDesign(K, h2, float(nom.omega_bar), weights, tuple(sigmas), sched)
