"""Closed-loop Hammerstein model and its predictor (dissertation 3.3-3.5, eqs. (3.1)-(3.21), (3.29)-(3.31)).

Model M(eta, mu) (3.11), in deviation variables:

    y_hat(t) = q^{-td} B(q)/A(q) delta_w(t),  delta_w(t) = rho(w_hat(t))^T mu      (3.3), (3.8), (3.10)
    w_hat(t) = f0(u_hat(t))                                                       (3.1)
    u_hat(t) = u0 + K(q) (r(t) - y_hat(t)) + u_add(t),   K = D/C known            (3.4)

``r`` is the known excitation that enters the controller error (speed-reference excitation) and
``u_add`` a known excitation added to the controller output (zero if absent); K and G start at
rest, u0 is the controller output at the start of the record (an integrating K holds it there).
delta(w_bar) = 0 at the operating point w_bar = f0(u_bar), u_bar = mean(u) (section 3.5.2).

Computation. The loop contains the static nonlinearity, so it is not an LTI filter and
scipy.signal.lfilter cannot run it (nor the gradients, whose loop gain is time varying). It is
solved over the whole record at once: with v = K(r - y) the equations C v - D (r - y) = 0 and
A y - q^{-td} B h(v) = 0 are a causal (block lower-triangular, banded) nonlinear system in the
interleaved unknowns [v(0), y(0), v(1), y(1), ...]. Newton's method on it needs one banded
triangular solve (LAPACK dtbtrs) per step; residuals are FIR filters (vectorised shifted sums).
The same banded Jacobian, at the solution, gives the closed-loop prediction-error gradients of
Lemma 1 / Lemma 2 ((3.26)-(3.34)): the sensitivity d y_hat / d p solves J dz/dp = -dF/dp, i.e.
exactly the filtering through the closed-loop relations (3.29)-(3.30) with (3.31), for all
parameters at once (one right-hand side per parameter). ``simulate_reference`` is the plain
per-sample recursion, kept as the reference the fast path is tested against.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from scipy.linalg.lapack import dtbtrs

from gt_ident.hammerstein.errors import IdentificationError
from gt_ident.hammerstein.rbf import RBFBasis

ArrayFn = Callable[[np.ndarray], np.ndarray]


#: Signal magnitudes beyond this are not physical measurements (and overflow the squared costs).
MAX_MAGNITUDE = 1e9


def _real_vector(name: str, x, allow_empty: bool = False) -> np.ndarray:
    """x as a finite real 1-D float array, or IdentificationError (never TypeError/ValueError)."""
    try:
        a = np.asarray(x)
        if np.iscomplexobj(a):
            raise IdentificationError(f"{name} must be real, got complex values")
        a = np.atleast_1d(a.astype(float))
    except (TypeError, ValueError, OverflowError) as exc:
        raise IdentificationError(f"{name} must be a real numeric vector: {exc}") from exc
    if a.ndim != 1:
        raise IdentificationError(f"{name} must be one-dimensional, got shape {a.shape}")
    if a.size == 0 and not allow_empty:
        raise IdentificationError(f"{name} is empty")
    if not np.all(np.isfinite(a)):
        raise IdentificationError(f"{name} contains NaN or Inf")
    if a.size and float(np.max(np.abs(a))) > MAX_MAGNITUDE:
        raise IdentificationError(f"{name} has magnitudes up to {np.max(np.abs(a)):.3g} (> {MAX_MAGNITUDE:g}): not a physical signal")
    return a


@dataclass(frozen=True)
class KnownLoop:
    """The known part of the loop: K(q) = D(q)/C(q) in powers of q^{-1} (C monic), f0 and f0'.

    ``num`` = [d_0, d_1, ...], ``den`` = [1, c_1, ...]. Build from python-control with
    :func:`known_loop_from_tf`. ``num_r`` (default ``num``) is the numerator acting on r when the known
    controllers treat r and y differently: C v = num_r r - num y (e.g. an outer loop that measures the speed
    but not the reference excitation, `outer_loop.combined_loop`).
    """

    num: np.ndarray
    den: np.ndarray
    f0: ArrayFn
    df0: ArrayFn
    num_r: np.ndarray | None = None

    def __post_init__(self) -> None:
        num = _real_vector("KnownLoop.num", self.num)
        den = _real_vector("KnownLoop.den", self.den)
        num_r = num if self.num_r is None else _real_vector("KnownLoop.num_r", self.num_r)
        if den[0] == 0:
            raise IdentificationError("controller denominator must have a nonzero leading coefficient")
        if not (callable(self.f0) and callable(self.df0)):
            raise IdentificationError("KnownLoop.f0 and df0 must be callables of the valve command")
        with np.errstate(all="ignore"):
            num, num_r, den = num / den[0], num_r / den[0], den / den[0]
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(num_r)) and np.all(np.isfinite(den))):
            raise IdentificationError("controller coefficients overflow after normalising by den[0]")
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "num_r", num_r)
        object.__setattr__(self, "den", den)

    def error_part(self, r: np.ndarray, y: np.ndarray) -> np.ndarray:
        """num_r(q) r - num(q) y (= D (r - y) for one controller on the error): the v-equation's input."""
        if self.num_r is self.num or np.array_equal(self.num_r, self.num):
            return fir(self.num, r - y)
        return fir(self.num_r, r) - fir(self.num, y)

    @property
    def strictly_proper(self) -> bool:
        return bool(self.num[0] == 0.0)


def known_loop_from_tf(tf, f0: ArrayFn, df0: ArrayFn) -> KnownLoop:
    """KnownLoop from a discrete SISO python-control TransferFunction K(z) (e.g. gt_sim c11(dt))."""
    try:
        num = np.atleast_1d(np.squeeze(np.asarray(tf.num[0][0], dtype=float)))
        den = np.atleast_1d(np.squeeze(np.asarray(tf.den[0][0], dtype=float)))
    except (AttributeError, IndexError, TypeError, ValueError) as exc:
        raise IdentificationError(f"controller must be a SISO python-control TransferFunction: {exc}") from exc
    num = np.trim_zeros(num, "f")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise IdentificationError("controller K(z) must be proper")
    num_q = np.concatenate([np.zeros(den.size - num.size), num])  # divide by z^{deg den}
    return KnownLoop(num=num_q, den=den, f0=f0, df0=df0)


@dataclass(frozen=True)
class ClosedLoopData:
    """One identification record. ``y`` is the output deviation (speed minus set point, %),
    ``u`` the measured controller output, ``r`` the excitation entering the error and ``u_add``
    the excitation added at the controller output; ``dt`` the sample period (s). ``u0`` is the
    controller output at the start of the record without excitation (the initial condition of
    the closed-loop predictor, u_hat(0) = u0 + u_add(0) since K is strictly proper); by default
    u(0) - u_add(0), exact when the record starts in steady state."""

    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    dt: float
    u_add: np.ndarray | None = None
    u0: float | None = None

    def __post_init__(self) -> None:
        arrs = {name: _real_vector(name, getattr(self, name), allow_empty=True) for name in ("r", "y", "u")}
        n = arrs["y"].size
        arrs["u_add"] = np.zeros(n) if self.u_add is None else _real_vector("u_add", self.u_add, allow_empty=True)
        for name, a in arrs.items():
            if a.size != n:
                raise IdentificationError(f"{name} has {a.size} samples, y has {n}")
            object.__setattr__(self, name, a)
        try:
            dt = float(self.dt)
        except (TypeError, ValueError) as exc:
            raise IdentificationError(f"dt must be a positive number, got {self.dt!r}") from exc
        if not (np.isfinite(dt) and dt > 0):
            raise IdentificationError("dt must be positive")
        object.__setattr__(self, "dt", dt)
        if n == 0:
            raise IdentificationError("empty record")
        try:
            u0 = float(arrs["u"][0] - arrs["u_add"][0]) if self.u0 is None else float(self.u0)
        except (TypeError, ValueError) as exc:
            raise IdentificationError(f"u0 must be a number, got {self.u0!r}") from exc
        if not np.isfinite(u0):
            raise IdentificationError("u0 must be finite")
        object.__setattr__(self, "u0", u0)

    @property
    def N(self) -> int:
        return int(self.y.size)

    def initial_samples(self, n0: int) -> tuple[np.ndarray, np.ndarray]:
        """Measured (v, y) of the first n0 samples, v = u - u0 - u_add (controller-output part),
        used to start the closed-loop predictor from the data (see :func:`simulate`)."""
        n0 = int(max(0, min(n0, self.N)))
        return (self.u - self.u0 - self.u_add)[:n0].copy(), self.y[:n0].copy()

    @staticmethod
    def from_measured(r, y, u, dt: float, u_add=None, r0: float | None = None) -> "ClosedLoopData":
        """From signals as recorded (absolute): ``r`` the speed reference actually applied (set point
        plus excitation), ``y`` the measured speed, ``u`` the controller output (valve command),
        ``u_add`` a known excitation added at the controller output (zero-mean, or None). The model
        sees r - r0 and y - r0 (the controller error r - y is exactly the recorded one) with the set
        point ``r0`` if known, else the midrange (max(r) + min(r)) / 2: exact to O(1/N) for the
        symmetric bounded excitations of an identification experiment (uniform, PRBS, multisine),
        where the sample mean of the excitation would bias the model (the loop's operating point
        then does not match the recorded u)."""
        r_a = _real_vector("r", r, allow_empty=True)
        y_a = _real_vector("y", y, allow_empty=True)
        if r_a.size == 0:
            raise IdentificationError("empty record")
        if r0 is None:
            r0 = 0.5 * (float(r_a.max()) + float(r_a.min()))
        elif not np.isfinite(r0):
            raise IdentificationError("r0 must be finite")
        return ClosedLoopData(r=r_a - r0, y=y_a - r0, u=u, dt=dt, u_add=u_add)

    @staticmethod
    def from_record(rec, start: int = 0, stop: int | None = None) -> "ClosedLoopData":
        """From a simulator/recorder record with fields n_gp, speed_ref, r_e, u_e1, fuel_demand
        and dt (docs/sim_api.md): y = N_GP - speed_ref, r = r_e, u = fuel demand, u_add = u_e1.
        Duck-typed, so this module does not depend on gt_sim."""
        s = slice(start, stop)
        return ClosedLoopData(
            r=np.asarray(rec.r_e, dtype=float)[s],
            y=(np.asarray(rec.n_gp, dtype=float) - np.asarray(rec.speed_ref, dtype=float))[s],
            u=np.asarray(rec.fuel_demand, dtype=float)[s],
            dt=float(rec.dt),
            u_add=np.asarray(rec.u_e1, dtype=float)[s],
        )

    def split(self, n_first: int) -> tuple["ClosedLoopData", "ClosedLoopData"]:
        s1, s2 = slice(0, n_first), slice(n_first, None)
        return (
            ClosedLoopData(self.r[s1], self.y[s1], self.u[s1], self.dt, self.u_add[s1], self.u0),
            ClosedLoopData(self.r[s2], self.y[s2], self.u[s2], self.dt, self.u_add[s2]),
        )


#: Levels of HammersteinModel.w_quantiles: every percent of the identification data.
W_QUANTILE_LEVELS = np.linspace(0.0, 1.0, 101)


@dataclass(frozen=True)
class HammersteinModel:
    """Identified closed-loop Hammerstein model: A = 1 + a_1 q^-1 + ..., B = b_0 + ... (3.9),
    delay ``td``, RBF weights ``mu`` on ``basis`` (delta(w_bar) = 0), operating point ``u_bar``,
    the excited range [w_lo, w_hi] of the identification data and, from the fit, the distribution of its
    measured w = f0(u) (the histogram of Fig. 3.4): ``w_quantiles`` at the levels `W_QUANTILE_LEVELS`
    (None for a model built by hand; valve_health judges where the data lie)."""

    a: np.ndarray
    b: np.ndarray
    mu: np.ndarray
    basis: RBFBasis
    td: int
    u_bar: float
    dt: float
    w_excited: tuple[float, float]
    w_quantiles: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("a", "b", "mu"):
            object.__setattr__(self, name, np.atleast_1d(np.asarray(getattr(self, name), dtype=float)))
        if self.w_quantiles is not None:
            q = np.asarray(self.w_quantiles, dtype=float)
            if q.shape != W_QUANTILE_LEVELS.shape or not np.all(np.isfinite(q)) or np.any(np.diff(q) < 0):
                raise IdentificationError(f"w_quantiles must be {W_QUANTILE_LEVELS.size} finite non-decreasing "
                                          "values (the quantiles of w at W_QUANTILE_LEVELS)")
            object.__setattr__(self, "w_quantiles", q)

    def w_cdf(self, w: np.ndarray) -> np.ndarray | None:
        """Share of the identification data's measured w below ``w`` (linear between the stored quantiles, 0 and 1
        outside them), or None without ``w_quantiles``."""
        if self.w_quantiles is None:
            return None
        return np.interp(np.asarray(w, dtype=float), self.w_quantiles, W_QUANTILE_LEVELS, left=0.0, right=1.0)

    @property
    def n_a(self) -> int:
        return int(self.a.size)

    @property
    def n_b(self) -> int:
        return int(self.b.size - 1)

    @property
    def A(self) -> np.ndarray:
        return np.concatenate([[1.0], self.a])

    @property
    def Bd(self) -> np.ndarray:
        """Numerator including the delay: q^{-td} B(q) as coefficients of q^0, q^-1, ..."""
        return np.concatenate([np.zeros(self.td), self.b])

    def poles(self) -> np.ndarray:
        return np.roots(self.A) if self.n_a else np.zeros(0)

    def delta(self, w: np.ndarray) -> np.ndarray:
        return self.basis.delta(w, self.mu)

    def theta(self) -> np.ndarray:
        """Non-minimal parameter (3.13): [a, b_0 mu, ..., b_nb mu] (invariant to the gain split)."""
        return np.concatenate([self.a, np.outer(self.b, self.mu).ravel()])

    def G(self):
        """G(q) = q^{-td} B/A as a discrete python-control TransferFunction."""
        import control

        n = max(self.A.size, self.Bd.size)
        num = np.concatenate([self.Bd, np.zeros(n - self.Bd.size)])
        den = np.concatenate([self.A, np.zeros(n - self.A.size)])
        return control.tf(np.trim_zeros(num, "b") if np.any(num) else [0.0], np.trim_zeros(den, "b"), self.dt)

    def with_params(self, a=None, b=None, mu=None) -> "HammersteinModel":
        m = HammersteinModel(
            a=self.a if a is None else a,
            b=self.b if b is None else b,
            mu=self.mu if mu is None else mu,
            basis=self.basis,
            td=self.td,
            u_bar=self.u_bar,
            dt=self.dt,
            w_excited=self.w_excited,
        )
        object.__setattr__(m, "w_quantiles", self.w_quantiles)   # already checked; the LM makes many models
        return m


@dataclass(frozen=True)
class Trajectory:
    """Closed-loop simulation of (3.11): y_hat, u_hat, w_hat, delta_w = h and g = d h / d v."""

    y: np.ndarray
    v: np.ndarray
    u: np.ndarray
    w: np.ndarray
    h: np.ndarray
    g: np.ndarray
    newton_steps: int
    ok: bool
    band: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    order_vy: tuple[int, int] = (0, 1)
    n_init: int = 0  # leading samples pinned to measured data


def fir(b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Causal FIR filter sum_k b_k x(t-k) along axis 0 (zero initial conditions); the same as
    scipy.signal.lfilter(b, [1], x, axis=0) without its per-call overhead."""
    b = np.asarray(b, dtype=float)
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    out = np.zeros_like(x)
    for k in range(b.size):
        if b[k] != 0.0 and k < n:
            out[k:] += b[k] * x[: n - k]
    return out


def _ordering(loop: KnownLoop, td: int, b0: float) -> tuple[int, int]:
    """Interleave offsets (v, y) that make the Jacobian lower triangular."""
    if loop.strictly_proper:
        return (0, 1)  # v(t) needs y up to t-1, y(t) may need v(t)
    if td >= 1:
        return (1, 0)  # y(t) needs v up to t-1, v(t) needs y(t)
    raise IdentificationError("algebraic loop: K(q) has a direct feedthrough and td = 0")


def _band_static(
    model: HammersteinModel, loop: KnownLoop, n: int, order: tuple[int, int]
) -> tuple[np.ndarray, list[tuple[int, int, int, float]]]:
    """Lower band storage ab[i - j, j] = J[i, j] of the Jacobian of the interleaved residual,
    without the input-gain terms -b_j g(t - td - j); those slots (odd offsets, never shared with
    the constant entries) are returned for :func:`_band_set_gain`."""
    ov, oy = order
    c, d = loop.den, loop.num
    A, Bd = model.A, model.Bd
    const: list[tuple[int, int, int, float]] = []  # (row_off, col_off, lag, value)
    for i in range(c.size):
        const.append((ov, ov, i, c[i]))
    for k in range(d.size):
        if d[k] != 0.0:
            const.append((ov, oy, k, d[k]))
    for i in range(A.size):
        const.append((oy, oy, i, A[i]))
    gain = [(oy, ov, j, -Bd[j]) for j in range(Bd.size) if Bd[j] != 0.0]
    kd = 0
    for ro, co, lag, _ in const + gain:
        diff = 2 * lag + ro - co
        if diff < 0:
            raise IdentificationError("non-causal loop ordering")
        kd = max(kd, diff)
    if c[0] != 1.0 or A[0] != 1.0:
        raise IdentificationError("C and A must be monic (unit diagonal of the closed-loop Jacobian)")
    ab = np.zeros((kd + 1, 2 * n), order="F")
    for ro, co, lag, val in const:
        m = n - lag
        if m > 0:
            ab[2 * lag + ro - co, co : co + 2 * m : 2] += val
    slots = [(2 * lag + ro - co, co, lag, val) for ro, co, lag, val in gain]
    return ab, slots


def _band_set_gain(ab: np.ndarray, slots: list[tuple[int, int, int, float]], g: np.ndarray) -> np.ndarray:
    n = g.size
    for diff, co, lag, val in slots:
        m = n - lag
        if m > 0:
            ab[diff, co : co + 2 * m : 2] = val * g[:m]
    return ab


def _pin_rows(ab: np.ndarray, n0: int) -> np.ndarray:
    """Make the first 2*n0 rows identity rows (pinned unknowns)."""
    for diff in range(1, ab.shape[0]):
        ab[diff, : max(0, 2 * n0 - diff)] = 0.0
    return ab


def init_length(loop: KnownLoop, model: HammersteinModel) -> int:
    """Samples needed so that every past value the recursions use at t = n0 is measured."""
    return max(loop.den.size, loop.num.size, loop.num_r.size, model.A.size, model.Bd.size) - 1


def _solve(ab: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    x, info = dtbtrs(ab, rhs, uplo="L", diag="U")  # unit diagonal: C and A are monic
    if info != 0:
        raise IdentificationError(f"singular closed-loop Jacobian (dtbtrs info={info})")
    return x


def _eval_static(model: HammersteinModel, loop: KnownLoop, v: np.ndarray, u_add: np.ndarray, u0: float):
    u = u0 + v + u_add
    w = loop.f0(u)
    R, dR = model.basis.rho_drho_fast(w)
    h = R @ model.mu
    g = (dR @ model.mu) * loop.df0(u)
    return u, w, h, g


def simulate(
    model: HammersteinModel,
    loop: KnownLoop,
    r: np.ndarray,
    u_add: np.ndarray | None = None,
    warm: Trajectory | None = None,
    guess: tuple[np.ndarray, np.ndarray] | None = None,
    u0: float | None = None,
    init: tuple[np.ndarray, ...] | None = None,
    tol: float = 1e-10,
    max_newton: int = 25,
    fallback: bool = True,
) -> Trajectory:
    """Closed-loop simulation of M(eta, mu) (3.11): u_hat = u0 + K(r - y_hat) + u_add with K and G
    at rest at t = 0 (u0 defaults to the model's operating point u_bar), by Newton's
    method on the whole record (banded triangular solves). ``warm`` seeds Newton with a nearby
    trajectory, or ``guess`` = (v, y) directly (e.g. warm + first-order sensitivity prediction).
    ``init`` = (v_meas, y_start[, y_ctrl]) pins the first n0 = len(v_meas) samples: v to the
    measured controller output, y_hat to ``y_start`` (the measured output, or an estimate of the
    noise-free one, see :func:`estimate_start`), while the controller recursion sees ``y_ctrl``
    (default y_start; the measured y, which is what the real controller saw). The predictor then
    starts from the measured state instead of rest (records that do not start in steady state,
    e.g. online windows); after n0 it follows (3.11) from that history. If Newton fails from rest
    (no ``warm``/``guess``) and ``fallback``, it is restarted from the explicit per-sample recursion.
    ``ok`` is False if Newton did not converge or the loop diverged."""
    r = np.asarray(r, dtype=float)
    n = r.size
    ua = np.zeros(n) if u_add is None else np.asarray(u_add, dtype=float)
    uoff = model.u_bar if u0 is None else float(u0)
    order = _ordering(loop, model.td, model.b[0])
    if guess is not None and guess[0].size == n:
        v, y = np.array(guess[0], dtype=float), np.array(guess[1], dtype=float)
    elif warm is not None and warm.y.size == n:
        v, y = warm.v.copy(), warm.y.copy()
    else:
        v, y = np.zeros(n), np.zeros(n)
    n0 = 0
    if init is not None:
        v_in, y_in = np.asarray(init[0], dtype=float), np.asarray(init[1], dtype=float)
        y_c = np.asarray(init[2], dtype=float) if len(init) > 2 else y_in
        n0 = int(v_in.size)
        if y_in.size != n0 or y_c.size != n0 or n0 > n or not all(np.all(np.isfinite(a)) for a in (v_in, y_in, y_c)):
            raise IdentificationError("init must be finite arrays of equal length <= N")
        v[:n0], y[:n0] = v_in, y_in
    pins = (v_in, y_in, y_c) if n0 else None
    tr = _newton(model, loop, r, ua, uoff, order, v, y, pins, tol, max_newton)
    if not tr.ok and fallback and guess is None and warm is None:
        # Cold start failed: from rest, Newton's first linearisations can be far from a strongly
        # nonlinear trajectory (a fouled valve's non-monotone delta) and its steps blow up although
        # the recursion (3.11) itself is well behaved. The explicit per-sample recursion is exact
        # for this causal loop; Newton from it converges at once (and builds the Jacobian band).
        try:
            with np.errstate(all="ignore"):
                v_r, y_r = _recursion(model, loop, r, ua, uoff, pins)
        except (OverflowError, ValueError, ZeroDivisionError):  # scalar arithmetic on a diverging loop
            v_r = y_r = np.full(1, np.nan)
        if np.all(np.isfinite(v_r)) and np.all(np.isfinite(y_r)):
            tr2 = _newton(model, loop, r, ua, uoff, order, v_r, y_r, pins, tol, max_newton)
            tr = replace(tr2, newton_steps=tr.newton_steps + tr2.newton_steps)
    return tr


def _recursion(model: HammersteinModel, loop: KnownLoop, r: np.ndarray, ua: np.ndarray, uoff: float,
               pins: tuple | None) -> tuple[np.ndarray, np.ndarray]:
    """(v, y) of (3.11) by the explicit per-sample recursion (scalar arithmetic; the start Newton is
    polished from when it fails from rest). Pinned samples as in :func:`simulate`."""
    n = r.size
    C, D, A, Bd = (list(map(float, x)) for x in (loop.den, loop.num, model.A, model.Bd))
    cen, mu = list(map(float, model.basis.centers)), list(map(float, model.mu))
    s2 = float(model.basis.sigma) ** 2
    v, y, h, e = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
    n0 = 0 if pins is None else int(pins[0].size)
    f0 = loop.f0
    vy_first = loop.strictly_proper

    def hval(t: int) -> float:
        w = float(np.asarray(f0(np.array([uoff + v[t] + float(ua[t])])), dtype=float).ravel()[0])
        return sum(m * math.exp(-((w - c) ** 2) / s2) for c, m in zip(cen, mu))

    for t in range(n):
        if t < n0:
            v[t], y[t] = float(pins[0][t]), float(pins[1][t])
            h[t] = hval(t)
            e[t] = float(r[t]) - float(pins[2][t])
            continue
        for part in ("v", "y") if vy_first else ("y", "v"):
            if part == "v":
                v[t] = (sum(D[k] * e[t - k] for k in range(min(len(D), t + 1)))
                        - sum(C[i] * v[t - i] for i in range(1, min(len(C), t + 1))))
                h[t] = hval(t)
            else:
                y[t] = (sum(Bd[j] * h[t - j] for j in range(min(len(Bd), t + 1)))
                        - sum(A[i] * y[t - i] for i in range(1, min(len(A), t + 1))))
                e[t] = float(r[t]) - y[t]
        if not (math.isfinite(y[t]) and abs(y[t]) < 1e12):
            return np.full(n, np.nan), np.full(n, np.nan)
    return np.array(v), np.array(y)


def _newton(model: HammersteinModel, loop: KnownLoop, r: np.ndarray, ua: np.ndarray, uoff: float,
            order: tuple[int, int], v: np.ndarray, y: np.ndarray, pins: tuple | None, tol: float,
            max_newton: int) -> Trajectory:
    """Newton's method on the interleaved closed-loop residual from (v, y) (see :func:`simulate`)."""
    n = r.size
    ov, oy = order
    n0 = 0 if pins is None else int(pins[0].size)
    if n0:
        v_in, y_in, y_c = pins
    C, D, A, Bd = loop.den, loop.num, model.A, model.Bd
    scale = 1.0 + float(np.max(np.abs(r))) + float(np.max(np.abs(ua)))
    ab, slots = _band_static(model, loop, n, order)
    if n0:  # the controller sees y_ctrl, not the unknowns, at the pinned samples
        for k in range(1, D.size):
            if D[k] != 0.0:
                ab[2 * k + ov - oy, oy : 2 * n0 : 2] = 0.0
    ok = False
    steps = 0
    grow, prev_norm = 0, np.inf
    F = np.empty(2 * n)
    with np.errstate(all="ignore"):
        for steps in range(1, max_newton + 1):
            u, w, h, g = _eval_static(model, loop, v, ua, uoff)
            if n0:
                yb = y.copy()
                yb[:n0] = y_c
                F[ov::2] = fir(C, v) - loop.error_part(r, yb)
            else:
                F[ov::2] = fir(C, v) - loop.error_part(r, y)
            F[oy::2] = fir(A, y) - fir(Bd, h)
            if n0:
                F[ov : 2 * n0 : 2] = v[:n0] - v_in
                F[oy : 2 * n0 : 2] = y[:n0] - y_in
            if not np.all(np.isfinite(F)):
                break
            _band_set_gain(ab, slots, g)
            if n0:
                _pin_rows(ab, n0)
            lim = tol * (scale + np.max(np.abs(y)) + np.max(np.abs(v)))
            if np.max(np.abs(F)) <= lim:  # converged at this iterate: band and signals are current
                ok = True
                break
            dz = _solve(ab, -F[:, None])[:, 0]
            v += dz[ov::2]
            y += dz[oy::2]
            if not (np.all(np.isfinite(v)) and np.all(np.isfinite(y))) or np.max(np.abs(y)) > 1e6 * scale:
                break
            step_norm = float(np.max(np.abs(dz)))
            grow = grow + 1 if step_norm > prev_norm else 0
            if grow >= 3:  # Newton diverging: the candidate loop is not well posed
                break
            prev_norm = step_norm
    if not ok:
        u = w = h = g = np.full(n, np.nan)
        ab = np.zeros((0, 0))
    return Trajectory(y=y, v=v, u=u, w=w, h=h, g=g, newton_steps=steps, ok=ok, band=ab, order_vy=order, n_init=n0)


def simulate_reference(
    model: HammersteinModel,
    loop: KnownLoop,
    r: np.ndarray,
    u_add: np.ndarray | None = None,
    u0: float | None = None,
    init: tuple[np.ndarray, ...] | None = None,
    with_v: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Plain per-sample recursion of (3.11): the reference the fast path is tested against, and
    the start :func:`simulate` falls back to when Newton fails from rest. Returns y_hat (and v
    first, ``with_v``)."""
    r = np.asarray(r, dtype=float)
    n = r.size
    ua = np.zeros(n) if u_add is None else np.asarray(u_add, dtype=float)
    C, D, Dr, A, Bd = loop.den, loop.num, loop.num_r, model.A, model.Bd
    v, y, h, ys = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)   # ys: the y the controller sees
    vy_first = _ordering(loop, model.td, model.b[0]) == (0, 1)
    uoff = model.u_bar if u0 is None else float(u0)

    def step_v(t: int) -> None:
        acc = sum(Dr[k] * r[t - k] for k in range(Dr.size) if t - k >= 0)
        acc -= sum(D[k] * ys[t - k] for k in range(D.size) if t - k >= 0)
        acc -= sum(C[i] * v[t - i] for i in range(1, C.size) if t - i >= 0)
        v[t] = acc
        u = uoff + v[t] + ua[t]
        h[t] = float(model.basis.delta(loop.f0(np.array([u])), model.mu)[0])

    def step_y(t: int) -> None:
        acc = sum(Bd[j] * h[t - j] for j in range(Bd.size) if t - j >= 0)
        acc -= sum(A[i] * y[t - i] for i in range(1, A.size) if t - i >= 0)
        y[t] = acc
        ys[t] = y[t]

    n0 = 0 if init is None else len(init[0])
    for t in range(n0):
        v[t], y[t] = init[0][t], init[1][t]
        h[t] = float(model.basis.delta(loop.f0(np.array([uoff + v[t] + ua[t]])), model.mu)[0])
        ys[t] = init[2][t] if len(init) > 2 else y[t]
    for t in range(n0, n):
        if vy_first:   # D[0] == 0: v(t) does not need y(t)
            step_v(t)
            step_y(t)
        else:
            step_y(t)
            step_v(t)
    return (v, y) if with_v else y


def sensitivities(
    model: HammersteinModel, traj: Trajectory, r: np.ndarray, which: str, with_v: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Closed-loop prediction gradients d y_hat / d p (N x n_p), Lemma 1 (3.29)-(3.31) for
    ``which='mu'`` (columns mu_1..mu_M) and Lemma 2 for ``which='eta'`` (a_1..a_na, b_0..b_nb);
    ``which='init'``: with respect to the pinned start values y_start (n_init columns).
    Not yet divided by sqrt(N). ``with_v`` also returns d v / d p (controller-output sensitivity)."""
    if not traj.ok:
        raise IdentificationError("sensitivities need a converged closed-loop trajectory")
    n = traj.y.size
    ov, oy = traj.order_vy
    if which == "mu":
        R = model.basis.rho(traj.w)
        src = fir(model.Bd, R)
    elif which == "eta":
        cols = []
        for i in range(1, model.n_a + 1):
            cols.append(-np.concatenate([np.zeros(i), traj.y[: n - i]]))
        for j in range(model.n_b + 1):
            lag = model.td + j
            cols.append(np.concatenate([np.zeros(lag), traj.h[: n - lag]]))
        src = np.column_stack(cols)
    elif which == "init":
        src = None
    else:
        raise ValueError("which must be 'mu', 'eta' or 'init'")
    if src is None:
        n0 = traj.n_init
        rhs = np.zeros((2 * n, n0), order="F")
        rhs[2 * np.arange(n0) + oy, np.arange(n0)] = 1.0  # F_y(t) = y(t) - y_start(t)
    else:
        rhs = np.zeros((2 * n, src.shape[1]), order="F")
        rhs[oy::2] = src
        rhs[: 2 * traj.n_init] = 0.0  # pinned samples do not depend on the model parameters
    dz = _solve(traj.band, rhs)
    if with_v:
        return dz[oy::2], dz[ov::2]
    return dz[oy::2]


def cost(y: np.ndarray, y_hat: np.ndarray, start: int = 0) -> float:
    """V^N = 1/(2N) sum eps^2 (3.21) over t >= start; +inf for a failed simulation."""
    e = (np.asarray(y, dtype=float) - np.asarray(y_hat, dtype=float))[start:]
    if not np.all(np.isfinite(e)):
        return float("inf")
    return float(0.5 * np.mean(e**2))


def predict(
    model: HammersteinModel,
    loop: KnownLoop,
    data: ClosedLoopData,
    check_grid: bool = True,
    n_init: int | None = None,
    estimate_init: bool = True,
    grid_tolerance: float = 0.5,
    outside_fraction: float = 0.01,
) -> Trajectory:
    """Closed-loop prediction of a (validation) record, started from its first ``n_init``
    measured samples (default :func:`init_length`; 0 = from rest), with the start values of
    y_hat estimated by least squares (``estimate_init``, see :func:`estimate_start`) or taken as
    measured. Score it with ``cost(data.y, traj.y)``.

    With ``check_grid``, raises IdentificationError if f0 of the measured u leaves the model's basis grid
    (`grid_reach`), and if the loop diverges."""
    if check_grid:
        grid_reach(model.basis, loop.f0(data.u), grid_tolerance, outside_fraction)
    n0 = init_length(loop, model) if n_init is None else int(n_init)
    if n0 > 0 and estimate_init:
        traj = estimate_start(model, loop, data, n0)
    else:
        init = data.initial_samples(n0) if n0 > 0 else None
        traj = simulate(model, loop, data.r, data.u_add, u0=data.u0, init=init)
    if not traj.ok:
        raise IdentificationError("closed-loop simulation of the model did not converge")
    return traj


def grid_reach(basis: RBFBasis, w: np.ndarray, tolerance: float = 0.5, outside_fraction: float = 0.01) -> None:
    """IdentificationError unless the flow areas ``w`` stay on the basis grid: every one finite and within
    ``tolerance`` + 1 spacings of the end nodes, and at most ``outside_fraction`` of them past ``tolerance``
    spacings. With sigma = h the Gaussian basis is still well determined half a spacing past its end nodes;
    the grid spans the identification data's 1 %..99 % excited quantiles (`HammersteinConfig.excited_quantiles`),
    so a validation record of the same experiment has about that share of samples near or past its ends, and
    a window is not refused for a handful of them."""
    pad, far = float(tolerance) * basis.spacing, (float(tolerance) + 1.0) * basis.spacing
    lo, hi = basis.lo, basis.hi
    n_out = int(np.sum(~((w >= lo - pad) & (w <= hi + pad))))
    n_far = int(np.sum(~((w >= lo - far) & (w <= hi + far))))
    if n_far or n_out > outside_fraction * w.size:
        raise IdentificationError(
            f"f0(u) spans [{np.nanmin(w):.4g}, {np.nanmax(w):.4g}] ({n_out} samples outside), outside the model grid "
            f"[{lo:.4g}, {hi:.4g}] +- {tolerance:g} spacing (at most {100 * outside_fraction:g} % of the samples "
            f"there, none past {tolerance + 1.0:g} spacings)")


def estimate_start(model: HammersteinModel, loop: KnownLoop, data: ClosedLoopData, n0: int, iters: int = 3) -> Trajectory:
    """Closed-loop prediction pinned to the first n0 samples, with the start values of y_hat
    estimated by Gauss-Newton on V^N (the measured ones carry the sensor noise, which the
    closed loop would otherwise propagate as a slow transient)."""
    v_m, y_m = data.initial_samples(n0)
    p = y_m.copy()
    traj = simulate(model, loop, data.r, data.u_add, u0=data.u0, init=(v_m, p, y_m))
    for _ in range(iters):
        if not traj.ok:
            break
        S = sensitivities(model, traj, data.r, "init")
        dp, *_ = np.linalg.lstsq(S, data.y - traj.y, rcond=None)
        cand = simulate(model, loop, data.r, data.u_add, u0=data.u0, init=(v_m, p + dp, y_m), warm=traj)
        if not cand.ok or cost(data.y, cand.y) >= cost(data.y, traj.y):
            break
        p, traj = p + dp, cand
    return traj
