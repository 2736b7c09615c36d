"""Valve-health metric Delta Psi (3.6.4) and its confidence band.

Two kinds of truth, both computed here independently of gt_ident's formulas:
- models with known nonlinearities (exact delta on a known grid): Delta Psi must be the cell
  average of delta_2 - delta_1, computed here by Simpson's rule on the exact functions;
- synthetic closed-loop records of a Hammerstein plant whose valve is fouled by a known Delta_f
  (the (3.38) form) and identified with the nominal f0: Delta Psi must be -Delta_f(f0^{-1}(v)),
  with f0^{-1} by dense tabulation, in size, shape and location.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from gt_ident.hammerstein import (ClosedLoopData, HammersteinConfig, IdentificationError, KnownLoop, ValveBaseline,
                                  compare, fit_hammerstein, make_baseline)
from gt_ident.hammerstein.model import HammersteinModel
from gt_ident.hammerstein.rbf import make_grid
from gt_ident.hammerstein.valve_health import DEFAULT_TAU, h2_gain

W_BAR = 0.33
A = np.real(np.poly([0.9, 0.75 + 0.2j, 0.75 - 0.2j]))
B = np.array([1.0, 0.6, 0.2])


def model_with(delta_fn, gain: float = 1.0, w_exc=(0.29, 0.37)) -> HammersteinModel:
    basis = make_grid(0.27, 0.39, W_BAR, M=9)
    c = basis.centers
    mu = np.linalg.solve(basis.omega(), delta_fn(c) - delta_fn(np.array([W_BAR]))[0])
    mu = basis.offset_correction(mu)
    return HammersteinModel(a=A[1:], b=B * gain, mu=mu / gain, basis=basis, td=1, u_bar=57.0, dt=0.1, w_excited=w_exc)


def healthy(w):
    return (w - W_BAR) + 2.0 * (w - W_BAR) ** 2  # mild turbine nonlinearity


def bump(w, k=0.03):
    return -k * np.exp(-(((w - 0.355) / 0.015) ** 2))


def cell_means(fn, v):
    """Mean of fn over each cell [v_r, v_{r+1}] by Simpson's rule (independent of the trapezoid)."""
    a, b = v[:-1], v[1:]
    return (fn(a) + 4 * fn(0.5 * (a + b)) + fn(b)) / 6.0


def test_identical_model_no_alarm():
    m = model_with(healthy)
    res = compare(m, make_baseline(m))
    assert res.max_abs < 1e-12 and not res.contaminated and res.tau == DEFAULT_TAU


def test_gain_split_does_not_matter():
    base = make_baseline(model_with(healthy))
    res = compare(model_with(healthy, gain=3.7), base)  # same input-output model, gain moved into G
    assert res.max_abs < 1e-9


def test_delta_psi_is_the_local_cell_mean_of_the_difference():
    m1 = model_with(healthy)
    base = make_baseline(m1, R=200)
    m2 = model_with(lambda w: healthy(w) + bump(w))
    res = compare(m2, base)
    assert res.v.size == 199 and np.all(np.diff(res.v) > 0)
    # reference: the RBF-represented difference, delta_2 - delta_1 (exact on the grid nodes), averaged per cell
    # in the baseline's gain (delta_1 has unit slope there, the new model is put on the same H2 gain)
    s1 = np.polyfit(base.v - W_BAR, m1.delta(base.v), 1)[0]
    k2 = h2_gain(m2) / (h2_gain(m1) * s1)
    ref = cell_means(lambda w: k2 * m2.delta(w) - m1.delta(w) / s1, base.v)
    assert np.max(np.abs(res.delta_psi - ref)) < 1e-5  # of values ~0.02
    # and it is the local size of the bump (not an integral that grows with the span)
    want = cell_means(lambda w: bump(w) - bump(np.array([W_BAR]))[0], base.v)
    assert np.corrcoef(res.delta_psi, want)[0, 1] > 0.98
    assert res.max_abs == pytest.approx(np.max(np.abs(want)), rel=0.15)
    assert abs(res.argmax_v - 0.355) < 0.005


def test_delta_psi_does_not_depend_on_the_grid_size():
    base_a, base_b = make_baseline(model_with(healthy), R=60), make_baseline(model_with(healthy), R=600)
    m2 = model_with(lambda w: healthy(w) + bump(w))
    ra, rb = compare(m2, base_a), compare(m2, base_b)
    assert ra.max_abs == pytest.approx(rb.max_abs, rel=0.02)
    assert np.max(np.abs(np.interp(ra.v, rb.v, rb.delta_psi) - ra.delta_psi)) < 1e-3


def test_baseline_roundtrip(tmp_path):
    m = model_with(healthy)
    base = make_baseline(m, tau=0.03, f0=lambda u: 0.3 + (np.asarray(u, dtype=float) - 57.0) / 300.0)
    p = base.save(tmp_path / "sub" / "baseline.json")
    back = ValveBaseline.load(p)
    assert np.array_equal(back.v, base.v) and np.array_equal(back.psi, base.psi)
    assert np.allclose(back.u, 57.0 + 300.0 * (back.v - 0.3))  # the valve-position axis, f0 inverted
    assert back.tau == 0.03 and back.h == base.h and back.g_h2 == base.g_h2
    m2 = model_with(lambda w: healthy(w) + bump(w))
    assert compare(m2, back).max_abs == pytest.approx(compare(m2, base).max_abs)


def _saved(tmp_path):
    return make_baseline(model_with(healthy)).save(tmp_path / "b.json")


@pytest.mark.parametrize("mutate", [
    lambda d: d.__setitem__("psi", d["psi"][:-3]),                 # wrong length
    lambda d: d["psi"].__setitem__(3, None),                       # null
    lambda d: d.__setitem__("v", d["v"][::-1]),                    # not increasing
    lambda d: d.__setitem__("h", -1.0),
    lambda d: d.__setitem__("tau", 0.0),
    lambda d: d.__setitem__("confidence", 1.5),
    lambda d: d.__setitem__("psi_factor", [[1.0, 2.0]]),           # wrong shape
    lambda d: d.__setitem__("psi_factor", "x"),
    lambda d: d.__setitem__("v", {"a": 1}),
    lambda d: d.pop("u"),
])
def test_corrupt_baseline_fields(tmp_path, mutate):
    p = _saved(tmp_path)
    doc = json.loads(p.read_text())
    mutate(doc)
    p.write_text(json.dumps(doc))
    with pytest.raises(IdentificationError):
        ValveBaseline.load(p)


def test_hostile_baseline_files(tmp_path):
    bad = tmp_path / "bad.json"
    for text in ("{not json", "[1, 2]", "null", "[" * 100000 + "]" * 100000, json.dumps({"format": "other"})):
        bad.write_text(text)
        with pytest.raises(IdentificationError):
            ValveBaseline.load(bad)
    bad.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(IdentificationError):
        ValveBaseline.load(bad)
    with pytest.raises(IdentificationError):
        ValveBaseline.load(tmp_path / "missing.json")
    with pytest.raises(IdentificationError):
        ValveBaseline.load(tmp_path)  # a directory
    big = tmp_path / "big.json"
    with big.open("wb") as fh:
        fh.truncate(17 * 1024 * 1024)  # sparse: refused by size, never read
    with pytest.raises(IdentificationError, match="limit"):
        ValveBaseline.load(big)


def test_old_cumulative_baseline_format_is_refused_with_the_reason(tmp_path):
    p = tmp_path / "old.json"
    p.write_text(json.dumps({"format": "gt_ident.valve_baseline/1", "v": [0, 1], "delta": [0, 1], "psi": [0, 1],
                             "h": 1, "g_h2": 1, "w_bar": 0, "tau": 0.02}))
    with pytest.raises(IdentificationError, match="rebuild"):
        ValveBaseline.load(p)


def model_on(delta_fn, lo: float, hi: float, w_bar: float = W_BAR) -> HammersteinModel:
    """Like model_with, excited over [lo, hi] (a record that excited another range), grid 0.02 wider."""
    basis = make_grid(lo - 0.02, hi + 0.02, w_bar, M=11)
    c = basis.centers
    mu = basis.offset_correction(np.linalg.solve(basis.omega(), delta_fn(c) - delta_fn(np.array([w_bar]))[0]))
    return HammersteinModel(a=A[1:], b=B, mu=mu, basis=basis, td=1, u_bar=57.0, dt=0.1, w_excited=(lo, hi))


def test_healthy_reference_is_continued_past_the_baseline_range():
    """A record exciting flow areas past the baseline's (0.29..0.37) on a strongly curved healthy turbine
    curve: the baseline is continued there by its own quadratic, so the same healthy curve gives a Delta Psi
    on the 40 continued cells as small as inside (the two RBF representations differ by ~4e-3), where the
    baseline's unit-slope line from its end would be off by > 0.012."""
    curved = lambda w: (w - W_BAR) + 8.0 * (w - W_BAR) ** 2  # noqa: E731
    base = make_baseline(model_with(curved), R=200)
    res = compare(model_on(curved, 0.30, 0.39), base)
    ext = res.v > base.v[-1]
    assert res.extended_cells == int(ext.sum()) > 40 and res.v[-1] > 0.385 and res.v[0] >= 0.30
    inside = np.max(np.abs(res.delta_psi[~ext]))
    assert np.max(np.abs(res.delta_psi[ext])) < min(1.3 * inside, 0.006) and not res.contaminated
    s1 = np.polyfit(base.v - W_BAR, curved(base.v), 1)[0]
    line = (curved(base.v[-1]) + s1 * (res.v[ext] - base.v[-1]) - curved(res.v[ext])) / s1
    assert np.max(np.abs(line)) > 0.012
    assert res.shift_w == pytest.approx(0.0, abs=1e-12)


def test_deposit_past_the_baseline_range_is_found_there():
    base = make_baseline(model_with(healthy), R=200)
    site = 0.38  # past the baseline's excited range (0.29..0.37)
    dep = lambda w: -0.03 * np.exp(-(((w - site) / 0.02) ** 2))  # noqa: E731
    res = compare(model_on(lambda w: healthy(w) + dep(w), 0.30, 0.40), base)
    want = cell_means(lambda w: dep(w) - dep(np.array([W_BAR]))[0], np.append(res.v - 0.5 * np.diff(base.v)[0],
                                                                             res.v[-1] + 0.5 * np.diff(base.v)[0]))
    assert res.max_abs == pytest.approx(np.max(np.abs(want)), rel=0.15)
    assert np.corrcoef(res.delta_psi, want)[0, 1] > 0.97
    assert abs(res.argmax_v - site) < 0.004 and res.argmax_v > base.v[-1]
    assert res.contaminated


def test_range_too_far_past_the_baseline_is_rejected():
    base = make_baseline(model_with(healthy, w_exc=(0.29, 0.37)))  # span 0.08: continued at most 0.16 each side
    compare(model_on(healthy, 0.40, 0.52, w_bar=0.46), base)  # 0.15 past: still compared
    with pytest.raises(IdentificationError, match="operating point moved"):
        compare(model_on(healthy, 0.45, 0.57, w_bar=0.51), base)
    with pytest.raises(IdentificationError, match="operating point moved"):
        compare(model_on(healthy, 0.40, 0.52, w_bar=0.46), base, max_extension=1.0)


def test_grid_must_be_finer_than_basis():
    with pytest.raises(IdentificationError, match="R <="):
        make_baseline(model_with(healthy), R=5)


def test_h2_gain_of_unstable_plant_rejected():
    m = model_with(healthy)
    with pytest.raises(IdentificationError):
        h2_gain(m.with_params(a=np.array([-2.5, 1.0])))
    assert h2_gain(m) > 0


# ---------------------------------------------------------------- closed-loop records of a fouled valve
DT = 0.1
U0 = 55.0
KP, KI = 1.0, 0.8
LOOP = KnownLoop(num=[0.0, KP + KI * DT, -KP], den=[1.0, -1.0],
                 f0=lambda u: 0.003 * np.asarray(u, dtype=float) + 4e-5 * np.asarray(u, dtype=float) ** 2,
                 df0=lambda u: 0.003 + 8e-5 * np.asarray(u, dtype=float))
W0 = float(LOOP.f0(np.array([U0]))[0])
PLANT_A = np.real(np.poly([0.9, 0.7]))
PLANT_B = np.array([0.5, 0.3]) * PLANT_A.sum() / 0.8 * 40.0  # 40 % speed per unit flow area at DC
SITE, WIDTH = 57.0, 6.0  # deposit centre and exp(-(u - c)^2 / sigma) width of (3.38), % span, % span^2


def delta_f(u, kappa):
    return kappa * np.exp(-((np.asarray(u, dtype=float) - SITE) ** 2) / WIDTH)


def record(seed: int, kappa: float = 0.0, n: int = 6000, noise: float = 0.01) -> ClosedLoopData:
    """PI loop around turbine(f(u)), f = f0 - Delta_f, turbine = (w - W0) + 3 (w - W0)^2 then G;
    r ~ U[-4, 4], white measurement noise fed back (per-sample, independent of gt_ident)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(-4.0, 4.0, n)
    e = noise * rng.standard_normal(n)
    y, ym, u, x = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    xi, err = 0.0, 0.0
    for t in range(n):
        u[t] = U0 + KP * err + xi
        w = float(LOOP.f0(np.array([u[t]]))[0]) - float(delta_f(u[t], kappa))
        x[t] = (w - W0) + 3.0 * (w - W0) ** 2
        y[t] = (-PLANT_A[1] * y[t - 1] - PLANT_A[2] * y[t - 2] if t >= 2 else 0.0) + (
            PLANT_B[0] * x[t - 1] + PLANT_B[1] * x[t - 2] if t >= 2 else 0.0)
        ym[t] = y[t] + e[t]
        err = r[t] - ym[t]
        xi += KI * DT * err
    s = slice(500, None)  # start in (statistical) steady state
    return ClosedLoopData(r=r[s], y=ym[s], u=u[s], dt=DT)


CFG = HammersteinConfig(n_a=2, n_b=1, td=1)


def fitted(seed: int, kappa: float = 0.0):
    return fit_hammerstein(record(seed, kappa), LOOP, CFG)


@pytest.fixture(scope="module")
def base_fit():
    return fitted(1)


@pytest.fixture(scope="module")
def baseline(base_fit):
    return make_baseline(base_fit.model, covariance=base_fit.covariance, f0=LOOP.f0)


def truth_on(v: np.ndarray, kappa: float) -> np.ndarray:
    u_tab = np.linspace(0.0, 100.0, 200001)
    return -delta_f(np.interp(v, LOOP.f0(u_tab), u_tab), kappa)


def test_fouled_valve_recovers_minus_delta_f(baseline):
    f2 = fitted(2, kappa=0.01)
    assert f2.converged
    res = compare(f2.model, baseline, covariance=f2.covariance, tau=0.005)
    truth = truth_on(res.v, 0.01)
    assert res.max_abs == pytest.approx(np.max(np.abs(truth)), rel=0.2)
    assert np.corrcoef(res.delta_psi, truth)[0, 1] >= 0.95
    assert abs(res.argmax_u - SITE) < np.sqrt(WIDTH)  # inside the deposit
    assert res.contaminated and res.exceeds_tau
    assert res.significant and res.band_complete


def test_verdict_needs_tau_and_significance(baseline):
    small = compare((f := fitted(3, kappa=0.006)).model, baseline, covariance=f.covariance)
    assert small.significant and not small.exceeds_tau and not small.contaminated  # real but below tau
    same = compare((g := fitted(4)).model, baseline, covariance=g.covariance, tau=1e-6)
    assert same.exceeds_tau  # any difference exceeds a tiny tau ...
    assert not same.contaminated  # ... but a healthy pair lies inside the 99 % band
    # the smallest flaggable |dPsi| is that of the simultaneous band, wider than the pointwise one
    z = 2.5758293035489
    assert z < same.z_simultaneous
    assert same.min_detectable == pytest.approx(np.min(same.z_simultaneous * same.std[same.judged]), rel=1e-12)
    assert same.min_detectable > np.min(same.band[same.judged])


def test_the_fit_records_the_distribution_of_its_data(base_fit):
    """The fit keeps the quantiles of its measured w (where valve_health judges) and the degrees of freedom of the
    operating point's std (how the simultaneous band treats that estimate)."""
    from gt_ident.hammerstein.model import W_QUANTILE_LEVELS
    from gt_ident.hammerstein.uncertainty import equivalent_dof
    data = record(1)
    q = np.quantile(LOOP.f0(data.u), W_QUANTILE_LEVELS)
    m = base_fit.model
    assert np.allclose(m.w_quantiles, q) and m.w_cdf(np.array([q[10], q[90]])) == pytest.approx([0.1, 0.9])
    assert base_fit.covariance.w_bar_dof == pytest.approx(equivalent_dof(data.N, data.N // 4))
    assert m.with_params(a=m.a * 1.0).w_quantiles is m.w_quantiles


def test_band_coverage_over_healthy_pairs():
    """Pointwise 99 % band: over independent healthy pairs the fraction of cells inside is near 0.99
    and the standardised differences have unit spread (an honest, not just a wide, band)."""
    inside, z = [], []
    for i in range(6):
        fa, fb = fitted(100 + 2 * i), fitted(101 + 2 * i)
        base = make_baseline(fa.model, covariance=fa.covariance)
        res = compare(fb.model, base, covariance=fb.covariance)
        inside.append(np.mean(np.abs(res.delta_psi) <= res.band))
        z.append(res.delta_psi / res.std)
    z = np.concatenate(z)
    assert np.mean(inside) >= 0.94  # nominal 0.99 - 5 %
    # not vacuously wide either: the standardised differences keep a sizeable spread (the band is
    # conservative here: the operating-point term uses the long-run variance of mean(u), which the
    # fit partly absorbs), and test_verdict_needs_tau_and_significance finds a 0.006 deposit with it
    assert 0.3 < np.std(z) < 1.5


def test_simultaneous_z_between_the_correlated_and_the_independent_limit():
    """c of the simultaneous band against closed forms: one common error (every cell the same) gives the
    pointwise z; n independent cells give P(max_i |Z_i| <= c) = (2 Phi(c) - 1)^n = confidence."""
    from scipy.stats import norm as N

    from gt_ident.hammerstein.valve_health import simultaneous_z
    z = N.ppf(0.995)
    common = np.outer(np.linspace(1.0, 3.0, 50), [2.0])               # rank one: s differs, the error does not
    assert simultaneous_z(common, 0.99) == pytest.approx(z, rel=0.03)
    for n in (10, 200):
        exact = N.ppf(0.5 + 0.5 * 0.99 ** (1.0 / n))
        assert simultaneous_z(np.diag(np.linspace(0.5, 2.0, n)), 0.99) == pytest.approx(exact, rel=0.03)
    assert simultaneous_z(np.zeros((5, 0)), 0.99) == pytest.approx(z)  # no uncertainty at all: the pointwise z
    assert simultaneous_z(np.zeros((5, 3)), 0.95) == pytest.approx(N.ppf(0.975))


def test_simultaneous_band_keeps_the_window_level_rate_at_the_nominal_level():
    """Errors drawn independently of the quantile's own draws, through a factor of mixed correlation (smooth
    columns as a fitted delta has, plus independent cells as a carried reference adds): the share of windows
    with any cell outside the band is 1 - confidence for the simultaneous band, far more for the pointwise."""
    from gt_ident.hammerstein.valve_health import simultaneous_z
    rng = np.random.default_rng(7)
    x = np.linspace(0.0, 1.0, 200)
    smooth = np.column_stack([np.exp(-((x - c) / 0.08) ** 2) for c in np.linspace(0, 1, 12)])
    F = np.hstack([smooth * rng.uniform(0.5, 1.5, 12), np.diag(np.full(200, 0.3))])
    s = np.sqrt(np.sum(F**2, axis=1))
    c = simultaneous_z(F, 0.99)
    e = rng.standard_normal((20000, F.shape[1])) @ F.T
    window_rate = np.mean(np.any(np.abs(e) > c * s, axis=1))
    pointwise_rate = np.mean(np.any(np.abs(e) > 2.5758 * s, axis=1))
    assert abs(window_rate - 0.01) < 0.004, window_rate
    assert pointwise_rate > 0.1, pointwise_rate
