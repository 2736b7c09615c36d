"""Valve-health prognosis on synthetic ΔΨ series whose crossing time is known in closed form.

Each series is a deposit of known amplitude m(t) on a fixed Gaussian shape, ΔΨ = -(m(t) + e) shape + small
independent noise, e ~ N(0, sd) per window (the estimation error of a window's ΔΨ is mostly one amplitude
error over the cells); the window's std is sd on the deposit. The true crossing time solves m(t) = τ, by
brentq on m itself, not by the code under test.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from gt_ident.online.prognosis import DAY_S, HealthSample, PrognosisConfig, prognose, segment_starts

TAU = 0.02
V = np.linspace(0.27, 0.33, 50)
SHAPE = np.exp(-(((V - 0.30) / 0.01) ** 2))


def series(rng, days, m, sd=1e-3, tau=TAU):
    out = []
    for d in days:
        dpsi = -(m(d) + rng.normal(0.0, sd)) * SHAPE + rng.normal(0.0, 0.05 * sd, V.size)
        out.append(HealthSample(float(d) * DAY_S, V, dpsi, np.full(V.size, sd) * np.clip(SHAPE, 0.2, None), tau))
    return out


def true_crossing_s(m, hi=1000.0) -> float:
    return brentq(lambda d: m(d) - TAU, 0.0, hi) * DAY_S


def linear(d):
    return 0.001 * d


def accelerating(d):
    return 1e-4 * d + 1.2e-4 * d * d


def coverage(m, days, reps, seed):
    rng = np.random.default_rng(seed)
    truth = true_crossing_s(m)
    hits, errs, n = 0, [], 0
    for _ in range(reps):
        f = prognose(series(rng, days, m)).max_abs
        if f.status == "forecast":
            n += 1
            hits += f.lower_t <= truth <= f.upper_t
            errs.append(abs(f.crossing_t - truth) / truth)
    return n, hits / max(n, 1), float(np.median(errs))


def test_linear_growth_crossing_and_its_interval_cover_the_truth_at_the_nominal_level():
    n, cov, err = coverage(linear, np.arange(12), 160, seed=1)
    assert n >= 155                       # a 0.001/day trend against sd 0.001 is significant after 12 days
    assert abs(cov - 0.9) <= 0.06
    assert err < 0.15                     # of the crossing time (20 days; the last window is on day 11)


def test_accelerating_growth_is_fitted_as_such_and_crosses_when_the_truth_does():
    rng = np.random.default_rng(2)
    f = prognose(series(rng, np.arange(11), accelerating)).max_abs
    truth = true_crossing_s(accelerating)       # 12.5 days
    assert f.status == "forecast" and f.degree == 2
    assert f.lower_t <= truth <= f.upper_t
    assert abs(f.crossing_t - truth) < 0.6 * DAY_S
    lin = prognose(series(np.random.default_rng(2), np.arange(11), accelerating),
                   PrognosisConfig(accelerating=False)).max_abs
    assert lin.crossing_t - truth > 1.5 * DAY_S    # a straight line is late on an accelerating deposit


def test_gaps_in_the_judged_windows_only_widen_the_interval():
    days = np.r_[0:3, 7:8, 10:12]          # six windows over 12 days, INVALID ones absent
    rng = np.random.default_rng(3)
    f = prognose(series(rng, days, linear)).max_abs
    truth = true_crossing_s(linear)
    assert f.status == "forecast" and f.n == 6
    assert f.lower_t <= truth <= f.upper_t
    n, cov, _ = coverage(linear, days, 120, seed=4)
    assert abs(cov - 0.9) <= 0.08


def test_a_cleaning_starts_a_new_trend_within_two_judged_windows():
    def cleaned(d):
        return 0.001 * d if d < 8 else 0.001 * (d - 8)

    h = series(np.random.default_rng(5), np.arange(14), cleaned)
    before = prognose(h[:8])
    assert before.resets == () and before.segment_start_t == 0.0
    first = prognose(h[:9])                                  # the first low window: pending, not in the fit
    assert first.pending_reset_t == 8 * DAY_S and first.max_abs.n == 8
    second = prognose(h[:10])                                # confirmed by the next one
    assert second.resets == (8 * DAY_S,) and second.segment_start_t == 8 * DAY_S
    assert second.max_abs.status == "too_few" and second.max_abs.n == 2
    late = prognose(h)                                       # the new trend, from day 8
    assert late.max_abs.n == 6 and late.max_abs.status == "forecast"
    assert late.max_abs.lower_t <= (8 + 20) * DAY_S <= late.max_abs.upper_t


def test_one_low_window_is_an_outlier_not_a_cleaning():
    h = series(np.random.default_rng(6), np.arange(12), linear)
    low = h[7]
    h[7] = HealthSample(low.t, low.v, low.delta_psi * 0.1, low.std, low.tau)
    p = prognose(h)
    assert p.resets == () and p.outliers == (7 * DAY_S,)
    assert p.max_abs.n == 11 and p.max_abs.lower_t <= true_crossing_s(linear) <= p.max_abs.upper_t


def test_a_redesign_that_keeps_the_scale_does_not_reset_the_series():
    # the carried reference keeps dPsi on one scale: a condition change is invisible to the trend
    h = series(np.random.default_rng(7), np.arange(12), linear)
    t, y, sd = (np.array([getattr(s, k) for s in h]) for k in ("t", "max_abs", "max_std"))
    assert segment_starts(t, y, sd)[0] == [0]


def test_healthy_valve_has_no_significant_trend_and_no_warning():
    rng = np.random.default_rng(8)
    warned, trends = 0, 0
    for _ in range(100):
        p = prognose(series(rng, np.arange(30), lambda d: 5e-4))
        trends += p.max_abs.status == "forecast"
        warned += bool(p.warning(29 * DAY_S, 14 * DAY_S))
    assert warned == 0
    assert trends <= 12       # the rate test is one-sided at 5 %, and a curvature may be kept at 5 %


def test_warning_when_the_interval_reaches_into_the_horizon():
    p = prognose(series(np.random.default_rng(9), np.arange(12), linear))
    f = p.max_abs
    now = 11 * DAY_S
    assert p.warning(now, f.lower_t - now + 1.0)
    assert p.warning(now, f.lower_t - now - 1.0) == ""


def test_crossed_trend_and_too_few_windows():
    crossed = prognose(series(np.random.default_rng(10), np.arange(10, 30), linear)).max_abs
    assert crossed.status == "crossed"
    assert abs(crossed.crossing_t - 20 * DAY_S) < 1.0 * DAY_S
    few = prognose(series(np.random.default_rng(10), np.arange(3), linear)).max_abs
    assert few.status == "too_few" and math.isnan(few.crossing_t)
    empty = prognose([])
    assert empty.max_abs.status == "too_few" and empty.n_samples == 0


def test_located_series_follows_the_deposit_cell():
    p = prognose(series(np.random.default_rng(11), np.arange(12), linear))
    assert abs(p.located_v - 0.30) < 0.002
    assert p.located.status == "forecast"
    assert p.located.lower_t <= true_crossing_s(linear) <= p.located.upper_t


def test_cone_holds_the_estimate_and_widens_away_from_the_data():
    f = prognose(series(np.random.default_rng(12), np.arange(12), linear)).max_abs
    t = np.array([5, 11, f.crossing_t / DAY_S, 40]) * DAY_S
    mean, lo, hi = f.cone(t)
    assert mean[2] == pytest.approx(TAU, abs=1e-9)
    width = hi - lo
    assert np.all(lo <= mean) and np.all(mean <= hi) and width[3] > width[2] > width[1]


def test_unknown_window_std_falls_back_to_the_scatter():
    rng = np.random.default_rng(13)
    hits = 0
    for _ in range(40):
        h = [HealthSample(s.t, s.v, s.delta_psi, np.full(s.v.size, np.nan), s.tau)
             for s in series(rng, np.arange(12), linear)]
        f = prognose(h).max_abs
        hits += f.status == "forecast" and f.lower_t <= true_crossing_s(linear) <= f.upper_t
    assert hits >= 31        # 0.9 nominal; 31 of 40 is its lower 1 % binomial bound


@pytest.mark.parametrize("doc", [
    {"t": 0.0, "v": [0.1, 0.2], "delta_psi": [0.0], "std": [0.0, 0.0], "tau": 0.02},
    {"t": float("nan"), "v": [0.1, 0.2], "delta_psi": [0.0, 0.0], "std": [0.0, 0.0], "tau": 0.02},
    {"t": 0.0, "v": [0.2, 0.1], "delta_psi": [0.0, 0.0], "std": [0.0, 0.0], "tau": 0.02},
    {"t": 0.0, "v": [0.1, 0.2], "delta_psi": [0.0, float("inf")], "std": [0.0, 0.0], "tau": 0.02},
    {"t": 0.0, "v": [0.1, 0.2], "delta_psi": [0.0, 0.0], "std": [0.0, 0.0], "tau": -1},
    {"t": 0.0, "v": [0.1, 0.2], "delta_psi": [0.0, 0.0], "std": [0.0, 0.0]},
    {"t": 0.0, "v": [0.1, 0.2], "delta_psi": [0.0, 0.0], "std": [0.0, 0.0], "tau": 0.02, "std_ref": [0.0]},
])
def test_malformed_samples_are_refused(doc):
    with pytest.raises((ValueError, KeyError, TypeError)):
        HealthSample.from_json(doc)


def test_the_references_error_widens_the_level_not_the_rate():
    h = series(np.random.default_rng(15), np.arange(12), linear)
    ref = 2e-3                                        # one offset of the whole series, as large as 2 sd
    with_ref = [HealthSample(s.t, s.v, s.delta_psi, s.std, s.tau, np.full(s.v.size, ref)) for s in h]
    a, b = prognose(h).max_abs, prognose(with_ref).max_abs
    assert b.rate_se_per_day == pytest.approx(a.rate_se_per_day, rel=1e-9)
    assert b.crossing_t == pytest.approx(a.crossing_t, rel=1e-9)
    # the level's variance grows by (at least) ref², everywhere: the band's half-width is q sqrt(se² + c²), c >= ref
    t = np.array([b.t_last, b.crossing_t])
    _, lo, hi = b.cone(t)
    _, lo0, hi0 = a.cone(t)
    half, half0 = (hi - lo) / 2, (hi0 - lo0) / 2
    assert np.all(half >= np.sqrt(half0**2 + (b.q * ref) ** 2) * (1 - 1e-9))
    assert b.lower_t < a.lower_t and b.upper_t > a.upper_t


def test_json_round_trip():
    s = series(np.random.default_rng(14), [3.0], linear)[0]
    back = HealthSample.from_json(s.as_json())
    assert back.t == s.t and np.array_equal(back.delta_psi, s.delta_psi) and back.max_abs == s.max_abs
    assert back.std_ref is None
    r = HealthSample(s.t, s.v, s.delta_psi, s.std, s.tau, s.std * 0.5)
    assert np.array_equal(HealthSample.from_json(r.as_json()).std_ref, r.std_ref)


@pytest.mark.parametrize("kw", [dict(level=1.0), dict(level=0.3), dict(min_points=2), dict(reset_z=0.0),
                                dict(reset_fraction=0.0), dict(horizon_s=float("nan"))])
def test_bad_config_is_refused(kw):
    with pytest.raises(ValueError):
        PrognosisConfig(**kw)


def test_a_compressed_clock_gives_the_same_interval_in_its_own_units():
    # a live run compressed in time: one deposit day every 409.6 s of the node clock
    h = series(np.random.default_rng(16), np.arange(12), linear)
    k = 409.6 / DAY_S
    fast = prognose([HealthSample(s.t * k, s.v, s.delta_psi, s.std, s.tau) for s in h]).max_abs
    slow = prognose(h).max_abs
    assert fast.status == slow.status == "forecast"
    for a, b in ((fast.lower_t, slow.lower_t), (fast.crossing_t, slow.crossing_t), (fast.upper_t, slow.upper_t)):
        assert a == pytest.approx(b * k, rel=1e-6)
    assert fast.upper_t - fast.lower_t > 0.2 * 409.6          # a day-scale interval, not one point
