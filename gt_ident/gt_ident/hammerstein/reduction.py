"""Reduction of the high-order initial plant G(q, eta_0) to orders (n_a*, n_b*) (dissertation 3.5.3).

The poles come from a singular-perturbation approximation of the discrete-time system (SLICOT
AB09ND through slycot; python-control's balred is wrong for discrete systems), with its
balancing-free variant and balanced truncation (AB09AD) as alternatives: the high-order
least-squares plant carries noise dynamics, so for some records one of them gives an unstable or
poor reduced plant; the fit keeps the candidate with the lowest closed-loop cost V^N. A reduced state
space of order n_a* has a numerator of degree n_a*, so the reduced numerator with n_b*+1
coefficients is then fitted by linear least squares so that q^{-td} B_1/A_1 reproduces the
high-order model's response to the identification input delta_w(t) (an output-error fit with
the denominator fixed, linear in B_1).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import companion
from scipy.signal import lfilter, tf2ss

from gt_ident.hammerstein.errors import ReductionError
from gt_ident.subspace import reflect_unstable


METHODS = ("spa", "spa_bf", "bt")  # SLICOT AB09ND job B / job N (balancing-free), AB09AD


def reduced_poles(A: np.ndarray, B: np.ndarray, n_target: int, method: str = "spa") -> np.ndarray:
    """Denominator (monic, powers of q^{-1}) of the order-``n_target`` reduction of B(q^-1)/A(q^-1).

    ``spa``: square-root singular perturbation approximation (AB09ND, job B, alpha-stable part);
    ``spa_bf``: its balancing-free variant (job N); ``bt``: balanced truncation (AB09AD).
    """
    import slycot

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.size - 1
    if n_target >= n:
        return A.copy()
    if B.size > A.size:
        raise ReductionError("numerator longer than denominator (improper in q)")
    num = np.concatenate([B, np.zeros(A.size - B.size)])
    a_ss, b_ss, c_ss, d_ss = tf2ss(num, A)
    try:
        if method in ("spa", "spa_bf"):
            job = "B" if method == "spa" else "N"
            nr, ar = slycot.ab09nd("D", job, "N", n, 1, 1, a_ss, b_ss, c_ss, d_ss, alpha=1.0, nr=n_target)[:2]
        elif method == "bt":
            if np.any(np.abs(np.roots(A)) >= 1.0):
                raise ReductionError("balanced truncation needs a stable high-order model")
            nr, ar = slycot.ab09ad("D", "B", "N", n, 1, 1, a_ss, b_ss, c_ss, nr=n_target)[:2]
        else:
            raise ValueError(f"unknown reduction method {method!r}")
    except ReductionError:
        raise
    except Exception as exc:  # slycot raises its own SlycotArithmeticError / ValueError
        raise ReductionError(f"{method} reduction failed: {exc}") from exc
    if nr != n_target:
        raise ReductionError(f"{method} returned order {nr} instead of {n_target} (unstable part too large?)")
    return np.real(np.poly(np.linalg.eigvals(ar[:nr, :nr])))


def spa_poles(A: np.ndarray, B: np.ndarray, n_target: int) -> np.ndarray:
    """Denominator of the SPA reduction (AB09ND), the text's singular perturbation procedure."""
    return reduced_poles(A, B, n_target, "spa")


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
    A_hi: np.ndarray, B_hi: np.ndarray, n_a: int, n_b: int, x: np.ndarray, td: int, method: str = "spa"
) -> tuple[np.ndarray, np.ndarray]:
    """(A_1, B_1) of orders (n_a, n_b) from the high-order (A_0, B_0), section 3.5.3."""
    A_lo = reduced_poles(A_hi, B_hi, n_a, method)
    if np.any(np.abs(np.roots(A_lo)) >= 1.0):
        raise ReductionError(f"{method}-reduced plant is unstable")
    B_lo = refit_numerator(A_hi, B_hi, A_lo, n_b, x, td)
    return A_lo, B_lo


def reduce_candidates(
    A_hi: np.ndarray, B_hi: np.ndarray, n_a: int, n_b: int, x: np.ndarray, td: int
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """All stable reductions by the methods in METHODS (the caller keeps the best by V^N).

    If none is stable and the high-order plant itself has poles outside the unit circle, the reductions
    of that plant with those poles reflected into it (λ -> 1/conj(λ), `gt_ident.subspace.order.reflect_unstable`
    on its companion matrix) are the candidates, named ``<method>/reflected``: closed-loop least squares with
    a slow plant pole (gt_sim's shaft, |λ| ~ 0.99 at 10 Hz) can put it just outside (1.002 measured on
    gt_sim with an aggressive outer loop inside the known loop), and the SPA keeps an unstable part as it
    is. A reflected pole near 1 changes the model's response over a window little; the LM refit
    (3.35)-(3.37) starts from it and the fit's own gates judge the result."""
    out = _stable_reductions(A_hi, B_hi, n_a, n_b, x, td, "")
    if out:
        return out
    a_refl, k = reflect_unstable(companion(np.asarray(A_hi, dtype=float)))
    return _stable_reductions(np.real(np.poly(a_refl)), B_hi, n_a, n_b, x, td, "/reflected") if k else []


def _stable_reductions(A_hi: np.ndarray, B_hi: np.ndarray, n_a: int, n_b: int, x: np.ndarray, td: int,
                       tag: str) -> list[tuple[str, np.ndarray, np.ndarray]]:
    out = []
    for meth in METHODS:
        try:
            A_lo, B_lo = reduce_plant(A_hi, B_hi, n_a, n_b, x, td, meth)
        except ReductionError:
            continue
        out.append((meth + tag, A_lo, B_lo))
    return out
