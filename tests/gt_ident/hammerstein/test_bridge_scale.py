"""The carried reference keeps the old condition's scale (`bridge_baseline`): a valve that keeps fouling
after one and after two outer-loop redesigns reads the Delta Psi the first design's own comparison gives.

Truth: the cell means (Simpson's rule) of the gain-free delta of the last window minus that of the healthy
baseline, over the healthy delta's unit least-squares slope, from the exact models' functions alone (no
bridge, no H2 scaling)."""
from __future__ import annotations

import bridge_cases as bc
import numpy as np
import pytest

from gt_ident.hammerstein.model import IdentificationError
from gt_ident.hammerstein.valve_health import ValveBaseline, bridge_baseline, compare, make_baseline


def _truth_max(center: float, depth: float) -> float:
    v = np.linspace(*bc.W_EXC, 200)
    healthy = bc.model(bc.healthy, 0, 1.0).delta
    fouled = bc.model(bc.fouled(depth, center), 0, 1.0).delta
    x = v - bc.W_BAR
    slope = float(np.dot(healthy(v), x) / np.dot(x, x))
    a, b = v[:-1], v[1:]
    diff = lambda w: fouled(w) - healthy(w)  # noqa: E731
    return float(np.max(np.abs((diff(a) + 4 * diff(0.5 * (a + b)) + diff(b)) / 6.0))) / slope


@pytest.mark.parametrize("center,depths", bc.CASES)
def test_a_valve_fouling_across_redesigns_reads_the_same_design_delta_psi(center, depths):
    case = bc.growth_case(center, depths, seed=len(depths))
    truth = _truth_max(center, depths[-1])
    assert case.same_design == pytest.approx(truth, rel=0.01)
    assert case.chained == pytest.approx(truth, rel=0.01), case


def test_unit_slope_of_a_fouled_first_window_is_not_the_old_scale():
    """What the fit of k corrects: the fouled first window's own unit slope differs from the healthy one by
    several per cent above and below the operating point, so a unit-slope reference would misread growth."""
    for center in (bc.ABOVE, bc.BELOW):
        m0 = bc.model(bc.healthy, 0, 1.0)
        ref = make_baseline(m0, covariance=bc.tiny_covariance(m0))
        last = bc.model(bc.fouled(0.03, center), 0, 1.0)
        prev = compare(last, ref, covariance=bc.tiny_covariance(last))
        first = bc.model(bc.fouled(0.03, center), 1, 3.0)
        bridged = bridge_baseline(first, prev, covariance=bc.tiny_covariance(first))
        v = np.linspace(*bc.W_EXC, 200)
        x = v - bc.W_BAR
        fouled_slope = np.dot(last.delta(v), x) / np.dot(x, x)
        healthy_slope = np.dot(m0.delta(v), x) / np.dot(x, x)
        assert abs(fouled_slope / healthy_slope - 1.0) > 0.05
        assert bridged.carried_scale == pytest.approx(fouled_slope / healthy_slope, rel=1e-3)


def test_the_scale_uncertainty_joins_the_band():
    """With the previous window's band wider, k is less certain and a later window's band wider where the
    valve changed since the bridge: an error in k scales Psi_first and, through the H2 gain, the later Psi_2
    alike, so only their difference (the growth since the bridge) carries it."""
    m0 = bc.model(bc.healthy, 0, 1.0)
    ref = make_baseline(m0, covariance=bc.tiny_covariance(m0))
    last = bc.model(bc.fouled(0.03, bc.ABOVE), 0, 1.0)
    prev = compare(last, ref, covariance=bc.tiny_covariance(last))
    first = bc.model(bc.fouled(0.03, bc.ABOVE), 1, 1.0)
    narrow = bridge_baseline(first, prev, covariance=bc.tiny_covariance(first))
    wide_prev = prev.__class__(**{**prev.__dict__, "std": prev.std + 1e-3})
    wide = bridge_baseline(first, wide_prev, covariance=bc.tiny_covariance(first))
    later = bc.model(bc.fouled(0.05, bc.ABOVE), 1, 1.0)
    s_narrow = compare(later, narrow, covariance=bc.tiny_covariance(later)).std
    judged = compare(later, wide, covariance=bc.tiny_covariance(later))
    s_wide = judged.std
    # the carried per-cell std grows by 1e-3 everywhere (in quadrature with a std ~4e-6); where the deposit
    # grew k's std adds to it, where it did not nothing
    grow = s_wide - s_narrow
    assert np.all(grow >= 0.99e-3)
    since = np.abs(judged.psi - wide.psi - np.interp(judged.v, prev.v, prev.delta_psi))
    assert np.max(grow[since > 0.8 * since.max()]) > 1.02e-3
    assert np.min(grow[since < 0.02 * since.max()]) < 1.001e-3


def test_a_window_without_psi_or_with_another_valve_is_refused():
    m0 = bc.model(bc.healthy, 0, 1.0)
    ref = make_baseline(m0, covariance=bc.tiny_covariance(m0))
    last = bc.model(bc.fouled(0.03, bc.ABOVE), 0, 1.0)
    prev = compare(last, ref, covariance=bc.tiny_covariance(last))
    first = bc.model(bc.fouled(0.03, bc.ABOVE), 1, 1.0)
    no_psi = prev.__class__(**{**prev.__dict__, "psi": np.full(prev.v.size, np.nan)})
    with pytest.raises(IdentificationError, match="no Psi_2"):
        bridge_baseline(first, no_psi, covariance=bc.tiny_covariance(first))
    mirrored = prev.__class__(**{**prev.__dict__, "psi": -prev.psi})   # a delta falling with the flow area
    with pytest.raises(IdentificationError, match="not the same valve"):
        bridge_baseline(first, mirrored, covariance=bc.tiny_covariance(first))


def test_the_scale_survives_the_file(tmp_path):
    case_first = bc.model(bc.fouled(0.03, bc.BELOW), 1, 2.0)
    m0 = bc.model(bc.healthy, 0, 1.0)
    ref = make_baseline(m0, covariance=bc.tiny_covariance(m0))
    last = bc.model(bc.fouled(0.03, bc.BELOW), 0, 1.0)
    prev = compare(last, ref, covariance=bc.tiny_covariance(last))
    bridged = bridge_baseline(case_first, prev, covariance=bc.tiny_covariance(case_first))
    back = ValveBaseline.load(bridged.save(tmp_path / "b.json"))
    assert back.carried_scale == bridged.carried_scale != 1.0
    doc = (tmp_path / "b.json").read_text().replace(f'"carried_scale": {bridged.carried_scale!r}',
                                                    '"carried_scale": -1.0')
    (tmp_path / "bad.json").write_text(doc)
    with pytest.raises(IdentificationError, match="carried_scale"):
        ValveBaseline.load(tmp_path / "bad.json")
