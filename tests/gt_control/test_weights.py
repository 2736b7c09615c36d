"""Design weights (weights.py): augmentation shape, relative weights make the design scale-invariant."""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_plants as sp  # noqa: E402

from gt_control.h2 import H2AssumptionError, check_assumptions, h2syn_discrete, hinf_norm  # noqa: E402
from gt_control.weights import DesignWeights, augment, effective_weights, peak_gains  # noqa: E402


def rescale(P, s_w, s_u, s_z, s_y):
    """The same plant in other units: w' = s_w w, u' = S_u u, z' = S_z z, y' = S_y y."""
    Su_inv, Sz, Sy = np.diag(1 / np.asarray(s_u)), np.diag(s_z), np.diag(s_y)
    return replace(P, B1=P.B1 / s_w, B2=P.B2 @ Su_inv, C1=Sz @ P.C1, C2=Sy @ P.C2,
                   D11=Sz @ P.D11 / s_w, D12=Sz @ P.D12 @ Su_inv, D21=Sy @ P.D21 / s_w,
                   D22=Sy @ P.D22 @ Su_inv)


def test_augmented_plant_shape_and_assumptions():
    P = sp.plant(0.6)
    Pa = augment(P, DesignWeights())
    assert Pa.n == P.n + 1                               # disturbance filter state
    assert (Pa.n_w, Pa.n_u, Pa.n_z, Pa.n_y) == (2, 2, 4, 1)
    check_assumptions(Pa)                                 # 7-11 hold after weighting
    Pw = augment(P, DesignWeights(disturbance_pole=None))
    assert Pw.n == P.n
    # the filter has unit DC gain: w -> z1 DC gain unchanged (up to the weight q1)
    q, _, _ = effective_weights(P, DesignWeights())
    dc_raw = (P.C1 @ np.linalg.solve(np.eye(P.n) - P.A, P.B1))[0, 0]
    dc_aug = (Pa.C1 @ np.linalg.solve(np.eye(Pa.n) - Pa.A, Pa.B1))[0, 0]
    assert dc_aug == pytest.approx(q[0] * dc_raw, rel=1e-9)


def test_peak_gains_match_ab13dd_per_channel():
    P = sp.plant(0.5)
    g = peak_gains(P.A, P.B2, P.C1, P.D12)
    for i in range(2):
        for j in range(2):
            h = hinf_norm(P.A, P.B2[:, j:j + 1], P.C1[i:i + 1], P.D12[i:i + 1, j:j + 1])
            assert g[i, j] <= h * (1 + 1e-9) and g[i, j] == pytest.approx(h, rel=1e-2)


def test_relative_weights_make_the_controller_scale_invariant():
    P = sp.plant(0.6)
    s_w, s_u, s_z, s_y = 5.5, (58.8, 0.02), (0.04, 7.0), (0.1, 2.0, 3.0)
    P2 = rescale(P, s_w, s_u, s_z, s_y)
    K = h2syn_discrete(augment(P, DesignWeights())).controller
    K2 = h2syn_discrete(augment(P2, DesignWeights())).controller
    for x in (0.0, 0.01, 0.1, 0.5, 1.0, 2.0, np.pi):
        z = np.exp(1j * x)
        expected = np.diag(s_u) @ K(z) / s_y[0]          # K' = S_u K S_y^-1 on y1
        assert np.allclose(K2(z), expected, rtol=1e-6, atol=1e-9 * np.max(np.abs(expected)))
    # absolute weights are not invariant: the same numbers mean something else in other units
    Ka = h2syn_discrete(augment(P, DesignWeights(relative=False))).controller
    Ka2 = h2syn_discrete(augment(P2, DesignWeights(relative=False))).controller
    assert not np.allclose(Ka2(1.0), np.diag(s_u) @ Ka(1.0) / s_y[0], rtol=1e-2)


def test_no_authority_or_no_disturbance_gain_is_a_clear_error():
    P = sp.plant(0.6)
    with pytest.raises(H2AssumptionError, match="authority"):
        augment(replace(P, B2=np.zeros_like(P.B2)))
    with pytest.raises(H2AssumptionError, match="disturbance gain"):
        augment(replace(P, B1=np.zeros_like(P.B1)))
    with pytest.raises(H2AssumptionError, match="rows"):
        augment(P, DesignWeights(rows=(5,)))
    with pytest.raises(H2AssumptionError, match="sized"):
        augment(P, DesignWeights(q=(1.0, 1.0, 1.0)))
