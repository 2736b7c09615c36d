"""Assumptions 7-11 of the H2 design (5.3.1) checked on an identified generalized plant.

COBRA with ``feedthrough=False`` returns D = 0 (G strictly proper: y(k) is sampled before u(k), w(k) act).
That satisfies Assumption 7 (D11 = 0, D22 = 0) but gives D12 = 0 and D21 = 0, which violates Assumption 9.
The H2 design therefore runs on a *regularised* plant, the identified one with a control penalty rho and a
measurement noise mu added (gt_control's ``weights.augment`` does this, with its loop-shaping weights):

    z_aug = [z; rho u]      ->  C1 = [C1; 0],  D12 = [D12; rho I]   (full column rank for rho > 0)
    w_aug = [w; v], y + mu v ->  B1 = [B1, 0],  D21 = [D21, mu I]   (full row rank for mu > 0)

`h2_assumptions(plant, rho, mu)` reports each assumption for that plant (rho = mu = 0: the identified plant
as it is), with the reason when one fails, so that a strictly proper identification never breaks the
design silently.  No rclpy, no gt_control import (gt_control checks the same on its own side).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gt_ident.cobra.generalized_plant import GeneralizedPlant

__all__ = ["AssumptionCheck", "H2Readiness", "h2_assumptions", "regularised_blocks"]


@dataclass(frozen=True)
class AssumptionCheck:
    number: int
    holds: bool
    reason: str


@dataclass(frozen=True)
class H2Readiness:
    """Assumptions 7-11 for the plant regularised by ``control_penalty`` (rho) and ``measurement_noise`` (mu)."""

    checks: tuple[AssumptionCheck, ...]
    control_penalty: float
    measurement_noise: float

    @property
    def ok(self) -> bool:
        return all(c.holds for c in self.checks)

    def failed(self) -> tuple[AssumptionCheck, ...]:
        return tuple(c for c in self.checks if not c.holds)


def regularised_blocks(plant: GeneralizedPlant, rho: float, mu: float) -> dict[str, np.ndarray]:
    """Blocks (5.7) of the plant with z_aug = [z; rho u] and y + mu v (see the module docstring)."""
    b = plant.blocks()
    n_u, n_y, n_w = b["B2"].shape[1], b["C2"].shape[0], b["B1"].shape[1]
    n = b["A"].shape[0]
    return {"A": b["A"], "B1": np.hstack([b["B1"], np.zeros((n, n_y))]), "B2": b["B2"],
            "C1": np.vstack([b["C1"], np.zeros((n_u, n))]), "C2": b["C2"],
            "D11": np.block([[b["D11"], np.zeros((b["D11"].shape[0], n_y))], [np.zeros((n_u, n_w + n_y))]]),
            "D12": np.vstack([b["D12"], rho * np.eye(n_u)]),
            "D21": np.hstack([b["D21"], mu * np.eye(n_y)]), "D22": b["D22"]}


def _uncontrollable_modes(a: np.ndarray, b: np.ndarray, on_circle: bool, tol: float) -> list[complex]:
    """PBH: eigenvalues lam (|lam| >= 1 - tol, or only |lam| ~ 1 if on_circle) with rank [A - lam I, B] < n."""
    n = a.shape[0]
    out = []
    for lam in np.linalg.eigvals(a):
        mag = abs(lam)
        if (on_circle and abs(mag - 1.0) > 1e-6) or (not on_circle and mag < 1.0 - tol):
            continue
        m = np.hstack([a - lam * np.eye(n), b])
        sv = np.linalg.svd(m, compute_uv=False)
        if sv[-1] <= 1e-8 * max(sv[0], 1.0):
            out.append(complex(lam))
    return out


def _rank(m: np.ndarray, tol: float) -> int:
    return int(np.linalg.matrix_rank(m, tol=tol * max(1.0, np.linalg.norm(m, 2)))) if m.size else 0


def h2_assumptions(plant: GeneralizedPlant, control_penalty: float = 0.0, measurement_noise: float = 0.0,
                   tol: float = 1e-9) -> H2Readiness:
    """Check Assumptions 7-11 (5.3.1) on the plant regularised by rho = control_penalty, mu = measurement_noise."""
    rho, mu = float(control_penalty), float(measurement_noise)
    if not (np.isfinite(rho) and np.isfinite(mu) and rho >= 0 and mu >= 0):
        raise ValueError("control_penalty and measurement_noise must be finite and >= 0")
    p = regularised_blocks(plant, rho, mu)
    if not all(np.all(np.isfinite(m)) for m in p.values()):
        return H2Readiness((AssumptionCheck(7, False, "plant matrices contain NaN or Inf"),), rho, mu)
    scale = max(1.0, *(float(np.max(np.abs(m), initial=0.0)) for m in p.values()))
    checks = []
    d11, d22 = float(np.max(np.abs(p["D11"]), initial=0.0)), float(np.max(np.abs(p["D22"]), initial=0.0))
    checks.append(AssumptionCheck(7, d11 <= tol * scale and d22 <= tol * scale,
                                  "" if d11 <= tol * scale and d22 <= tol * scale else
                                  f"max|D11| = {d11:.3g}, max|D22| = {d22:.3g} (estimated feed-through; identify with "
                                  "feedthrough=False or drop D11/D22 for synthesis)"))
    bad_s = _uncontrollable_modes(p["A"], p["B2"], False, tol)
    bad_d = _uncontrollable_modes(p["A"].T, p["C2"].T, False, tol)
    checks.append(AssumptionCheck(8, not bad_s and not bad_d,
                                  "" if not (bad_s or bad_d) else
                                  f"(A, B2) not stabilizable at {bad_s}; (A, C2) not detectable at {bad_d}"))
    n_u, n_y = p["B2"].shape[1], p["C2"].shape[0]
    r12, r21 = _rank(p["D12"], tol), _rank(p["D21"], tol)
    ok9 = r12 == n_u and r21 == n_y
    checks.append(AssumptionCheck(9, ok9, "" if ok9 else
                                  f"rank D12 = {r12} < n_u = {n_u} or rank D21 = {r21} < n_y = {n_y} (a strictly "
                                  "proper identification has D12 = D21 = 0: add a control penalty and measurement "
                                  "noise)"))
    ok10, why10 = False, "not decidable: needs Assumption 9 (D12, D21 full rank)"
    if ok9:
        d12p, d21p = np.linalg.pinv(p["D12"]), np.linalg.pinv(p["D21"])
        at = p["A"] - p["B2"] @ d12p @ p["C1"]
        ct = (np.eye(p["D12"].shape[0]) - p["D12"] @ d12p) @ p["C1"]
        ah = p["A"] - p["B1"] @ d21p @ p["C2"]
        bh = p["B1"] @ (np.eye(p["D21"].shape[1]) - d21p @ p["D21"])
        z1 = _uncontrollable_modes(at.T, ct.T, True, tol)
        z2 = _uncontrollable_modes(ah, bh, True, tol)
        ok10, why10 = not z1 and not z2, f"invariant zeros on the unit circle: {z1} (control), {z2} (filter)"
    checks.append(AssumptionCheck(10, ok10, "" if ok10 else why10))
    m11 = np.hstack([p["C1"], p["D12"]])
    ev = np.linalg.eigvalsh(m11.T @ m11)
    ok11 = bool(ev.min() >= -tol * max(1.0, ev.max()))
    checks.append(AssumptionCheck(11, ok11, "" if ok11 else f"[C1 D12]'[C1 D12] has eigenvalue {ev.min():.3g}"))
    return H2Readiness(tuple(checks), rho, mu)
