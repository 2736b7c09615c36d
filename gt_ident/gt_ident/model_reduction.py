"""Reduction of the high-order initial plant G(q, eta_0) to orders (n_a*, n_b*) (dissertation 3.5.3).

The poles come from a singular-perturbation approximation of the discrete-time system (SLICOT
AB09ND through slycot; python-control's balred is wrong for discrete systems). A reduced state
space of order n_a* has a numerator of degree n_a*, so the reduced numerator with n_b*+1
coefficients is then fitted by linear least squares so that q^{-td} B_1/A_1 reproduces the
high-order model's response to the identification input delta_w(t) (an output-error fit with
the denominator fixed, linear in B_1).
"""
from __future__ import annotations

import numpy as np
from scipy.signal import lfilter, tf2ss


class ReductionError(ValueError):
    """Model reduction impossible (e.g. more unstable poles than the target order)."""


def spa_poles(A: np.ndarray, B: np.ndarray, n_target: int) -> np.ndarray:
    """Denominator (monic, powers of q^{-1}) of the order-``n_target`` SPA reduction of B(q^-1)/A(q^-1)."""
    import slycot

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.size - 1
    if n_target >= n:
        return A.copy()
    num = np.concatenate([B, np.zeros(A.size - B.size)]) if B.size <= A.size else None
    if num is None:
        raise ReductionError("numerator longer than denominator (improper in q)")
    a_ss, b_ss, c_ss, d_ss = tf2ss(num, A)
    try:
        nr, ar, _, _, _, _, _ = slycot.ab09nd(
            "D", "B", "N", n, 1, 1, a_ss, b_ss, c_ss, d_ss, alpha=1.0, nr=n_target
        )
    except Exception as exc:  # slycot raises its own SlycotArithmeticError / ValueError
        raise ReductionError(f"SPA reduction failed: {exc}") from exc
    if nr != n_target:
        raise ReductionError(f"SPA returned order {nr} instead of {n_target} (unstable part too large?)")
    return np.real(np.poly(np.linalg.eigvals(ar[:nr, :nr])))


def refit_numerator(
    A_hi: np.ndarray, B_hi: np.ndarray, A_lo: np.ndarray, n_b: int, x: np.ndarray, td: int
) -> np.ndarray:
    """Least-squares B_lo (n_b+1 coefficients) such that q^{-td} B_lo/A_lo x ~ q^{-td} B_hi/A_hi x."""
    x = np.asarray(x, dtype=float)
    xd = np.concatenate([np.zeros(td), x[: x.size - td]])
    target = lfilter(B_hi, A_hi, xd)
    xf = lfilter([1.0], A_lo, xd)
    cols = [np.concatenate([np.zeros(j), xf[: xf.size - j]]) for j in range(n_b + 1)]
    Phi = np.column_stack(cols)
    sol, *_ = np.linalg.lstsq(Phi, target, rcond=None)
    return sol


def reduce_plant(
    A_hi: np.ndarray, B_hi: np.ndarray, n_a: int, n_b: int, x: np.ndarray, td: int
) -> tuple[np.ndarray, np.ndarray]:
    """(A_1, B_1) of orders (n_a, n_b) from the high-order (A_0, B_0), section 3.5.3."""
    A_lo = spa_poles(A_hi, B_hi, n_a)
    if np.any(np.abs(np.roots(A_lo)) >= 1.0):
        raise ReductionError("reduced plant is unstable")
    B_lo = refit_numerator(A_hi, B_hi, A_lo, n_b, x, td)
    return A_lo, B_lo
