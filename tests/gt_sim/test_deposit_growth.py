"""Growing (3.38) deposit run compressed: true scale over days, the daily chapter-3 tests, the true
crossing day of a detection threshold, bad settings."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gt_sim.deposit_growth import (DepositGrowthConfig, daily_test, daily_tests, dispatch_load, n_tests,
                                   scale_at, schedule_days, true_crossing_day, true_max_dpsi)
from gt_sim.valve import Contamination, delta_f, f0

SINGLE = Contamination(kappa=(0.04,), c=(60.0,), sigma=(10.0,))
V_SINGLE = f0(np.linspace(40.0, 80.0, 81))          # flow-area cells; u = 60 % span is one of them


def test_scale_grows_linearly_from_onset():
    cfg = DepositGrowthConfig()
    assert scale_at(cfg, 0.0) == 0.0
    assert scale_at(cfg, 10.0) == pytest.approx(0.25)
    assert scale_at(cfg, 40.0) == pytest.approx(1.0)
    np.testing.assert_allclose(scale_at(cfg, np.array([1.0, 2.0, 3.0])), [0.025, 0.05, 0.075])
    late = DepositGrowthConfig(onset_day=5.0)
    assert scale_at(late, 3.0) == 0.0
    assert scale_at(late, 15.0) == pytest.approx(0.25)


def test_scale_accelerates():
    cfg = DepositGrowthConfig(scale_per_day=0.01, acceleration=0.001, onset_day=2.0)
    assert scale_at(cfg, 12.0) == pytest.approx(0.01 * 10 + 0.001 * 100)
    assert scale_at(cfg, 22.0) == pytest.approx(0.01 * 20 + 0.001 * 400)


def test_cleaning_drops_the_scale_and_growth_restarts_at_the_same_rate():
    cfg = DepositGrowthConfig(onset_day=4.0, clean_day=20.0)
    assert scale_at(cfg, 19.999) == pytest.approx(0.025 * 15.999)
    assert scale_at(cfg, 20.0) == 0.0
    assert scale_at(cfg, 24.0) == pytest.approx(0.1)
    assert scale_at(cfg, 30.0) == pytest.approx(0.25)


def test_schedule_has_one_test_per_slot_ending_at_the_slot_end():
    cfg = DepositGrowthConfig()
    assert n_tests(cfg) == 40
    np.testing.assert_allclose(schedule_days(cfg), np.arange(1.0, 41.0))
    assert scale_at(cfg, schedule_days(cfg)[-1]) == pytest.approx(1.0)
    every_other = DepositGrowthConfig(days=9.0, tests_per_day=0.5)
    np.testing.assert_allclose(schedule_days(every_other), [2.0, 4.0, 6.0, 8.0])


@pytest.fixture(scope="module")
def small():
    return DepositGrowthConfig(days=3.0, n_samples=600, seed=7)


@pytest.fixture(scope="module")
def tests3(small):
    return list(daily_tests(small, keep_approach=True))


def test_daily_tests_follow_the_schedule_and_the_true_scale(small, tests3):
    assert [t.index for t in tests3] == [0, 1, 2]
    for t in tests3:
        assert t.day == pytest.approx(t.index + 1.0)
        assert t.t_s == pytest.approx(86400.0 * t.day)
        assert t.scale == pytest.approx(scale_at(small, t.day))
        assert small.dispatch_loads[0] <= t.dispatch_load <= small.dispatch_loads[1]
        assert t.dispatch_load == dispatch_load(small, t.index)
    assert len({round(t.dispatch_load, 6) for t in tests3}) == 3


def test_record_is_the_experiment_at_the_test_load_with_the_day_scale(small, tests3):
    for t in tests3:
        rec = t.record
        assert len(rec) == 600 and rec.dt == pytest.approx(0.1)
        assert np.mean(rec.load_fraction) == pytest.approx(small.test_load, abs=0.005)
        assert 3.5 < np.max(np.abs(rec.r_e)) <= 4.0
        # the deposit is the day's scale of (3.38), constant over the test
        np.testing.assert_allclose(rec.delta_f, t.scale * delta_f(rec.fuel_demand, small.deposit), rtol=1e-9)


def test_approach_ramps_from_the_dispatch_load_to_the_test_load(small, tests3):
    for t in tests3:
        a = t.approach
        assert a is not None and len(a) == 1200
        assert np.all(a.r_e == 0.0)
        assert np.mean(a.load_fraction[:100]) == pytest.approx(t.dispatch_load, abs=0.005)
        assert np.mean(a.load_fraction[-100:]) == pytest.approx(small.test_load, abs=0.005)
    assert next(daily_tests(small)).approach is None


def test_tests_are_reproducible_independent_and_seeded(small, tests3):
    again = daily_test(small, 1)
    np.testing.assert_array_equal(again.record.n_gp, tests3[1].record.n_gp)
    longer = daily_test(DepositGrowthConfig(days=5.0, n_samples=600, seed=7), 1)
    np.testing.assert_array_equal(longer.record.n_gp, tests3[1].record.n_gp)
    other = daily_test(DepositGrowthConfig(days=3.0, n_samples=600, seed=8), 1)
    assert other.dispatch_load != tests3[1].dispatch_load
    assert not np.array_equal(other.record.r_e, tests3[1].record.r_e)
    assert not np.array_equal(tests3[0].record.r_e, tests3[1].record.r_e)


def test_true_max_dpsi_of_a_single_gaussian_is_its_peak():
    assert true_max_dpsi(V_SINGLE, 0.5, deposit=SINGLE) == pytest.approx(0.02, rel=1e-6)
    assert true_max_dpsi(V_SINGLE, 0.0, deposit=SINGLE) == 0.0
    dense = f0(np.linspace(0.0, 100.0, 20001))
    u = np.linspace(0.0, 100.0, 200001)
    assert true_max_dpsi(dense, 1.0) == pytest.approx(float(np.max(delta_f(u))), rel=1e-6)


def test_true_crossing_day_single_gaussian_by_hand():
    # 0.04 s(t) = tau = 0.02  <=>  s(t) = 0.5
    lin = DepositGrowthConfig(deposit=SINGLE)
    assert true_crossing_day(lin, V_SINGLE, 0.02) == pytest.approx(20.0, abs=1e-6)
    late = DepositGrowthConfig(deposit=SINGLE, onset_day=5.0)
    assert true_crossing_day(late, V_SINGLE, 0.02) == pytest.approx(25.0, abs=1e-6)
    acc = DepositGrowthConfig(deposit=SINGLE, scale_per_day=0.01, acceleration=0.001)
    tau_day = (-0.01 + math.sqrt(0.01**2 + 4 * 0.001 * 0.5)) / (2 * 0.001)
    assert true_crossing_day(acc, V_SINGLE, 0.02) == pytest.approx(tau_day, abs=1e-6)
    assert math.isnan(true_crossing_day(lin, V_SINGLE, 0.04 * 1.01))


def test_true_crossing_day_after_cleaning():
    cleaned = DepositGrowthConfig(deposit=SINGLE, days=50.0, clean_day=22.0)
    assert true_crossing_day(cleaned, V_SINGLE, 0.02) == pytest.approx(42.0, abs=1e-6)
    assert true_crossing_day(cleaned, V_SINGLE, 0.02, after_day=0.0) == pytest.approx(20.0, abs=1e-6)
    assert true_crossing_day(cleaned, V_SINGLE, 0.02, after_day=21.0) == pytest.approx(21.0)
    short = DepositGrowthConfig(deposit=SINGLE, clean_day=22.0)
    assert math.isnan(true_crossing_day(short, V_SINGLE, 0.02))


@pytest.mark.parametrize("kw", [
    {"days": 0.0}, {"days": -1.0}, {"days": float("nan")}, {"days": 0.5},
    {"tests_per_day": 0.0}, {"tests_per_day": 100.0},
    {"scale_per_day": -0.01}, {"acceleration": -1e-4},
    {"onset_day": -1.0}, {"onset_day": 40.0},
    {"clean_day": 0.0}, {"onset_day": 5.0, "clean_day": 5.0}, {"clean_day": 40.0}, {"clean_day": float("inf")},
    {"test_load": 0.95}, {"dispatch_loads": (0.9, 0.5)}, {"dispatch_loads": (0.3, 0.6)}, {"dispatch_loads": (0.5,)},
    {"approach_s": 50.0}, {"hold_s": -1.0}, {"ramp_per_s": 0.0}, {"ramp_per_s": 0.001},
    {"n_samples": 0}, {"n_samples": 1.5}, {"sample_rate_hz": 20.0}, {"seed": -1}, {"seed": True},
    {"deposit": Contamination(scale=2.0)}, {"valve": None},
])
def test_bad_config_raises(kw):
    with pytest.raises(ValueError):
        DepositGrowthConfig(**kw)


def test_bad_arguments_raise():
    cfg = DepositGrowthConfig(deposit=SINGLE)
    for bad in (lambda: true_crossing_day(cfg, V_SINGLE, 0.0), lambda: true_crossing_day(cfg, V_SINGLE, 0.02, 41.0),
                lambda: true_max_dpsi(np.array([1.5]), 1.0), lambda: true_max_dpsi(np.array([]), 1.0),
                lambda: true_max_dpsi(V_SINGLE, -1.0), lambda: scale_at(cfg, float("nan")),
                lambda: daily_test(cfg, 40), lambda: daily_test(cfg, -1), lambda: dispatch_load(cfg, 1.0)):
        with pytest.raises(ValueError):
            bad()
