"""Shared data for the SSI tests (example 4.5.1 and a random stable MIMO system as in 4.5.2)."""
from __future__ import annotations

import control
import numpy as np

from gt_ident.subspace.invariants import simulate

A451 = np.array([[0.9, 0.2], [0.0, 0.8]])
B451 = np.array([[1.0], [1.0]])
C451 = np.array([[1.0, 1.0]])
D451 = np.array([[1.0]])


def example_451() -> control.StateSpace:
    """The system of section 4.5.1."""
    return control.ss(A451, B451, C451, D451, 1.0)


def two_sine_segments(n: int = 150) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[np.ndarray]]:
    """Two noise-free segments of 4.5.1, each driven by two sinusoids (rank(U_6) = 4 each, 6 together)."""
    t = np.arange(n)
    u1 = (np.sin(0.3 * t) + 0.5 * np.sin(1.1 * t + 0.4))[:, None]
    u2 = (np.cos(0.7 * t) + 0.8 * np.sin(2.3 * t + 1.0))[:, None]
    x01, x02 = np.array([1.0, -0.5]), np.array([-2.0, 0.3])
    sys_ = example_451()
    return [(u1, simulate(sys_, u1, x01)), (u2, simulate(sys_, u2, x02))], [x01, x02]


def random_mimo(seed: int) -> control.StateSpace:
    """Stable n=3, n_u=3, n_y=2 system with a lightly damped complex pair and a real pole."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    a = q @ np.array([[0.8, 0.3, 0.0], [-0.3, 0.8, 0.0], [0.0, 0.0, 0.5]]) @ q.T
    return control.ss(a, rng.standard_normal((3, 3)), rng.standard_normal((2, 3)), rng.standard_normal((2, 3)), 1.0)


def noisy_segments(sys_: control.StateSpace, count: int, rng: np.random.Generator, noise: float = 0.3,
                   x0_scale: float = 5.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` short segments (150-300 samples) with white inputs, large initial states and output noise."""
    out = []
    for _ in range(count):
        n = int(rng.integers(150, 300))
        u = rng.standard_normal((n, 3))
        y = simulate(sys_, u, x0_scale * rng.standard_normal(3)) + noise * rng.standard_normal((n, 2))
        out.append((u, y))
    return out
