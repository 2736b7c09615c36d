"""The outer loop at its design rate on a faster stream: integer hold factor or a refusal with the
reason; stepping every m-th sample with a hold is the sampled-data loop the design assumes."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from gt_control.rate import RateError, StepClock, hold_factor
from gt_control.runtime import ControllerRuntime


@pytest.mark.parametrize("signal_dt, design_dt, m", [(0.1, 0.2, 2), (0.1, 0.3, 3), (0.25, 0.25, 1),
                                                     (0.05, 0.25, 5), (0.1, 0.1 * 7, 7)])
def test_integer_ratios_give_the_hold_factor(signal_dt, design_dt, m):
    assert hold_factor(signal_dt, design_dt) == m


@pytest.mark.parametrize("signal_dt, design_dt, words", [
    (0.1, 0.25, "not an integer multiple"),     # chapter 5's 0.25 s on a 10 Hz stream
    (0.25, 0.1, "not an integer multiple"),     # a design faster than the data
    (0.1, math.inf, "finite"),
    (-0.1, 0.2, "finite"),
])
def test_other_ratios_are_refused_with_the_reason(signal_dt, design_dt, words):
    with pytest.raises(RateError, match=words):
        hold_factor(signal_dt, design_dt)


def test_step_clock_steps_every_factor_samples_and_reanchors_on_gaps_and_restarts():
    c = StepClock(3)
    idx = [10, 11, 12, 13, 14, 15, 16, 20, 21, 22, 23, 5, 6, 7, 8]
    got = [k for k in idx if c.due(k)]
    #      grid 10,13,16 | gap to 20: steps, re-anchors | 23 | restart at 5 | 8
    assert got == [10, 13, 16, 20, 23, 5, 8]
    with pytest.raises(RateError):
        StepClock(0)


def test_stepping_every_m_samples_with_hold_is_the_design_rate_loop():
    """Fast simulation (0.1 s, the real runtime stepped on StepClock samples, output held) equals the loop
    simulated at the design period 0.2 s with the plant discretised by ZOH at 0.2 s, at every design
    instant; stepping on every fast sample (no hold) is a different, wrong loop."""
    A, B, C = np.array([[-1.0, 1.0], [0.0, -3.0]]), np.array([[0.0], [3.0]]), np.array([[1.0, 0.0]])
    Ts, dt, m = 0.2, 0.1, 2
    K = control.ss(control.tf([0.8, -0.6], [1.0, -1.0], Ts))          # a PI at the design period
    slow = cont2discrete((A, B, C, np.zeros((1, 1))), Ts, method="zoh")
    fast = cont2discrete((A, B, C, np.zeros((1, 1))), dt, method="zoh")

    def run(sys_d, n, clock):
        Ad, Bd = sys_d[0], sys_d[1]
        rt = ControllerRuntime(K, [50.0], [1e3])
        rt.set_point([1.0], [0.0], [1.0], [1.0])
        x, u, ys, us = np.array([0.5, -0.2]), 0.0, [], []
        for k in range(n):
            y = float((C @ x)[0])
            if clock is None or clock.due(k):
                u = -rt.step([y])[0]
            ys.append(y)
            us.append(u)
            x = Ad @ x + (Bd * u).ravel()
        return np.array(ys), np.array(us)

    n = 60
    y_slow, u_slow = run(slow, n, None)
    y_fast, u_fast = run(fast, n * m, StepClock(m))
    np.testing.assert_allclose(y_fast[::m], y_slow, atol=1e-12)
    np.testing.assert_allclose(u_fast[::m], u_slow, atol=1e-12)
    np.testing.assert_allclose(u_fast[1::m], u_fast[::m], atol=0)      # held between steps
    assert np.max(np.abs(np.diff(u_slow))) > 1e-3                       # and it does move at the steps
    y_every, _ = run(fast, n * m, None)                                 # no hold: not the designed loop
    assert np.max(np.abs(y_every[::m] - y_slow)) > 1e-2
