"""FRF (3.39) and coherence (3.40) helpers against known linear systems."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from gt_ident.hammerstein.frf import SpectralError, coherence, frf, model_response

DT = 0.1
NUM = [0.0, 0.2, 0.1]  # q^-1 (0.2 + 0.1 q^-1)
DEN = [1.0, -1.2, 0.5]


@pytest.fixture(scope="module")
def io():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(16384)
    y = lfilter(NUM, DEN, u)
    return u, y, rng


def test_frf_matches_the_true_response(io):
    u, y, _ = io
    est = frf(u, y, DT, nperseg=512)
    G = model_response(NUM, DEN, est.f_hz, DT)
    band = est.f_hz > 0.05
    assert np.max(np.abs(est.G[band] - G[band]) / np.abs(G[band])) < 0.05
    assert np.max(np.abs(est.G)) == pytest.approx(np.max(np.abs(G)), rel=0.03)


def test_frf_phase_sign(io):
    u, _, _ = io
    y = np.concatenate([[0.0], u[:-1]])  # pure one-sample delay: phase -omega dt
    est = frf(u, y, DT, nperseg=256)
    i = np.argmin(np.abs(est.f_hz - 1.0))
    assert np.angle(est.G[i]) == pytest.approx(-2 * np.pi * est.f_hz[i] * DT, abs=1e-3)


def test_coherence_linear_vs_independent(io):
    u, y, rng = io
    assert np.min(coherence(u, y, DT).gamma2[1:-1]) > 0.98
    sn = 0.5 * np.std(y)
    noisy = y + sn * rng.standard_normal(y.size)
    co = coherence(u, noisy, DT)
    G2 = np.abs(model_response(NUM, DEN, co.f_hz, DT)) ** 2
    expected = G2 / (G2 + sn**2)  # unit-variance white input, white noise of variance sn^2
    assert np.mean(np.abs(co.gamma2 - expected)) < 0.05
    assert np.mean(coherence(u, rng.standard_normal(u.size), DT).gamma2) < 0.05


@pytest.mark.parametrize(
    "u,y,err",
    [
        (np.ones(2000), np.ones(2000), "constant"),
        (np.r_[np.nan, np.zeros(1999)], np.zeros(2000), "NaN"),
        (np.zeros(100), np.zeros(100), "at least"),
        (np.zeros(2000), np.zeros(1999), "equal length"),
    ],
)
def test_bad_input(u, y, err):
    with pytest.raises(SpectralError, match=err):
        frf(u, y, DT, nperseg=256)
