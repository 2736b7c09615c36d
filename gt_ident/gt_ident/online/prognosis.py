"""Valve-health prognosis: the trend of ΔΨ over judged windows and when it will cross τ (no ROS).

Chapter 3 ends at a verdict per window; 3.6.4 notes that "successive batch estimates may be evaluated and
trended over time". This module does that for people who plan outages: from the judged windows of one
valve (each with its ΔΨ curve and the curve's standard deviation, `ValveHealth`) it fits a trend of

* ``max_abs``: max |ΔΨ| of each window (what the FAULT rule compares with τ), and
* ``located``: ΔΨ at the cell where the newest window has its maximum (sign turned so growth is positive),
  interpolated on each window's grid,

and gives the time the trend's mean crosses τ with an interval at ``level``, or says there is no significant
trend.

The model, per series, on one *segment* (the windows since the last cleaning):

* y_i = p(t_i) + b + e_i, p a polynomial in time (degree 2 when its curvature is positive and the segment
  has min_points + 2 windows, else degree 1; `PrognosisConfig.curvature_level`), e_i ~ N(0, s² (σ_i² + σ_0²)), σ_i the window's own
  standard deviation of ΔΨ at that cell (the band of (3.6.4) divided by its z; none below the segment's
  median), σ_0 the scatter between windows the band does not hold (Paule-Mandel: the smallest σ_0 ≥ 0 that
  makes the weighted residuals' mean square 1), s² the weighted residual mean square (Student t with n - p
  degrees of freedom), b the error of the reference every window was compared with: one offset of the
  whole series, its first-order std (`ValveHealth.std_reference`) inflated as the windows' band was, added
  to the level's variance (not to the rate's);
* the crossing interval is the set of times at which τ lies inside the trend's confidence band,
  {t : |p̂(t) - τ| ≤ q se(p̂(t))} (Fieller's interval for the linear case); whether there is a trend at all
  is the straight line's slope, significant at the same q (the more powerful test: "no significant trend"
  otherwise); the crossing and its interval come from the chosen degree.

Gaps (INVALID windows, outages) are simply absent: the series is over time, not over window number. A
controller redesign does not break the series: the carried reference (`valve_health.bridge_baseline`) keeps
ΔΨ on one scale. A cleaning is detected, not assumed: a window far below the segment's prediction (its
standardised prediction residual below ``-reset_z`` and back at least ``reset_fraction`` of the way to the
segment's lowest level), confirmed by the next window, starts a new segment at the first of the two.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from scipy import optimize, stats

from gt_ident.hammerstein import ValveHealth

__all__ = ["DAY_S", "JUDGED_VERDICTS", "MAX_HORIZON_DAYS", "Forecast", "HealthSample", "Prognosis", "PrognosisConfig", "prognose", "segment_starts",
           "urgency"]

DAY_S = 86400.0
#: Verdicts of the windows a trend is made of (`pipeline.Verdict` values).
JUDGED_VERDICTS = ("healthy", "fault")
#: The cleaning test compares a window with the trend of at most this many windows before it.
RESET_WINDOWS = 30
#: Furthest a crossing is looked for, past the last window [days] (an upper end beyond it is "unbounded").
MAX_HORIZON_DAYS = 3650.0


@dataclass(frozen=True)
class HealthSample:
    """One judged window for the trend: its time ``t`` [s] (window end, any epoch, the same for all), the
    ΔΨ curve on its cells ``v`` with the standard deviation ``std`` per cell, and τ."""

    t: float
    v: np.ndarray
    delta_psi: np.ndarray
    std: np.ndarray
    tau: float
    std_ref: np.ndarray | None = None     # the reference's part of std (common to the windows), None: unknown

    @staticmethod
    def from_health(t: float, h: ValveHealth) -> "HealthSample":
        ref = None if h.std_reference is None else np.asarray(h.std_reference, dtype=float)
        return HealthSample(float(t), np.asarray(h.v, dtype=float), np.asarray(h.delta_psi, dtype=float),
                            np.asarray(h.std, dtype=float), float(h.tau), ref)

    @staticmethod
    def of_window(t: float, verdict: str, h: ValveHealth | None) -> "HealthSample | None":
        """The trend's sample of a window ending at ``t`` [s], or None: only a window judged against its
        reference (verdict HEALTHY or FAULT, with its ΔΨ) is one; INVALID and NO_BASELINE windows are gaps."""
        if h is None or verdict not in JUDGED_VERDICTS:
            return None
        return HealthSample.from_health(t, h)

    @property
    def argmax(self) -> int:
        return int(np.argmax(np.abs(self.delta_psi)))

    @property
    def max_abs(self) -> float:
        return float(np.abs(self.delta_psi[self.argmax]))

    @property
    def max_std(self) -> float:
        return float(self.std[self.argmax])

    def ref_std_at(self, v: float) -> float:
        """The reference's std at flow area ``v`` (0 when unknown or outside the grid)."""
        if self.std_ref is None or not (self.v[0] <= v <= self.v[-1]):
            return 0.0
        r = float(np.interp(v, self.v, self.std_ref))
        return r if math.isfinite(r) and r > 0 else 0.0

    def at(self, v: float) -> tuple[float, float]:
        """(ΔΨ, std) interpolated at flow area ``v``; NaN outside the window's grid."""
        if not (self.v[0] <= v <= self.v[-1]):
            return float("nan"), float("nan")
        return float(np.interp(v, self.v, self.delta_psi)), float(np.interp(v, self.v, self.std))

    def as_json(self) -> dict:
        doc = {"t": self.t, "v": self.v.tolist(), "delta_psi": self.delta_psi.tolist(), "std": self.std.tolist(),
               "tau": self.tau}
        if self.std_ref is not None:
            doc["std_ref"] = self.std_ref.tolist()
        return doc

    @staticmethod
    def from_json(doc: dict) -> "HealthSample":
        """A sample back from `as_json` (ValueError / KeyError / TypeError on a malformed one)."""
        v, d, s = (np.asarray(doc[k], dtype=float) for k in ("v", "delta_psi", "std"))
        t, tau = float(doc["t"]), float(doc["tau"])
        ok = (v.ndim == 1 and 1 <= v.size <= 100_000 and d.shape == v.shape == s.shape and math.isfinite(t)
              and math.isfinite(tau) and tau > 0 and np.all(np.isfinite(v)) and np.all(np.isfinite(d))
              and np.all(np.diff(v) > 0) and not np.any(s < 0))
        ref = np.asarray(doc["std_ref"], dtype=float) if doc.get("std_ref") is not None else None
        if ref is not None and (ref.shape != v.shape or not np.all(np.isfinite(ref)) or np.any(ref < 0)):
            ok = False
        if not ok:
            raise ValueError("not a valve-health sample (v, delta_psi, std of one shape, finite, v increasing)")
        return HealthSample(t, v, d, s, tau, ref)


@dataclass(frozen=True)
class PrognosisConfig:
    """``level`` of the crossing interval (two-sided), ``min_points`` judged windows a segment needs for a
    trend, ``reset_z`` / ``reset_fraction`` of the cleaning test (module docstring), ``accelerating``: allow a
    degree-2 trend once the segment has min_points + 2 windows, kept when its curvature is positive and
    significant at ``curvature_level`` (0: whenever it is positive), ``horizon_s``: a forecast whose interval
    starts within it is a warning.

    ``curvature_level`` 0 by default: on gt_sim's growing deposit max |ΔΨ| is slightly convex in time (the
    operating point moves towards the deposit as it grows), too little to be significant at half of τ but
    enough to put a straight line's crossing a day late with an interval that misses it (bench_prognosis,
    coverage at half of τ: 0.3 with the curvature kept at 95 %, 0.85 kept whenever positive). A negative
    curvature is not kept: a deposit does not shrink by itself, and a trend levelling off would put the
    crossing late, the unsafe side for planning."""

    level: float = 0.9
    min_points: int = 4
    reset_z: float = 4.0
    reset_fraction: float = 0.5
    accelerating: bool = True
    horizon_s: float = 14 * DAY_S
    curvature_level: float = 0.0

    def __post_init__(self) -> None:
        if not (0.5 <= self.level < 1.0):
            raise ValueError(f"PrognosisConfig.level must be in [0.5, 1), got {self.level}")
        if not (3 <= self.min_points <= 10_000):
            raise ValueError(f"PrognosisConfig.min_points must be in [3, 10000], got {self.min_points}")
        if not (math.isfinite(self.reset_z) and self.reset_z > 0):
            raise ValueError(f"PrognosisConfig.reset_z must be > 0, got {self.reset_z}")
        if not (0.0 < self.reset_fraction <= 1.0):
            raise ValueError(f"PrognosisConfig.reset_fraction must be in (0, 1], got {self.reset_fraction}")
        if not (0.0 <= self.curvature_level < 1.0):
            raise ValueError(f"PrognosisConfig.curvature_level must be in [0, 1), got {self.curvature_level}")
        if not (math.isfinite(self.horizon_s) and self.horizon_s >= 0):
            raise ValueError(f"PrognosisConfig.horizon_s must be >= 0, got {self.horizon_s}")


@dataclass(frozen=True)
class _Fit:
    coef: np.ndarray          # polynomial in x = (t - t_ref) / DAY_S, lowest degree first
    cov: np.ndarray           # covariance of coef (scaled by s²)
    q: float                  # two-sided t quantile at the level, n - p dof
    sigma0: float
    dof: int
    s2: float = 1.0           # weighted residual mean square

    def mean(self, x: np.ndarray) -> np.ndarray:
        return np.polynomial.polynomial.polyval(x, self.coef)

    def se(self, x: np.ndarray) -> np.ndarray:
        X = np.vander(np.atleast_1d(x), self.coef.size, increasing=True)
        return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", X, self.cov, X), 0.0))

    def rate(self, x: float) -> tuple[float, float]:
        """dp/dx at x and its standard error [per day]."""
        g = np.array([k * x ** (k - 1) if k else 0.0 for k in range(self.coef.size)])
        return float(g @ self.coef), float(math.sqrt(max(g @ self.cov @ g, 0.0)))


@dataclass(frozen=True)
class Forecast:
    """The trend of one series on the current segment.

    ``status``: "too_few" (fewer than min_points windows), "no_trend" (rate not significant at ``level``),
    "crossed" (the trend is at or above τ at the last window), "forecast". Times are in the samples' epoch
    [s]: ``crossing_t`` the point estimate, ``lower_t`` / ``upper_t`` the interval at ``level`` (``upper_t``
    inf when τ stays inside the band past MAX_HORIZON_DAYS); NaN where there is none. ``rate_per_day`` ± its
    standard error is the slope at the last window; ``sigma0`` the scatter between windows beyond their bands."""

    series: str
    status: str
    reason: str
    n: int
    t_first: float
    t_last: float
    tau: float
    level: float
    degree: int = 0
    rate_per_day: float = float("nan")
    rate_se_per_day: float = float("nan")
    crossing_t: float = float("nan")
    lower_t: float = float("nan")
    upper_t: float = float("nan")
    sigma0: float = float("nan")
    coef: tuple[float, ...] = ()
    cov: tuple[tuple[float, ...], ...] = ()
    q: float = float("nan")

    def cone_end(self, horizon_s: float) -> float:
        """Where a drawn cone ends [s]: the last window plus ``horizon_s``, or the crossing interval's upper
        end (the crossing when unbounded) if later, at most MAX_HORIZON_DAYS past the last window."""
        end = self.t_last + horizon_s
        if self.status == "forecast":
            end = max(end, self.upper_t if math.isfinite(self.upper_t) else self.crossing_t)
        return max(min(end, self.t_last + MAX_HORIZON_DAYS * DAY_S), self.t_first)

    def cone(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mean, lower, upper) of the trend's confidence band at times ``t`` [s] (NaN without a fit)."""
        t = np.asarray(t, dtype=float)
        if not self.coef:
            nan = np.full(t.shape, np.nan)
            return nan, nan, nan
        f = _Fit(np.array(self.coef), np.array(self.cov), self.q, self.sigma0, 0)
        x = (t - self.t_last) / DAY_S
        m, h = f.mean(x), self.q * f.se(x)
        return m, m - h, m + h


@dataclass(frozen=True)
class Prognosis:
    """Both series' forecasts on the current segment (since ``segment_start_t``), where ``located`` is
    (``located_v``), the cleanings detected (``resets``: start times of later segments), and a window that
    may be a cleaning waiting for the next one to confirm it (``pending_reset_t``, NaN if none)."""

    max_abs: Forecast
    located: Forecast
    located_v: float
    segment_start_t: float
    resets: tuple[float, ...] = ()
    pending_reset_t: float = float("nan")
    n_samples: int = 0
    outliers: tuple[float, ...] = field(default=())

    def warning(self, now: float, horizon_s: float) -> str:
        """Why the valve needs planning within ``horizon_s`` of ``now`` ("" if not): the lower end of the
        max |ΔΨ| crossing interval lies within it, or the trend already crossed τ."""
        f = self.max_abs
        if f.status == "crossed":
            return f"max |dPsi| trend crossed tau {f.tau:g} {_days(f.crossing_t - now)}"
        if f.status == "forecast" and f.lower_t - now <= horizon_s:
            return (f"max |dPsi| trend crosses tau {f.tau:g} {_days(f.crossing_t - now)} "
                    f"({100 * f.level:g} % interval {_days(f.lower_t - now)} .. {_days(f.upper_t - now)}), "
                    f"within the {horizon_s / DAY_S:g}-day horizon")
        return ""


def urgency(status: str, crossing_t: float | None) -> tuple[int, float]:
    """Sort key of valves by need, from a max |ΔΨ| forecast's status and crossing time: trends above τ
    first, then forecasts, each by crossing time (earliest first); no significant trend or too few windows last."""
    group = {"crossed": 0, "forecast": 1}.get(status, 2)
    ok = group < 2 and crossing_t is not None and math.isfinite(crossing_t)
    return group, (float(crossing_t) if ok else math.inf)


def _days(dt_s: float) -> str:
    if math.isinf(dt_s):
        return "never (unbounded)"
    d = dt_s / DAY_S
    return f"in {d:.1f} days" if d >= 0 else f"{-d:.1f} days ago"


# -- fitting -------------------------------------------------------------------------------------------
def _wls(X: np.ndarray, y: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Weighted least squares: (coef, (X'WX)^-1, weighted RSS)."""
    w = 1.0 / var
    A = X.T @ (X * w[:, None])
    try:
        Ai = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        Ai = np.linalg.pinv(A)
    beta = Ai @ (X.T @ (w * y))
    r = y - X @ beta
    return beta, Ai, float(np.sum(w * r * r))


def _sigma0(X: np.ndarray, y: np.ndarray, var: np.ndarray, dof: int) -> float:
    """Paule-Mandel: the smallest σ_0 ≥ 0 with weighted RSS / dof = 1 (0 when the bands already explain it)."""
    if _wls(X, y, var)[2] <= dof:
        return 0.0
    excess = lambda s0: _wls(X, y, var + s0 * s0)[2] - dof  # noqa: E731  (decreasing in s0)
    hi = float(np.std(y) + np.sqrt(np.max(var)) + 1e-300)
    while excess(hi) > 0:
        hi *= 2.0
    return float(optimize.brentq(excess, 0.0, hi, xtol=1e-12 * hi, rtol=1e-10))


def _fit(x: np.ndarray, y: np.ndarray, sd: np.ndarray, degree: int, level: float) -> _Fit:
    X = np.vander(x, degree + 1, increasing=True)
    dof = x.size - degree - 1
    var = sd * sd
    s0 = _sigma0(X, y, var, dof)
    beta, Ai, rss = _wls(X, y, var + s0 * s0)
    s2 = rss / dof
    q = float(stats.t.ppf(0.5 + level / 2, dof))
    return _Fit(beta, Ai * s2, q, s0, dof, s2)


def _choose(x: np.ndarray, y: np.ndarray, sd: np.ndarray, cfg: PrognosisConfig) -> _Fit:
    """Degree 1, or 2 when allowed, with enough windows and its curvature positive and significant at
    ``curvature_level`` (one-sided)."""
    lin = _fit(x, y, sd, 1, cfg.level)
    if not cfg.accelerating or x.size < cfg.min_points + 2:
        return lin
    quad = _fit(x, y, sd, 2, cfg.level)
    t2 = quad.coef[2] / math.sqrt(max(quad.cov[2, 2], 1e-300))
    return quad if t2 > max(stats.t.ppf(cfg.curvature_level, quad.dof), 0.0) else lin


def _sd(sd: np.ndarray) -> np.ndarray:
    """Per-window standard deviations, none below the median of the known ones: unknown ones (NaN, <= 0)
    and the narrow band of a window whose max |ΔΨ| fell on a cell off the deposit (a healthy or barely
    fouled valve) would otherwise carry the fit (all unknown: equal weights, the scatter comes from σ_0 and s²)."""
    sd = np.asarray(sd, dtype=float)
    good = np.isfinite(sd) & (sd > 0)
    floor = float(np.median(sd[good])) if good.any() else 1.0
    return np.where(good, np.maximum(sd, floor), floor)


# -- crossing ------------------------------------------------------------------------------------------
def _inside(f: _Fit, x: np.ndarray, tau: float) -> np.ndarray:
    """Where τ lies inside the band: |p̂(x) - τ| <= q se(x)."""
    return np.abs(f.mean(x) - tau) <= f.q * f.se(x)


def _refine(mask_of, a: float, b: float) -> float:
    """The first point between grid neighbours a < b at which ``mask_of`` changes from its value at a
    (two dense passes: a resolution of (b - a) / 1e6)."""
    for _ in range(2):
        xs = np.linspace(a, b, 1001)
        m = mask_of(xs)
        k = np.flatnonzero(m != m[0])
        if k.size == 0:
            return float(b)
        a, b = xs[k[0] - 1], xs[k[0]]
    return float(0.5 * (a + b))


def _outward(x0: float, span: float, limit: float) -> np.ndarray:
    """Points from x0 towards ``limit`` (either side) in geometric steps from 1e-6 of the data's ``span`` on,
    ``limit`` itself last: fine near x0 whatever the clock's unit, and out to the horizon in a few hundred."""
    d = limit - x0
    if d == 0.0:
        return np.array([x0])
    steps = np.geomspace(1e-6 * span, abs(d), 600)
    return np.concatenate([[x0], x0 + np.sign(d) * steps[steps < abs(d)], [limit]])


def _first_root(f: _Fit, x0: float, x1: float, tau: float, span: float) -> float:
    """First x in [x0, x1] with p̂(x) = τ, p̂ rising through it (NaN if none)."""
    xs = _outward(x0, span, x1)
    g = f.mean(xs) - tau
    k = np.flatnonzero((g[:-1] < 0) & (g[1:] >= 0))
    if k.size == 0:
        return float("nan")
    return _refine(lambda z: f.mean(z) >= tau, xs[k[0]], xs[k[0] + 1])


def _interval(f: _Fit, x_hat: float, x_first: float, tau: float, span: float) -> tuple[float, float]:
    """The connected part of {x : τ inside the band} around ``x_hat`` (upper inf past MAX_HORIZON_DAYS),
    searched outwards from ``x_hat`` (geometric steps, `_outward`) and refined at each end."""
    if not _inside(f, np.array([x_hat]), tau)[0]:
        return x_hat, x_hat
    test = lambda z: _inside(f, z, tau)  # noqa: E731
    ends = []
    for limit in (x_first, MAX_HORIZON_DAYS):
        xs = _outward(x_hat, span, limit)
        out = np.flatnonzero(~test(xs))
        if out.size == 0:
            ends.append(float(limit) if limit == x_first else math.inf)
            continue
        a, b = (xs[out[0] - 1], xs[out[0]])
        ends.append(_refine(test, b, a) if limit == x_first else _refine(test, a, b))
    return ends[0], ends[1]


def _with_reference(f: _Fit, sd: np.ndarray, ref_sd: float) -> _Fit:
    """The fit with the reference's error added to its level: every window was compared with the same
    reference, so its error is one offset of the whole series, which no number of windows averages out and
    the residuals do not show. Its first-order std ``ref_sd`` is inflated as the windows' own band was
    (the median of s² (σ_i² + σ_0²) / σ_i²)."""
    if not (math.isfinite(ref_sd) and ref_sd > 0):
        return f
    inflation = float(np.median(f.s2 * (sd * sd + f.sigma0 ** 2) / (sd * sd)))
    cov = f.cov.copy()
    cov[0, 0] += max(inflation, 1.0) * ref_sd * ref_sd
    return replace(f, cov=cov)


def _forecast(series: str, t: np.ndarray, y: np.ndarray, sd: np.ndarray, tau: float,
              cfg: PrognosisConfig, ref_sd: float = 0.0) -> Forecast:
    n = int(t.size)
    base = dict(series=series, n=n, t_first=float(t[0]) if n else math.nan, t_last=float(t[-1]) if n else math.nan,
                tau=tau, level=cfg.level)
    if n < cfg.min_points:
        return Forecast(status="too_few", reason=f"{n} judged windows in this trend, need {cfg.min_points}", **base)
    x = (t - t[-1]) / DAY_S
    span = float(np.ptp(x))
    if span <= 0.0:
        return Forecast(status="too_few", reason="all judged windows at one time", **base)
    f = _with_reference(_choose(x, y, _sd(sd), cfg), _sd(sd), ref_sd)
    rate, rate_se = f.rate(0.0)
    lin = f if f.coef.size == 2 else _fit(x, y, _sd(sd), 1, cfg.level)
    lin_rate, lin_se = lin.rate(0.0)
    fitted = dict(degree=f.coef.size - 1, rate_per_day=rate, rate_se_per_day=rate_se, sigma0=f.sigma0,
                  coef=tuple(float(c) for c in f.coef), cov=tuple(tuple(float(c) for c in r) for r in f.cov), q=f.q)
    now = float(f.mean(np.array([0.0]))[0])
    if now >= tau:
        xc = _first_root(f, float(x[0]), 0.0, tau, span)
        tc = float(t[0]) if math.isnan(xc) else float(t[-1] + xc * DAY_S)
        return Forecast(status="crossed", reason=f"trend {now:.4f} at the last window, above tau {tau:g}",
                        crossing_t=tc, **base, **fitted)
    if not (lin_rate > lin.q * lin_se):
        return Forecast(status="no_trend", reason=(f"no significant trend: {lin_rate:+.2e} +- {lin.q * lin_se:.2e} "
                                                   f"per day ({100 * cfg.level:g} %)"), **base, **fitted)
    xc = _first_root(f, 0.0, MAX_HORIZON_DAYS, tau, span)
    if math.isnan(xc):
        return Forecast(status="no_trend", reason=(f"rising ({lin_rate:+.2e} per day) but the trend levels off below "
                                                   f"tau {tau:g} within {MAX_HORIZON_DAYS:g} days"), **base, **fitted)
    lo, hi = _interval(f, xc, float(x[0]), tau, span)
    to_t = lambda z: float(t[-1] + z * DAY_S) if math.isfinite(z) else math.inf  # noqa: E731
    return Forecast(status="forecast", reason=(f"rate {rate:+.2e} per day; crosses tau {tau:g} in {xc:.1f} days "
                                               f"({100 * cfg.level:g} %: {lo:.1f} .. {hi:.1f})"),
                    crossing_t=to_t(xc), lower_t=to_t(lo), upper_t=to_t(hi), **base, **fitted)


# -- segments (cleanings) ------------------------------------------------------------------------------
def _below(t: np.ndarray, y: np.ndarray, sd: np.ndarray, j: int, cfg: PrognosisConfig) -> bool:
    """Is window j far below the linear trend of the windows before it (the cleaning test)?"""
    x = (t[:j] - t[j - 1]) / DAY_S
    if float(np.ptp(x)) <= 0.0:
        return False
    s = _sd(sd[: j + 1])
    f = _fit(x, y[:j], s[:j], 1, cfg.level)
    xj = np.array([(t[j] - t[j - 1]) / DAY_S])
    pred = float(f.mean(xj)[0])
    sd_pred = math.sqrt(float(f.se(xj)[0]) ** 2 + f.s2 * (s[j] ** 2 + f.sigma0 ** 2))
    drop = pred - y[j]
    return drop > cfg.reset_z * sd_pred and drop >= cfg.reset_fraction * (pred - float(np.min(y[:j])))


def segment_starts(t: np.ndarray, y: np.ndarray, sd: np.ndarray, cfg: PrognosisConfig = PrognosisConfig()
                   ) -> tuple[list[int], int | None, list[int]]:
    """Indices at which a segment starts (0 first), the index of an unconfirmed cleaning candidate (the last
    window, None if none) and the windows dropped as one-off low outliers (a candidate the next window did
    not confirm). Windows in time order; the test needs 3 windows in the segment before and uses the linear
    trend of the last RESET_WINDOWS of them."""
    starts, outliers, start, j = [0], [], 0, 3
    n = int(t.size)
    pending: int | None = None
    while j < n:
        keep = [i for i in range(start, j) if i not in outliers][-RESET_WINDOWS:]
        idx = np.array(keep + [j])
        if len(keep) < 3 or not _below(t[idx], y[idx], sd[idx], len(keep), cfg):
            j += 1
            continue
        if j == n - 1:
            pending = j
            break
        idx2 = np.array(keep + [j + 1])
        if _below(t[idx2], y[idx2], sd[idx2], len(keep), cfg):
            starts.append(j)
            start, j = j, j + 3
        else:
            outliers.append(j)
            j += 1
    return starts, pending, outliers


def _located_series(samples: Sequence[HealthSample]) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(v of the newest window's max, t, y, sd) of ΔΨ at that v, sign turned so the newest is positive."""
    v_loc = float(samples[-1].v[samples[-1].argmax])
    sign = 1.0 if samples[-1].delta_psi[samples[-1].argmax] >= 0 else -1.0
    rows = [(s.t, *s.at(v_loc)) for s in samples]
    rows = [r for r in rows if math.isfinite(r[1])]
    t, y, sd = (np.array([r[k] for r in rows], dtype=float) for k in range(3))
    return v_loc, t, sign * y, sd


def prognose(history: Sequence[HealthSample], cfg: PrognosisConfig = PrognosisConfig()) -> Prognosis:
    """The prognosis of a valve from its judged windows (any order; sorted by time here)."""
    samples = sorted(history, key=lambda s: s.t)
    tau = samples[-1].tau if samples else math.nan
    t = np.array([s.t for s in samples], dtype=float)
    y = np.array([s.max_abs for s in samples], dtype=float)
    sd = np.array([s.max_std for s in samples], dtype=float)
    starts, pending, outliers = segment_starts(t, y, sd, cfg)
    drop = set(outliers) | ({pending} if pending is not None else set())
    seg = [samples[i] for i in range(starts[-1], len(samples)) if i not in drop]
    if not seg:
        empty = _forecast("max_abs", np.array([]), np.array([]), np.array([]), tau, cfg)
        return Prognosis(empty, replace(empty, series="located"), math.nan, math.nan, n_samples=len(samples))
    ts = np.array([s.t for s in seg])
    newest = seg[-1]
    fmax = _forecast("max_abs", ts, np.array([s.max_abs for s in seg]), np.array([s.max_std for s in seg]), tau, cfg,
                     newest.ref_std_at(float(newest.v[newest.argmax])))
    v_loc, tl, yl, sdl = _located_series(seg)
    floc = _forecast("located", tl, yl, sdl, tau, cfg, newest.ref_std_at(v_loc))
    return Prognosis(fmax, floc, v_loc, float(ts[0]), tuple(float(t[i]) for i in starts[1:]),
                     float(t[pending]) if pending is not None else math.nan, len(samples),
                     tuple(float(t[i]) for i in outliers))
