"""The load the loop is scheduled on: a first-order low pass of the measured load."""
from __future__ import annotations

import math

import pytest

from gt_control.load_filter import low_pass


def test_the_first_sample_and_no_filter_pass_the_load_through():
    assert low_pass(None, 0.6, 0.1, 10.0) == 0.6
    assert low_pass(math.nan, 0.6, 0.1, 10.0) == 0.6
    assert low_pass(0.5, 0.6, 0.1, 0.0) == 0.6
    assert low_pass(0.5, 0.6, None, 10.0) == 0.6          # sample period not known yet


def test_a_step_moves_by_one_minus_exp_of_dt_over_tf():
    assert low_pass(0.5, 0.6, 0.1, 10.0) == pytest.approx(0.5 + 0.1 * (1 - math.exp(-0.01)))
    x = 0.5
    for _ in range(100):                                  # 10 s = one time constant
        x = low_pass(x, 0.6, 0.1, 10.0)
    assert x == pytest.approx(0.6 - 0.1 * math.exp(-1.0))
