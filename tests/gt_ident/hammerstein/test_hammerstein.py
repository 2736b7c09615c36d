"""Closed-loop Hammerstein identification on synthetic data from an exactly known system.

The truth is in the model class: known PI controller K(q), known f0, delta = rho(w)^T mu_true on a
known grid (with delta(w_bar) = 0), G = q^-1 B/A of orders (3, 2). The data are generated here by
an independent per-sample loop, with white output noise that is fed back through the controller.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import pytest

from gt_ident.hammerstein.model import (
    ClosedLoopData,
    HammersteinModel,
    IdentificationError,
    KnownLoop,
    cost,
    init_length,
    known_loop_from_tf,
    predict,
    sensitivities,
    simulate,
    simulate_reference,
)
from gt_ident.hammerstein.fit import HammersteinConfig, fit_hammerstein, gain_normalized
from gt_ident.hammerstein.reduction import ReductionError, reduce_candidates, reduce_plant, reduced_poles, spa_poles
from gt_ident.hammerstein.init import decompose
from gt_ident.hammerstein.rbf import GridError, RBFBasis, make_grid

DT = 0.1
U_BAR = 50.0
NOISE = 0.01


def f0(u):
    u = np.asarray(u, dtype=float)
    return 0.005 * u + 2e-5 * u**2


def df0(u):
    return 0.005 + 4e-5 * np.asarray(u, dtype=float)


KP, KI = 1.0, 0.8
# K(q) = q^-1 (kp + ki dt / (1 - q^-1)): strictly proper PI
LOOP = KnownLoop(num=[0.0, KP + KI * DT, -KP], den=[1.0, -1.0], f0=f0, df0=df0)
TRUE_POLES = np.array([0.9, 0.75 + 0.2j, 0.75 - 0.2j])


def true_model() -> HammersteinModel:
    A = np.real(np.poly(TRUE_POLES))
    b = np.array([1.0, 0.6, 0.2])
    b = b * (A.sum() / b.sum()) * 20.0  # DC gain 20 % speed per unit flow area
    wb = float(f0(U_BAR))
    basis = make_grid(wb - 0.06, wb + 0.06, wb, M=9)
    c = basis.centers
    bump = lambda w: -0.01 * np.exp(-(((w - wb - 0.02) / 0.015) ** 2))  # local valve distortion
    mu = np.linalg.solve(basis.omega(), (c - wb) + bump(c) - bump(wb))
    mu = basis.offset_correction(mu)
    return HammersteinModel(a=A[1:], b=b, mu=mu, basis=basis, td=1, u_bar=U_BAR, dt=DT, w_excited=(wb - 0.05, wb + 0.05))


def pi_loop(model: HammersteinModel, n: int, seed: int, noise: float = NOISE,
            outer: Callable[[float], float] | None = None) -> tuple[np.ndarray, ...]:
    """Independent per-sample closed loop y = G delta(f0(u)), u = u_bar + PI(e) + u_o, with measurement noise
    fed back; ``outer`` maps the measured y(t) to u_o(t + 1) (without it u_o = 0). Returns r, y, the measured
    y, u and u_o."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(-4.0, 4.0, n)
    e = noise * rng.standard_normal(n)
    A, Bd = model.A, model.Bd
    xi, ek_prev, uo_next = 0.0, 0.0, 0.0  # PI integrator state, last error, next outer-loop input
    y, ym, u, h, uo = (np.zeros(n) for _ in range(5))
    for t in range(n):
        # strictly proper PI: u(t) = u_bar + kp e(t-1) + ki dt sum_{s<=t-1} e(s)
        uo[t] = uo_next
        u[t] = U_BAR + KP * ek_prev + xi + uo[t]
        h[t] = model.delta(f0(np.array([u[t]])))[0]
        acc = sum(Bd[j] * h[t - j] for j in range(Bd.size) if t - j >= 0)
        acc -= sum(A[i] * y[t - i] for i in range(1, A.size) if t - i >= 0)
        y[t] = acc
        ym[t] = y[t] + e[t]
        ek_prev = r[t] - ym[t]
        xi += KI * DT * ek_prev
        if outer is not None:
            uo_next = outer(ym[t])
    return r, y, ym, u, uo


def generate(model: HammersteinModel, n: int, seed: int, noise: float = NOISE) -> ClosedLoopData:
    """Independent per-sample closed loop with measurement noise fed back (`pi_loop`, no outer loop)."""
    r, _, ym, u, _ = pi_loop(model, n, seed, noise)
    return ClosedLoopData(r=r, y=ym, u=u, dt=DT)


@pytest.fixture(scope="module")
def data8k(truth):
    return generate(truth, 8192, seed=1)


@pytest.fixture(scope="module")
def fit8k(truth, data8k):
    return fit_hammerstein(data8k, LOOP, HammersteinConfig(max_iter=40), basis=truth.basis)


# ---------------------------------------------------------------- predictor and gradients
def test_newton_closed_loop_equals_per_sample_recursion(truth):
    r = np.random.default_rng(3).uniform(-4, 4, 600)
    ua = np.random.default_rng(4).uniform(-1, 1, 600)
    tr = simulate(truth, LOOP, r, ua)
    assert tr.ok and tr.newton_steps < 15
    y_ref = simulate_reference(truth, LOOP, r, ua)
    assert np.max(np.abs(tr.y - y_ref)) < 1e-10 * (1 + np.max(np.abs(y_ref)))
    assert np.std(y_ref) > 0.05  # the loop actually moves


def test_predictor_started_from_measured_samples(truth):
    """Pinning the first n0 samples to data = starting the recursions from the measured state."""
    d = generate(truth, 1200, seed=6, noise=0.0)
    win = ClosedLoopData(r=d.r[500:], y=d.y[500:], u=d.u[500:], dt=DT)  # starts mid-experiment
    n0 = 4
    init = win.initial_samples(n0)
    tr = simulate(truth, LOOP, win.r, u0=win.u0, init=init)
    y_ref = simulate_reference(truth, LOOP, win.r, u0=win.u0, init=init)
    assert tr.ok and tr.n_init == n0 and np.max(np.abs(tr.y - y_ref)) < 1e-10
    # from rest the window is mis-predicted; from its measured start it is exact (noise-free)
    assert np.max(np.abs(tr.y - win.y)) < 1e-8
    assert np.max(np.abs(simulate(truth, LOOP, win.r, u0=win.u0).y - win.y)) > 1e-3
    assert cost(win.y, predict(truth, LOOP, win).y) < 1e-16
    # gradients of pinned samples are zero
    S = sensitivities(truth, tr, win.r, "eta")
    assert np.all(S[:n0] == 0.0) and np.any(S[n0:] != 0.0)


def test_estimated_start_values_with_noisy_output(truth):
    """Noisy pinned outputs start a slow closed-loop transient; estimating the start values of
    y_hat (controller still fed the measured y) removes it. Gradient w.r.t. them checked by FD."""
    d = generate(truth, 3000, seed=9)
    win = ClosedLoopData(r=d.r[800:], y=d.y[800:], u=d.u[800:], dt=DT)
    n0 = init_length(LOOP, truth)
    v_m, y_m = win.initial_samples(n0)
    tr = simulate(truth, LOOP, win.r, u0=win.u0, init=(v_m, y_m, y_m))
    y_ref = simulate_reference(truth, LOOP, win.r, u0=win.u0, init=(v_m, y_m + 0.01, y_m))
    tr2 = simulate(truth, LOOP, win.r, u0=win.u0, init=(v_m, y_m + 0.01, y_m))
    assert np.max(np.abs(tr2.y - y_ref)) < 1e-10
    Si = sensitivities(truth, tr, win.r, "init")
    k, eps = 1, 1e-6
    p = y_m.copy()
    p[k] += eps
    fd = (simulate(truth, LOOP, win.r, u0=win.u0, init=(v_m, p, y_m)).y - tr.y) / eps
    assert np.max(np.abs(fd - Si[:, k])) < 1e-5 * (1 + np.max(np.abs(fd)))
    est = predict(truth, LOOP, win)  # estimate_init=True
    raw = predict(truth, LOOP, win, estimate_init=False)
    assert cost(win.y, est.y) <= cost(win.y, raw.y)
    assert cost(win.y, est.y) < 1.1 * 0.5 * NOISE**2


def test_generator_is_the_model_without_noise(truth):
    d = generate(truth, 400, seed=5, noise=0.0)
    assert np.max(np.abs(simulate(truth, LOOP, d.r).y - d.y)) < 1e-10


@pytest.mark.parametrize("which", ["mu", "eta"])
def test_closed_loop_gradients_match_central_differences(truth, which):
    r = np.random.default_rng(7).uniform(-4, 4, 800)
    tr = simulate(truth, LOOP, r)
    S = sensitivities(truth, tr, r, which)
    p0 = truth.mu if which == "mu" else np.concatenate([truth.a, truth.b])
    for k in range(p0.size):
        step = 1e-6 * max(1.0, abs(p0[k]))
        ys = []
        for sgn in (1.0, -1.0):
            p = p0.copy()
            p[k] += sgn * step
            m = truth.with_params(mu=p) if which == "mu" else truth.with_params(a=p[: truth.n_a], b=p[truth.n_a :])
            ys.append(simulate(m, LOOP, r).y)
        fd = (ys[0] - ys[1]) / (2 * step)
        assert np.max(np.abs(fd - S[:, k])) <= 1e-5 * (1.0 + np.max(np.abs(fd))), (which, k)


# ---------------------------------------------------------------- building blocks
def test_fast_basis_equals_direct_formula(truth):
    b = truth.basis
    w = np.linspace(b.lo - 2 * b.spacing, b.hi + 2 * b.spacing, 5001)
    E, dE = b.rho_drho(w)
    Ef, dEf = b.rho_drho_fast(w)
    assert np.max(np.abs(Ef - E)) < 1e-13 and np.max(np.abs(dEf - dE)) < 1e-13 / b.sigma
    far = np.array([b.lo - 1e3, b.hi + 1e3, np.nan])
    Ef, _ = b.rho_drho_fast(far[:2])
    assert np.all(np.isfinite(Ef)) and np.max(Ef) < 1e-15


def test_fir_equals_lfilter():
    from scipy.signal import lfilter

    from gt_ident.hammerstein.model import fir

    x = np.random.default_rng(1).normal(size=(300, 4))
    b = [0.0, 0.5, -0.2, 0.1]
    assert np.allclose(fir(b, x), lfilter(b, [1.0], x, axis=0), atol=1e-14)
    assert np.allclose(fir(b, x[:, 0]), lfilter(b, [1.0], x[:, 0]), atol=1e-14)


def test_offset_correction_makes_delta_zero_at_w_bar(truth):
    mu = np.random.default_rng(0).normal(size=truth.basis.M)
    mc = truth.basis.offset_correction(mu)
    assert abs(truth.basis.delta(np.array([truth.basis.w_bar]), mc)[0]) < 1e-12
    # the correction is a (near-)constant shift: the value differences on the nodes are kept
    d0, d1 = truth.basis.omega() @ mu, truth.basis.omega() @ mc
    assert np.allclose(np.diff(d0), np.diff(d1), atol=1e-10)


def test_rank_one_decomposition_recovers_product(truth):
    theta = np.concatenate([truth.a, np.outer(truth.b, truth.mu).ravel()])
    a, b, mu = decompose(theta, truth.n_a, truth.n_b, truth.basis)
    assert np.allclose(a, truth.a)
    assert np.allclose(np.outer(b, mu), np.outer(truth.b, truth.mu), atol=1e-9)
    assert abs(truth.basis.delta(np.array([truth.basis.w_bar]), mu)[0]) < 1e-12


def test_constrained_least_squares_is_exact_on_noise_free_data(truth):
    from scipy.linalg import null_space

    from gt_ident.hammerstein.init import least_squares_theta

    d = generate(truth, 1500, seed=8, noise=0.0)
    R = truth.basis.rho(f0(d.u))
    Z = null_space(truth.basis.rho(np.array([truth.basis.w_bar])))
    th = least_squares_theta(d.y, R, truth.n_a, truth.n_b, 1, Z=Z)
    assert np.allclose(th[: truth.n_a], truth.a, atol=1e-8)
    Gamma = th[truth.n_a :].reshape(truth.n_b + 1, truth.basis.M)
    assert np.allclose(Gamma, np.outer(truth.b, truth.mu), atol=1e-6 * np.max(np.abs(Gamma)))
    sv = np.linalg.svd(Gamma, compute_uv=False)
    assert sv[1] < 1e-8 * sv[0]  # rank one, as the Hammerstein structure requires


def test_spa_reduction_removes_cancelling_modes():
    A3 = np.real(np.poly(TRUE_POLES))
    B3 = np.array([1.0, 0.6, 0.2])
    extra = np.poly([0.3, -0.2])
    A5, B5 = np.convolve(A3, extra), np.convolve(B3, extra)
    A_red = spa_poles(A5, B5, 3)
    assert np.allclose(np.sort_complex(np.roots(A_red)), np.sort_complex(TRUE_POLES), atol=1e-6)
    x = np.random.default_rng(2).normal(size=2000)
    A1, B1 = reduce_plant(A5, B5, 3, 2, x, td=1)
    assert np.allclose(B1, B3, atol=1e-6)
    for meth in ("spa_bf", "bt"):
        Ar = reduced_poles(A5, B5, 3, meth)
        assert np.allclose(np.sort_complex(np.roots(Ar)), np.sort_complex(TRUE_POLES), atol=1e-6), meth
    assert [c[0] for c in reduce_candidates(A5, B5, 3, 2, x, td=1)] == ["spa", "spa_bf", "bt"]


def test_a_high_order_plant_with_a_pole_just_outside_the_circle_is_reduced_after_reflection():
    """Closed-loop least squares can put a slow pole just outside the unit circle (1.0022 measured on gt_sim):
    every method then refuses (the SPA keeps the unstable part), and the candidates come from the plant with
    that pole reflected, 1/1.0022; a stable plant's candidates are never reflected."""
    poles = np.array([1.0022, 0.8 + 0.3j, 0.8 - 0.3j, 0.3, -0.2])
    A5 = np.real(np.poly(poles))
    B5 = np.convolve([1.0, 0.6, 0.2], np.poly([0.3, -0.2]))
    x = np.random.default_rng(3).normal(size=2000)
    for meth in ("spa", "spa_bf", "bt"):
        with pytest.raises(ReductionError):
            reduce_plant(A5, B5, 3, 2, x, td=1, method=meth)
    cands = reduce_candidates(A5, B5, 3, 2, x, td=1)
    assert [c[0] for c in cands] == ["spa/reflected", "spa_bf/reflected", "bt/reflected"]
    for _, A1, _ in cands:
        got = np.sort_complex(np.roots(A1))
        assert np.allclose(got, np.sort_complex([1.0 / 1.0022, 0.8 + 0.3j, 0.8 - 0.3j]), atol=1e-4), got
    # a root on the circle is not reflected (subspace.order.reflect_unstable moves only |λ| > 1): no candidate,
    # and the fit says it has no stable initial model
    on = np.real(np.poly([1.0, 0.8 + 0.3j, 0.8 - 0.3j, 0.3, -0.2]))
    assert reduce_candidates(on, B5, 3, 2, x, td=1) == []
    stable = reduce_candidates(np.real(np.poly(poles[1:])), np.array([1.0, 0.6, 0.2, 0.1]), 3, 2, x, td=1)
    assert stable and not [c[0] for c in stable if "reflected" in c[0]]


def test_reduction_of_a_genuinely_higher_order_plant_keeps_dominant_poles():
    # a 5th-order plant with two fast, weak modes: the order-3 reduction keeps the slow poles
    A3 = np.real(np.poly(TRUE_POLES))
    A5 = np.convolve(A3, np.poly([0.05, -0.1]))
    B5 = np.convolve([1.0, 0.6, 0.2], [1.0, 0.02])
    for meth in ("spa", "bt"):
        p = np.sort_complex(np.roots(reduced_poles(A5, B5, 3, meth)))
        assert np.all(np.abs(p - np.sort_complex(TRUE_POLES)) < 0.03), (meth, p)


def test_grid_has_node_at_w_bar_and_covers_data():
    g = make_grid(0.2, 0.5, 0.3, M=9)
    assert g.centers[g.i_bar] == pytest.approx(0.3)
    assert g.lo <= 0.2 and g.hi >= 0.5 and np.allclose(np.diff(g.centers), g.spacing)
    with pytest.raises(GridError):
        make_grid(0.2, 0.5, 0.6, M=9)


def test_known_loop_from_python_control_tf():
    import control

    K = control.tf([KP + KI * DT, -KP], [1.0, -1.0, 0.0], DT)  # same PI as LOOP, in z
    lp = known_loop_from_tf(K, f0, df0)
    assert np.allclose(lp.num, [0.0, KP + KI * DT, -KP]) and np.allclose(lp.den, [1.0, -1.0, 0.0])


# ---------------------------------------------------------------- identification
def test_recovers_poles_and_nonlinearity(truth, fit8k):
    fit = fit8k
    p_hat = np.sort_complex(fit.model.poles())
    p_true = np.sort_complex(truth.poles())
    assert np.all(np.abs(p_hat - p_true) / np.abs(p_true) < 0.02), p_hat
    # delta over the excited range, compared under the same constraint delta(w_bar_hat) = 0 and gain
    lo, hi = fit.model.w_excited
    v = np.linspace(lo, hi, 101)
    wb = fit.model.basis.w_bar
    d_true = truth.delta(v) - truth.delta(np.array([wb]))[0]
    x = v - wb
    d_true = d_true / (np.dot(d_true, x) / np.dot(x, x))
    d_hat = gain_normalized(fit.model, v).delta(v)
    assert np.max(np.abs(d_hat - d_true)) / np.max(np.abs(d_true)) < 0.05
    # the model gain G * delta is the truth's
    assert np.isclose(np.sum(fit.model.b) / np.sum(fit.model.A), np.sum(truth.b) / np.sum(truth.A) * (np.dot(truth.delta(v) - truth.delta(np.array([wb]))[0], x) / np.dot(x, x)), rtol=0.05)


def test_lm_history_and_noise_floor(fit8k):
    assert fit8k.converged and fit8k.status == "converged" and fit8k.iterations < 15
    floor = 0.5 * NOISE**2
    assert floor * 0.9 < fit8k.V < floor * 1.15  # output-error optimum sits at the noise floor
    assert fit8k.V < fit8k.V1 and fit8k.V < fit8k.V0


def test_validation_prediction(truth, fit8k):
    dv = generate(truth, 2000, seed=11)
    tr = predict(fit8k.model, LOOP, dv)
    assert cost(dv.y, tr.y) < 1.2 * 0.5 * NOISE**2


def test_iteration_cap_is_respected(truth):
    d = generate(truth, 2048, seed=2)
    fit = fit_hammerstein(d, LOOP, HammersteinConfig(max_iter=2, n_e=2), basis=truth.basis)
    assert fit.iterations == 2 and fit.status == "max_iter" and not fit.converged and len(fit.cost_history) == 3


# ---------------------------------------------------------------- bad input
@pytest.fixture(scope="module")
def small(truth):
    return generate(truth, 2048, seed=3)


def test_too_short_raises(truth, small):
    short = ClosedLoopData(r=small.r[:300], y=small.y[:300], u=small.u[:300], dt=DT)
    with pytest.raises(IdentificationError, match="too short"):
        fit_hammerstein(short, LOOP, HammersteinConfig(n_e=2))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_raises(small, bad):
    y = small.y.copy()
    y[100] = bad
    with pytest.raises(IdentificationError, match="NaN or Inf"):
        ClosedLoopData(r=small.r, y=y, u=small.u, dt=DT)


def test_length_mismatch_raises(small):
    with pytest.raises(IdentificationError):
        ClosedLoopData(r=small.r[:-1], y=small.y, u=small.u, dt=DT)


def test_u_outside_given_grid_raises(truth, small):
    narrow = RBFBasis(centers=truth.basis.centers * 0.02 + truth.basis.w_bar * 0.98, sigma=truth.basis.sigma * 0.02, i_bar=truth.basis.i_bar)
    with pytest.raises(IdentificationError, match="outside the given grid"):
        fit_hammerstein(small, LOOP, HammersteinConfig(n_e=2), basis=narrow)


def test_u_outside_valve_domain_raises(small):
    with pytest.raises(IdentificationError, match="domain"):
        fit_hammerstein(small, LOOP, HammersteinConfig(n_e=2, u_range=(0.0, 52.0)))


def test_predict_outside_grid_raises(truth, fit8k):
    d = generate(truth, 500, seed=12)
    far = ClosedLoopData(r=d.r, y=d.y, u=d.u + 40.0, dt=DT)
    with pytest.raises(IdentificationError, match="outside the model grid"):
        predict(fit8k.model, LOOP, far)


def test_unexciting_data_raises(small):
    zero = ClosedLoopData(r=np.zeros(small.N), y=small.y, u=small.u, dt=DT)
    with pytest.raises(IdentificationError, match="persistently exciting"):
        fit_hammerstein(zero, LOOP, HammersteinConfig(n_e=2))
    slow = ClosedLoopData(r=np.sign(np.sin(np.arange(small.N) * 1e-3)) + 0.0, y=small.y, u=small.u, dt=DT)
    with pytest.raises(IdentificationError, match="persistently exciting"):
        fit_hammerstein(slow, LOOP, HammersteinConfig(n_e=2))


def test_constant_u_raises(small):
    d = ClosedLoopData(r=small.r, y=small.y, u=np.full(small.N, U_BAR), dt=DT)
    with pytest.raises(IdentificationError):
        fit_hammerstein(d, LOOP, HammersteinConfig(n_e=2))


def test_algebraic_loop_rejected(truth):
    lp = KnownLoop(num=[0.5, 0.1], den=[1.0, -1.0], f0=f0, df0=df0)
    m0 = truth.with_params()
    m0 = HammersteinModel(a=m0.a, b=m0.b, mu=m0.mu, basis=m0.basis, td=0, u_bar=U_BAR, dt=DT, w_excited=m0.w_excited)
    with pytest.raises(IdentificationError, match="algebraic loop"):
        simulate(m0, lp, np.zeros(10))


@pytest.mark.parametrize("kw", [dict(n_a=0), dict(n_e=-1), dict(M=2), dict(tol=0.0), dict(max_iter=1.5), dict(excited_quantiles=(0.9, 0.1))])
def test_bad_config_rejected(kw):
    with pytest.raises(IdentificationError):
        HammersteinConfig(**kw)
