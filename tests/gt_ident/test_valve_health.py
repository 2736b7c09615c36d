"""Valve-health metric Delta Psi (3.6.4) on models with known nonlinearities; baseline file I/O."""
from __future__ import annotations

import json

import numpy as np
import pytest

from gt_ident.hammerstein.model import HammersteinModel, IdentificationError
from gt_ident.hammerstein.rbf import make_grid
from gt_ident.hammerstein.valve_health import (
    DEFAULT_TAU,
    ValveBaseline,
    compare,
    h2_gain,
    make_baseline,
    psi_curve,
    true_delta_psi,
)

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
    return -k * np.exp(-(((w - 0.34) / 0.015) ** 2))


def test_psi_is_the_trapezoidal_integral():
    v = np.linspace(0.3, 0.36, 301)
    h = 0.015
    psi = psi_curve(v - W_BAR, v, h)
    exact = (0.5 * (v - W_BAR) ** 2 - 0.5 * (v[0] - W_BAR) ** 2) / h
    assert np.max(np.abs(psi - exact)) < 1e-12  # trapezoid is exact for a linear integrand
    assert psi[0] == 0.0


def test_identical_model_no_alarm():
    m = model_with(healthy)
    base = make_baseline(m)
    res = compare(m, base)
    assert res.max_abs < 1e-12 and not res.contaminated and res.tau == DEFAULT_TAU


def test_gain_split_does_not_matter():
    base = make_baseline(model_with(healthy))
    # same input-output model, gain moved between G and delta
    res = compare(model_with(healthy, gain=3.7), base)
    assert res.max_abs < 1e-9


def test_local_distortion_detected_with_the_right_shape_and_size():
    m1 = model_with(healthy)
    base = make_baseline(m1)
    m2 = model_with(lambda w: healthy(w) + bump(w))
    res = compare(m2, base)
    assert res.contaminated and res.max_abs >= 0.02
    # Delta Psi is the integral of the difference of the (zero-at-w_bar) nonlinearities
    d = (bump(res.v) - bump(np.array([W_BAR]))[0])
    ref = psi_curve(d, res.v, base.h)
    # the RBF expansion (M = 9) approximates the narrow bump: shape and size, not exactly
    assert np.corrcoef(res.delta_psi, ref)[0, 1] > 0.98
    assert res.max_abs == pytest.approx(np.max(np.abs(ref)), rel=0.15)
    assert 0.33 < res.argmax_v <= 0.37  # accumulates across the bump at 0.34


def test_true_delta_psi_sign_and_units():
    v = np.linspace(0.3, 0.36, 101)
    t = true_delta_psi(v, np.full(v.size, 0.01), h=0.01)
    assert t[-1] == pytest.approx(-0.06)  # -integral of 0.01 over 0.06 in units of 0.01


def test_baseline_roundtrip(tmp_path):
    base = make_baseline(model_with(healthy), tau=0.03)
    p = base.save(tmp_path / "sub" / "baseline.json")
    back = ValveBaseline.load(p)
    assert np.array_equal(back.v, base.v) and np.array_equal(back.psi, base.psi)
    assert back.tau == 0.03 and back.h == base.h and back.g_h2 == base.g_h2
    m2 = model_with(lambda w: healthy(w) + bump(w))
    assert compare(m2, back).max_abs == pytest.approx(compare(m2, base).max_abs)


def test_corrupt_baseline_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(IdentificationError):
        ValveBaseline.load(bad)
    bad.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(IdentificationError, match="not a valve baseline"):
        ValveBaseline.load(bad)
    base = make_baseline(model_with(healthy))
    p = base.save(tmp_path / "b.json")
    doc = json.loads(p.read_text())
    doc["psi"][3] = None
    p.write_text(json.dumps(doc))
    with pytest.raises(IdentificationError, match="corrupt"):
        ValveBaseline.load(p)
    with pytest.raises(IdentificationError):
        ValveBaseline.load(tmp_path / "missing.json")


def test_non_overlapping_ranges_rejected():
    base = make_baseline(model_with(healthy, w_exc=(0.29, 0.37)))
    other = model_with(healthy, w_exc=(0.36, 0.38))
    with pytest.raises(IdentificationError, match="overlap"):
        compare(other, base)


def test_grid_must_be_finer_than_basis():
    with pytest.raises(IdentificationError, match="R > M"):
        make_baseline(model_with(healthy), R=5)


def test_h2_gain_of_unstable_plant_rejected():
    m = model_with(healthy)
    bad = m.with_params(a=np.array([-2.5, 1.0]))
    with pytest.raises(IdentificationError):
        h2_gain(bad)
    assert h2_gain(m) > 0
