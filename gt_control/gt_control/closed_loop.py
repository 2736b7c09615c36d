"""Closed-loop checks of the outer loop on a family of generalized plants (5.27)-(5.28), Figs 5.9-5.11.

For each plant G_ell three loops are compared on the performance channels z = [speed error, T5 error]
for the load disturbance w:
    open    : the existing controllers alone,  T_zw = G11
    nominal : + K_p                            T_zw = F_l(G_ell, K_p)
    scaled  : + diag(sigma_ell) K_p            T_zw = F_l(G_ell, diag(sigma_ell) K_p)   (5.29)
reporting internal stability, ||T_z1w||_inf, ||T_z2w||_inf and the peaks of |z1|, |z2| for a unit step
on w (the paper's objective, 5.3.2).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import control
import numpy as np

from .h2 import H2Plant, closed_loop_matrices, hinf_norm, is_schur


@dataclass(frozen=True)
class LoopFigures:
    stable: bool
    spectral_radius: float
    hinf: np.ndarray           # (n_z,) ||T_{z_i w}||_inf per performance channel
    peak: np.ndarray           # (n_z,) max_k |z_i(k)| for a unit step on w (inf if unstable)


@dataclass(frozen=True)
class LoadEvaluation:
    omega_bar: float
    open: LoopFigures
    nominal: LoopFigures
    scaled: LoopFigures | None   # None where the outer loop is disabled


@dataclass(frozen=True)
class EvaluationSummary:
    speed_peak_reduction_mean: float    # mean over loads of 1 - peak_scaled/peak_open, channel z1
    temp_peak_reduction_mean: float     # same, z2
    nominal_speed_peak_reduction_mean: float
    nominal_temp_peak_reduction_mean: float
    worst_point_change: float           # max over loads and channels of peak_scaled/peak_open - 1
    stable_all_loads: bool              # scaled loop (or bypass where disabled) stable everywhere


def step_peaks(A, B, C, D, n_steps: int = 400, w_index: int = 0) -> np.ndarray:
    """Peak |z_i| of the response to a unit step on input ``w_index`` (x0 = 0)."""
    if not is_schur(A):
        return np.full(C.shape[0], np.inf)
    b = B[:, w_index]
    d = D[:, w_index]
    x = np.zeros(A.shape[0])
    peak = np.abs(d).copy()
    for _ in range(n_steps):
        x = A @ x + b
        peak = np.maximum(peak, np.abs(C @ x + d))
    return peak


def step_response(A, B, C, D, n_steps: int = 400, w_index: int = 0) -> np.ndarray:
    """(n_steps + 1, n_z) response to a unit step on input ``w_index``."""
    b, d = B[:, w_index], D[:, w_index]
    x = np.zeros(A.shape[0])
    out = [d.copy()]
    for _ in range(n_steps):
        x = A @ x + b
        out.append(C @ x + d)
    return np.array(out)


def loop_figures(A, B, C, D, n_steps: int = 400) -> LoopFigures:
    stable = is_schur(A)
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if not stable:
        inf = np.full(C.shape[0], np.inf)
        return LoopFigures(False, rho, inf, inf)
    hinf = np.array([hinf_norm(A, B, C[i:i + 1], D[i:i + 1]) for i in range(C.shape[0])])
    return LoopFigures(True, rho, hinf, step_peaks(A, B, C, D, n_steps))


def scaled_controller(K: control.StateSpace, sigma: Sequence[float]) -> control.StateSpace:
    S = np.diag(np.asarray(sigma, dtype=float))
    return control.ss(K.A, K.B, S @ K.C, S @ K.D, K.dt)


def evaluate_load(P: H2Plant, K: control.StateSpace, sigma: Sequence[float] | None,
                  omega_bar: float, n_steps: int = 400) -> LoadEvaluation:
    """Figures at one load; P carries only the controller's measurements."""
    op = loop_figures(P.A, P.B1, P.C1, P.D11, n_steps)
    nom = loop_figures(*closed_loop_matrices(P, K.A, K.B, K.C, K.D), n_steps=n_steps)
    sc = None
    if sigma is not None and np.all(np.isfinite(sigma)):
        Ks = scaled_controller(K, sigma)
        sc = loop_figures(*closed_loop_matrices(P, Ks.A, Ks.B, Ks.C, Ks.D), n_steps=n_steps)
    return LoadEvaluation(float(omega_bar), op, nom, sc)


def summarize(evals: Sequence[LoadEvaluation]) -> EvaluationSummary:
    """Relative peak changes w.r.t. the existing controllers (disabled loads count as 0 change)."""
    if not evals:
        raise ValueError("no load evaluations to summarize")

    def change(e: LoadEvaluation, which: str) -> np.ndarray:
        loop = getattr(e, which)
        if loop is None:                       # disabled: the existing controllers alone
            return np.zeros_like(e.open.peak)
        return loop.peak / e.open.peak - 1.0

    sc = np.array([change(e, "scaled") for e in evals])
    nom = np.array([change(e, "nominal") for e in evals])
    stable = all((e.scaled.stable if e.scaled is not None else e.open.stable) for e in evals)
    return EvaluationSummary(
        speed_peak_reduction_mean=float(-sc[:, 0].mean()),
        temp_peak_reduction_mean=float(-sc[:, 1].mean()),
        nominal_speed_peak_reduction_mean=float(-nom[:, 0].mean()),
        nominal_temp_peak_reduction_mean=float(-nom[:, 1].mean()),
        worst_point_change=float(np.max(sc)),
        stable_all_loads=bool(stable))
