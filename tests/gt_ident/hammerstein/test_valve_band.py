"""The window verdict's simultaneous band (valve_health module docstring), against computations made here
another way:

- its critical value c against closed forms: equicorrelated cells (one common error plus independent ones, the
  max-|z| law by quadrature over the common error), Student t for an estimated column, independent t cells, and
  the equicorrelated case whose common column is estimated (quadrature over its chi-square as well);
- the equivalent degrees of freedom of the anchor's long-run std against the spread of the estimate over
  simulated AR(1) records;
- the judged cells against the data's quantiles, and a deposit in the unjudged tail;
- the window-level rate of `compare` over healthy pairs whose estimation errors are drawn from the first-order
  model itself (Gaussian parameters, an anchor with a chi-square estimated std), within a binomial tolerance.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import brentq
from scipy.stats import chi2, norm, t as student

from gt_ident.hammerstein import IdentificationError, ValveBaseline, compare, make_baseline
from gt_ident.hammerstein.model import W_QUANTILE_LEVELS, HammersteinModel
from gt_ident.hammerstein.rbf import make_grid
from gt_ident.hammerstein.uncertainty import ParameterCovariance, equivalent_dof, long_run_std_of_mean, perturbed
from gt_ident.hammerstein.valve_health import JUDGED_TAIL, judged_cells, simultaneous_z
from gt_ident.online.pipeline import _health_reason

GH_X, GH_W = np.polynomial.hermite_e.hermegauss(120)   # E f(N) = sum w f(x) / sqrt(2 pi)
GH_W = GH_W / np.sqrt(2.0 * np.pi)


def _equicorrelated_coverage(c: float, n: int, rho: float, scale2: np.ndarray | None = None) -> float:
    """P(max_i |z_i| <= c), z_i = (sqrt(rho) Z0 + sqrt(1 - rho) Z_i) / d, d^2 = 1 - rho + rho r (r = 1: known
    common variance; else r over the points ``scale2`` with equal weight, the chi2/nu quantile midpoints)."""
    rs = np.ones(1) if scale2 is None else np.asarray(scale2)
    d = np.sqrt(1.0 - rho + rho * rs)[:, None]
    x = np.sqrt(rho) * GH_X[None, :]
    p = norm.cdf((c * d - x) / np.sqrt(1 - rho)) - norm.cdf((-c * d - x) / np.sqrt(1 - rho))
    return float(np.mean(np.sum(GH_W * p**n, axis=1)))


def test_equicorrelated_cells_match_the_quadrature():
    n, rho, conf = 120, 0.6, 0.99
    s = np.random.default_rng(0).uniform(0.5, 2.0, n)      # cell scales do not matter after standardising
    F = s[:, None] * np.hstack([np.full((n, 1), np.sqrt(rho)), np.sqrt(1 - rho) * np.eye(n)])
    exact = brentq(lambda c: _equicorrelated_coverage(c, n, rho) - conf, 2.0, 6.0)
    assert simultaneous_z(F, conf, draws=20000) == pytest.approx(exact, rel=0.02)
    # the common column's scale estimated with nu degrees of freedom: studentised by the redrawn estimate
    nu = 6.0
    r = chi2.ppf((np.arange(400) + 0.5) / 400, nu) / nu
    exact_t = brentq(lambda c: _equicorrelated_coverage(c, n, rho, r) - conf, 2.0, 8.0)
    dof = np.concatenate([[nu], np.full(n, np.inf)])
    got = simultaneous_z(F, conf, draws=20000, dof=dof)
    assert got == pytest.approx(exact_t, rel=0.025)
    assert got > exact + 0.1                               # and it is wider than with the scale known


def test_estimated_columns_give_student_t():
    nu, conf = 8.0, 0.99
    one = np.linspace(1.0, 3.0, 30)[:, None]                # one common error, its scale estimated
    assert simultaneous_z(one, conf, draws=40000, dof=[nu]) == pytest.approx(student.ppf(0.995, nu), rel=0.03)
    for n in (5, 50):                                      # independent cells, each with its own estimated scale
        exact = student.ppf(0.5 + 0.5 * conf ** (1.0 / n), nu)
        assert simultaneous_z(np.diag(np.linspace(0.5, 2.0, n)), conf, draws=40000,
                              dof=np.full(n, nu)) == pytest.approx(exact, rel=0.03)
    assert simultaneous_z(one, conf, dof=[np.inf]) == pytest.approx(norm.ppf(0.995), rel=0.03)
    with pytest.raises(IdentificationError):
        simultaneous_z(one, conf, dof=[nu, nu])
    with pytest.raises(IdentificationError):
        simultaneous_z(one, conf, dof=[0.0])


def test_equivalent_dof_matches_the_spread_of_the_long_run_variance():
    """nu = 2 mean^2 / var of the Parzen long-run variance at lags N / 4 over AR(1) records (independent of the
    formula: the spread of the estimates themselves)."""
    n, phi, reps = 2048, 0.5, 400
    rng = np.random.default_rng(3)
    e = rng.standard_normal((reps, n + 200))
    x = np.zeros_like(e)
    for k in range(1, e.shape[1]):
        x[:, k] = phi * x[:, k - 1] + e[:, k]
    lrv = np.array([long_run_std_of_mean(xi[200:], n // 4) ** 2 * n for xi in x])
    measured = 2.0 * np.mean(lrv) ** 2 / np.var(lrv)
    assert equivalent_dof(n, n // 4) == pytest.approx(measured, rel=0.25)
    assert 6.5 < equivalent_dof(8192, 2048) < 8.5 and equivalent_dof(8192, 2048) == pytest.approx(
        equivalent_dof(6144, 1536), rel=1e-3)
    assert equivalent_dof(500, 0) == 499


# ------------------------------------------------------------------------------------------ synthetic models
W_BAR = 0.33
A = np.real(np.poly([0.9, 0.75 + 0.2j, 0.75 - 0.2j]))
B = np.array([1.0, 0.6, 0.2])
W_SD = 0.04 / 2.326          # w ~ N(W_BAR, W_SD): its 1 % .. 99 % quantiles are the excited range below


def healthy(w):
    return (w - W_BAR) + 2.0 * (w - W_BAR) ** 2


def model_of(delta_fn, M: int = 9, quantiles: bool = True) -> HammersteinModel:
    basis = make_grid(0.27, 0.39, W_BAR, M=M)
    mu = basis.offset_correction(np.linalg.solve(basis.omega(), delta_fn(basis.centers)))
    q = W_BAR + W_SD * norm.ppf(np.clip(W_QUANTILE_LEVELS, 1e-4, 1 - 1e-4)) if quantiles else None
    return HammersteinModel(a=A[1:], b=B, mu=mu, basis=basis, td=1, u_bar=57.0, dt=0.1, w_excited=(0.29, 0.37),
                            w_quantiles=q)


def test_judged_cells_are_where_the_data_lie():
    m = model_of(healthy)
    mid = np.linspace(0.29, 0.37, 81)
    lo, hi = W_BAR + W_SD * norm.ppf([JUDGED_TAIL, 1 - JUDGED_TAIL])
    j = judged_cells(m, mid)
    inner = (mid > lo + 1e-3) & (mid < hi - 1e-3)
    outer = (mid < lo - 1e-3) | (mid > hi + 1e-3)
    assert np.all(j[inner]) and not np.any(j[outer])
    assert np.all(judged_cells(model_of(healthy, quantiles=False), mid))   # no quantiles: every cell
    assert np.all(judged_cells(m, mid, 0.0))
    with pytest.raises(IdentificationError):
        model_of(healthy).__class__(**{**m.__dict__, "w_quantiles": np.arange(5.0)})


def _cov(m: HammersteinModel, sd: float, w_bar_std: float = 0.0, nu: float = np.inf) -> ParameterCovariance:
    Z = null_space(m.basis.rho(np.array([W_BAR])))
    n = Z.shape[1] + m.a.size + m.b.size
    C = np.zeros((n, n))
    C[: Z.shape[1], : Z.shape[1]] = sd**2 * np.eye(Z.shape[1])
    return ParameterCovariance(cov=C, Z=Z, sigma2=1.0, dof=1000, rank=Z.shape[1], w_bar_std=w_bar_std, w_bar_dof=nu)


def test_a_deposit_in_the_unjudged_tail_is_not_a_fault_and_the_reason_says_so():
    m1 = model_of(healthy, M=17)
    m2 = model_of(lambda w: healthy(w) - 0.03 * np.exp(-(((w - 0.367) / 0.006) ** 2)), M=17)
    base = make_baseline(m1, R=160, covariance=_cov(m1, 1e-3))
    h = compare(m2, base, covariance=_cov(m2, 1e-3))
    i = int(np.argmax(np.abs(h.delta_psi)))
    assert h.max_abs >= h.tau and h.exceeds_tau and not h.judged[i]
    assert not h.significant and not h.contaminated
    assert np.isfinite(h.min_detectable) and h.min_detectable == pytest.approx(
        np.min(np.maximum(h.tau, h.z_simultaneous * h.std[h.judged])))
    verdict, reason = _health_reason(h)
    assert verdict.value == "healthy" and "not judged" in reason, reason
    everywhere = compare(m2, base, covariance=_cov(m2, 1e-3), judged_tail=0.0)   # judged over the whole range
    assert everywhere.contaminated and np.all(everywhere.judged)
    assert "outside the simultaneous" in _health_reason(everywhere)[1]


# ---------------------------------------------------- window-level rate of compare over first-order healthy pairs
def _record(truth: HammersteinModel, rng, sd: float, sa: float, nu: float):
    """A healthy record's model: parameters drawn from the first-order law, the anchor delta(w_bar) = 0 moved by
    a N(0, sa^2) operating point (a constant shift of delta), its std reported as an estimate ~ sa chi2_nu / nu."""
    cov = _cov(truth, sd)
    m = perturbed(truth, cov.Z, np.concatenate([sd * rng.standard_normal(cov.Z.shape[1]), np.zeros(6)]))
    ones = np.linalg.solve(m.basis.omega(), np.ones(m.basis.M))
    slope = float(m.basis.drho(np.array([W_BAR]))[0] @ m.mu)
    m = m.with_params(mu=m.mu - ones * slope * sa * rng.standard_normal())
    est = sa * np.sqrt(rng.chisquare(nu) / nu)
    return m, _cov(truth, sd, est, nu)


def test_window_rate_over_first_order_healthy_pairs_is_the_nominal_level():
    """80 % level (so that few pairs test it): the share of pairs called significant is 0.2 within a 3-sigma
    binomial tolerance; anchor std estimated with nu = 4 (a large effect) and taken into account. The pointwise
    band, any cell, is far off."""
    truth = model_of(healthy)
    rng = np.random.default_rng(5)
    n, conf = 150, 0.8
    sig = pointwise = 0
    for _ in range(n):
        ma, ca = _record(truth, rng, 2e-3, 3e-3, 4.0)
        mb, cb = _record(truth, rng, 2e-3, 3e-3, 4.0)
        h = compare(mb, make_baseline(ma, R=40, covariance=ca), covariance=cb, confidence=conf)
        sig += h.significant
        pointwise += bool(np.any(np.abs(h.delta_psi) > h.band))
    tol = 3.0 * np.sqrt(0.2 * 0.8 / n)
    assert abs(sig / n - 0.2) <= tol, sig / n
    assert pointwise / n > 0.45, pointwise / n


def test_the_baseline_keeps_the_anchor_dof(tmp_path):
    m = model_of(healthy)
    m2 = model_of(lambda w: healthy(w) + 1e-3 * (w - W_BAR) ** 2)
    base = make_baseline(m, covariance=_cov(m, 1e-3, 2e-3, 7.4))
    assert base.factor_dof[-1] == 7.4 and np.all(np.isinf(base.factor_dof[:-1]))
    p = base.save(tmp_path / "b.json")
    back = ValveBaseline.load(p)
    assert np.array_equal(back.factor_dof, base.factor_dof)
    h, hb = (compare(m2, b, covariance=_cov(m2, 1e-3, 2e-3, 7.4)) for b in (base, back))
    assert hb.z_simultaneous == h.z_simultaneous
    # with both anchors' scales taken as known the band is narrower: the estimate's spread is what widens it
    known = compare(m2, make_baseline(m, covariance=_cov(m, 1e-3, 2e-3)), covariance=_cov(m2, 1e-3, 2e-3))
    assert known.z_simultaneous < h.z_simultaneous - 0.05
    doc = json.loads(p.read_text())
    doc.pop("factor_dof")                       # a file written without it: every scale taken as known
    p.write_text(json.dumps(doc))
    assert np.all(np.isinf(ValveBaseline.load(p).factor_dof))
    k = base.psi_factor.shape[1]
    for bad in ([-1.0] * k, [7.4] * (k - 1), "x", [0.0] * k):
        doc["factor_dof"] = bad
        p.write_text(json.dumps(doc))
        with pytest.raises(IdentificationError):
            ValveBaseline.load(p)
