"""Valve map f0, contamination (3.38), inversion, bad settings."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gt_sim.valve import (DEFAULT_CONTAMINATION, Contamination, ValveParams, delta_f, df0, f, f0,
                          f_scalar, invert_f)


def test_f0_is_monotonic_4th_order_from_0_to_1():
    u = np.linspace(0.0, 100.0, 2001)
    v = f0(u)
    assert v[0] == 0.0
    assert v[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(v) > 0.0)
    # exactly a 4th-order polynomial without constant term
    coef = np.polyfit(u / 100.0, v, 4)
    assert coef[-1] == pytest.approx(0.0, abs=1e-10)
    np.testing.assert_allclose(coef[::-1][1:], ValveParams().alpha, atol=1e-9)


def test_df0_matches_numerical_derivative():
    u = np.linspace(1.0, 99.0, 99)
    num = (f0(u + 1e-4) - f0(u - 1e-4)) / 2e-4
    np.testing.assert_allclose(df0(u), num, rtol=1e-7)


def test_delta_f_defaults_follow_3_38():
    c = DEFAULT_CONTAMINATION
    assert c.kappa == (0.02, 0.03) and c.c == (55.0, 60.0) and c.sigma == (20.0, 10.0)
    u = 57.0
    expect = 0.02 * math.exp(-(2.0**2) / 20.0) + 0.03 * math.exp(-(3.0**2) / 10.0)
    assert float(delta_f(u, c)) == pytest.approx(expect, rel=1e-12)
    assert float(delta_f(u, Contamination(scale=2.0))) == pytest.approx(2 * expect, rel=1e-12)
    assert float(delta_f(20.0, c)) < 1e-10
    assert np.all(delta_f(np.linspace(0, 100, 11), None) == 0.0)
    nom, d = f_scalar(u, ValveParams().alpha, c)
    assert nom == pytest.approx(float(f0(u)), rel=1e-14) and d == pytest.approx(expect, rel=1e-12)


def test_contamination_flattens_f_and_removes_about_ten_percent_area():
    u = np.linspace(45.0, 65.0, 2001)
    slope = np.gradient(f(u, cont=DEFAULT_CONTAMINATION), u)
    nominal = df0(u)
    band = (u >= 50.0) & (u <= 58.0)
    # a near-flat stretch: the local gain drops below 50 % of the nominal valve's
    assert np.min(slope[band] / nominal[band]) < 0.5
    # remains monotonic (no reversal) with the default deposit
    assert np.all(slope > 0.0)
    loss = delta_f(58.0) / f0(58.0)
    assert 0.07 < float(loss) < 0.13


@pytest.mark.parametrize("cont_u", [40.0, 54.0, 71.3])
def test_invert_f_roundtrip(cont_u):
    for cont in (None, DEFAULT_CONTAMINATION):
        w = float(f(cont_u, cont=cont))
        assert invert_f(w, cont=cont) == pytest.approx(cont_u, abs=1e-8)


def test_invert_f_out_of_range():
    with pytest.raises(ValueError, match="outside"):
        invert_f(1.2)
    with pytest.raises(ValueError, match="finite"):
        invert_f(float("nan"))


@pytest.mark.parametrize("kwargs, msg", [
    (dict(kappa=(-0.01, 0.03)), "kappa"),
    (dict(sigma=(20.0, -10.0)), "sigma"),
    (dict(sigma=(20.0, 0.0)), "sigma"),
    (dict(kappa=(float("nan"), 0.03)), "finite"),
    (dict(c=(55.0, float("inf"))), "finite"),
    (dict(kappa=(0.02,)), "equal length"),
    (dict(scale=-1.0), "scale"),
])
def test_bad_contamination_refused(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        Contamination(**kwargs)


def test_bad_valve_params_refused():
    with pytest.raises(ValueError, match="increasing"):
        ValveParams(alpha=(0.1, -1.0, 0.0, 1.9))
    with pytest.raises(ValueError, match="4 coefficients"):
        ValveParams(alpha=(1.0, 0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tau_pos_s"):
        ValveParams(tau_pos_s=0.0)
