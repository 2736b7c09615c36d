"""A slowly growing valve deposit (3.38) compressed in time: the scale in force, refusals, scenario keys."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gt_sim import scenario as sc
from gt_sim.excitation import CHAPTER3
from gt_sim.simulator import DAYS_PER_HOUR_MAX, NOISE_OFF, REAL_TIME_DAYS_PER_HOUR, SAMPLE_FIELDS, SimConfig, \
    Simulator, config_from_dict, simulate
from gt_sim.valve import DEFAULT_CONTAMINATION, DEFAULT_VALVE, Contamination, delta_f, f_scalar

EXAMPLE = Path(__file__).resolve().parents[2] / "gt_sim" / "config" / "deposit_growth.yaml"


def _growing(base: float = 0.2, growth: float = 0.025, days_per_hour: float = 240.0, **kw) -> SimConfig:
    return SimConfig(load_fraction=0.7, excitation=CHAPTER3, seed=4, contamination=Contamination(scale=base),
                     contamination_growth_per_day=growth, deposit_days_per_hour=days_per_hour, **kw)


def _hand_scale(base: float, growth: float, days_per_hour: float, t: np.ndarray | float, onset: float = 0.0):
    """(3.38) scale by hand: base + growth * deposit days, days = (t - onset) * days_per_hour / 3600."""
    return base + growth * ((np.asarray(t) - onset) * days_per_hour / 3600.0)


def _all(rec) -> np.ndarray:
    return np.column_stack([getattr(rec, f) for f in SAMPLE_FIELDS])


def test_scale_in_force_after_n_seconds_is_the_hand_computed_one():
    sim = Simulator(_growing())
    rec = sim.run(1200)                                    # 120 simulated s = 8 deposit days at 240 per hour
    t_last = rec.t[-1]
    assert sim.deposit_day == pytest.approx(t_last * 240.0 / 3600.0, rel=1e-12)
    assert sim.deposit_scale == pytest.approx(_hand_scale(0.2, 0.025, 240.0, t_last), rel=1e-12)
    assert sim.contamination == Contamination(scale=sim.deposit_scale)
    assert sim.contamination.scale == pytest.approx(0.2 + 0.025 * 119.9 / 15.0, rel=1e-12)
    # every sample's valve map used the scale of its own time
    per_unit = delta_f(rec.fuel_demand, Contamination(scale=1.0))
    np.testing.assert_allclose(rec.delta_f, _hand_scale(0.2, 0.025, 240.0, rec.t) * per_unit, rtol=1e-12)


def test_growth_starts_at_the_onset():
    sim = Simulator(_growing(base=0.5, growth=0.1, days_per_hour=360.0, contamination_onset_s=30.0))
    rec = sim.run(600)
    before, after = rec.t < 30.0, rec.t >= 30.0
    assert np.all(rec.delta_f[before] == 0.0)
    per_unit = delta_f(rec.fuel_demand[after], Contamination(scale=1.0))
    np.testing.assert_allclose(rec.delta_f[after], _hand_scale(0.5, 0.1, 360.0, rec.t[after], 30.0) * per_unit,
                               rtol=1e-12)
    assert sim.deposit_day == pytest.approx((rec.t[-1] - 30.0) * 0.1, rel=1e-12)


def test_constant_deposit_is_bit_identical_to_no_growth_settings():
    plain = SimConfig(load_fraction=0.7, excitation=CHAPTER3, seed=4, contamination=DEFAULT_CONTAMINATION,
                      contamination_onset_s=20.0)
    for days_per_hour in (REAL_TIME_DAYS_PER_HOUR, 240.0, 0.0):
        same = SimConfig(load_fraction=0.7, excitation=CHAPTER3, seed=4, contamination=DEFAULT_CONTAMINATION,
                         contamination_onset_s=20.0, contamination_growth_per_day=0.0,
                         deposit_days_per_hour=days_per_hour)
        assert np.array_equal(_all(simulate(plain, 800)), _all(simulate(same, 800)))
    sim = Simulator(SimConfig(contamination=DEFAULT_CONTAMINATION, deposit_days_per_hour=240.0))
    rec = sim.run(200)
    assert sim.contamination is DEFAULT_CONTAMINATION and sim.deposit_scale == 1.0
    # the valve map is the plain (3.38) one, bit for bit
    scalar = [f_scalar(u, DEFAULT_VALVE.alpha, DEFAULT_CONTAMINATION)[1] for u in rec.fuel_demand]
    assert np.array_equal(rec.delta_f, scalar)


def test_frozen_compression_holds_the_scale():
    sim = Simulator(_growing(days_per_hour=0.0))
    rec = sim.run(300)
    assert sim.deposit_scale == 0.2 and sim.deposit_day == 0.0
    np.testing.assert_allclose(rec.delta_f, delta_f(rec.fuel_demand, Contamination(scale=0.2)), rtol=1e-12)


def test_set_growth_changes_the_slope_without_a_step():
    sim = Simulator(_growing(noise=NOISE_OFF))
    sim.run(600)
    t = sim.t
    scale_now, day_now = _hand_scale(0.2, 0.025, 240.0, t), t * 240.0 / 3600.0
    sim.set_growth(0.05, 120.0)
    assert sim.deposit_scale == pytest.approx(scale_now, rel=1e-12)
    assert sim.deposit_day == pytest.approx(day_now, rel=1e-12)
    rec = sim.run(300)
    expected = scale_now + 0.05 * (rec.t - t) * 120.0 / 3600.0
    np.testing.assert_allclose(rec.delta_f, expected * delta_f(rec.fuel_demand, Contamination(scale=1.0)),
                               rtol=1e-12)
    sim.set_growth(0.0, 120.0)                          # growth stops: the grown deposit stays
    held = sim.deposit_scale
    sim.run(50)
    assert sim.deposit_scale == held and sim.contamination.scale == held


def test_set_fault_restarts_the_deposit_and_off_ends_the_growth():
    sim = Simulator(_growing())
    sim.run(300)
    sim.set_fault(Contamination(scale=1.5))
    assert sim.deposit_day == 0.0 and sim.deposit_scale == 1.5
    t0 = sim.t
    sim.run(100)
    assert sim.deposit_scale == pytest.approx(_hand_scale(1.5, 0.025, 240.0, sim.t - sim.dt, t0), rel=1e-12)
    sim.set_fault(None)
    assert sim.contamination is None and sim.deposit_day is None and sim.contamination_growth_per_day == 0.0
    sim.set_fault(Contamination(scale=0.3))
    sim.run(100)
    assert sim.deposit_scale == 0.3


@pytest.mark.parametrize("kwargs, msg", [
    (dict(contamination_growth_per_day=math.nan), "finite"),
    (dict(contamination_growth_per_day=math.inf), "finite"),
    (dict(contamination_growth_per_day=-0.01), "shrink"),
    (dict(deposit_days_per_hour=math.nan), "finite"),
    (dict(deposit_days_per_hour=-1.0), "deposit days per simulated hour"),
    (dict(deposit_days_per_hour=DAYS_PER_HOUR_MAX * 1.01), "one deposit day per simulated second"),
    (dict(contamination=None, contamination_growth_per_day=0.025), "fault is off"),
])
def test_bad_growth_config_refused(kwargs, msg):
    base = dict(contamination=DEFAULT_CONTAMINATION, contamination_growth_per_day=0.025)
    with pytest.raises(ValueError, match=msg):
        SimConfig(**{**base, **kwargs})


def test_refused_set_growth_changes_nothing():
    a, b = Simulator(_growing()), Simulator(_growing())
    a.run(100)
    b.run(100)
    for bad in ((math.nan, 240.0), (-1.0, 240.0), (0.025, -1.0), (0.025, math.inf), (0.025, 1e6)):
        with pytest.raises(ValueError):
            b.set_growth(*bad)
    healthy = Simulator(SimConfig())
    with pytest.raises(ValueError, match="fault is off"):
        healthy.set_growth(0.025, 240.0)
    assert np.array_equal(_all(a.run(200)), _all(b.run(200)))


@pytest.mark.parametrize("params, msg", [
    ({"fault_growth_per_day": "x"}, "number"),
    ({"fault_growth_per_day": math.nan}, "finite"),
    ({"fault_growth_per_day": -0.1}, ">= 0"),
    ({"fault_days_per_hour": math.inf}, "finite"),
    ({"fault_days_per_hour": -24.0}, "0..3600"),
    ({"fault_days_per_hour": 1e5}, "one deposit day per simulated second"),
    ({"fault_enabled": False}, "needs fault_enabled"),
])
def test_bad_growth_keys_refused_with_the_key(params, msg):
    good = {"fault_enabled": True, "fault_growth_per_day": 0.025, "fault_days_per_hour": 240.0}
    with pytest.raises(ValueError, match=msg):
        sc.config_from_parameters({**good, **params})


def test_growth_keys_round_trip_through_config_from_parameters():
    assert sc.PARAMETER_DEFAULTS["fault_growth_per_day"] == 0.0
    assert sc.PARAMETER_DEFAULTS["fault_days_per_hour"] == REAL_TIME_DAYS_PER_HOUR
    default = sc.config_from_parameters({})
    assert default.contamination_growth_per_day == 0.0 and default.deposit_days_per_hour == REAL_TIME_DAYS_PER_HOUR
    cfg = sc.config_from_parameters({"fault_enabled": True, "fault_scale": 0.4, "fault_onset_s": 12.0,
                                     "fault_growth_per_day": 0.03, "fault_days_per_hour": 480})
    assert cfg.contamination.scale == 0.4 and cfg.contamination_onset_s == 12.0
    assert cfg.contamination_growth_per_day == 0.03 and cfg.deposit_days_per_hour == 480.0
    assert sc.growth({"fault_enabled": False, "fault_growth_per_day": 0.0, "fault_days_per_hour": 0.0}) == (0.0, 0.0)
    plain = config_from_dict({"contamination": True, "contamination_growth_per_day": 0.03,
                              "deposit_days_per_hour": 480.0})
    assert plain.contamination_growth_per_day == 0.03 and plain.deposit_days_per_hour == 480.0
    with pytest.raises(ValueError, match="fault is off"):
        config_from_dict({"contamination_growth_per_day": 0.03})


def test_example_scenario_file():
    cfg = sc.config_from_parameters(sc.parse_scenario(EXAMPLE.read_text()))
    assert cfg.load_fraction == 0.7 and cfg.excitation.speed_ref == 4.0 == CHAPTER3.speed_ref
    assert cfg.contamination is not None and cfg.contamination.scale == 0.0
    assert cfg.contamination_growth_per_day == 0.025 and cfg.deposit_days_per_hour == 240.0
    sim = Simulator(cfg)
    sim.run(6001)                                        # 10 simulated minutes = 40 deposit days
    assert sim.deposit_day == pytest.approx(40.0) and sim.deposit_scale == pytest.approx(1.0)


def test_apply_growth_message():
    sim = Simulator(_growing())
    assert "0.05 per day" in sc.apply_growth(sim, 0.05, 240.0)
    assert sc.apply_growth(sim, 0.0, 240.0) == "deposit constant"
    assert "growing 0" not in sc.apply_fault(sim, True, 1.0, [], [], [])
