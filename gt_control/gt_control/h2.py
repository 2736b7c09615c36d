"""Discrete-time H2-optimal output-feedback synthesis (dissertation 5.3.1).

The generalized plant (5.6)/(5.7) is

    x+ = A x + B1 w + B2 u
    z  = C1 x + D11 w + D12 u
    y  = C2 x + D21 w + D22 u

and the criterion is J = ||F_l(G, K)||_2^2 (5.26).  Under Assumptions 7-11 the optimum over *all causal*
controllers (what MATLAB's ``dh2lqg`` returns) is the predictor-form estimator with a direct term D_K:

    X : control DARE  X = A'XA - (A'XB2 + C1'D12) R^-1 (B2'XA + D12'C1) + C1'C1,  R = B2'XB2 + D12'D12
    Y : filter  DARE  Y = AYA' - (AYC2' + B1D21') V^-1 (C2YA' + D21B1') + B1B1',  V = C2YC2' + D21D21'
    F  = -R^-1 (B2'XA + D12'C1)          (A + B2 F Schur stable)
    F0 = -R^-1 (B2'XB1 + D12'D11)        (full-information feed-through of w)
    L  = -(AYC2' + B1D21') V^-1          (A + L C2 Schur stable)
    L0 = (F Y C2' + F0 D21') V^-1        (= E[F x + F0 w | current innovation]: the direct term D_K)

    K = [ A + B2 F + L C2 - B2 L0 C2 | B2 L0 - L ]
        [ F - L0 C2                  | L0        ]

and the optimal cost is  J* = tr(B1'XB1) + tr(R F Y F') - tr(R L0 V L0')  (D11 = 0).

A strictly proper controller (D_K = 0) is *not* optimal in discrete time: the current measurement carries
information about the current state and about w.  python-control's ``h2syn`` calls the continuous-time
SLICOT routine sb10hd and ignores ``dt``: on a discrete plant its result is simply wrong (see the tests).
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla
import slycot
from gt_control.errors import H2AssumptionError, H2SynthesisError


@dataclass(frozen=True)
class H2Plant:
    """Partitioned discrete generalized plant (5.7): inputs [w; u], outputs [z; y]."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    dt: float

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def n_w(self) -> int:
        return self.B1.shape[1]

    @property
    def n_u(self) -> int:
        return self.B2.shape[1]

    @property
    def n_z(self) -> int:
        return self.C1.shape[0]

    @property
    def n_y(self) -> int:
        return self.C2.shape[0]

    @classmethod
    def from_matrices(cls, A, B, C, D, n_w: int, n_u: int, n_z: int, n_y: int,
                      dt: float) -> "H2Plant":
        """Split packed matrices (5.7) by the partition (n_w, n_u | n_z, n_y)."""
        A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
        n = A.shape[0]
        if A.shape != (n, n) or B.shape != (n, n_w + n_u) or C.shape != (n_z + n_y, n) \
                or D.shape != (n_z + n_y, n_w + n_u):
            raise H2AssumptionError(
                f"partition (n_w={n_w}, n_u={n_u}, n_z={n_z}, n_y={n_y}) does not match "
                f"A{A.shape} B{B.shape} C{C.shape} D{D.shape}")
        return cls(A=A, B1=B[:, :n_w], B2=B[:, n_w:], C1=C[:n_z], C2=C[n_z:],
                   D11=D[:n_z, :n_w], D12=D[:n_z, n_w:], D21=D[n_z:, :n_w], D22=D[n_z:, n_w:],
                   dt=dt)

    @classmethod
    def from_statespace(cls, sys: control.StateSpace, n_w: int, n_u: int, n_z: int,
                        n_y: int) -> "H2Plant":
        dt = sys.dt
        if dt is None or dt is True or not dt:
            raise H2AssumptionError("plant is not discrete-time (dt must be a positive sample time)")
        return cls.from_matrices(sys.A, sys.B, sys.C, sys.D, n_w, n_u, n_z, n_y, float(dt))

    def to_statespace(self) -> control.StateSpace:
        B = np.hstack([self.B1, self.B2])
        C = np.vstack([self.C1, self.C2])
        D = np.block([[self.D11, self.D12], [self.D21, self.D22]])
        return control.ss(self.A, B, C, D, self.dt)

    def select_measurements(self, rows) -> "H2Plant":
        """Keep only the measurements y[rows] (e.g. [0] for the SIMO design on y1 = N_GP)."""
        r = list(rows)
        return H2Plant(self.A, self.B1, self.B2, self.C1, self.C2[r], self.D11,
                                self.D12, self.D21[r], self.D22[r], self.dt)


@dataclass(frozen=True)
class H2Design:
    """Result of :func:`h2syn_discrete`."""

    controller: control.StateSpace   # y -> u, dt = plant dt
    h2_norm: float                   # ||F_l(G, K)||_2, from the Riccati solutions (J*^(1/2))
    X: np.ndarray
    Y: np.ndarray
    F: np.ndarray
    F0: np.ndarray
    L: np.ndarray
    L0: np.ndarray
    closed_loop_poles: np.ndarray


# ---------------------------------------------------------------- assumption checks

def _scale(*Ms: np.ndarray) -> float:
    return max([1.0] + [float(np.max(np.abs(M))) for M in Ms if M.size])


def _uncontrollable_on_circle(A: np.ndarray, B: np.ndarray, tol: float) -> list[complex]:
    """Eigenvalues of A on the unit circle that are not controllable from B (PBH test)."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        if abs(abs(lam) - 1.0) < 1e-6:
            s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
            if s[n - 1] <= tol * max(1.0, s[0]):
                bad.append(complex(lam))
    return bad


def _not_stabilizable(A: np.ndarray, B: np.ndarray, tol: float) -> list[complex]:
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-9:
            s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
            if s[n - 1] <= tol * max(1.0, s[0]):
                bad.append(complex(lam))
    return bad


def check_assumptions(P: H2Plant, tol: float = 1e-9) -> None:
    """Raise :class:`H2AssumptionError` naming the first violated assumption of 5.3.1.

    7: D11 = 0 and D22 = 0;  8: (A, B2) stabilizable, (A, C2) detectable;  9: D12 full column rank,
    D21 full row rank;  10: no invariant zeros of (A, B2, C1, D12) nor of (A, B1, C2, D21) on the
    unit circle;  11: [C1 D12]'[C1 D12] >= 0 (a Gram matrix, so it can only fail on non-finite data).
    """
    if not (P.dt and P.dt > 0):
        raise H2AssumptionError("plant is not discrete-time (dt must be a positive sample time)")
    mats = (P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21, P.D22)
    if not all(np.all(np.isfinite(M)) for M in mats):
        raise H2AssumptionError("plant matrices contain NaN or Inf")
    if P.n_y < 1 or P.n_u < 1 or P.n_w < 1 or P.n_z < 1:
        raise H2AssumptionError("empty partition: need n_w, n_u, n_z, n_y >= 1")
    s = _scale(*mats)
    # Assumption 7
    if np.max(np.abs(P.D11), initial=0.0) > 1e-9 * s:
        raise H2AssumptionError(f"Assumption 7 violated: D11 != 0 (max |D11| = {np.max(np.abs(P.D11)):.3g})")
    if np.max(np.abs(P.D22), initial=0.0) > 1e-9 * s:
        raise H2AssumptionError(f"Assumption 7 violated: D22 != 0 (max |D22| = {np.max(np.abs(P.D22)):.3g})")
    # Assumption 8
    bad = _not_stabilizable(P.A, P.B2, tol)
    if bad:
        raise H2AssumptionError(f"Assumption 8 violated: (A, B2) not stabilizable, modes {bad}")
    bad = _not_stabilizable(P.A.T, P.C2.T, tol)
    if bad:
        raise H2AssumptionError(f"Assumption 8 violated: (A, C2) not detectable, modes {bad}")
    # Assumption 9
    r12 = np.linalg.matrix_rank(P.D12, tol=tol * max(1.0, np.linalg.norm(P.D12, 2)))
    if r12 < P.n_u:
        raise H2AssumptionError(
            f"Assumption 9 violated: D12 ({P.n_z}x{P.n_u}) has rank {r12} < n_u = {P.n_u} "
            "(add a control penalty, see weights.py)")
    r21 = np.linalg.matrix_rank(P.D21, tol=tol * max(1.0, np.linalg.norm(P.D21, 2)))
    if r21 < P.n_y:
        raise H2AssumptionError(
            f"Assumption 9 violated: D21 ({P.n_y}x{P.n_w}) has rank {r21} < n_y = {P.n_y} "
            "(add measurement noise, see weights.py)")
    # Assumption 10: with D12 full column rank the pencil [A - zI, B2; C1, D12] loses column rank
    # exactly at the unobservable modes of (A - B2 D12^+ C1, (I - D12 D12^+) C1); dually for D21.
    D12p = np.linalg.pinv(P.D12)
    At = P.A - P.B2 @ D12p @ P.C1
    Ct = (np.eye(P.n_z) - P.D12 @ D12p) @ P.C1
    bad = _uncontrollable_on_circle(At.T, Ct.T, 1e-8)
    if bad:
        raise H2AssumptionError(
            f"Assumption 10 violated: [A - zI, B2; C1, D12] loses column rank on the unit circle at {bad}")
    D21p = np.linalg.pinv(P.D21)
    Ah = P.A - P.B1 @ D21p @ P.C2
    Bh = P.B1 @ (np.eye(P.n_w) - D21p @ P.D21)
    bad = _uncontrollable_on_circle(Ah, Bh, 1e-8)
    if bad:
        raise H2AssumptionError(
            f"Assumption 10 violated: [A - zI, B1; C2, D21] loses row rank on the unit circle at {bad}")
    # Assumption 11
    M = np.hstack([P.C1, P.D12])
    if np.min(np.linalg.eigvalsh(M.T @ M)) < -1e-9 * max(1.0, np.linalg.norm(M) ** 2):
        raise H2AssumptionError("Assumption 11 violated: [C1 D12]'[C1 D12] is not positive semidefinite")


# ---------------------------------------------------------------- synthesis

def _dare(a, b, q, r, s) -> np.ndarray:
    try:
        X = sla.solve_discrete_are(a, b, q, r, s=s)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise H2SynthesisError(f"DARE has no stabilizing solution: {exc}") from exc
    if not np.all(np.isfinite(X)):
        raise H2SynthesisError("DARE solution is not finite")
    return 0.5 * (X + X.T)


def h2syn_discrete(P: H2Plant, check: bool = True) -> H2Design:
    """H2-optimal controller over all causal controllers for a discrete plant (5.26), cf. ``dh2lqg``.

    Returns the controller y -> u as a ``control.StateSpace`` with the plant's dt and the optimal
    closed-loop H2 norm.  Raises :class:`H2AssumptionError` if Assumptions 7-11 fail.
    """
    if check:
        check_assumptions(P)
    A, B1, B2, C1, C2, D12, D21 = P.A, P.B1, P.B2, P.C1, P.C2, P.D12, P.D21
    X = _dare(A, B2, C1.T @ C1, D12.T @ D12, C1.T @ D12)
    Y = _dare(A.T, C2.T, B1 @ B1.T, D21 @ D21.T, B1 @ D21.T)
    R = B2.T @ X @ B2 + D12.T @ D12
    V = C2 @ Y @ C2.T + D21 @ D21.T
    F = -np.linalg.solve(R, B2.T @ X @ A + D12.T @ C1)
    F0 = -np.linalg.solve(R, B2.T @ X @ B1 + D12.T @ P.D11)
    L = -np.linalg.solve(V.T, (A @ Y @ C2.T + B1 @ D21.T).T).T
    L0 = np.linalg.solve(V.T, (F @ Y @ C2.T + F0 @ D21.T).T).T
    for name, M in (("A + B2 F", A + B2 @ F), ("A + L C2", A + L @ C2)):
        rho = np.max(np.abs(np.linalg.eigvals(M)))
        if rho >= 1.0:
            raise H2SynthesisError(f"{name} not Schur stable (spectral radius {rho:.6f})")
    Ak = A + B2 @ F + L @ C2 - B2 @ L0 @ C2
    Bk = B2 @ L0 - L
    Ck = F - L0 @ C2
    Dk = L0
    K = control.ss(Ak, Bk, Ck, Dk, P.dt)
    J = np.trace(B1.T @ X @ B1) + np.trace(R @ F @ Y @ F.T) - np.trace(R @ L0 @ V @ L0.T)
    poles = closed_loop_matrices(P, Ak, Bk, Ck, Dk)[0]
    return H2Design(controller=K, h2_norm=float(np.sqrt(max(J, 0.0))), X=X, Y=Y, F=F, F0=F0,
                    L=L, L0=L0, closed_loop_poles=np.linalg.eigvals(poles))


# ---------------------------------------------------------------- closed loop

def closed_loop_matrices(P: H2Plant, Ak, Bk, Ck, Dk):
    """State-space matrices of F_l(P, K) (w -> z), general D22 (well-posedness checked)."""
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (Ak, Bk, Ck, Dk))
    nk = Ak.shape[0]
    Ak = Ak.reshape(nk, nk)
    Bk = Bk.reshape(nk, P.n_y)
    Ck = Ck.reshape(P.n_u, nk)
    M = np.eye(P.n_y) - P.D22 @ Dk
    if abs(np.linalg.det(M)) < 1e-12:
        raise H2AssumptionError("closed loop is not well posed: I - D22 D_K is singular")
    Minv = np.linalg.inv(M)
    # y = Minv (C2 x + D21 w + D22 Ck xk);  u = Ck xk + Dk y
    Yx, Yk, Yw = Minv @ P.C2, Minv @ P.D22 @ Ck, Minv @ P.D21
    Ux, Uk, Uw = Dk @ Yx, Ck + Dk @ Yk, Dk @ Yw
    Acl = np.block([[P.A + P.B2 @ Ux, P.B2 @ Uk], [Bk @ Yx, Ak + Bk @ Yk]])
    Bcl = np.vstack([P.B1 + P.B2 @ Uw, Bk @ Yw])
    Ccl = np.hstack([P.C1 + P.D12 @ Ux, P.D12 @ Uk])
    Dcl = P.D11 + P.D12 @ Uw
    return Acl, Bcl, Ccl, Dcl


def lft_lower(P: H2Plant, K: control.StateSpace) -> control.StateSpace:
    """F_l(P, K), the closed-loop map w -> z, as a discrete StateSpace."""
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(P, K.A, K.B, K.C, K.D)
    return control.ss(Acl, Bcl, Ccl, Dcl, P.dt)


def is_schur(A: np.ndarray, margin: float = 0.0) -> bool:
    """All eigenvalues strictly inside the circle of radius 1 - margin."""
    if A.size == 0:
        return True
    return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0 - margin)


def h2_norm_gramian(A, B, C, D) -> float:
    """Discrete H2 norm sqrt(tr(C P C' + D D')) with P = A P A' + B B' (controllability Gramian)."""
    if not is_schur(A):
        return float("inf")
    Pc = sla.solve_discrete_lyapunov(A, B @ B.T)
    return float(np.sqrt(max(np.trace(C @ Pc @ C.T + D @ D.T), 0.0)))


def hinf_norm(A, B, C, D, tol: float = 1e-8) -> float:
    """Discrete H-infinity norm via SLICOT ab13dd (inf if A is not Schur stable)."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    if not is_schur(A):
        return float("inf")
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    gpeak, _ = slycot.ab13dd('D', 'I', 'N', 'D', n, m, p, A, np.eye(n), B, C, D, tol)
    return float(gpeak)
