"""Compare state-space models by similarity-invariant quantities (Definition 1, section 4.5.1).

Two realizations of one system differ by x' = T x; Markov parameters D, CB, CAB, ..., the frequency
response and the poles do not change, so models identified in different state bases (segments, methods,
tools) are compared through these.  ``similarity_transform`` recovers T itself from the extended
observability matrices when both models are minimal of the same order (used to map initial states).
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize as sopt
import scipy.signal as ssig

__all__ = ["SystemComparison", "compare_systems", "frequency_response", "markov_parameters", "poles",
           "prediction_error", "similarity_transform", "simulate"]


def _mats(sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return (np.asarray(sys.A, float), np.asarray(sys.B, float), np.asarray(sys.C, float),
            np.asarray(sys.D, float))


def markov_parameters(sys: control.StateSpace, count: int) -> np.ndarray:
    """(count, n_y, n_u): D, CB, CAB, ..., CA^{count-2}B."""
    a, b, c, d = _mats(sys)
    out = np.empty((count, c.shape[0], b.shape[1]))
    out[0] = d
    x = b
    for k in range(1, count):
        out[k] = c @ x
        x = a @ x
    return out


def frequency_response(sys: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    """(len(omega), n_y, n_u) complex G(e^{jω dt}) for ω in rad per time unit (dt from the model)."""
    a, b, c, d = _mats(sys)
    dt = 1.0 if sys.dt in (None, True, 0) else float(sys.dt)
    zs = np.exp(1j * np.asarray(omega, dtype=float) * dt)
    n = a.shape[0]
    out = np.empty((zs.size, c.shape[0], b.shape[1]), dtype=complex)
    for k, z in enumerate(zs):
        out[k] = c @ np.linalg.solve(z * np.eye(n) - a, b) + d
    return out


def poles(sys: control.StateSpace) -> np.ndarray:
    """Eigenvalues of A sorted by decreasing modulus."""
    ev = np.linalg.eigvals(np.asarray(sys.A, float))
    return ev[np.argsort(-np.abs(ev), kind="stable")]


@dataclass(frozen=True)
class SystemComparison:
    """Distances between two models: ``markov_max_abs`` / ``markov_rel`` over the first ``n_markov``
    Markov parameters (relative to the largest of the reference), ``freq_max_rel`` max |G1-G2| / max |G2|
    on the grid, ``pole_max_dist`` the largest distance after optimal pole matching (inf if the orders
    differ)."""

    markov_max_abs: float
    markov_rel: float
    freq_max_rel: float
    pole_max_dist: float
    n_markov: int


def compare_systems(sys: control.StateSpace, ref: control.StateSpace, n_markov: int = 50,
                    omega: np.ndarray | None = None) -> SystemComparison:
    """Compare ``sys`` with the reference ``ref`` by invariants (see ``SystemComparison``)."""
    m1, m2 = markov_parameters(sys, n_markov), markov_parameters(ref, n_markov)
    if m1.shape != m2.shape:
        raise ValueError(f"input/output sizes differ: {m1.shape[1:]} vs {m2.shape[1:]}")
    if omega is None:
        omega = np.linspace(1e-3, np.pi, 200) / (1.0 if ref.dt in (None, True, 0) else float(ref.dt))
    f1, f2 = frequency_response(sys, omega), frequency_response(ref, omega)
    p1, p2 = poles(sys), poles(ref)
    if p1.size == p2.size:
        cost = np.abs(p1[:, None] - p2[None, :])
        r, c = sopt.linear_sum_assignment(cost)
        pd = float(cost[r, c].max()) if p1.size else 0.0
    else:
        pd = float("inf")
    d_abs = float(np.abs(m1 - m2).max())
    return SystemComparison(markov_max_abs=d_abs, markov_rel=d_abs / max(float(np.abs(m2).max()), 1e-300),
                            freq_max_rel=float(np.abs(f1 - f2).max() / max(float(np.abs(f2).max()), 1e-300)),
                            pole_max_dist=pd, n_markov=n_markov)


def similarity_transform(sys: control.StateSpace, ref: control.StateSpace) -> np.ndarray:
    """T with  A_ref = T A T^{-1},  B_ref = T B,  C_ref = C T^{-1}  (both minimal, same order).

    From the extended observability matrices: O_ref T = O  =>  T = O_ref^† O (k = 2n block rows).
    A state x of ``sys`` is T x in the coordinates of ``ref``.
    """
    a1, _, c1, _ = _mats(sys)
    a2, _, c2, _ = _mats(ref)
    n = a1.shape[0]
    if a2.shape[0] != n:
        raise ValueError("orders differ: no similarity transformation")

    def obs(a: np.ndarray, c: np.ndarray) -> np.ndarray:
        rows, x = [], c
        for _ in range(2 * n):
            rows.append(x)
            x = x @ a
        return np.vstack(rows)

    return np.linalg.lstsq(obs(a2, c2), obs(a1, c1), rcond=None)[0]


def simulate(sys: control.StateSpace, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Output (N, n_y) of the discrete model for input u (N, n_u) from x0 (zeros if None)."""
    a, b, c, d = _mats(sys)
    u = np.asarray(u, dtype=float)
    u = u[:, None] if u.ndim == 1 else u
    x0 = np.zeros(a.shape[0]) if x0 is None else np.asarray(x0, dtype=float)
    _, y, _ = ssig.dlsim((a, b, c, d, 1.0), u, x0=x0)
    return np.asarray(y).reshape(u.shape[0], c.shape[0])


def prediction_error(sys: control.StateSpace, u: np.ndarray, y: np.ndarray,
                     estimate_x0: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rms per output, fit % per output, x0) of the simulated output against y.

    With ``estimate_x0`` the initial state is the least-squares fit of the free response C A^t x0 to the
    zero-state residual (as (4.16)); else x0 = 0.  Fit = 100 (1 - ||y - ŷ|| / ||y - ȳ||).
    """
    a, _, c, _ = _mats(sys)
    y = np.asarray(y, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    y0 = simulate(sys, u)
    res = y - y0
    x0 = np.zeros(a.shape[0])
    if estimate_x0 and a.shape[0]:
        obs = np.empty((y.shape[0], c.shape[0], a.shape[0]))
        m = c.copy()
        for t in range(y.shape[0]):
            obs[t] = m
            m = m @ a
        x0 = np.linalg.lstsq(obs.reshape(-1, a.shape[0]), res.reshape(-1), rcond=None)[0]
        res = res - np.einsum("toj,j->to", obs, x0)
    rms = np.sqrt(np.mean(res ** 2, axis=0))
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    fit = 100.0 * (1.0 - np.linalg.norm(res, axis=0) / np.where(den > 0, den, np.inf))
    return rms, fit, x0
