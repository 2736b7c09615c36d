"""COBRA: covariance-based realization of the generalized plant (dissertation 5.2.2, (5.11)-(5.24)).

Given scaled inputs eta (N, n_eta), outputs nu (N, n_nu) and an instrument xi (N, n_xi) correlated
with eta and uncorrelated with the noise (default xi = eta, i.e. the known excitation signals, which
is right for the closed-loop turbine because w = Omega_d and u = additive controller-output
excitation are both exogenous):

1. cross-covariances R_eta_xi(tau), R_nu_xi(tau), tau in [tau_q, tau_r]          (5.11), (5.12)
   computed for all lags at once by one zero-padded FFT (no lag loops), summed over the time range
   common to all lags so that (5.14) holds exactly for the sample covariances (see cross_covariance);
2. block-Hankel covariance matrices with i block rows and j = L - i block columns, L = tau_r-tau_q+1
   (5.15); R_eta_xi^+ with one extra block row; the lag-shifted bar-R_nu_xi                  (5.20);
3. projection onto the orthogonal complement of the row space of R_eta_xi^+                 (5.21);
4. SVD of the projected R_nu_xi                                                            (5.22);
   Gamma_i = U_1 Sigma_1^{1/2}                                                              (5.23);
   A = Sigma_1^{-1/2} U_1^T barR_nu_xi Pi V_1 Sigma_1^{-1/2}                                 (5.24);
   C = first n_nu rows of Gamma_i;
5. B, D (and the state cross-covariance R_x_xi(tau_q)) by linear least squares.  Method chosen:
   every instrument column c gives one "experiment" in which the lag sequence R_eta_xi(.)[:, c] is
   the input and R_nu_xi(.)[:, c] the output of the same (A, B, C, D), by (5.14):
       R_nu_xi(tau) = C A^(tau-tau_q) R_x_xi(tau_q)[:, c]
                      + sum_{k=tau_q}^{tau-1} C A^(tau-1-k) B R_eta_xi(k)[:, c] + D R_eta_xi(tau)[:, c],
   which is linear in (R_x_xi(tau_q), vec B, vec D); it is solved over all lags of the window and all
   instrument columns in one `lstsq` (bd="covariance").  bd="time" solves the same regression on the
   time-domain identification data (one experiment, unknown x(0)) instead.
   **When the covariance domain cannot separate B from R_x_xi(tau_q):** the free response C A^k x(tau_q)
   and the response to an input covariance at the first lag, C A^(k-1) B R_eta_xi(tau_q), span the same
   directions, so B is determined only if the free response is seen on its own over at least n lags
   (the observability index is <= n) before the input covariance concentrates.  `bd_window_ok` tests
   tau_q <= tau_peak - n, tau_peak the lag where |R_eta_xi(tau)| peaks (0 for the instrument xi = eta,
   whose autocovariance peaks at lag 0: a window starting at 0 fails).  bd="covariance" refuses such a window with that
   reason; bd="auto" (default) then uses the time-domain regression, which is consistent in N for
   exogenous eta (tested); ``CobraResult.bd_used`` says which one ran.
6. Order: `realize` takes it as given; ``gt_ident.cobra.order.cobra`` with ``order=None`` chooses it from the
   singular values (5.22), which every `CobraResult` keeps (``singular_values``, also for the plot).

Arrays are (N, channels); an input with fewer rows than columns is refused as "transposed?".

All arrays are time-major (N, channels).  Bad data raise `CobraError` (a ValueError), never a model.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.fft
from gt_ident.cobra.errors import CobraError

Array = np.ndarray


@dataclass(frozen=True)
class CobraResult:
    """Realization (A, B, C, D) from eta to nu plus the diagnostics used to choose order and window."""

    A: Array
    B: Array
    C: Array
    D: Array
    dt: float
    order: int
    lag_window: tuple[int, int]
    block_rows: int
    singular_values: Array
    bd_used: str = "covariance"

    @property
    def system(self) -> control.StateSpace:
        return control.ss(self.A, self.B, self.C, self.D, self.dt)

    @property
    def max_abs_eig(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.A))))

    @property
    def stable(self) -> bool:
        return self.max_abs_eig < 1.0


# ----------------------------------------------------------------------------------- checks
def _as_2d(x: Array, name: str) -> Array:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise CobraError(f"{name} must be a non-empty (N, channels) array, got shape {np.shape(x)}")
    if a.shape[0] < a.shape[1]:
        raise CobraError(f"{name} has shape {a.shape}: fewer samples than channels - transposed? "
                         "pass (N, channels), time along the first axis")
    if not np.all(np.isfinite(a)):
        raise CobraError(f"{name} contains NaN or Inf; split the record at the gap instead")
    return a


def common_range(n_samples: int, lag_window: tuple[int, int]) -> tuple[int, int]:
    """First sample t0 and length M of the time range shared by every lag of the window:
    t in [max(0, -tau_q), N - 1 - max(0, tau_r)]."""
    tq, tr = lag_window
    t0 = max(0, -tq)
    return t0, n_samples - max(0, tr) - t0


def check_window(n_samples: int, lag_window: tuple[int, int]) -> tuple[int, int]:
    """Validate [tau_q, tau_r]: tau_q < tau_r, and the common summation range M (see
    `cross_covariance`) must hold at least max(50, L/2) samples, L = tau_r - tau_q + 1; otherwise
    the covariance estimates are too noisy to be worth a model."""
    tq, tr = (int(v) for v in lag_window)
    if tr <= tq:
        raise CobraError(f"lag window needs tau_q < tau_r, got [{tq}, {tr}]")
    _, m = common_range(n_samples, (tq, tr))
    need = max(50, (tr - tq + 1 + 1) // 2)
    if m < need:
        raise CobraError(f"too few samples for lag window [{tq}, {tr}]: N={n_samples} leaves {m} "
                         f"samples common to all lags, need >= {need}")
    return tq, tr


# ----------------------------------------------------------------------- covariances, Hankels
def cross_covariance(a: Array, b: Array, tau_q: int, tau_r: int, common: bool = True) -> Array:
    """R_ab(tau) = 1/M sum_t a(t+tau) b(t)^T for tau = tau_q..tau_r  ((5.11), (5.12)); shape (L, n_a, n_b).

    common=True (used by `cobra`): the sum runs over the same range t in [t0, t0+M) for every lag
    (`common_range`), so the sample covariances satisfy the state relations (5.14) exactly for
    noise-free data.  common=False: the textbook biased estimate 1/N sum_{t=0}^{N-tau-1} of (5.11),
    whose edge terms break (5.14) by O(|tau|/N).  Computed for all lags by one zero-padded real FFT
    (length >= 2N-1, so no circular wrap).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = a.shape[0]
    if b.shape[0] != n:
        raise CobraError(f"signals must have equal length, got {a.shape[0]} and {b.shape[0]}")
    if max(abs(tau_q), abs(tau_r)) >= n:
        raise CobraError(f"lags [{tau_q}, {tau_r}] exceed the record length {n}")
    norm = n
    if common:
        t0, m = common_range(n, (tau_q, tau_r))
        if m < 1:
            raise CobraError(f"no samples common to all lags [{tau_q}, {tau_r}] for N={n}")
        bm = np.zeros_like(b)
        bm[t0:t0 + m] = b[t0:t0 + m]
        b, norm = bm, m
    nfft = scipy.fft.next_fast_len(2 * n - 1, real=True)
    fa = scipy.fft.rfft(a, nfft, axis=0)
    fb = scipy.fft.rfft(b, nfft, axis=0)
    spec = fa[:, :, None] * np.conj(fb[:, None, :])
    r = scipy.fft.irfft(spec, nfft, axis=0)
    lags = np.arange(tau_q, tau_r + 1) % nfft
    return r[lags] / norm


def covariance_hankel(cov: Array, rows: int, cols: int, first: int = 0) -> Array:
    """Block Hankel (5.15): block (r, c) = cov[first + r + c]; cov has shape (L, n_a, n_b)."""
    if first + rows + cols - 1 > cov.shape[0]:
        raise CobraError("covariance sequence too short for the requested Hankel size")
    idx = first + np.arange(rows)[:, None] + np.arange(cols)[None, :]
    blocks = cov[idx]                                 # (rows, cols, n_a, n_b)
    na, nb = cov.shape[1], cov.shape[2]
    return blocks.transpose(0, 2, 1, 3).reshape(rows * na, cols * nb)


# ------------------------------------------------------------------------------------ B, D
def _bd_regression(A: Array, C: Array, u: Array, y: Array, feedthrough: bool) -> tuple[Array, Array]:
    """Least squares for B, D (and one initial state per experiment) with A, C fixed.

    u: (E, L, m), y: (E, L, p).  Model x_e(t+1) = A x_e(t) + B u_e(t), y_e = C x_e + D u_e.
    """
    E, L, m = u.shape
    p = y.shape[2]
    n = A.shape[0]
    eye = np.eye(n)
    # M_e(t) = sum_{k<t} A^{t-1-k} (u_e(k)^T kron I_n): state response to vec(B), column-major vec.
    M = np.zeros((E, n, m * n))
    CM = np.empty((E, L, p, m * n))
    CAt = np.empty((L, p, n))
    Apow = np.eye(n)
    kron = np.einsum("etb,ac->etabc", u, eye).reshape(E, L, n, m * n)
    for t in range(L):
        CM[:, t] = np.einsum("pn,enk->epk", C, M)
        CAt[t] = C @ Apow
        M = np.einsum("nk,ekj->enj", A, M) + kron[:, t]
        Apow = A @ Apow
    blocks = [np.zeros((E, L, p, E * n))]
    for e in range(E):
        blocks[0][e, :, :, e * n:(e + 1) * n] = CAt
    blocks.append(CM)
    if feedthrough:
        blocks.append(np.einsum("etb,pq->etpbq", u, np.eye(p)).reshape(E, L, p, m * p))
    phi = np.concatenate(blocks, axis=3).reshape(E * L * p, -1)
    theta, *_ = np.linalg.lstsq(phi, y.reshape(-1), rcond=None)
    nb = E * n
    B = theta[nb:nb + n * m].reshape(m, n).T
    D = theta[nb + n * m:].reshape(m, p).T if feedthrough else np.zeros((p, m))
    return B, D


def choose_order(sv: Array, n_max: int) -> int:
    """Order at the largest gap log(s_k / s_{k+1}), 1 <= k <= n_max (s below 1e-12 s_1 taken as
    1e-12 s_1): the rule `gt_ident.subspace` uses for the SSI singular values, applied to (5.22)."""
    sv = np.asarray(sv, dtype=float)
    k = min(int(n_max), sv.size - 1)
    if sv.size == 0 or sv[0] <= 0 or k < 1:
        return 1
    s = np.maximum(sv[: k + 1], 1e-12 * sv[0])
    return int(np.argmax(np.log(s[:-1] / s[1:])) + 1)


def order_cap(s: Array, nu: Array, i: int) -> int:
    """Largest order considered automatically: k <= 2i - 1 and below the numerical rank r of (5.22) (1e-10 s_1);
    when r reaches the structural rank i * rank(nu) (dependent outputs) the drop at r is not an order gap."""
    nu_c = nu - nu.mean(axis=0)
    sv_nu = np.linalg.svd(nu_c, compute_uv=False)
    n_struct = i * int(np.sum(sv_nu > 1e-10 * max(sv_nu[0], 1e-300)))
    r = int(np.sum(s > 1e-10 * s[0]))
    return max(1, min(2 * i - 1, r if r < n_struct else n_struct - 1))


def peak_input_lag(r_eta: Array, tau_q: int) -> int:
    """Lag of the window at which |R_eta_xi(tau)| (Frobenius norm over channels) is largest."""
    return int(tau_q + np.argmax((r_eta ** 2).sum(axis=(1, 2))))


def bd_window_ok(r_eta: Array, tau_q: int, order: int) -> tuple[bool, str]:
    """Can the covariance-domain regression separate B from R_x_xi(tau_q)?  (see the module docstring)"""
    tp = peak_input_lag(r_eta, tau_q)
    if tau_q <= tp - order:
        return True, ""
    return False, (f"lag window starts at tau_q = {tau_q} but R_eta_xi peaks at lag {tp}: B cannot be separated "
                   f"from the state covariance R_x_xi(tau_q) in the covariance domain (needs tau_q <= {tp - order}"
                   " = peak lag - n); use bd='time' or 'auto', or a window starting earlier")


# ------------------------------------------------------------------------------------- core
def checked_inputs(eta: Array, nu: Array, xi: Array | None, lag_window: tuple[int, int], bd: str,
                   order: int | None) -> tuple[Array, Array, Array, tuple[int, int]]:
    """(eta, nu, xi, window) as (N, channels) float arrays (xi is eta itself when None) and the checked
    [tau_q, tau_r]; raises CobraError for NaN/Inf, (channels, N) input, unequal lengths, an unknown ``bd``,
    an order that is neither a positive integer nor None, and too few samples for the window."""
    eta = _as_2d(eta, "eta")
    nu = _as_2d(nu, "nu")
    xi = eta if xi is None else _as_2d(xi, "xi")
    n_s = eta.shape[0]
    if nu.shape[0] != n_s or xi.shape[0] != n_s:
        raise CobraError(f"eta, nu, xi lengths differ: {eta.shape[0]}, {nu.shape[0]}, {xi.shape[0]}")
    if bd not in ("covariance", "time", "auto"):
        raise CobraError(f"bd must be 'covariance', 'time' or 'auto', got {bd!r}")
    if order is not None and (isinstance(order, bool) or not float(order).is_integer() or order < 1):
        raise CobraError(f"order must be a positive integer or None, got {order!r}")
    return eta, nu, xi, check_window(n_s, lag_window)


@dataclass(frozen=True)
class RealizeSettings:
    """What a realization takes besides the data, the instrument and the order: the lag window [tq, tr] of the
    covariances (5.11), the block rows i of the Hankels (5.15), the sample time, whether G has a feedthrough D,
    and how B, D are estimated (``bd``: "auto", "covariance" or "time"; see `realize`)."""

    lag_window: tuple[int, int] = (-100, 100)
    block_rows: int = 10
    dt: float = 1.0
    feedthrough: bool = True
    bd: str = "auto"


def realize(eta: Array, nu: Array, order: int, xi: Array | None = None,
            settings: RealizeSettings = RealizeSettings()) -> CobraResult:
    """COBRA realization of nu = G eta (5.10) at the given order by (5.11)-(5.24); see the module docstring.

    ``feedthrough=False`` fixes D = 0 (strictly proper G: right when y(k) is sampled before u(k), w(k) act); this
    satisfies Assumption 7 but makes D12 = 0 and D21 = 0, so Assumption 9 holds only for a design plant with a
    control penalty and measurement noise added (`GeneralizedPlant.h2_assumptions`, gt_control's weights).
    Raises CobraError for the input errors of `checked_inputs`, a missing order, an unexcited input
    channel or an instrument not correlated with eta, outputs not correlated with the instrument, an order
    larger than the rank of the projected covariance Hankel, and bd="covariance" on a window where the
    covariance domain cannot determine B (`bd_window_ok`).
    """
    block_rows, dt, feedthrough, bd = settings.block_rows, settings.dt, settings.feedthrough, settings.bd
    eta, nu, xi, (tq, tr) = checked_inputs(eta, nu, xi, settings.lag_window, bd, order)
    if order is None:
        raise CobraError("realize needs an order; gt_ident.cobra.cobra with order=None chooses one")
    n_s = eta.shape[0]
    n_eta, n_nu, n_xi = eta.shape[1], nu.shape[1], xi.shape[1]
    i = int(block_rows)
    n_lags = tr - tq + 1
    j = n_lags - i
    n_chk = int(order)
    if i * n_nu <= n_chk or i < 2:
        raise CobraError(f"block_rows={i} too small for order {order} with {n_nu} outputs")
    if j * n_xi < n_eta * (i + 1) + n_chk:
        raise CobraError(f"lag window [{tq}, {tr}] too short for block_rows={i}, order={order}")

    t0, m = common_range(n_s, (tq, tr))
    xi_c = xi - xi[t0:t0 + m].mean(axis=0)
    dead = np.flatnonzero(np.abs(xi_c).max(axis=0) <= 1e-12 * (1.0 + np.abs(xi).max(axis=0)))
    if dead.size:
        raise CobraError(f"instrument channel(s) {dead.tolist()} are constant: no excitation")
    r_eta = cross_covariance(eta, xi_c, tq, tr)       # (L, n_eta, n_xi)
    r_nu = cross_covariance(nu, xi_c, tq, tr)         # (L, n_nu, n_xi)

    # each input channel must be correlated with the instrument over the window
    e_in = np.sqrt((r_eta ** 2).sum(axis=(0, 2)))
    ref = np.std(eta, axis=0) * np.sqrt((xi_c ** 2).mean(axis=0)).max()
    weak = np.flatnonzero(e_in <= 1e-3 * np.maximum(ref, 1e-300))
    if weak.size:
        raise CobraError(f"input channel(s) {weak.tolist()} of eta not excited / not correlated with the instrument")

    h_eta_p = covariance_hankel(r_eta, i + 1, j)      # R_eta_xi^+
    h_nu = covariance_hankel(r_nu, i, j)              # R_nu_xi (5.15)
    h_nu_bar = covariance_hankel(r_nu, i, j, first=1)  # lag-shifted
    _, s_in, vt_in = np.linalg.svd(h_eta_p, full_matrices=False)
    if s_in[-1] <= 1e-8 * s_in[0]:
        raise CobraError("R_eta_xi^+ is rank deficient: the instrument does not excite all inputs over the window")
    # (5.21): X Pi = X - X V V^T with V the orthonormal row-space basis of R_eta_xi^+
    proj = lambda x: x - (x @ vt_in.T) @ vt_in  # noqa: E731
    p_nu, p_nu_bar = proj(h_nu), proj(h_nu_bar)
    u, s, vt = np.linalg.svd(p_nu, full_matrices=False)        # (5.22)
    if s[0] <= 1e-12 * max(np.abs(h_nu).max(), 1e-300) or s[0] == 0.0:
        raise CobraError("outputs carry no signal correlated with the instrument")
    order = int(order)
    if order > s.size or s[order - 1] <= 1e-10 * s[0]:
        raise CobraError(f"order {order} exceeds the numerical rank of the projected covariance Hankel")
    u1, s1, v1 = u[:, :order], s[:order], vt[:order].T
    s_half = np.sqrt(s1)
    gamma = u1 * s_half                                              # (5.23)
    A = (u1.T @ p_nu_bar @ v1) / s_half[:, None] / s_half[None, :]  # (5.24)
    C = gamma[:n_nu]

    used = bd
    if bd != "time":
        ok, why = bd_window_ok(r_eta, tq, order)
        if not ok and bd == "covariance":
            raise CobraError(why)
        used = "covariance" if ok else "time"
    if used == "covariance":
        B, D = _bd_regression(A, C, r_eta.transpose(2, 0, 1), r_nu.transpose(2, 0, 1), feedthrough)
    else:
        B, D = _bd_regression(A, C, eta[None], nu[None], feedthrough)
    return CobraResult(A=A, B=B, C=C, D=D, dt=float(dt), order=order, lag_window=(tq, tr),
                       block_rows=i, singular_values=s.copy(), bd_used=used)


# ------------------------------------------------------------------------------ validation
def simulate(system: control.StateSpace, eta: Array, x0: Array | None = None) -> Array:
    """Deterministic simulation nu_hat of `system` driven by eta (N, n_eta) from x0 (default 0)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C, system.D))
    eta = _as_2d(eta, "eta")
    n = A.shape[0]
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    bu = eta @ B.T
    xs = np.empty((eta.shape[0], n))
    for t in range(eta.shape[0]):
        xs[t] = x
        x = A @ x + bu[t]
    return xs @ C.T + eta @ D.T


def estimate_initial_state(system: control.StateSpace, eta: Array, nu: Array) -> Array:
    """Least-squares x0 so that simulate(system, eta, x0) matches nu (MATLAB `compare`-style)."""
    A, C = np.asarray(system.A, dtype=float), np.asarray(system.C, dtype=float)
    resid = _as_2d(nu, "nu") - simulate(system, eta)
    obs = np.empty((resid.shape[0], C.shape[0], A.shape[0]))
    m = C.copy()
    for t in range(resid.shape[0]):
        obs[t] = m
        m = m @ A
    x0, *_ = np.linalg.lstsq(obs.reshape(-1, A.shape[0]), resid.reshape(-1), rcond=None)
    return x0


def fit_percent(nu: Array, nu_hat: Array) -> Array:
    """Per channel 100 (1 - ||nu - nu_hat|| / ||nu - mean(nu)||); 100 is perfect, may be negative."""
    nu = _as_2d(nu, "nu")
    nu_hat = _as_2d(nu_hat, "nu_hat")
    den = np.linalg.norm(nu - nu.mean(axis=0), axis=0)
    den = np.where(den > 0, den, np.nan)
    return 100.0 * (1.0 - np.linalg.norm(nu - nu_hat, axis=0) / den)


def validation_fit(system: control.StateSpace, eta: Array, nu: Array,
                   eta_before: Array | None = None, x0: str = "zero") -> tuple[Array, Array]:
    """Fit (%) per output channel on (eta, nu) and the prediction nu_hat.

    If eta_before (the samples immediately preceding the validation segment, e.g. the identification
    half of one contiguous record) is given, the model runs from x=0 over [eta_before; eta] and only
    the validation part is scored, so no validation output is used to set the state.  Otherwise
    x0="zero" starts from 0 and x0="estimate" fits the initial state by least squares.
    """
    eta = _as_2d(eta, "eta")
    if eta_before is not None:
        full = np.vstack([_as_2d(eta_before, "eta_before"), eta])
        nu_hat = simulate(system, full)[-eta.shape[0]:]
    elif x0 == "estimate":
        nu_hat = simulate(system, eta, estimate_initial_state(system, eta, nu))
    elif x0 == "zero":
        nu_hat = simulate(system, eta)
    else:
        raise CobraError(f"x0 must be 'zero' or 'estimate', got {x0!r}")
    return fit_percent(nu, nu_hat), nu_hat
