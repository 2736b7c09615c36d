"""gt_plant.skew.ClockSkew: median host - source over a sliding window, its range, and what it refuses."""
from __future__ import annotations

import math

import pytest

from gt_plant.errors import PlantError
from gt_plant.skew import ClockSkew

E = 1_700_000_000.0


def test_the_offset_is_the_median_so_one_slow_delivery_does_not_move_it():
    skew = ClockSkew()
    for k, delay in enumerate([0.010, 0.012, 0.011, 0.500, 0.013]):
        skew.add(E + 0.1 * k, E + 0.1 * k + delay)
    assert skew.n == 5
    assert skew.offset_s == pytest.approx(0.012, abs=1e-6)       # sorted: .010 .011 .012 .013 .500
    assert skew.spread_s == pytest.approx(0.490, abs=1e-6)       # .500 - .010


def test_an_even_window_takes_the_mean_of_the_middle_two_and_a_host_behind_is_negative():
    skew = ClockSkew()
    for d in (-2.0, -1.0, -4.0, -3.0):
        skew.add(E, E + d)
    assert skew.offset_s == pytest.approx(-2.5) and skew.spread_s == pytest.approx(3.0)


def test_only_the_newest_window_pairs_count():
    skew = ClockSkew(window=3)
    for d in (1.0, 2.0, 3.0, 10.0):
        skew.add(100.0, 100.0 + d)
    assert (skew.n, skew.window) == (3, 3)
    assert skew.offset_s == pytest.approx(3.0) and skew.spread_s == pytest.approx(8.0)   # 2, 3, 10


def test_without_pairs_offset_and_spread_are_nan():
    skew = ClockSkew()
    assert skew.n == 0 and math.isnan(skew.offset_s) and math.isnan(skew.spread_s)
    assert skew.describe() == "host - plant: no samples yet"


@pytest.mark.parametrize("source, host", [(math.nan, E), (E, math.inf), (None, E), (E, None), (True, E), ("1", E)])
def test_pairs_with_a_missing_or_non_finite_time_are_rejected(source, host):
    skew = ClockSkew()
    skew.add(source, host)
    skew.add(E, E + 0.25)
    assert (skew.n, skew.rejected, skew.offset_s) == (1, 1, pytest.approx(0.25))


def test_describe_is_one_line_with_sign_spread_and_count():
    skew = ClockSkew()
    skew.add(E, E + 0.012)
    skew.add(E + 0.1, E + 0.1 + 0.018)
    assert skew.describe() == "host - plant +0.015 s (spread 0.006 s, 2 samples)"


@pytest.mark.parametrize("window", [0, -1, 2.5, True, None])
def test_a_window_that_cannot_work_is_refused(window):
    with pytest.raises(PlantError, match="window must be an int >= 1"):
        ClockSkew(window)
