"""Closed-loop Hammerstein identification: initialisation and two-step Levenberg-Marquardt
(dissertation 3.5.3-3.5.4, eqs. (3.22)-(3.37)).

    fit_hammerstein(data, loop, HammersteinConfig()) -> HammersteinFit

1. Grid m (3.5) over the measured w = f0(u) with a node at w_bar = f0(u_bar), u_bar = mean(u).
2. High-order least squares theta_0 (n_a*+n_e, n_b*+n_e) with delta(w_bar) = 0 on every lag
   (oe_init), rank-one split (3.22)-(3.25); V^N(theta_0) by closed-loop simulation (3.11).
3. SPA reduction of G(q, eta_0) to (n_a*, n_b*), theta_1 with mu_0 (3.5.3); balancing-free SPA and
   balanced truncation are tried too and the reduced start with the lowest V^N is kept.
4. Two-step LM (3.35)-(3.36): a step in mu (eta fixed) with Psi_mu (Lemma 1), then a step in eta
   (mu fixed) with Psi_eta (Lemma 2), both with the closed-loop gradients. The text's update
   theta - gamma N^-1 F with N = I + gamma Psi^T Psi is the LM step (Psi^T Psi + lambda I)^-1 Psi^T E
   with lambda = 1/gamma; lambda is adapted (Marquardt-scaled diagonal, /10 on success, x10 on
   failure). The mu step is taken in the null space of rho(w_bar)^T so delta(w_bar) = 0 is kept.
   An accepted step of either block is extended (2x, 4x, 8x while V^N falls): a nearly cancelling
   pole/zero pair otherwise drifts along a flat valley in many tiny damped steps (on gt_sim's
   chapter-3 data the plain scheme needs ~19 iterations, with the extension 11-16; extending only
   the eta steps, or only once, leaves 2 % of healthy and 40 % of half-fouled records at the cap).
   Stop when ||theta_s - theta_{s-1}|| / ||theta_{s-1}|| < tol (3.37) after an accepted step
   ("converged"), when neither block lowers V^N ("stalled": theta unchanged is not convergence),
   or after max_iter ("max_iter").
6. Parameter covariance of the final model from the stacked closed-loop gradients (uncertainty.py).
5. Gain assignment: mu and b are rescaled (product unchanged) so delta has unit least-squares
   slope in (w - w_bar) over the excited range: delta is then in flow-area units and G carries
   the plant gain.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import null_space

from gt_ident.hammerstein.model import (
    ClosedLoopData,
    HammersteinModel,
    IdentificationError,
    KnownLoop,
    W_QUANTILE_LEVELS,
    Trajectory,
    cost,
    sensitivities,
    simulate,
)
from gt_ident.hammerstein.reduction import reduce_candidates
from gt_ident.hammerstein.init import decompose, excitation_rank_ok, least_squares_theta
from gt_ident.hammerstein.rbf import GridError, RBFBasis, make_grid
from gt_ident.hammerstein.uncertainty import (ParameterCovariance, equivalent_dof, operating_point_std,
                                              parameter_covariance)

_LOG = logging.getLogger(__name__)


def _pair(x) -> bool:
    """A finite real pair (lo, hi)."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.shape == (2,) and bool(np.all(np.isfinite(a)))


@dataclass(frozen=True)
class HammersteinConfig:
    n_a: int = 3
    n_b: int = 2
    n_e: int = 5
    M: int = 9
    td: int = 1
    sigma_rel: float = 1.0  # sigma = sigma_rel * grid spacing
    grid_margin: float = 0.02
    max_iter: int = 100  # a cap, not a stop rule: gt_sim's healthy records converge in ~11-15, fouled ones up to ~35
    tol: float = 1e-4  # (3.37)
    noise_lags: int = 200  # residual autocovariance lags of the parameter covariance (0: white noise)
    min_explained: float = 0.05  # fraction of var(y) the initial model must explain (else: no response)
    max_extend: int = 3  # line extensions (2x, 4x, 8x) tried after an accepted LM step
    lam0: float = 1e-3
    max_tries: int = 6
    excited_quantiles: tuple[float, float] = (0.01, 0.99)
    min_samples_per_param: int = 8
    u_range: tuple[float, float] | None = (0.0, 100.0)  # valid domain of f0 (None: unchecked)
    normalize_gain: bool = True
    init_from_data: bool = True  # start the predictor from the first measured samples, their
    # y_hat start values estimated along with eta (see hammerstein.simulate / estimate_start)

    def __post_init__(self) -> None:
        ints = {"n_a": 1, "n_b": 0, "n_e": 0, "M": 3, "td": 0, "max_iter": 0, "max_extend": 0, "noise_lags": 0, "max_tries": 1, "min_samples_per_param": 1}
        for name, lo in ints.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise IdentificationError(f"HammersteinConfig.{name} must be an int >= {lo}, got {v!r}")
        if not (isinstance(self.min_explained, (int, float)) and 0.0 <= self.min_explained < 1.0):
            raise IdentificationError("HammersteinConfig.min_explained must be in [0, 1)")
        for name in ("sigma_rel", "tol", "lam0", "grid_margin"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not (np.isfinite(v) and v > 0):
                raise IdentificationError(f"HammersteinConfig.{name} must be a positive number, got {v!r}")
        if not (_pair(self.excited_quantiles) and 0.0 <= self.excited_quantiles[0] < self.excited_quantiles[1] <= 1.0):
            raise IdentificationError("HammersteinConfig.excited_quantiles must satisfy 0 <= q0 < q1 <= 1")
        if self.u_range is not None and not (_pair(self.u_range) and self.u_range[0] < self.u_range[1]):
            raise IdentificationError("HammersteinConfig.u_range must be None or finite (lo, hi) with lo < hi")


@dataclass(frozen=True)
class HammersteinFit:
    model: HammersteinModel  # final (n_a*, n_b*) model
    model_high: HammersteinModel  # theta_0: high-order initial estimate
    model_reduced: HammersteinModel  # theta_1: reduced initial estimate
    V0: float  # V^N(theta_0)
    V1: float  # V^N(theta_1)
    cost_history: tuple[float, ...]  # V^N after each iteration (index 0 = theta_1)
    iterations: int
    converged: bool
    timing: dict = field(default_factory=dict)  # simulate_s, gradient_s, solve_s, init_s, lm_s, total_s, ...
    status: str = "converged"  # "converged" by (3.37), "stalled" (no step lowers V^N) or "max_iter"
    covariance: ParameterCovariance | None = None  # of the final model's [z, a, b] (uncertainty.py)
    warnings: tuple[str, ...] = ()  # data issues that did not stop the fit (also logged)

    @property
    def V(self) -> float:
        return self.cost_history[-1]


def _check_data(data: ClosedLoopData, loop: KnownLoop, cfg: HammersteinConfig) -> None:
    na0, nb0 = cfg.n_a + cfg.n_e, cfg.n_b + cfg.n_e
    p = na0 + (nb0 + 1) * cfg.M
    n_min = max(200, cfg.min_samples_per_param * p)
    if data.N < n_min:
        raise IdentificationError(f"record too short: {data.N} samples, need >= {n_min} for {p} parameters")
    if cfg.u_range is not None:
        lo, hi = cfg.u_range
        if data.u.min() < lo or data.u.max() > hi:
            raise IdentificationError(f"u spans [{data.u.min():.4g}, {data.u.max():.4g}], outside f0's domain [{lo}, {hi}]")
    n_lags = na0 + nb0 + 1
    exc = data.r + data.u_add
    if not (excitation_rank_ok(data.r, n_lags) or excitation_rank_ok(data.u_add, n_lags) or excitation_rank_ok(exc, n_lags)):
        raise IdentificationError(f"excitation is not persistently exciting of order {n_lags}")
    if np.std(data.y) == 0.0 or np.std(data.u) == 0.0:
        raise IdentificationError("constant y or u: nothing to identify")
    _check_deviation("y", data.y, "the measured output minus the set point")
    _check_deviation("r", data.r, "the excitation entering the controller error")
    if cfg.u_range is not None:
        lo, hi = cfg.u_range
        if data.u.max() - lo <= 0.02 * (hi - lo):
            raise IdentificationError(
                f"u spans [{data.u.min():.4g}, {data.u.max():.4g}], within the bottom 2 % of f0's domain [{lo}, {hi}]: "
                "if u is a fraction of span, give it in % (x 100) as f0 expects")


def _offset_warnings(data: ClosedLoopData) -> list[str]:
    """Means between 1 and 3 standard deviations: not refused, but suspicious (a set point that
    moved during the record, or one not fully removed). Logged and kept in HammersteinFit.warnings."""
    out = []
    for name, x in (("y", data.y), ("r", data.r)):
        m, sd = float(np.mean(x)), float(np.std(x))
        if abs(m) > sd:
            out.append(f"{name} has mean {m:.4g} = {abs(m) / sd:.1f} standard deviations: is the set point removed "
                       "and constant over the record?")
    for w in out:
        _LOG.warning(w)
    return out


def _check_deviation(name: str, x: np.ndarray, what: str) -> None:
    """Deviation variables have a mean near zero; an absolute signal (set point not removed) does not."""
    m, sd = float(np.mean(x)), float(np.std(x))
    if abs(m) > 3.0 * sd:
        raise IdentificationError(
            f"{name} has mean {m:.4g} = {abs(m) / sd:.1f} standard deviations: {name} must be {what} (a deviation); "
            "for absolute signals as recorded use ClosedLoopData.from_measured(r, y, u, dt)")


def _check_response(data: ClosedLoopData, V1: float, min_explained: float) -> None:
    """The reduced start must explain part of y: otherwise y is noise only (no response to the excitation)."""
    explained = 1.0 - 2.0 * V1 / float(np.var(data.y))
    if not explained >= min_explained:
        raise IdentificationError(
            f"the output does not respond to the excitation: the initial model explains {100 * max(explained, 0.0):.1f} % "
            f"of var(y) (< {100 * min_explained:g} %); y looks like noise only")


def _basis_for(data: ClosedLoopData, loop: KnownLoop, cfg: HammersteinConfig, basis: RBFBasis | None, u_bar: float) -> RBFBasis:
    w = loop.f0(data.u)
    if not np.all(np.isfinite(w)):
        raise IdentificationError("f0(u) is not finite")
    if basis is None:
        try:
            return make_grid(float(w.min()), float(w.max()), float(loop.f0(np.array([u_bar]))[0]), cfg.M, cfg.sigma_rel, cfg.grid_margin)
        except GridError as exc:
            raise IdentificationError(str(exc)) from exc
    if not basis.covers(w):
        raise IdentificationError(
            f"f0(u) spans [{w.min():.4g}, {w.max():.4g}], outside the given grid [{basis.lo:.4g}, {basis.hi:.4g}]"
        )
    return basis


def _stable(A: np.ndarray) -> bool:
    return A.size <= 1 or bool(np.all(np.abs(np.roots(A)) < 1.0))


class _Timer:
    """Runs and times simulations and gradients; holds the measured start (v_meas, y_meas)."""

    def __init__(self, init=None) -> None:
        self.init = init
        self.n0 = 0 if init is None else int(init[0].size)
        self.t = {"simulate_s": 0.0, "gradient_s": 0.0, "solve_s": 0.0}
        self.n_sim = 0

    def sim(self, model, loop, data, warm=None, guess=None, p=None, fallback=True) -> Trajectory:
        t0 = time.perf_counter()
        init = None
        if self.n0:
            init = (self.init[0], self.init[1] if p is None else p, self.init[1])
        tr = simulate(model, loop, data.r, data.u_add, warm=warm, guess=guess, u0=data.u0, init=init, fallback=fallback)
        self.t["simulate_s"] += time.perf_counter() - t0
        self.n_sim += 1
        return tr

    def grad(self, model, traj, data, which):
        t0 = time.perf_counter()
        S, Sv = sensitivities(model, traj, data.r, which, with_v=True)
        self.t["gradient_s"] += time.perf_counter() - t0
        return S, Sv


def _start_trajectory(m_c: HammersteinModel, tr_high: Trajectory, data: ClosedLoopData, loop: KnownLoop,
                      timer: _Timer) -> Trajectory:
    """Closed-loop simulation of a reduced candidate: from rest; if Newton fails there (strongly
    nonlinear delta, e.g. a badly fouled valve), from the high-order model's trajectory, and last
    from the per-sample recursion (model.simulate's fallback)."""
    tr = timer.sim(m_c, loop, data, fallback=False)
    if not tr.ok and tr_high.ok:
        tr = timer.sim(m_c, loop, data, guess=(tr_high.v, tr_high.y))
    return tr if tr.ok else timer.sim(m_c, loop, data)


def _jacobian(model: HammersteinModel, traj: Trajectory, data: ClosedLoopData, timer: _Timer, Z: np.ndarray,
              which: str) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop gradients d y_hat / d p and d v / d p for the block ``which``: 'mu' (coordinates z
    of mu = mu_s + Z z, Lemma 1), 'eta' (a, b, Lemma 2, plus the pinned start values of y_hat) or
    'joint' (all of them: [z, a, b, start values], for the covariance)."""
    parts = []
    if which in ("mu", "joint"):
        S, Sv = timer.grad(model, traj, data, "mu")
        parts.append((S @ Z, Sv @ Z))
    if which in ("eta", "joint"):
        parts.append(timer.grad(model, traj, data, "eta"))
        if timer.n0:  # the pinned start values of y_hat are estimated with eta
            parts.append(timer.grad(model, traj, data, "init"))
    return np.hstack([q[0] for q in parts]), np.hstack([q[1] for q in parts])


def _candidate(model: HammersteinModel, step: np.ndarray, which: str, Z: np.ndarray,
               p_now: np.ndarray) -> tuple[HammersteinModel | None, np.ndarray]:
    """Model and start values after ``step`` in block ``which``; None if A would be unstable."""
    k = 0
    mu, a, b, p = model.mu, model.a, model.b, p_now
    if which in ("mu", "joint"):
        mu = model.mu + Z @ step[: Z.shape[1]]
        k = Z.shape[1]
    if which in ("eta", "joint"):
        n_eta = model.n_a + model.n_b + 1
        a, b = model.a + step[k: k + model.n_a], model.b + step[k + model.n_a: k + n_eta]
        p = p_now + step[k + n_eta:]
        if not _stable(np.concatenate([[1.0], a])):
            return None, p
    return model.with_params(a=a, b=b, mu=mu), p


def _lm_step(model, traj, V, lam, which, data, loop, cfg, timer, Z):
    """One LM step (3.35)/(3.36) in the block ``which`` ('mu' or 'eta').
    Returns (model, traj, V, lam, improved)."""
    S, Sv = _jacobian(model, traj, data, timer, Z, which)
    p_now = traj.y[: timer.n0].copy()
    t0 = time.perf_counter()
    E = data.y - traj.y
    JtJ = S.T @ S
    grad = S.T @ E
    dg = np.diag(JtJ).copy()
    dg[dg <= 0] = 1.0
    timer.t["solve_s"] += time.perf_counter() - t0
    for _ in range(cfg.max_tries):
        t0 = time.perf_counter()
        try:
            step = np.linalg.solve(JtJ + lam * np.diag(dg), grad)
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        timer.t["solve_s"] += time.perf_counter() - t0
        cand, p_new = _candidate(model, step, which, Z, p_now)
        if cand is None:
            lam *= 10.0
            continue
        # Newton starts from the first-order prediction of the new trajectory
        tr = timer.sim(cand, loop, data, guess=(traj.v + Sv @ step, traj.y + S @ step), p=p_new)
        Vc = cost(data.y, tr.y) if tr.ok else float("inf")
        if Vc < V:
            cand, tr, Vc = _extend(model, cand, tr, Vc, step, which, Z, p_now, S, Sv, traj, data, loop, cfg, timer)
            return cand, tr, Vc, max(lam / 10.0, 1e-12), True
        lam *= 10.0
    return model, traj, V, lam, False


def _extend(model, cand, tr, Vc, step, which, Z, p_now, S, Sv, traj, data, loop, cfg, timer):
    """Line extension of an accepted step: try 2, 4, ... times the step while V^N keeps falling
    (at most ``cfg.max_extend`` extra simulations). Moves along a flat, nearly straight valley
    (a nearly cancelling pole/zero pair) in a few simulations instead of many damped steps."""
    k = 1.0
    for _ in range(cfg.max_extend):
        k *= 2.0
        c2, p2 = _candidate(model, k * step, which, Z, p_now)
        if c2 is None:
            break
        t2 = timer.sim(c2, loop, data, guess=(traj.v + k * (Sv @ step), traj.y + k * (S @ step)), p=p2)
        V2 = cost(data.y, t2.y) if t2.ok else float("inf")
        if not V2 < Vc:
            break
        cand, tr, Vc = c2, t2, V2
    return cand, tr, Vc


def _iterate(model: HammersteinModel, tr: Trajectory, V: float, data: ClosedLoopData, loop: KnownLoop,
             cfg: HammersteinConfig, timer: _Timer, Z: np.ndarray):
    """Two-step LM iterations (3.35)-(3.36) from theta_1 (a mu step, then an eta step, each with
    its line extension, see :func:`_extend`) until (3.37)
    ||theta_s - theta_{s-1}|| / ||theta_{s-1}|| < tol after an accepted step ("converged"), no
    step in any block lowers V^N ("stalled"), or ``max_iter`` ("max_iter").
    Returns (model, trajectory, cost history, iterations, status)."""
    lam = {"mu": cfg.lam0, "eta": cfg.lam0}
    hist = [V]
    it, status = 0, "max_iter"
    for it in range(1, cfg.max_iter + 1):
        th_prev = model.theta()
        improved = False
        for which in ("mu", "eta"):
            model, tr, V, lam[which], ok = _lm_step(model, tr, V, lam[which], which, data, loop, cfg, timer, Z)
            improved = improved or ok
        hist.append(V)
        if not improved:
            status = "stalled"
            break
        rel = np.linalg.norm(model.theta() - th_prev) / max(np.linalg.norm(th_prev), 1e-300)
        if rel < cfg.tol:
            status = "converged"
            break
    return model, tr, hist, it, status


def _final_covariance(model: HammersteinModel, tr: Trajectory, data: ClosedLoopData, loop: KnownLoop,
                      cfg: HammersteinConfig, timer: _Timer, Z: np.ndarray) -> tuple[ParameterCovariance | None, float]:
    """Covariance of the final (gain-normalised) model's [z, a, b] from its closed-loop gradients
    (see :mod:`gt_ident.hammerstein.uncertainty`); None if the gradients cannot be formed."""
    tr_n = timer.sim(model, loop, data, guess=(tr.v, tr.y), p=tr.y[: timer.n0].copy())
    if not tr_n.ok:
        return None, float("inf")
    S, _ = _jacobian(model, tr_n, data, timer, Z, "joint")
    n_keep = Z.shape[1] + model.n_a + model.n_b + 1
    try:
        return parameter_covariance(S, data.y - tr_n.y, n_keep, Z, cfg.noise_lags), cost(data.y, tr_n.y)
    except (IdentificationError, np.linalg.LinAlgError):
        return None, cost(data.y, tr_n.y)


def gain_normalized(model: HammersteinModel, v: np.ndarray | None = None) -> HammersteinModel:
    """Rescale (mu, b) -> (mu/s, b*s), s = least-squares slope of delta in (w - w_bar) over ``v``
    (default: the model's excited range). The model output is unchanged."""
    if v is None:
        v = np.linspace(model.w_excited[0], model.w_excited[1], 201)
    x = v - model.basis.w_bar
    s = float(np.dot(model.delta(v), x) / np.dot(x, x))
    if not np.isfinite(s) or abs(s) < 1e-12:
        raise IdentificationError("identified nonlinearity has no slope over the excited range")
    return model.with_params(mu=model.mu / s, b=model.b * s)


def fit_hammerstein(
    data: ClosedLoopData,
    loop: KnownLoop,
    cfg: HammersteinConfig = HammersteinConfig(),
    basis: RBFBasis | None = None,
    u_bar: float | None = None,
) -> HammersteinFit:
    """Identify the closed-loop Hammerstein model (3.11) from one record. Raises
    IdentificationError for unusable data (see :class:`IdentificationError`), also when the
    arithmetic fails on extreme inputs (overflow, singular systems)."""
    if not isinstance(data, ClosedLoopData) or not isinstance(loop, KnownLoop) or not isinstance(cfg, HammersteinConfig):
        raise IdentificationError("fit_hammerstein needs ClosedLoopData, KnownLoop and HammersteinConfig")
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return _fit(data, loop, cfg, basis, u_bar)
    except IdentificationError:
        raise
    except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:  # e.g. scipy's check_finite on NaN
        raise IdentificationError(f"numerical failure on this record ({type(exc).__name__}: {exc})") from exc


def _fit(data: ClosedLoopData, loop: KnownLoop, cfg: HammersteinConfig, basis: RBFBasis | None,
         u_bar: float | None) -> HammersteinFit:
    t_all = time.perf_counter()
    _check_data(data, loop, cfg)
    warns = _offset_warnings(data)
    ub = float(np.mean(data.u)) if u_bar is None else float(u_bar)
    basis = _basis_for(data, loop, cfg, basis, ub)
    w_meas = loop.f0(data.u)
    q = np.quantile(w_meas, cfg.excited_quantiles)
    w_exc = (float(min(q[0], basis.w_bar)), float(max(q[1], basis.w_bar)))
    na0, nb0 = cfg.n_a + cfg.n_e, cfg.n_b + cfg.n_e
    n0 = max(loop.den.size, loop.num.size, na0 + 1, cfg.td + nb0 + 1) - 1 if cfg.init_from_data else 0
    timer = _Timer(data.initial_samples(n0) if n0 else None)

    # -- initialisation (3.5.3)
    t0 = time.perf_counter()
    R = basis.rho(w_meas)
    Z = null_space(basis.rho(np.array([basis.w_bar])))  # directions with delta(w_bar) = 0
    theta0 = least_squares_theta(data.y, R, na0, nb0, cfg.td, Z=Z)
    a0, b0, mu0 = decompose(theta0, na0, nb0, basis)
    m_high = HammersteinModel(a=a0, b=b0, mu=mu0, basis=basis, td=cfg.td, u_bar=ub, dt=data.dt, w_excited=w_exc,
                              w_quantiles=np.quantile(w_meas, W_QUANTILE_LEVELS))
    cands = reduce_candidates(m_high.A, b0, cfg.n_a, cfg.n_b, R @ mu0, cfg.td)
    t_init = time.perf_counter() - t0
    tr_high = timer.sim(m_high, loop, data)
    V0 = cost(data.y, tr_high.y) if tr_high.ok else float("inf")
    best = None
    for meth, A1, B1 in cands:
        m_c = m_high.with_params(a=A1[1:], b=B1)
        tr_c = _start_trajectory(m_c, tr_high, data, loop, timer)
        V_c = cost(data.y, tr_c.y) if tr_c.ok else float("inf")
        if np.isfinite(V_c) and (best is None or V_c < best[0]):
            best = (V_c, m_c, tr_c, meth)
    if best is None:
        raise IdentificationError("no stable reduced initial model with a convergent closed-loop simulation")
    V, m1, tr, reduction_method = best
    V1 = V
    _check_response(data, V1, cfg.min_explained)

    # -- two-step LM (3.35)-(3.37)
    t_lm = time.perf_counter()
    model, tr, hist, it, status = _iterate(m1, tr, V, data, loop, cfg, timer, Z)
    t_lm = time.perf_counter() - t_lm
    if cfg.normalize_gain:
        model = gain_normalized(model)
        m_high = gain_normalized(m_high)
        m1 = gain_normalized(m1)
    t0 = time.perf_counter()
    cov, _ = _final_covariance(model, tr, data, loop, cfg, timer, Z)
    if cov is not None:
        cov = replace(cov, w_bar_std=operating_point_std(data.u, loop.df0, data.N // 4),
                      w_bar_dof=equivalent_dof(data.N, data.N // 4))
    timing = dict(timer.t)
    timing.update(init_s=t_init, lm_s=t_lm, cov_s=time.perf_counter() - t0, total_s=time.perf_counter() - t_all,
                  n_simulations=timer.n_sim)
    timing["reduction"] = reduction_method
    return HammersteinFit(
        model=model,
        model_high=m_high,
        model_reduced=m1,
        V0=V0,
        V1=V1,
        cost_history=tuple(hist),
        iterations=it,
        converged=status == "converged",
        timing=timing,
        status=status,
        covariance=cov,
        warnings=tuple(warns),
    )
