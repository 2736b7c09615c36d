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


#: the lightly damped case set: (damping ratios of the two modes, output noise / signal RMS, N, order)
LIGHTLY_DAMPED = tuple((z, s, n, o) for z in ((0.002, 0.01), (0.005, 0.02)) for s in (0.3, 1.0)
                       for n in (1024, 4096) for o in (4, 6))


def flexible_arm(seed: int, n: int = 1024, zeta: tuple[float, float] = (0.002, 0.01), noise: float = 1.0,
                 wn: tuple[float, float] = (0.3, 0.9)) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """A record like a flexible arm's: two lightly damped modes (damping ``zeta`` at ``wn`` rad/sample, |λ| =
    exp(-ζ ω_n), 0.998-0.9994), driven by an AR(1) input (pole 0.9), with MA(1)/AR(1)-coloured output noise
    at ``noise`` times the output's RMS, 500 samples of start-up dropped. Returns u (n, 1), y (n, 1) and the
    true (num, den) in powers of q^-1."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    poles = []
    for z, w in zip(zeta, wn):
        p = np.exp(-z * w + 1j * w * np.sqrt(1 - z * z))
        poles += [p, np.conj(p)]
    den = np.real(np.poly(poles))
    num = np.array([0.0, 0.2, 0.1, -0.05, 0.02])
    u = lfilter([1.0], [1.0, -0.9], rng.standard_normal(n + 500))
    y0 = lfilter(num, den, u)
    e = lfilter([1.0, 0.5], [1.0, -0.8], rng.standard_normal(n + 500))
    y = y0 + noise * np.std(y0) * e / np.std(e)
    return u[500:, None], y[500:, None], (num, den)


def noise_free_fit(model: control.StateSpace, true: tuple[np.ndarray, np.ndarray], seed: int = 99,
                   n: int = 4096) -> float:
    """Fit [%] of ``model``'s simulation to the true system's noise-free output on a fresh AR(1) input."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    u = lfilter([1.0], [1.0, -0.9], rng.standard_normal(n + 500))
    y0 = lfilter(*true, u)[500:]
    yh = simulate(model, u[:, None], np.zeros(model.nstates))[500:, 0]
    return float(100.0 * (1.0 - np.linalg.norm(y0 - yh) / np.linalg.norm(y0 - y0.mean())))
