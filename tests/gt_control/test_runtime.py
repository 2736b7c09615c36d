"""Controller runtime: exact state-space stepping with scalings, saturation, rate limit, ramp."""
from __future__ import annotations

import sys
from pathlib import Path

import control
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_plants as sp  # noqa: E402

from gt_control.h2 import h2syn_discrete  # noqa: E402
from gt_control.runtime import ControllerRuntime  # noqa: E402
from gt_control.weights import DesignWeights, augment  # noqa: E402


@pytest.fixture(scope="module")
def K():
    return h2syn_discrete(augment(sp.plant(0.6), DesignWeights())).controller


def test_steps_equal_the_scaled_state_space_recursion(K):
    rt = ControllerRuntime(K, u_max=(1e9, 1e9), rate_max=(1e12, 1e12))
    sigma, y_bar, w_y, w_u = (1.7, 0.6), (100.0,), (2.5,), (0.4, 3.0)
    rt.set_point(sigma, y_bar, w_y, w_u)
    rng = np.random.default_rng(1)
    y = 100.0 + rng.standard_normal(200)
    A, B, C, D = (np.asarray(M) for M in (K.A, K.B, K.C, K.D))
    x = np.zeros(A.shape[0])
    for yk in y:
        yg = np.array([(yk - y_bar[0]) / w_y[0]])
        u_ref = np.array(sigma) * (C @ x + D @ yg) / np.array(w_u)
        x = A @ x + B @ yg
        u = rt.step((yk,))
        assert np.allclose(u, u_ref, rtol=1e-12, atol=1e-12)
    assert np.allclose(rt.x, x, rtol=1e-12, atol=1e-12)
    # python-control agrees on the unscaled controller too
    rt2 = ControllerRuntime(K, u_max=(1e9, 1e9), rate_max=(1e12, 1e12))
    out = np.array([rt2.step((v,)) for v in y - 100.0])
    ref = control.forced_response(K, U=(y - 100.0)[None, :]).outputs
    assert np.allclose(out.T, ref, atol=1e-10)


def test_saturation_and_rate_limit_bound_the_command(K):
    rt = ControllerRuntime(K, u_max=(0.5, 0.2), rate_max=(0.4, 0.2))   # dt = 0.25 s
    du = (0.1, 0.05)
    us = [rt.step((v,)) for v in 50.0 * np.sign(np.sin(np.arange(300) / 7.0))]
    us = np.array([(0.0, 0.0)] + us)
    d = np.abs(np.diff(us, axis=0))
    assert np.all(d <= np.array(du) * (1 + 1e-9))
    assert np.any(np.isclose(d[:, 0], du[0]))          # the rate limit is actually reached
    assert np.all(np.abs(us) <= np.array([0.5, 0.2]) + 1e-15)
    assert np.isclose(np.max(np.abs(us[:, 0])), 0.5)    # the saturation is actually reached
    assert np.isclose(np.max(np.abs(us[:, 1])), 0.2)


def test_asymmetric_limits(K):
    rt = ControllerRuntime(K, u_max=(0.3, 0.3), u_min=(-0.1, -0.2), rate_max=(100.0, 100.0))
    us = np.array([rt.step((v,)) for v in 30 * np.sin(np.arange(100) / 5.0)])
    assert us[:, 0].min() == pytest.approx(-0.1) and us[:, 0].max() == pytest.approx(0.3)
    assert us[:, 1].min() == pytest.approx(-0.2)


def test_ramp_to_zero_is_rate_limited_and_exact(K):
    rt = ControllerRuntime(K, u_max=(5.0, 5.0), rate_max=(0.8, 0.4))  # du = 0.2, 0.1 per step
    rt.u = [1.0, -0.35]
    x_before = list(rt.x)
    seq = [rt.ramp_to_zero() for _ in range(6)]
    assert seq[0] == pytest.approx((0.8, -0.25))
    assert seq[3] == pytest.approx((0.2, 0.0))
    assert seq[4] == (0.0, 0.0) and seq[5] == (0.0, 0.0)
    assert rt.at_zero and rt.x == x_before


def test_reset_zeroes_state_but_keeps_output(K):
    rt = ControllerRuntime(K, u_max=(5.0, 5.0), rate_max=(10.0, 10.0))
    for _ in range(10):
        rt.step((0.3,))
    u = list(rt.u)
    rt.reset()
    assert rt.x == [0.0] * K.nstates and rt.u == u


def test_bad_inputs_raise_and_leave_state_untouched(K):
    rt = ControllerRuntime(K, u_max=(5.0, 5.0), rate_max=(10.0, 10.0))
    rt.step((0.1,))
    x = list(rt.x)
    for bad in ((float("nan"),), (float("inf"),), (0.1, 0.2), ()):
        with pytest.raises(ValueError, match="finite"):
            rt.step(bad)
    assert rt.x == x


def test_non_finite_gain_gives_zero_command_not_nan(K):
    rt = ControllerRuntime(K, u_max=(5.0, 5.0), rate_max=(10.0, 10.0))
    rt.set_point((float("inf"), 1.0), (0.0,), (1.0,), (1.0, 1.0))
    u = rt.step((0.5,))
    assert u[0] == 0.0 and np.isfinite(u[1])


@pytest.mark.parametrize("kwargs, match", [
    (dict(u_max=(1.0,), rate_max=(1.0, 1.0)), "saturation"),
    (dict(u_max=(1.0, 1.0), rate_max=(0.0, 1.0)), "rate_max"),
    (dict(u_max=(1.0, 1.0), rate_max=(1.0, 1.0), u_min=(0.5, -1.0)), "u_min < 0"),
])
def test_invalid_limits_rejected(K, kwargs, match):
    with pytest.raises(ValueError, match=match):
        ControllerRuntime(K, **kwargs)


def test_continuous_or_nan_controller_rejected(K):
    with pytest.raises(ValueError, match="discrete"):
        ControllerRuntime(control.ss(-1.0, 1.0, [[1.0], [1.0]], [[0.0], [0.0]]), (1, 1), (1, 1))
    A = np.array(K.A)
    A[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ControllerRuntime(control.ss(A, K.B, K.C, K.D, K.dt), (1, 1), (1, 1))
